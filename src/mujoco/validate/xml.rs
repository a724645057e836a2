//! A small owned XML tree (read with `quick-xml`) and MJCF `<include>` expansion as 2.2.2 does it.

use super::{Resolver, Sources};
use quick_xml::events::{BytesStart, Event};
use quick_xml::Reader;

/// One XML element, with the file and line it came from.
#[derive(Debug)]
pub(super) struct Element {
    /// tag name
    pub name: String,
    /// attributes in file order, values unescaped
    pub attrs: Vec<(String, String)>,
    /// child elements in file order (text and comments dropped)
    pub children: Vec<Element>,
    /// index of the file in [`Sources`] (0: the model itself)
    pub file: usize,
    /// 1-based line of the start tag
    pub line: usize,
}

impl Element {
    /// The value of attribute `key`.
    pub fn attr(&self, key: &str) -> Option<&str> {
        self.attrs
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }

    /// `<geom name="torso">`, or `<geom>` when unnamed.
    pub fn describe(&self) -> String {
        match self.attr("name") {
            Some(n) => format!("<{} name=\"{n}\">", self.name),
            None => format!("<{}>", self.name),
        }
    }

    /// This element and every element below it, depth first, each with its parent's tag.
    pub fn walk<'a>(
        &'a self,
        parent: Option<&'a Element>,
        f: &mut dyn FnMut(&'a Element, Option<&'a Element>),
    ) {
        f(self, parent);
        for c in &self.children {
            c.walk(Some(self), f);
        }
    }
}

/// Parses `text` into its root element, tagging every element with `file`; `None` when it is
/// not well-formed (MuJoCo reports that with its own message).
pub(super) fn parse(text: &str, file: usize) -> Option<Element> {
    let mut reader = Reader::from_str(text);
    let mut stack: Vec<Element> = Vec::new();
    // line counting: the line at byte `counted`
    let (mut counted, mut line) = (0usize, 1usize);
    let mut line_at = |offset: usize| {
        let offset = offset.min(text.len());
        if offset > counted {
            line += text.as_bytes()[counted..offset]
                .iter()
                .filter(|&&b| b == b'\n')
                .count();
            counted = offset;
        }
        line
    };
    loop {
        let event = reader.read_event().ok()?;
        let end = usize::try_from(reader.buffer_position()).ok()?;
        match event {
            Event::Start(e) => {
                let start = end.saturating_sub(e.len() + 2);
                stack.push(element(&e, file, line_at(start))?);
            }
            Event::Empty(e) => {
                let start = end.saturating_sub(e.len() + 3);
                let elem = element(&e, file, line_at(start))?;
                match stack.last_mut() {
                    Some(parent) => parent.children.push(elem),
                    None => return Some(elem),
                }
            }
            Event::End(_) => {
                let elem = stack.pop()?;
                match stack.last_mut() {
                    Some(parent) => parent.children.push(elem),
                    None => return Some(elem),
                }
            }
            Event::Eof => return None,
            _ => {}
        }
    }
}

fn element(e: &BytesStart, file: usize, line: usize) -> Option<Element> {
    let name = String::from_utf8(e.name().as_ref().to_vec()).ok()?;
    let mut attrs = Vec::new();
    for a in e.attributes() {
        let a = a.ok()?;
        let key = String::from_utf8(a.key.as_ref().to_vec()).ok()?;
        let value = a.decode_and_unescape_value(e.decoder()).ok()?.into_owned();
        attrs.push((key, value));
    }
    Some(Element {
        name,
        attrs,
        children: Vec::new(),
        file,
        line,
    })
}

/// Replaces every `<include file="…"/>` below `elem` by the children of the included file's
/// root, recursively, as `mjIncludeXML` does: the file is the main model's folder + `file`, read
/// from the VFS first. An include that cannot be read or parsed, or that repeats a file already
/// included (`included`, compared without case), stays in place for MuJoCo to report.
pub(super) fn expand_includes(
    elem: &mut Element,
    resolver: &Resolver,
    sources: &mut Sources,
    included: &mut Vec<String>,
) {
    let mut out = Vec::with_capacity(elem.children.len());
    for mut child in std::mem::take(&mut elem.children) {
        if !child.name.eq_ignore_ascii_case("include") {
            expand_includes(&mut child, resolver, sources, included);
            out.push(child);
            continue;
        }
        let Some(file) = child.attr("file") else {
            out.push(child);
            continue;
        };
        let full = format!("{}{file}", resolver.model_dir);
        if included.iter().any(|f| f.eq_ignore_ascii_case(&full)) {
            out.push(child);
            continue;
        }
        let parsed = resolver.files.read(&full).and_then(|bytes| {
            let text = std::str::from_utf8(&bytes).ok()?;
            parse(text, sources.paths.len())
        });
        let Some(mut root) = parsed else {
            out.push(child);
            continue;
        };
        sources.paths.push(resolver.display(&full));
        included.push(full);
        expand_includes(&mut root, resolver, sources, included);
        out.append(&mut root.children);
    }
    elem.children = out;
}

//! A TOML config file as its user wrote it: the parsed table and where each key sits, so that a
//! bad value is reported at its file, line and key (`c.toml:3: [smal] batch: …`) and an unknown
//! key or value with the nearest known one ("did you mean `batch`?").
//!
//! Reading a file checks what TOML's own parser lets through: integers beyond TOML's 64 bits
//! and non-finite floats (`nan`, `inf`), which no key of this project accepts.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Errors of config files.
#[derive(Debug, thiserror::Error)]
pub enum ConfigFileError {
    /// The file cannot be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// the file
        path: PathBuf,
        /// the error
        source: std::io::Error,
    },
    /// The file is not valid TOML, or holds a value no key accepts.
    #[error("{path}:{line}:{column}: {message}")]
    Syntax {
        /// the file
        path: PathBuf,
        /// 1-based line
        line: usize,
        /// 1-based column (characters)
        column: usize,
        /// what is wrong
        message: String,
    },
    /// A key's value is refused by the table that reads it.
    #[error("{path}{}: {key}: {message}", line.map(|l| format!(":{l}")).unwrap_or_default())]
    Value {
        /// the file
        path: PathBuf,
        /// 1-based line of the key (None: the key is not in the file, e.g. a preset's value
        /// that another key conflicts with)
        line: Option<usize>,
        /// the key as `[table] dotted.key`
        key: String,
        /// what is wrong, with the allowed range
        message: String,
    },
}

/// A parsed config file.
#[derive(Clone, Debug)]
pub struct ConfigFile {
    /// the file's path (as given)
    pub path: PathBuf,
    /// its text
    pub text: String,
    /// its contents
    pub table: toml::Table,
    /// byte offset of every key in the text, by dotted path (`smal.pg.rollout`,
    /// `agent[0].joints`)
    keys: BTreeMap<String, usize>,
}

impl ConfigFile {
    /// Reads and parses `path`.
    pub fn read(path: &Path) -> Result<Self, ConfigFileError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigFileError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(path, text)
    }

    /// Parses `text`, read from `path`.
    pub fn parse(path: &Path, text: String) -> Result<Self, ConfigFileError> {
        let syntax = |offset: usize, message: String| {
            let (line, column) = line_column(&text, offset);
            ConfigFileError::Syntax {
                path: path.to_path_buf(),
                line,
                column,
                message,
            }
        };
        let mut keys = BTreeMap::new();
        match toml::de::DeTable::parse(&text) {
            Ok(top) => {
                if let Some((offset, message)) = index_table(top.get_ref(), "", &mut keys) {
                    return Err(syntax(offset, message));
                }
            }
            Err(e) => {
                let offset = e.span().map_or(0, |s| s.start);
                return Err(syntax(offset, syntax_message(&text, &e)));
            }
        }
        let table = text.parse::<toml::Table>().map_err(|e| {
            let offset = e.span().map_or(0, |s| s.start);
            syntax(offset, e.message().trim().to_string())
        })?;
        Ok(Self {
            path: path.to_path_buf(),
            text,
            table,
            keys,
        })
    }

    /// The 1-based line of the key at dotted path `key` (`smal.batch`), or of the nearest
    /// enclosing table the file names (`smal` for a key the file leaves to a preset).
    pub fn line_of(&self, key: &str) -> Option<usize> {
        let mut k = key;
        loop {
            if let Some(&offset) = self.keys.get(k) {
                return Some(line_column(&self.text, offset).0);
            }
            k = &k[..k.rfind(['.', '['])?];
        }
    }

    /// The error for `key` (dotted, inside table `table`) with `message`, at its line.
    pub fn value_error(&self, table: &str, key: &str, message: &str) -> ConfigFileError {
        let dotted = if key.is_empty() {
            table.to_string()
        } else {
            format!("{table}.{key}")
        };
        ConfigFileError::Value {
            path: self.path.clone(),
            line: self.line_of(&dotted),
            key: if key.is_empty() || key == table {
                format!("[{table}]")
            } else {
                format!("[{table}] {key}")
            },
            message: message.to_string(),
        }
    }
}

/// 1-based line and column (in characters) of byte `offset` of `text`.
pub fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().unwrap_or("").chars().count() + 1;
    (line, column)
}

fn join(prefix: &str, key: &str) -> String {
    if prefix.is_empty() {
        key.to_string()
    } else {
        format!("{prefix}.{key}")
    }
}

/// Records every key's offset under `prefix`; returns the first value no key accepts.
fn index_table(
    t: &toml::de::DeTable<'_>,
    prefix: &str,
    keys: &mut BTreeMap<String, usize>,
) -> Option<(usize, String)> {
    for (k, v) in t.iter() {
        let path = join(prefix, k.get_ref());
        keys.entry(path.clone()).or_insert(k.span().start);
        if let Some(bad) = index_value(v, &path, keys) {
            return Some(bad);
        }
    }
    None
}

fn index_value(
    v: &toml::Spanned<toml::de::DeValue<'_>>,
    path: &str,
    keys: &mut BTreeMap<String, usize>,
) -> Option<(usize, String)> {
    use toml::de::DeValue;
    match v.get_ref() {
        DeValue::Table(t) => index_table(t, path, keys),
        DeValue::Array(a) => a.into_iter().enumerate().find_map(|(i, item)| {
            let p = format!("{path}[{i}]");
            keys.entry(p.clone()).or_insert(item.span().start);
            index_value(item, &p, keys)
        }),
        DeValue::Integer(i) => (i64::from_str_radix(i.as_str(), i.radix()).is_err()).then(|| {
            (
                v.span().start,
                format!(
                    "{path}: the integer {} is beyond TOML's 64-bit range (±{})",
                    i.as_str(),
                    i64::MAX
                ),
            )
        }),
        DeValue::Float(f) => {
            let s = f.as_str().trim_start_matches(['+', '-']);
            (s == "nan" || s == "inf").then(|| {
                (
                    v.span().start,
                    format!(
                        "{path}: {} is not a finite number (no key takes nan or inf)",
                        f.as_str()
                    ),
                )
            })
        }
        _ => None,
    }
}

/// A syntax error's message, with the key named where TOML's message leaves it out.
fn syntax_message(text: &str, e: &toml::de::Error) -> String {
    let message = e.message().trim().to_string();
    if message.starts_with("duplicate key") {
        if let Some(s) = e.span() {
            let key = text.get(s.clone()).unwrap_or("").trim();
            if !key.is_empty() {
                return format!("duplicate key `{key}`: each key may appear once per table");
            }
        }
    }
    message
}

/// Edit distance between `a` and `b` in characters, a swap of two neighbours counting as one
/// edit (optimal string alignment), so `btach` is one edit from `batch`.
fn distance(a: &str, b: &str) -> usize {
    let (a, b): (Vec<char>, Vec<char>) = (a.chars().collect(), b.chars().collect());
    // d[i][j]: distance between a[..i] and b[..j]
    let mut d = vec![vec![0usize; b.len() + 1]; a.len() + 1];
    for (i, row) in d.iter_mut().enumerate() {
        row[0] = i;
    }
    for (j, v) in d[0].iter_mut().enumerate() {
        *v = j;
    }
    for i in 1..=a.len() {
        for j in 1..=b.len() {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            let mut v = (d[i - 1][j - 1] + cost)
                .min(d[i - 1][j] + 1)
                .min(d[i][j - 1] + 1);
            if i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1] {
                v = v.min(d[i - 2][j - 2] + 1);
            }
            d[i][j] = v;
        }
    }
    d[a.len()][b.len()]
}

/// The candidate nearest to `word`, if it is near enough to be a typo (at most a third of the
/// word's letters, and at least 1, edited).
pub fn did_you_mean<'a>(
    word: &str,
    candidates: impl IntoIterator<Item = &'a str>,
) -> Option<&'a str> {
    let limit = (word.chars().count() / 3).max(1);
    candidates
        .into_iter()
        .map(|c| (distance(word, c), c))
        .filter(|&(d, _)| d <= limit)
        .min_by_key(|&(d, _)| d)
        .map(|(_, c)| c)
}

/// The backticked words of `s` (serde puts names and values between backticks).
fn backticked(s: &str) -> Vec<&str> {
    s.split('`').skip(1).step_by(2).collect()
}

/// Rewrites serde's "unknown field" and "unknown variant" messages: the nearest known name
/// when one is near enough to be a typo ("did you mean"), else the known names.
pub fn friendlier(message: &str) -> String {
    let message = message.trim();
    for (prefix, noun) in [("unknown field `", "key"), ("unknown variant `", "value")] {
        let Some(rest) = message.strip_prefix(prefix) else {
            continue;
        };
        let Some(end) = rest.find('`') else {
            continue;
        };
        let (word, tail) = (&rest[..end], &rest[end + 1..]);
        let known = backticked(tail);
        let known_list = if known.is_empty() {
            String::new()
        } else {
            format!("; known {noun}s: {}", known.join(", "))
        };
        return match did_you_mean(word, known.iter().copied()) {
            Some(m) => format!("unknown {noun} `{word}`: did you mean `{m}`?"),
            None => format!("unknown {noun} `{word}`{known_list}"),
        };
    }
    message.to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<ConfigFile, ConfigFileError> {
        ConfigFile::parse(Path::new("c.toml"), text.to_string())
    }

    #[test]
    fn keys_are_found_at_their_lines() {
        let f = parse(
            "[env]\nmax_cycles = 5\n\n[smal]\nbatch = 4\npg.rollout = 8\n[[agent]]\nname = \"a\"\n",
        )
        .unwrap();
        assert_eq!(f.line_of("env.max_cycles"), Some(2));
        assert_eq!(f.line_of("smal.batch"), Some(5));
        assert_eq!(f.line_of("smal.pg.rollout"), Some(6));
        assert_eq!(f.line_of("agent[0].name"), Some(8));
        // a key the file leaves to a preset: its table's line
        assert_eq!(f.line_of("smal.hidden"), Some(4));
        assert_eq!(f.line_of("ic3net.lr"), None);
    }

    #[test]
    fn values_no_key_accepts_are_refused_at_their_line() {
        for (text, line, needle) in [
            ("[smal]\nlambda = nan\n", 2, "not a finite number"),
            ("[smal]\nx = 1\nlambda = -inf\n", 3, "-inf is not a finite"),
            (
                "[smal]\nbatch = 99999999999999999999\n",
                2,
                "beyond TOML's 64-bit",
            ),
            ("[env]\nr = [1.0, inf]\n", 2, "env.r[1]: inf"),
        ] {
            let e = parse(text).unwrap_err().to_string();
            assert!(e.starts_with(&format!("c.toml:{line}:")), "{e}");
            assert!(e.contains(needle), "{e}");
        }
    }

    #[test]
    fn syntax_errors_name_the_line_and_the_duplicate_key() {
        let e = parse("[smal]\nbatch = 1\nbatch = 2\n")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("c.toml:3:1: duplicate key `batch`"), "{e}");
        let e = parse("[smal]\nname = \"abc\n").unwrap_err().to_string();
        assert!(e.starts_with("c.toml:2:"), "{e}");
    }

    #[test]
    fn value_errors_name_the_table_the_key_and_the_line() {
        let f = parse("[smal]\nhidden = 8\nbatch = 0\n").unwrap();
        let e = f.value_error("smal", "batch", "must be ≥ 1").to_string();
        assert_eq!(e, "c.toml:3: [smal] batch: must be ≥ 1");
    }

    #[test]
    fn unknown_names_get_the_nearest_known_one() {
        let m = friendlier("unknown field `btach`, expected one of `batch`, `buffer`, `hidden`");
        assert_eq!(m, "unknown key `btach`: did you mean `batch`?");
        let m = friendlier("unknown variant `acc`, expected `pg` or `ac`");
        assert!(
            m.starts_with("unknown value `acc`: did you mean `ac`?"),
            "{m}"
        );
        let m = friendlier("unknown field `zzzzzz`, expected `batch` or `buffer`");
        assert_eq!(m, "unknown key `zzzzzz`; known keys: batch, buffer");
        assert_eq!(friendlier("invalid type"), "invalid type");
        assert_eq!(did_you_mean("lamda", ["lambda", "alpha"]), Some("lambda"));
        assert_eq!(did_you_mean("x", ["lambda"]), None);
        assert_eq!(distance("btach", "batch"), 1);
        assert_eq!(distance("kitten", "sitting"), 3);
    }
}

//! Checks a model's files before MuJoCo 2.2.2 reads them, so a broken file is refused with the
//! real reason instead of loading, blowing up later or failing with an unrelated message.
//!
//! [`check_model`] runs from every [`Model`](super::Model) constructor, before `mj_loadXML`:
//! - MJCF ([`mjcf`]): numbers finite (positions, sizes, masses, ranges, gains, ...), sizes,
//!   masses, densities and inertias ≥ 0, `<option timestep>` > 0, limited ranges ordered
//!   (`range`, `ctrlrange`, `forcerange`, `actrange`); `<include>` files are followed the way
//!   2.2.2 resolves them (relative to the main model's folder).
//! - URDF ([`urdf`]): link and joint names unique, joint types URDF's, numbers finite, of the
//!   right count and in range (masses, sizes, efforts ≥ 0), limits ordered; one tree of links
//!   (at least one link, joints between defined links, one parent per link, no cycle, one
//!   root); and the MJCF checks on its `<mujoco>` section.
//! - meshes ([`mesh`]): every OBJ and STL file the model references, resolved as 2.2.2 does
//!   (`<compiler meshdir>` and `strippath`, relative to the model's folder, the VFS first):
//!   OBJ face indices in range (2.2.2 reads past its vertex array otherwise), STL binary size
//!   against its triangle count, ASCII STL structure.
//!
//! What it does not do: anything MuJoCo already reports well. A file that is missing, that is
//! not well-formed XML, or a value that is not a number is left alone, so MuJoCo's own message
//! names it (except in URDF files, whose reader in 2.2.2 checks less: it crashes on an unknown
//! joint type, so there non-numbers are refused here too). No check refuses a model MuJoCo would compile and simulate correctly.

mod mesh;
mod mjcf;
mod urdf;
mod xml;

use super::{MjError, Result, UrdfInfo, Vfs};
use std::borrow::Cow;
use std::path::{Path, PathBuf};
use xml::Element;

/// Where MuJoCo will read a model's files from: disk, or a VFS first and disk after (as
/// `mj_loadXML` does when handed a VFS).
#[derive(Clone, Copy)]
pub(crate) struct Files<'a> {
    vfs: Option<&'a Vfs>,
}

impl<'a> Files<'a> {
    /// Files on disk only.
    pub(crate) fn disk() -> Self {
        Files { vfs: None }
    }

    /// Files in `vfs`, then on disk.
    pub(crate) fn vfs(vfs: &'a Vfs) -> Self {
        Files { vfs: Some(vfs) }
    }

    /// The bytes MuJoCo would read for `name`; `None` when it would find nothing.
    fn read(&self, name: &str) -> Option<Cow<'a, [u8]>> {
        if let Some(bytes) = self.vfs.and_then(|v| v.find(name)) {
            return Some(Cow::Borrowed(bytes));
        }
        std::fs::read(name).ok().map(Cow::Owned)
    }
}

/// Names files as MuJoCo 2.2.2 builds them, and as the user knows them.
struct Resolver<'a> {
    files: Files<'a>,
    /// the main model's folder as MuJoCo sees it (`mjuu_getfiledir`: up to the last `/`)
    model_dir: String,
    /// the main model's folder as messages show it
    display_dir: PathBuf,
}

impl Resolver<'_> {
    /// How messages name the file MuJoCo reads as `full`: below the model's folder as the
    /// model is shown, else as MuJoCo reads it.
    fn display(&self, full: &str) -> PathBuf {
        match full.strip_prefix(self.model_dir.as_str()) {
            Some(rest) if !(self.model_dir.is_empty() && is_abs(full)) => {
                self.display_dir.join(rest)
            }
            _ => PathBuf::from(full),
        }
    }

    /// `mjuu_makefullname`: an absolute file as is, else an absolute `dir` + file, else the
    /// model's folder + `dir` + file.
    fn full_name(&self, dir: &str, file: &str) -> String {
        if is_abs(file) {
            file.to_string()
        } else if is_abs(dir) {
            format!("{dir}{file}")
        } else {
            format!("{}{dir}{file}", self.model_dir)
        }
    }
}

/// `mjuu_isabspath` on Linux: starts with a slash (or a backslash, or a drive letter).
fn is_abs(path: &str) -> bool {
    let b = path.as_bytes();
    matches!(b.first(), Some(b'/') | Some(b'\\')) || (b.len() > 1 && b[1] == b':')
}

/// `mjuu_getfiledir`: everything up to and including the last `/` or `\`, or "".
fn file_dir(name: &str) -> String {
    match name.rfind(['/', '\\']) {
        Some(i) => name[..=i].to_string(),
        None => String::new(),
    }
}

/// What is wrong with a file name a model gives (`<include file>`, `<mesh file>`, a URDF mesh's
/// `filename`), as 2.2.2's VFS would take it: its name without the folder must be 1 to
/// `mjMAXVFSNAME - 1` bytes, or the VFS lookup raises an engine error inside `mj_loadXML`
/// (outside smal's error trap, so the process would end). `None`: nothing.
pub(super) fn file_name_problem(file: &str) -> Option<String> {
    let base = strip_path(file);
    let most = mujoco_sys::mjMAXVFSNAME as usize - 1;
    if base.is_empty() {
        Some(format!("\"{file}\" names a folder, not a file"))
    } else if base.len() > most {
        Some(format!(
            "the file name is {} bytes long; MuJoCo 2.2.2 takes at most {most} (without the folder)",
            base.len()
        ))
    } else {
        None
    }
}

/// `mjuu_strippath`: the name after the last `/` or `\`.
fn strip_path(name: &str) -> &str {
    name.rsplit(['/', '\\']).next().unwrap_or(name)
}

/// The files one model is made of, for messages: index 0 is the model, then its includes.
pub(super) struct Sources {
    paths: Vec<PathBuf>,
}

impl Sources {
    /// The error for a defect at `elem` (its file and line), attribute `attr`.
    fn invalid(&self, elem: &Element, attr: Option<&str>, problem: String) -> MjError {
        let mut location = elem.describe();
        if let Some(a) = attr {
            location.push(' ');
            location.push_str(a);
        }
        MjError::Invalid {
            path: self.paths[elem.file].clone(),
            location,
            problem: format!("{problem} (line {})", elem.line),
        }
    }

    /// `<mesh name="foot"> in robot.xml line 12`, for a defect in the file `elem` names.
    fn referrer(&self, elem: &Element) -> String {
        format!(
            "{} in {} line {}",
            elem.describe(),
            self.paths[elem.file].display(),
            elem.line
        )
    }
}

/// Checks the model MuJoCo will load as `name` (a path on disk, or a VFS name) and every file
/// it includes or meshes it references; `display` names the model in messages.
///
/// Returns [`MjError::Invalid`] for the first defect found; `Ok` when there is none, or when
/// the file cannot be read or parsed (MuJoCo then reports that itself).
pub(crate) fn check_model(name: &str, display: &Path, files: Files) -> Result<()> {
    let Some(bytes) = files.read(name) else {
        return Ok(());
    };
    let Ok(text) = std::str::from_utf8(&bytes) else {
        return Ok(());
    };
    let Some(mut root) = xml::parse(text, 0) else {
        return Ok(());
    };
    let resolver = Resolver {
        files,
        model_dir: file_dir(name),
        display_dir: display.parent().map(Path::to_path_buf).unwrap_or_default(),
    };
    let mut sources = Sources {
        paths: vec![display.to_path_buf()],
    };
    if root.name.eq_ignore_ascii_case("mujoco") {
        xml::expand_includes(
            &mut root,
            &resolver,
            &mut sources,
            &mut vec![name.to_string()],
        );
        mjcf::check(&root, &sources)?;
        let meshes = mjcf::mesh_files(&root);
        check_meshes(&meshes, &resolver, &sources)
    } else if root.name.eq_ignore_ascii_case("robot") {
        urdf::check(&root, &sources)?;
        if let Some(section) = root.children.iter().find(|c| c.name == "mujoco") {
            mjcf::check(section, &sources)?;
        }
        // urdf-rs is the reader of record for URDF; a file it cannot read is MuJoCo's to judge
        if let Ok(info) = UrdfInfo::parse(display, text) {
            info.check_tree(display)?;
        }
        let meshes = urdf::mesh_files(&root);
        check_meshes(&meshes, &resolver, &sources)
    } else {
        Ok(())
    }
}

/// Checks URDF text read from `path` as [`check_model_file`](super::check_model_file) checks a
/// URDF file, but for smal's own conversion (`crate::urdf`): names unique, joint types known,
/// numbers finite and in range, limits ordered, one tree of links. Meshes are left to the conversion, which finds them
/// itself (`package://` paths, folders kept).
pub fn check_urdf_text(path: &Path, text: &str) -> Result<()> {
    let sources = Sources {
        paths: vec![path.to_path_buf()],
    };
    if let Some(root) = xml::parse(text, 0) {
        if root.name.eq_ignore_ascii_case("robot") {
            urdf::check(&root, &sources)?;
        }
    }
    // urdf-rs is the reader of record for URDF; a file it cannot read, it reports
    if let Ok(info) = UrdfInfo::parse(path, text) {
        info.check_tree(path)?;
    }
    Ok(())
}

/// A mesh file a model references, as its `<mesh>` (MJCF) or `<mesh filename>` (URDF) says.
pub(super) struct MeshRef<'a> {
    /// the element that names it
    elem: &'a Element,
    /// the file as written, folder stripped when `strippath` says so
    file: String,
    /// `<compiler meshdir>`, with a trailing `/` when not empty
    meshdir: String,
}

impl<'a> MeshRef<'a> {
    /// The mesh file `file` that `elem` names, its folder stripped when `strip`
    /// (`<compiler strippath>`), looked up under `meshdir`.
    fn new(elem: &'a Element, file: &str, strip: bool, meshdir: &str) -> Self {
        MeshRef {
            elem,
            file: if strip { strip_path(file) } else { file }.to_string(),
            meshdir: meshdir.to_string(),
        }
    }
}

fn check_meshes(meshes: &[MeshRef], resolver: &Resolver, sources: &Sources) -> Result<()> {
    for m in meshes {
        let full = resolver.full_name(&m.meshdir, &m.file);
        let lower = m.file.to_ascii_lowercase();
        let kind = if lower.ends_with("obj") {
            mesh::Kind::Obj
        } else if lower.ends_with("stl") {
            mesh::Kind::Stl
        } else {
            continue;
        };
        let Some(bytes) = resolver.files.read(&full) else {
            continue; // MuJoCo names the missing file
        };
        if let Err(defect) = mesh::check(kind, &bytes) {
            return Err(MjError::Invalid {
                path: resolver.display(&full),
                location: defect.location,
                problem: format!(
                    "{} (the mesh file of {})",
                    defect.problem,
                    sources.referrer(m.elem)
                ),
            });
        }
    }
    Ok(())
}

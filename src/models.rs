//! The robot files bundled from `models/`, and resolving what a user names to a loaded model.
//!
//! A user names a model by a path (`models/ant.xml`, `~/robots/arm.urdf`) or by a bundled name
//! (`ant`, `ant.xml`, `models/ant.xml`). A file that exists on disk always wins; otherwise the
//! bundled copy is loaded through MuJoCo's VFS together with every other bundled file, so
//! `<include>`s and meshes between bundled files resolve. Sidecars (`<stem>.agents.toml`) are
//! found the same way.

use crate::mujoco::{MjError, Model, Vfs};
use std::path::{Path, PathBuf};

include!(concat!(env!("OUT_DIR"), "/bundled_models.rs"));

/// The names of the bundled model files (`.xml` and `.urdf`), sorted.
pub fn bundled_models() -> Vec<&'static str> {
    BUNDLED
        .iter()
        .map(|(n, _)| *n)
        .filter(|n| n.ends_with(".xml") || n.ends_with(".urdf"))
        .collect()
}

/// The bytes of a bundled file, by its path relative to `models/`.
pub fn bundled(name: &str) -> Option<&'static [u8]> {
    BUNDLED.iter().find(|(n, _)| *n == name).map(|(_, b)| *b)
}

/// Where a model comes from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Source {
    /// a file on disk
    File(PathBuf),
    /// a bundled file, by its path relative to `models/`
    Bundled(&'static str),
}

impl Source {
    /// Resolves what a user typed: an existing file first, then a bundled name
    /// (`ant`, `ant.xml`, `models/ant.xml`).
    pub fn resolve(spec: &str) -> Result<Source, MjError> {
        let path = Path::new(spec);
        if path.exists() {
            return Ok(Source::File(path.to_path_buf()));
        }
        let stripped = spec.strip_prefix("models/").unwrap_or(spec);
        for candidate in [stripped.to_string(), format!("{stripped}.xml")] {
            if let Some((name, _)) = BUNDLED.iter().find(|(n, _)| *n == candidate) {
                return Ok(Source::Bundled(name));
            }
        }
        Err(MjError::Load {
            path: path.to_path_buf(),
            message: format!(
                "file not found, and not a bundled model (bundled: {})",
                bundled_models().join(", ")
            ),
        })
    }

    /// How to name this source in messages.
    pub fn display(&self) -> String {
        match self {
            Source::File(p) => p.display().to_string(),
            Source::Bundled(n) => format!("models/{n} (bundled)"),
        }
    }

    /// Loads and compiles the model.
    pub fn load(&self) -> Result<Model, MjError> {
        match self {
            Source::File(p) => Model::load(p),
            Source::Bundled(name) => {
                let mut vfs = Vfs::new()?;
                for (n, bytes) in BUNDLED {
                    vfs.add(n, bytes)?;
                }
                let display = PathBuf::from(format!("models/{name}"));
                let mut model = Model::load_vfs(&vfs, name, &display)?;
                if name.ends_with(".urdf") {
                    let text = String::from_utf8_lossy(bundled(name).unwrap_or_default());
                    model.set_urdf(crate::mujoco::UrdfInfo::parse(&display, &text)?);
                }
                Ok(model)
            }
        }
    }

    /// The text of the sidecar `<stem>.agents.toml` beside the model, if there is one,
    /// with the path it was read from.
    pub fn sidecar(&self) -> Result<Option<(PathBuf, String)>, MjError> {
        match self {
            Source::File(p) => {
                let side = sidecar_path(p);
                if !side.exists() {
                    return Ok(None);
                }
                std::fs::read_to_string(&side)
                    .map(|t| Some((side.clone(), t)))
                    .map_err(|e| MjError::Load {
                        path: side,
                        message: e.to_string(),
                    })
            }
            Source::Bundled(name) => {
                let side = sidecar_path(Path::new(name));
                let key = side.to_string_lossy().replace('\\', "/");
                Ok(bundled(&key).map(|b| {
                    (
                        PathBuf::from(format!("models/{key}")),
                        String::from_utf8_lossy(b).into_owned(),
                    )
                }))
            }
        }
    }
}

/// The sidecar path of a model file: `robot.xml` → `robot.agents.toml` in the same folder.
pub fn sidecar_path(model: &Path) -> PathBuf {
    let stem = model
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    model.with_file_name(format!("{stem}.agents.toml"))
}

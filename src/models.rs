//! The robot files bundled from `models/`, and resolving what a user names to a loaded model.
//!
//! A user names a model by a path (`models/ant.xml`, `~/robots/arm.urdf`) or by a bundled name
//! (`ant`, `ant.xml`, `models/ant.xml`). A file that exists on disk always wins; otherwise the
//! bundled copy is loaded through MuJoCo's VFS together with every other bundled file, so
//! `<include>`s and meshes between bundled files resolve. Sidecars (`<stem>.agents.toml`) are
//! found the same way.

use crate::agents::{AgentsError, Sidecar};
use crate::mujoco::{MjError, Model, Vfs};
use crate::urdf::{MeshPaths, Urdf, UrdfError, UrdfOptions};
use std::path::{Path, PathBuf};

/// Errors of finding and loading a model with its sidecar.
#[derive(Debug, thiserror::Error)]
pub enum ModelsError {
    /// MuJoCo could not load the file (or a check before it refused it).
    #[error(transparent)]
    Mujoco(#[from] MjError),
    /// A URDF file could not be converted.
    #[error(transparent)]
    Urdf(#[from] UrdfError),
    /// The sidecar is not valid.
    #[error(transparent)]
    Agents(#[from] AgentsError),
}

/// A loaded model with its sidecar and, for URDF, the conversion.
pub struct Loaded {
    /// the compiled model
    pub model: Model,
    /// the sidecar and the file it came from, if there is one
    pub sidecar: Option<(Sidecar, PathBuf)>,
    /// URDF files: the conversion and the root's lift, m
    pub urdf: Option<(Urdf, f64)>,
}

impl Loaded {
    /// The MJCF text smal compiled for a URDF file (mesh files named as `paths` says); `None`
    /// for an MJCF file.
    pub fn mjcf(&self, paths: MeshPaths) -> Option<String> {
        self.urdf.as_ref().map(|(u, lift)| u.mjcf(*lift, paths))
    }
}

impl Sidecar {
    /// The URDF options of this sidecar.
    pub fn urdf_options(&self) -> UrdfOptions {
        UrdfOptions {
            floating_base: self.floating_base,
            package_path: self.package_path.clone(),
            default_effort: self.default_effort,
        }
    }
}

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

    /// Loads and compiles the model (a URDF file through [`crate::urdf`], with its sidecar's
    /// options).
    pub fn load(&self) -> Result<Model, ModelsError> {
        Ok(self.open()?.model)
    }

    /// Reads the sidecar and loads the model: an MJCF file as it is, a URDF file converted with
    /// the sidecar's URDF options.
    pub fn open(&self) -> Result<Loaded, ModelsError> {
        let sidecar = match self.sidecar()? {
            Some((path, text)) => Some((Sidecar::parse(&path, &text)?, path)),
            None => None,
        };
        let is_urdf = match self {
            Source::File(p) => p
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("urdf")),
            Source::Bundled(n) => n.to_ascii_lowercase().ends_with(".urdf"),
        };
        if !is_urdf {
            return Ok(Loaded {
                model: self.load_mjcf()?,
                sidecar,
                urdf: None,
            });
        }
        let opts = sidecar
            .as_ref()
            .map(|(s, _)| s.urdf_options())
            .unwrap_or_default();
        let (path, text) = match self {
            Source::File(p) => {
                let text = std::fs::read_to_string(p).map_err(|e| MjError::Load {
                    path: p.clone(),
                    message: e.to_string(),
                })?;
                (p.clone(), text)
            }
            Source::Bundled(n) => (
                PathBuf::from(format!("models/{n}")),
                String::from_utf8_lossy(bundled(n).unwrap_or_default()).into_owned(),
            ),
        };
        let built = crate::urdf::build(&path, &text, &opts)?;
        warn_once(&path, built.urdf.warnings());
        Ok(Loaded {
            model: built.model,
            sidecar,
            urdf: Some((built.urdf, built.lift)),
        })
    }

    /// Loads an MJCF file (or a URDF file as MuJoCo itself reads it).
    fn load_mjcf(&self) -> Result<Model, MjError> {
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

/// Prints each conversion warning to stderr once per file and warning in this process (every
/// env loads the model again; one line each is enough).
fn warn_once(path: &Path, warnings: &[String]) {
    static PRINTED: std::sync::Mutex<Option<std::collections::HashSet<(PathBuf, String)>>> =
        std::sync::Mutex::new(None);
    let mut printed = PRINTED.lock().unwrap_or_else(|e| e.into_inner());
    let printed = printed.get_or_insert_with(Default::default);
    for w in warnings {
        if printed.insert((path.to_path_buf(), w.clone())) {
            eprintln!("smal: warning: {}: {w}", path.display());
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

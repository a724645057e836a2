//! Errors of the MuJoCo layer.

use std::path::PathBuf;

/// Everything that can go wrong between smal and MuJoCo.
#[derive(Debug, thiserror::Error)]
pub enum MjError {
    /// A model file could not be read, parsed or compiled; `message` is MuJoCo's own text.
    #[error("cannot load model {path}: {message}")]
    Load {
        /// the model file (or its name in the virtual file system)
        path: PathBuf,
        /// what MuJoCo (or the URDF reader) said
        message: String,
    },
    /// A model file, a file it includes or a mesh it references holds a value that smal refuses
    /// before MuJoCo sees it (see `validate`): a number that is not finite or out of range, a
    /// reversed range, a mesh face that points past the vertices, a URDF that is not one tree.
    #[error("{path}: {location}: {problem}")]
    Invalid {
        /// the file that holds the defect (the included file or the mesh, not only the model)
        path: PathBuf,
        /// where in it: `<geom name="torso"> pos`, `face 3`, `<joint name="knee">`
        location: String,
        /// what is wrong, with the bad value and the line where known
        problem: String,
    },
    /// The run-time library is not the version the bindings were made for.
    #[error("libmujoco reports version {found}, but smal binds MuJoCo 2.2.2 (222): install Debian's libmujoco2.2.2")]
    Version {
        /// `mj_version()` of the loaded library
        found: i32,
    },
    /// `mju_error` fired inside an engine call; the data was reset and stays usable.
    #[error("MuJoCo engine error in {call}: {message}")]
    Engine {
        /// the guarded call that failed (`mj_step`, `mj_makeData`, ...)
        call: &'static str,
        /// MuJoCo's message
        message: String,
    },
    /// A name that the model does not define.
    #[error("model has no {kind} named {name:?}")]
    UnknownName {
        /// object kind (body, joint, actuator, ...)
        kind: &'static str,
        /// the name looked up
        name: String,
    },
    /// An id outside the model's range.
    #[error("{kind} id {id} out of range (model has {count})")]
    BadId {
        /// object kind
        kind: &'static str,
        /// the offending id
        id: usize,
        /// how many objects of that kind exist
        count: usize,
    },
    /// A slice handed to MuJoCo has the wrong length.
    #[error("{what}: expected length {expected}, got {got}")]
    Length {
        /// which array
        what: &'static str,
        /// length the model requires
        expected: usize,
        /// length supplied
        got: usize,
    },
    /// A value handed to MuJoCo is NaN or infinite.
    #[error("{what}[{index}] is not finite ({value})")]
    NonFinite {
        /// which array
        what: &'static str,
        /// offending entry
        index: usize,
        /// offending value
        value: f64,
    },
    /// The offscreen renderer could not be made or failed to draw (libOSMesa missing, a bad
    /// frame size, an OpenGL error).
    #[error("rendering: {0}")]
    Render(String),
    /// The virtual file system is full or a file is too large for it.
    #[error("virtual file system: {0}")]
    Vfs(String),
}

/// Result type of the MuJoCo layer.
pub type Result<T> = std::result::Result<T, MjError>;

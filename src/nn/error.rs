//! The one error type of the neural-network core.
//!
//! Every fallible operation in `nn` returns [`Result`]; the variants carry the names and shapes a
//! user needs to find the fault. It does not wrap foreign error types: their messages are kept as
//! strings so the enum stays `Clone` and comparable in tests.

use std::path::PathBuf;

/// Errors of the neural-network core.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NnError {
    /// An input to a layer does not have the shape the layer expects.
    #[error("{layer}: expected shape {expected:?}, got {got:?}")]
    ShapeMismatch {
        /// the layer (or operation) that rejected the input
        layer: String,
        /// the shape it expects
        expected: Vec<usize>,
        /// the shape it was given
        got: Vec<usize>,
    },
    /// A checkpoint could not be read or written, or is not a checkpoint of ours.
    #[error("checkpoint {path}: {message}", path = path.display())]
    Checkpoint {
        /// the checkpoint file
        path: PathBuf,
        /// what went wrong
        message: String,
    },
    /// A tensor in a checkpoint (or a parameter store) differs in shape or type from the model.
    #[error("tensor {name}: expected {expected}, got {got}")]
    TensorMismatch {
        /// the tensor's name
        name: String,
        /// what the model expects (shape and type, or "present")
        expected: String,
        /// what was found (shape and type, or "absent")
        got: String,
    },
    /// A parameter name was registered twice in one store.
    #[error("parameter {name} is already registered")]
    DuplicateParameter {
        /// the repeated name
        name: String,
    },
    /// An argument is outside the range an operation accepts.
    #[error("{what}: {message}")]
    InvalidArgument {
        /// the operation and argument
        what: String,
        /// why it was rejected
        message: String,
    },
    /// A finite-difference check failed.
    #[error("gradient check {name}: {message}")]
    GradientCheck {
        /// the checked quantity
        name: String,
        /// which entry failed and by how much
        message: String,
    },
}

/// Result of the neural-network core.
pub type Result<T> = std::result::Result<T, NnError>;

/// Fails with [`NnError::ShapeMismatch`] unless `got == expected`.
pub fn check_shape(layer: &str, expected: (usize, usize), got: (usize, usize)) -> Result<()> {
    if expected == got {
        Ok(())
    } else {
        Err(NnError::ShapeMismatch {
            layer: layer.to_string(),
            expected: vec![expected.0, expected.1],
            got: vec![got.0, got.1],
        })
    }
}

/// As [`check_shape`], building the layer name only on failure (so the check never allocates).
pub fn check_shape_with(
    layer: impl FnOnce() -> String,
    expected: (usize, usize),
    got: (usize, usize),
) -> Result<()> {
    if expected == got {
        Ok(())
    } else {
        check_shape(&layer(), expected, got)
    }
}

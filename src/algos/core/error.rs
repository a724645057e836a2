//! [`AlgoError`]: the one error type of every learner.

/// Errors of the learners.
#[derive(Debug, thiserror::Error)]
pub enum AlgoError {
    /// A config value is impossible.
    #[error("config: {key}: {message}")]
    Config {
        /// the offending key
        key: String,
        /// what is wrong
        message: String,
    },
    /// A network or optimiser operation failed.
    #[error(transparent)]
    Nn(#[from] crate::nn::NnError),
    /// The environment failed.
    #[error(transparent)]
    Env(#[from] crate::envs::EnvError),
    /// A checkpoint could not be read or does not fit the model.
    #[error("checkpoint {path}: {message}")]
    Checkpoint {
        /// the file
        path: std::path::PathBuf,
        /// what is wrong
        message: String,
    },
    /// Reading or writing run files failed.
    #[error("{path}: {source}")]
    Io {
        /// the file
        path: std::path::PathBuf,
        /// the error
        source: std::io::Error,
    },
}

impl AlgoError {
    /// A [`AlgoError::Config`] error for `key`.
    pub fn config(key: impl Into<String>, message: impl Into<String>) -> Self {
        AlgoError::Config {
            key: key.into(),
            message: message.into(),
        }
    }
}

impl From<std::io::Error> for AlgoError {
    fn from(source: std::io::Error) -> Self {
        AlgoError::Io {
            path: std::path::PathBuf::new(),
            source,
        }
    }
}

/// Result type of the learners.
pub type Result<T> = std::result::Result<T, AlgoError>;

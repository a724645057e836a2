//! SMAL, Structural Multi-Agent Learning: the model, both learners, training, evaluation and
//! exact resume. The doc page is `docs/algorithms/smal.md`; the spec `../shared/spec/smal.md`.
//!
//! | file | what it holds |
//! |---|---|
//! | [`config`] | [`SmalConfig`], every option with the paper's A.2 defaults |
//! | [`networks`] | π, f, φ, ψ, the critic, messages, shared rewards, the gate, with backward passes |
//! | [`losses`] | the actor-critic and policy-gradient losses as pure functions of a batch |
//! | [`train`] | the training loop (rollout → store → update → graph update → log → checkpoint) and evaluation |
//! | [`run`] | a run directory: config, metrics CSV files, checkpoints, resume |
//! | [`checkpoint`] | one safetensors file with every parameter, optimiser state, the replay buffer and the RNG |

pub mod algo;
pub mod checkpoint;
pub mod config;
pub mod losses;
pub mod networks;
pub mod run;
pub mod train;

pub use config::SmalConfig;
pub use train::{bench_train, evaluate, EvalSummary, RunSpec, Trainer};

/// Errors of the learners.
#[derive(Debug, thiserror::Error)]
pub enum AlgoError {
    /// A config value is impossible.
    #[error("smal config: {key}: {message}")]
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

/// Result type of the learners.
pub type Result<T> = std::result::Result<T, AlgoError>;

//! Sweeps: many `smal train` runs from one file, run here or on a Slurm cluster, and their
//! results gathered into one table.
//!
//! A sweep file ([`mod@file`]) names a base config, a budget and the axes to vary (`env`, `algo`,
//! `seeds` and any config key by dotted name). [`plan`] expands it into the cartesian product
//! of runs, each with a stable name (`waterworld__smal__lambda=0.1__seed=2`) and a run
//! directory under the sweep's output directory holding its merged config (`train.toml`).
//! Every run is one `smal train --run-dir DIR --config DIR/train.toml …` ([`plan::Sweep::train_args`]),
//! which starts the run, resumes it from its last checkpoint or does nothing if it is done, so
//! the same command serves a first start, a restart after a kill and a resubmission.
//! [`local`] runs them as child processes, a few at a time; [`slurm`] writes (and submits) a
//! job-array script with one array task per run; [`mod@collect`] reads whatever has finished into
//! `sweep.csv`, `sweep_groups.csv` and `sweep.json`.
//!
//! It builds no trainer itself: configs are checked through [`crate::algos::registry`] and
//! [`crate::envs::registry`], runs go through the `smal` binary, and results come from the
//! run directories' files.

pub mod collect;
pub mod file;
pub mod local;
pub mod plan;
pub mod slurm;

use std::path::PathBuf;

pub use collect::{collect, Collection};
pub use file::SweepFile;
pub use plan::{Run, Status, Sweep};

/// Errors of sweeps.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// the file
        path: PathBuf,
        /// the error
        source: std::io::Error,
    },
    /// The sweep file (or its base config) is not valid TOML.
    #[error("{path}: {message}")]
    Syntax {
        /// the file
        path: PathBuf,
        /// the parser's message
        message: String,
    },
    /// A key of the sweep file is unknown or has a bad value.
    #[error("{path}: `{key}`: {message}")]
    Key {
        /// the sweep file
        path: PathBuf,
        /// the key, dotted from the top of the file (`axes.smal.lambda`, `slurm.time`)
        key: String,
        /// what is wrong
        message: String,
    },
    /// The algorithm or env of one run refuses its merged config.
    #[error("{path}: run {run}: {refusal}")]
    Run {
        /// the sweep file
        path: PathBuf,
        /// the run's name
        run: String,
        /// the refusal (in the message, not a `source`: it would be printed twice)
        refusal: Box<crate::algos::core::AlgoError>,
    },
    /// A run directory holds another run than the sweep's.
    #[error("{dir}: {message}")]
    RunDir {
        /// the run directory
        dir: PathBuf,
        /// what is wrong
        message: String,
    },
    /// A child process (`smal train`, `sbatch`) could not be started or failed.
    #[error("{program}: {message}")]
    Process {
        /// the program
        program: String,
        /// what happened
        message: String,
    },
    /// Run files could not be read.
    #[error(transparent)]
    Record(#[from] crate::record::RecordError),
}

/// Result type of sweeps.
pub type Result<T> = std::result::Result<T, SweepError>;

pub(crate) fn io_err(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> SweepError + '_ {
    move |source| SweepError::Io {
        path: path.to_path_buf(),
        source,
    }
}

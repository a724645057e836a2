//! What every algorithm shares, and nothing algorithm-specific: the error type, the run spec
//! and counters, the rows a training loop emits and the [`Observer`] that takes them, named
//! update metrics, the [`Algorithm`] trait the CLI drives, one evaluation loop, the
//! run-directory machinery ([`run`]) and config helpers ([`config`]).
//!
//! Dependencies point one way: every algorithm under `algos/<algo>/` imports `core` (and
//! `nn`, `envs`, `record`); `core` imports no algorithm, and no algorithm imports another.
//! [`crate::algos::registry`] sits above them all.

pub mod algorithm;
pub mod config;
pub mod divergence;
pub mod error;
pub mod eval;
pub mod memory;
pub mod normalize;
pub mod observer;
pub mod run;
pub mod spec;

pub use algorithm::{Acting, Algorithm, EvalPolicy, TraceStep, Traced};
pub use error::{AlgoError, Result};
pub use eval::{evaluate, evaluate_with, summarize, EvalSummary};
pub use observer::{EpisodeRow, Metrics, NullObserver, Observer, UpdateRow};
pub use spec::{Counters, NoExtra, RunSpec};

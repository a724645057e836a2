//! PS-TRPO, parameter-sharing TRPO (Gupta et al. 2017), the paper's on-policy baseline. The doc
//! page is `docs/algorithms/trpo.md`; the reference behaviour is `../shared/spec/baselines.md`
//! section 4.
//!
//! | file | what it holds |
//! |---|---|
//! | [`config`] | [`TrpoConfig`]: Gupta et al.'s defaults, the `trpo_baselines` preset, the `sharing` modes |
//! | [`networks`] | the Gaussian MLP policy, the linear-feature and MLP baselines, the input normaliser |
//! | [`losses`] | the surrogate, the KL and the value loss as pure functions of a batch, with backward passes |
//! | [`train`] | the iteration (rollout → advantages → surrogate gradient → CG → line search → baseline → log → checkpoint), evaluation, the benchmark |
//! | [`checkpoint`] | one safetensors file with every parameter, baseline, normaliser, optimiser state and the RNG |
//!
//! `sharing = "centralised"` needs a fixed set of agents and stops with
//! [`AlgoError::Config`] (key `sharing`) on an env whose agents leave or join.

pub mod checkpoint;
pub mod config;
pub mod losses;
pub mod networks;
pub mod train;

pub use crate::algos::smal::AlgoError;
pub use config::TrpoConfig;
pub use train::{bench_train, evaluate, RunSpec, Trainer};

/// Result type of PS-TRPO (the learners' shared error).
pub type Result<T> = std::result::Result<T, AlgoError>;

crate::algos::run::resumable_trainer!(Trainer, RunSpec, checkpoint::restore);

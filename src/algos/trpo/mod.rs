//! PS-TRPO, parameter-sharing TRPO (Gupta et al. 2017), the paper's on-policy baseline. The doc
//! page is `docs/algorithms/trpo.md`; the reference behaviour is `../shared/spec/baselines.md`
//! section 4.
//!
//! | file | what it holds |
//! |---|---|
//! | [`config`] | [`TrpoConfig`]: Gupta et al.'s defaults, the `trpo_baselines` preset, the `sharing` modes |
//! | [`networks`] | the Gaussian MLP policy, the linear-feature and MLP baselines, the input normaliser |
//! | [`losses`] | the surrogate, the KL and the value loss as pure functions of a batch, with backward passes |
//! | [`train`] | the iteration (rollout → advantages → surrogate gradient → CG → line search → baseline → log → checkpoint) |
//! | [`algo`] | the `trpo` [`crate::algos::registry`] entry: config, fresh start, resume, evaluation, benchmark |
//! | [`checkpoint`] | one safetensors file with every parameter, baseline, normaliser, optimiser state and the RNG |
//!
//! `sharing = "centralised"` needs a fixed set of agents: an env whose spec says agents leave
//! or join ([`crate::envs::EnvSpec::fixed_agents`]) is refused with [`AlgoError::Config`] (key
//! `sharing`) before any file is written.

pub mod algo;
pub mod checkpoint;
pub mod config;
pub mod losses;
pub mod networks;
pub mod train;

pub use crate::algos::core::AlgoError;
pub use config::TrpoConfig;
pub use train::{RunSpec, Trainer};

/// Result type of PS-TRPO (the learners' shared error).
pub type Result<T> = std::result::Result<T, AlgoError>;

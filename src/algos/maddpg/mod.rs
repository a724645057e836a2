//! MADDPG (Lowe et al. 2017) and centralised MADDPG, the paper's replay baselines. The doc
//! pages are `docs/algorithms/maddpg.md` and `docs/algorithms/cmaddpg.md`; the reference
//! behaviour is `../shared/spec/baselines.md` sections 1–2.
//!
//! | file | what it holds |
//! |---|---|
//! | [`config`] | [`MaddpgConfig`]: A.2 defaults, the `official` preset, both actor modes |
//! | [`networks`] | slots and groups: per-agent actors and centralised critics, or one of each (C-MADDPG), with targets |
//! | [`losses`] | the critic and actor losses as pure functions of a batch, with backward passes |
//! | [`train`] | the training loop (act → env step → store → update → log → checkpoint) |
//! | [`algo`] | the `maddpg` and `cmaddpg` [`crate::algos::registry`] entries: config, fresh start, resume, evaluation, benchmark |
//! | [`checkpoint`] | one safetensors file with every parameter, optimiser state, the replay buffer and the RNG |
//!
//! C-MADDPG is `centralised = true` (`smal train --algo cmaddpg`): one group on every slot,
//! team reward Σ_i r_i. It needs a fixed set of agents: an env whose spec says agents leave or
//! join ([`crate::envs::EnvSpec::fixed_agents`]) is refused with [`AlgoError::Config`] (key
//! `cmaddpg`) before any file is written.

pub mod algo;
pub mod checkpoint;
pub mod config;
pub mod losses;
pub mod networks;
pub mod train;

pub use crate::algos::core::AlgoError;
pub use config::MaddpgConfig;
pub use train::{RunSpec, Trainer};

/// Result type of MADDPG (the learners' shared error).
pub type Result<T> = std::result::Result<T, AlgoError>;

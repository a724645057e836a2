//! SMAL, Structural Multi-Agent Learning: the model, both learners, training, evaluation and
//! exact resume. The doc page is `docs/algorithms/smal.md`; the spec `../shared/spec/smal.md`.
//!
//! | file | what it holds |
//! |---|---|
//! | [`config`] | [`SmalConfig`], every option with the paper's A.2 defaults |
//! | [`networks`] | π, f, φ, ψ, the critic, messages, shared rewards, the gate, with backward passes |
//! | [`losses`] | the actor-critic and policy-gradient losses as pure functions of a batch |
//! | [`train`] | the training loop (rollout → store → update → graph update → log → checkpoint) |
//! | [`algo`] | SMAL's [`crate::algos::registry`] entry: config parsing, fresh start, resume, evaluation, benchmark |
//! | [`checkpoint`] | one safetensors file with every parameter, optimiser state, the replay buffer and the RNG |

pub mod algo;
pub mod checkpoint;
pub mod config;
pub mod losses;
pub mod networks;
pub mod train;

pub use config::SmalConfig;
pub use train::{RunSpec, Trainer};

pub use crate::algos::core::{AlgoError, Result};

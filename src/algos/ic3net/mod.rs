//! IC3Net (Singh et al. 2018), continuous-action port: the paper's communication baseline.
//! The doc page is `docs/algorithms/ic3net.md`; the reference behaviour is
//! `../shared/spec/baselines.md` section 3 (IC3Net/IC3Net @`69b7e0c`).
//!
//! | file | what it holds |
//! |---|---|
//! | [`config`] | [`Ic3netConfig`]: the spec's defaults, the `ic3net_reference` preset (γ = 1) |
//! | [`networks`] | the shared encoder, comm matrix C, LSTM cell and heads, one env step at a time |
//! | [`losses`] | the REINFORCE + value loss of one episode with BPTT through the LSTM and the messages |
//! | [`train`] | the training loop (rollout → returns → update → log → checkpoint) |
//! | [`algo`] | the `ic3net` [`crate::algos::registry`] entry: config, fresh start, resume, evaluation, benchmark |
//! | [`checkpoint`] | one safetensors file with the parameters, the RMSprop state and the counters |
//!
//! One set of parameters is shared by every agent; agents are slots (id k is slot k <
//! `max_agents`) and the alive set may change: a joining agent starts with h = 0 and gate 0, a
//! departing one is masked out. Training is on-policy REINFORCE with a value baseline and
//! Monte-Carlo returns, so checkpoints carry no buffer.

pub mod algo;
pub mod checkpoint;
pub mod config;
pub mod losses;
pub mod networks;
pub mod train;

pub use crate::algos::core::AlgoError;
pub use config::Ic3netConfig;
pub use train::{RunSpec, Trainer};

/// Result type of IC3Net (the learners' shared error).
pub type Result<T> = std::result::Result<T, AlgoError>;

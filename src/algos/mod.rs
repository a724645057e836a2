//! Learning algorithms. Shared pieces ([`replay`], [`returns`]) live here once; each algorithm
//! has its own folder with `config.rs`, `networks.rs`, `losses.rs`, `train.rs` and
//! `checkpoint.rs`, and a doc page in `docs/algorithms/`.

pub mod config;
pub mod ic3net;
pub mod maddpg;
pub mod replay;
pub mod returns;
pub mod run;
pub mod smal;
pub mod trpo;

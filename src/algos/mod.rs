//! Learning algorithms. What they share lives in [`core`] (errors, rows, observers, the run
//! driver, evaluation) and in [`replay`] and [`returns`]; each algorithm has its own folder
//! with `config.rs`, `networks.rs`, `losses.rs`, `train.rs`, `checkpoint.rs` and `algo.rs` (its
//! [`registry`] entry), and a doc page in `docs/algorithms/`. No algorithm imports another;
//! the [`registry`] lists them all for the CLI and the tests.

pub mod core;
pub mod ic3net;
pub mod maddpg;
pub mod registry;
pub mod replay;
pub mod returns;
pub mod smal;
pub mod trpo;

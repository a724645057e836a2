//! MADDPG (Lowe et al. 2017) and centralised MADDPG, the paper's replay baselines. The doc
//! pages are `docs/algorithms/maddpg.md` and `docs/algorithms/cmaddpg.md`; the reference
//! behaviour is `../shared/spec/baselines.md` sections 1–2.
//!
//! | file | what it holds |
//! |---|---|
//! | [`config`] | [`MaddpgConfig`]: A.2 defaults, the `official` preset, both actor modes |
//! | [`networks`] | slots and groups: per-agent actors and centralised critics, or one of each (C-MADDPG), with targets |
//! | [`losses`] | the critic and actor losses as pure functions of a batch, with backward passes |
//! | [`train`] | the training loop (act → env step → store → update → log → checkpoint), evaluation, the benchmark |
//! | [`checkpoint`] | one safetensors file with every parameter, optimiser state, the replay buffer and the RNG |
//!
//! C-MADDPG is `centralised = true` (`smal train --algo cmaddpg`): one group on every slot,
//! team reward Σ_i r_i. It needs a fixed set of agents and stops with
//! [`AlgoError::Config`] (key `cmaddpg`) on an env whose agents leave or join.

pub mod checkpoint;
pub mod config;
pub mod losses;
pub mod networks;
pub mod train;

use std::path::Path;

pub use crate::algos::smal::AlgoError;
pub use config::MaddpgConfig;
pub use train::{bench_train, evaluate, RunSpec, Trainer};

use crate::algos::run::{self, Progress};

/// Result type of MADDPG (the learners' shared error).
pub type Result<T> = std::result::Result<T, AlgoError>;

/// Trains in `dir`, as `smal::run::train_in_dir`. Fresh (`resume = None`): writes
/// `config_toml` as `config.toml` and new metrics files. Resume (`Some(steps)`): restores the
/// newest resumable checkpoint in `dir`, cuts the metrics files back to its step and trains to
/// `steps` total (or the stored budget).
pub fn train_in_dir(
    dir: &Path,
    spec: Option<(&RunSpec, &str)>,
    resume: Option<Option<u64>>,
    progress: &mut dyn Progress,
) -> Result<Trainer> {
    let mut tr = match (resume, spec) {
        (Some(steps), _) => {
            let path = run::last_resumable(dir)?;
            progress.line(&format!("resuming from {}", path.display()));
            let mut tr = checkpoint::restore(&path)?;
            if let Some(s) = steps {
                tr.spec.steps = s;
            }
            tr
        }
        (None, Some((spec, config_toml))) => {
            // a bad config or an env C-MADDPG cannot run fails before any file is written
            let tr = Trainer::new(spec.clone())?;
            run::prepare_fresh(dir, config_toml)?;
            tr
        }
        (None, None) => {
            return Err(AlgoError::Config {
                key: "run".into(),
                message: "a fresh run needs its spec".into(),
            })
        }
    };
    run::drive(dir, &mut tr, resume.is_some(), progress)?;
    Ok(tr)
}

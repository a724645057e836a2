//! IC3Net checkpoints: one safetensors file (through `nn::checkpoint`) holding
//!
//! - the shared network's parameters `param.{encoder,comm,lstm,mean,log_std,gate,value}.*`;
//! - the RMSprop state `rmsprop.v.*` (its step count in the file's metadata);
//! - one metadata key `"config"` with `"algo" = "ic3net"`, the [`RunSpec`], the [`Counters`],
//!   whether the file is resumable (taken at an update boundary after a full, uncut batch) and
//!   the observation normaliser's and reward scale's state (`norm`, exact f64 bits).
//!
//! Updates are on-policy, so there is no replay buffer; episodes draw from streams seeded by
//! (seed, episode index) and every update boundary is an episode boundary, so a resume point
//! needs no env or RNG state.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::train::{Counters, RunSpec, Trainer};
use super::Result;
use crate::algos::core::normalize::NormState;
use crate::algos::core::AlgoError;
use crate::nn::checkpoint as ck;

/// What the metadata key holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Ic3netMeta {
    /// always `ic3net`
    pub algo: String,
    /// the run
    pub run: RunSpec,
    /// the loop's counters
    pub counters: Counters,
    /// taken at a resume point
    pub resumable: bool,
    /// the observation normaliser's and reward scale's state (exact bits; absent in files
    /// written before them)
    #[serde(default)]
    pub norm: NormState,
}

/// Serialises the trainer's full state (see the module docs).
pub fn to_bytes(tr: &Trainer, resumable: bool) -> Result<Vec<u8>> {
    let meta = Ic3netMeta {
        algo: "ic3net".into(),
        run: tr.spec.clone(),
        counters: tr.counters.clone(),
        resumable,
        norm: NormState::capture(tr.obs_norm.as_ref(), tr.reward_scale.as_ref()),
    };
    let meta = crate::algos::core::run::checkpoint_meta(&meta, tr.counters.step, None)?;
    Ok(ck::to_bytes(&tr.params, Some(&tr.opt), &meta)?)
}

/// Reads only the IC3Net metadata of a checkpoint.
pub fn read_meta(path: &Path) -> Result<Ic3netMeta> {
    let m: Ic3netMeta = crate::algos::core::run::read_algo_meta(path, "an IC3Net")?;
    if m.algo != "ic3net" {
        return Err(AlgoError::Checkpoint {
            path: path.to_path_buf(),
            message: format!("written by {}, not ic3net", m.algo),
        });
    }
    Ok(m)
}

/// Rebuilds a trainer from a checkpoint: env, network, optimiser state, counters and the
/// normalisers. With `obs_norm` (or `reward_scale = true`) on, a file without that state is
/// an error that names it.
pub fn restore(path: &Path) -> Result<Trainer> {
    let sm = read_meta(path)?;
    let mut tr = Trainer::new(sm.run.clone())?;
    let bytes = std::fs::read(path).map_err(|source| AlgoError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    ck::from_bytes(&bytes, path, &mut tr.params, Some(&mut tr.opt))?;
    let (dim, slots) = (tr.env.spec().obs_dim, tr.slots);
    tr.obs_norm = sm.norm.restore_obs(tr.obs_norm.is_some(), dim, path)?;
    tr.reward_scale = sm
        .norm
        .restore_reward(tr.reward_scale.is_some(), slots, path)?;
    tr.counters = sm.counters;
    tr.at_resume_point = sm.resumable;
    Ok(tr)
}

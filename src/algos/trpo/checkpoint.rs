//! PS-TRPO checkpoints: one safetensors file (through `nn::checkpoint`) holding
//!
//! - every group's policy: `param.g{k}.policy.l{i}.{weight,bias}` and `param.g{k}.policy.log_std`
//!   (k = 0 for shared and centralised, the agent id for concurrent);
//! - with the `mlp` baseline, every group's value MLP `param.g{k}.value.*` and its Adam
//!   moments `param.opt.g{k}.value.{m,v}.*` (step counts in the metadata);
//! - one metadata key `"config"` with `"algo" = "trpo"`, the [`RunSpec`], the [`Counters`],
//!   whether the file is resumable (taken at a complete iteration boundary), each group's
//!   Adam step count and linear-baseline weights (f64, stored as their bit patterns so they
//!   round-trip exactly), the observation normaliser's and reward scale's state (`norm`, exact
//!   bits), plus the learner RNG's exact state.
//!
//! Iteration boundaries are episode boundaries and episodes draw from streams seeded by
//! (seed, episode, agent id), so a resumable checkpoint needs no env state and no rollout.

use std::path::Path;

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::train::{reward_slots, Counters, RunSpec, Trainer};
use super::Result;
use crate::algos::core::normalize::NormState;
use crate::algos::core::AlgoError;
use crate::nn::checkpoint::{self as ck, RngState};
use crate::nn::params::ParamStore;

/// One group's f64 state, as bit patterns.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GroupMeta {
    /// Adam step count of the value MLP
    pub adam_t: u64,
    /// linear-baseline weights, `f64::to_bits`, (2·input + 4,)
    pub linear_w: Vec<u64>,
}

/// What the metadata key holds besides the RNG.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrpoMeta {
    /// always `trpo`
    pub algo: String,
    /// the run
    pub run: RunSpec,
    /// the loop's counters
    pub counters: Counters,
    /// taken at a complete iteration boundary (a resume point)
    pub resumable: bool,
    /// every group's f64 state
    pub groups: Vec<GroupMeta>,
    /// the observation normaliser's and reward scale's state (exact bits; absent in files
    /// written before the shared normaliser, whose per-group statistics are not read)
    #[serde(default)]
    pub norm: NormState,
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn unbits(v: &[u64]) -> Vec<f64> {
    v.iter().map(|&x| f64::from_bits(x)).collect()
}

// the combined store: every group's policy, value MLP and its Adam moments
fn combined(tr: &Trainer) -> Result<ParamStore<f32>> {
    let mut out = ParamStore::new();
    for (k, g) in tr.groups.iter().enumerate() {
        for (role, s) in [("policy", &g.policy), ("value", &g.value)] {
            for id in s.ids() {
                out.add(&format!("g{k}.{role}.{}", s.name(id)), s.value(id).clone())?;
            }
        }
        for (kind, state) in [("m", &g.opt_value.m), ("v", &g.opt_value.v)] {
            for id in g.value.ids() {
                let (r, c) = g.value.value(id).shape();
                let t = state
                    .get(id.0)
                    .cloned()
                    .unwrap_or_else(|| DMatrix::zeros(r, c));
                out.add(&format!("opt.g{k}.value.{kind}.{}", g.value.name(id)), t)?;
            }
        }
    }
    Ok(out)
}

/// Serialises the trainer's full state (see the module docs).
pub fn to_bytes(tr: &Trainer, resumable: bool) -> Result<Vec<u8>> {
    let store = combined(tr)?;
    let meta = TrpoMeta {
        algo: "trpo".into(),
        run: tr.spec.clone(),
        counters: tr.counters.clone(),
        resumable,
        groups: tr
            .groups
            .iter()
            .map(|g| GroupMeta {
                adam_t: g.opt_value.t,
                linear_w: bits(g.linear.w.as_slice()),
            })
            .collect(),
        norm: NormState::capture(tr.obs_norm.as_ref(), tr.reward_scale.as_ref()),
    };
    let meta = crate::algos::core::run::checkpoint_meta(
        &meta,
        tr.counters.step,
        Some(RngState::capture(&tr.rng)),
    )?;
    Ok(ck::to_bytes(&store, None, &meta)?)
}

/// Reads only the TRPO metadata of a checkpoint.
pub fn read_meta(path: &Path) -> Result<TrpoMeta> {
    crate::algos::core::run::read_algo_meta(path, "a TRPO")
}

/// Rebuilds a trainer from a checkpoint: env, networks, baselines, normalisers, optimisers,
/// RNG and counters. With `obs_norm` (or `reward_scale = true`) on, a file without that state
/// is an error that names it.
pub fn restore(path: &Path) -> Result<Trainer> {
    let sm = read_meta(path)?;
    let mut tr = Trainer::new(sm.run.clone())?;
    let bad = |message: String| AlgoError::Checkpoint {
        path: path.to_path_buf(),
        message,
    };
    if sm.groups.len() != tr.groups.len() {
        return Err(bad(format!(
            "{} groups, the model has {}",
            sm.groups.len(),
            tr.groups.len()
        )));
    }
    let mut store = combined(&tr)?;
    let bytes = std::fs::read(path).map_err(|source| AlgoError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let meta = ck::from_bytes(&bytes, path, &mut store, None)?;
    for (k, (g, gm)) in tr.groups.iter_mut().zip(&sm.groups).enumerate() {
        for (role, dst) in [("policy", &mut g.policy), ("value", &mut g.value)] {
            let ids: Vec<_> = dst.ids().collect();
            for id in ids {
                let name = format!("g{k}.{role}.{}", dst.name(id));
                let sid = store.id(&name).expect("checked by from_bytes");
                dst.value_mut(id).copy_from(store.value(sid));
            }
        }
        g.opt_value.t = gm.adam_t;
        if gm.adam_t > 0 {
            for kind in ["m", "v"] {
                let state: Vec<DMatrix<f32>> = g
                    .value
                    .ids()
                    .map(|id| {
                        let name = format!("opt.g{k}.value.{kind}.{}", g.value.name(id));
                        store
                            .value(store.id(&name).expect("checked by from_bytes"))
                            .clone()
                    })
                    .collect();
                if kind == "m" {
                    g.opt_value.m = state;
                } else {
                    g.opt_value.v = state;
                }
            }
        }
        let wn = g.linear.w.len();
        if gm.linear_w.len() != wn {
            return Err(bad(format!(
                "group {k}: {} linear-baseline weights, the model has {wn}",
                gm.linear_w.len()
            )));
        }
        g.linear.w = DVector::from_vec(unbits(&gm.linear_w));
    }
    let (dim, agents) = (tr.env.spec().obs_dim, tr.env.spec().max_agents);
    tr.obs_norm = sm.norm.restore_obs(tr.obs_norm.is_some(), dim, path)?;
    let slots = reward_slots(&tr.spec.algo, agents);
    tr.reward_scale = sm
        .norm
        .restore_reward(tr.reward_scale.is_some(), slots, path)?;
    if let Some(rng) = meta.rng {
        tr.rng = rng.restore()?;
    }
    tr.counters = sm.counters.clone();
    tr.clean = sm.resumable;
    Ok(tr)
}

//! SMAL checkpoints: one safetensors file (through `nn::checkpoint`) holding
//!
//! - every parameter: `param.agent.*` (π, f), `param.graph.*` (φ, ψ), `param.critic.*`
//!   (`critic.*` and, with `twin_q`, `critic2.*`), `param.target.*` (the same names), and with
//!   `autotune` `param.alpha.log_alpha` (1, 1);
//! - the Adam states: `param.opt.{agent,graph,critic,alpha}.{m,v}.*` (their step counters in
//!   the metadata; `alpha` only with `autotune`);
//! - the replay (or rollout) buffer, one row tensor per field: `param.replay.{field}` (f32; the
//!   integer fields, agent ids and counts, are exact in f32 below 2²⁴), when
//!   `checkpoint_replay` is on;
//! - one metadata key `"config"` with the [`RunSpec`], the [`Counters`], the Adam step counts,
//!   the buffer's field lengths and whether the file is resumable (taken at an episode
//!   boundary), and the learner RNG's exact state.
//!
//! Episodes draw from streams seeded by (seed, episode index), so a checkpoint at an episode
//! boundary needs no env state: resuming from it continues the run bit for bit.

use std::collections::BTreeMap;
use std::path::Path;

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use super::train::{Counters, RunSpec, SmalExtra, SmalReplay, Trainer};
use super::{AlgoError, Result};
use crate::algos::core::normalize::NormState;
use crate::algos::replay::{Column, Extra, Per};
use crate::nn::checkpoint::{self as ck, RngState};
use crate::nn::optim::Adam;
use crate::nn::params::ParamStore;

/// What the metadata key holds besides the RNG.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SmalMeta {
    /// the run
    pub run: RunSpec,
    /// the loop's counters
    pub counters: Counters,
    /// Adam step counts of (agent, graph, critic)
    pub adam_t: [u64; 3],
    /// Adam step count of log α (`autotune`; 0 in checkpoints made before it existed)
    #[serde(default)]
    pub adam_t_alpha: u64,
    /// taken at an episode boundary (a resume point)
    pub resumable: bool,
    /// whether the buffer is stored
    pub has_replay: bool,
    /// sequence number of the buffer's first record
    pub replay_first_seq: u64,
    /// length of each stored buffer field
    pub replay_lens: BTreeMap<String, usize>,
    /// the observation and reward normalisers' state (exact bits)
    #[serde(default)]
    pub norm: NormState,
}

/// SMAL's extras as replay columns (`replay.<name>` in a checkpoint, after the common ones).
impl Extra for SmalExtra {
    fn columns() -> Vec<Column<Self>> {
        vec![
            Column {
                name: "h",
                per: Per::Agent,
                get: |r| r.extra.h.clone(),
                set: |r, v| r.extra.h = v,
            },
            Column {
                name: "m",
                per: Per::Agent,
                get: |r| r.extra.m.clone(),
                set: |r, v| r.extra.m = v,
            },
            Column {
                name: "mbar",
                per: Per::Agent,
                get: |r| r.extra.mbar.clone(),
                set: |r, v| r.extra.mbar = v,
            },
            Column {
                name: "next_h",
                per: Per::Agent,
                get: |r| r.extra.next_h.clone(),
                set: |r, v| r.extra.next_h = v,
            },
            Column {
                name: "next_mbar",
                per: Per::Agent,
                get: |r| r.extra.next_mbar.clone(),
                set: |r, v| r.extra.next_mbar = v,
            },
            Column {
                name: "v",
                per: Per::Pair,
                get: |r| r.extra.v.clone(),
                set: |r, v| r.extra.v = v,
            },
            Column {
                name: "h_src",
                per: Per::Agent,
                get: |r| r.extra.h_src.clone(),
                set: |r, v| r.extra.h_src = v,
            },
            Column {
                name: "g_src",
                per: Per::Pair,
                get: |r| r.extra.g_src.clone(),
                set: |r, v| r.extra.g_src = v,
            },
            Column {
                name: "gate_noise",
                per: Per::DistinctPair,
                get: |r| r.extra.gate_noise.clone(),
                set: |r, v| r.extra.gate_noise = v,
            },
        ]
    }
}

fn add_group(out: &mut ParamStore<f32>, prefix: &str, s: &ParamStore<f32>) -> Result<()> {
    for id in s.ids() {
        out.add(&format!("{prefix}.{}", s.name(id)), s.value(id).clone())?;
    }
    Ok(())
}

fn add_adam(
    out: &mut ParamStore<f32>,
    prefix: &str,
    s: &ParamStore<f32>,
    a: &Adam<f32>,
) -> Result<()> {
    for (kind, state) in [("m", &a.m), ("v", &a.v)] {
        for id in s.ids() {
            let (r, c) = s.value(id).shape();
            let t = state
                .get(id.0)
                .cloned()
                .unwrap_or_else(|| DMatrix::zeros(r, c));
            out.add(&format!("opt.{prefix}.{kind}.{}", s.name(id)), t)?;
        }
    }
    Ok(())
}

// the combined store: parameters, Adam state, buffer (values or zeros of the right shapes)
fn combined(
    tr: &Trainer,
    replay: Option<(&SmalReplay, Option<&BTreeMap<String, usize>>)>,
) -> Result<ParamStore<f32>> {
    let mut out = ParamStore::new();
    let s = &tr.stores;
    add_group(&mut out, "agent", &s.agent)?;
    add_group(&mut out, "graph", &s.graph)?;
    add_group(&mut out, "critic", &s.critic)?;
    add_group(&mut out, "target", &s.target)?;
    add_group(&mut out, "alpha", &s.alpha)?;
    add_adam(&mut out, "agent", &s.agent, &tr.opt_agent)?;
    add_adam(&mut out, "graph", &s.graph, &tr.opt_graph)?;
    add_adam(&mut out, "critic", &s.critic, &tr.opt_critic)?;
    add_adam(&mut out, "alpha", &s.alpha, &tr.opt_alpha)?;
    if let Some((rp, lens)) = replay {
        rp.add_to_store(&mut out, lens)?;
    }
    Ok(out)
}

/// Serialises the trainer's full state (see the module docs).
pub fn to_bytes(tr: &Trainer, resumable: bool) -> Result<Vec<u8>> {
    let has_replay = tr.spec.algo.checkpoint_replay;
    let store = combined(tr, has_replay.then_some((&tr.replay, None)))?;
    let lens = if has_replay {
        tr.replay.column_lens()
    } else {
        BTreeMap::new()
    };
    let meta = SmalMeta {
        run: tr.spec.clone(),
        counters: tr.counters.clone(),
        adam_t: [tr.opt_agent.t, tr.opt_graph.t, tr.opt_critic.t],
        adam_t_alpha: tr.opt_alpha.t,
        resumable: resumable && has_replay,
        has_replay,
        replay_first_seq: tr.replay.first_seq,
        replay_lens: lens,
        norm: NormState::capture(tr.obs_norm.as_ref(), tr.reward_scale.as_ref()),
    };
    let meta = crate::algos::core::run::checkpoint_meta(
        &meta,
        tr.counters.step,
        Some(RngState::capture(&tr.rng)),
    )?;
    Ok(ck::to_bytes(&store, None, &meta)?)
}

/// Reads only the SMAL metadata of a checkpoint.
pub fn read_meta(path: &Path) -> Result<SmalMeta> {
    crate::algos::core::run::read_algo_meta(path, "a SMAL")
}

fn copy_group(dst: &mut ParamStore<f32>, prefix: &str, src: &ParamStore<f32>) {
    let ids: Vec<_> = dst.ids().collect();
    for id in ids {
        let name = format!("{prefix}.{}", dst.name(id));
        let sid = src.id(&name).expect("checked by from_bytes");
        dst.value_mut(id).copy_from(src.value(sid));
    }
}

fn copy_adam(a: &mut Adam<f32>, t: u64, prefix: &str, s: &ParamStore<f32>, src: &ParamStore<f32>) {
    a.t = t;
    if t == 0 {
        return;
    }
    for (kind, state) in [("m", &mut a.m), ("v", &mut a.v)] {
        *state = s
            .ids()
            .map(|id| {
                src.value(
                    src.id(&format!("opt.{prefix}.{kind}.{}", s.name(id)))
                        .expect("checked"),
                )
                .clone()
            })
            .collect();
    }
}

/// Rebuilds a trainer from a checkpoint: env, networks, optimisers, RNG, counters and (if
/// stored) the buffer.
pub fn restore(path: &Path) -> Result<Trainer> {
    let sm = read_meta(path)?;
    let mut tr = Trainer::new(sm.run.clone())?;
    let mut store = combined(
        &tr,
        sm.has_replay.then_some((&tr.replay, Some(&sm.replay_lens))),
    )?;
    let bytes = std::fs::read(path).map_err(|source| AlgoError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let meta = ck::from_bytes(&bytes, path, &mut store, None)?;
    copy_group(&mut tr.stores.agent, "agent", &store);
    copy_group(&mut tr.stores.graph, "graph", &store);
    copy_group(&mut tr.stores.critic, "critic", &store);
    copy_group(&mut tr.stores.target, "target", &store);
    copy_group(&mut tr.stores.alpha, "alpha", &store);
    let s = tr.stores.clone();
    copy_adam(&mut tr.opt_agent, sm.adam_t[0], "agent", &s.agent, &store);
    copy_adam(&mut tr.opt_graph, sm.adam_t[1], "graph", &s.graph, &store);
    copy_adam(
        &mut tr.opt_critic,
        sm.adam_t[2],
        "critic",
        &s.critic,
        &store,
    );
    copy_adam(
        &mut tr.opt_alpha,
        sm.adam_t_alpha,
        "alpha",
        &s.alpha,
        &store,
    );
    if let Some(rng) = meta.rng {
        tr.rng = rng.restore()?;
    }
    tr.counters = sm.counters.clone();
    let (dim, slots) = (tr.env.spec().obs_dim, tr.env.spec().max_agents);
    tr.obs_norm = sm.norm.restore_obs(tr.obs_norm.is_some(), dim, path)?;
    tr.reward_scale = sm
        .norm
        .restore_reward(tr.reward_scale.is_some(), slots, path)?;
    if sm.has_replay {
        let replay = SmalReplay::from_store(tr.replay.capacity, sm.replay_first_seq, &store)
            .map_err(|message| AlgoError::Checkpoint {
                path: path.to_path_buf(),
                message,
            })?;
        tr.replay = replay;
    }
    Ok(tr)
}

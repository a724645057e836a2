//! SMAL checkpoints: one safetensors file (through `nn::checkpoint`) holding
//!
//! - every parameter: `param.agent.*` (π, f), `param.graph.*` (φ, ψ), `param.critic.*`,
//!   `param.target.*`;
//! - the three Adam states: `param.opt.{agent,graph,critic}.{m,v}.*` (their step counters in
//!   the metadata);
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

use super::train::{Counters, RunSpec, SmalExtra, SmalRecord, SmalReplay, Trainer};
use super::{AlgoError, Result};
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
    /// taken at an episode boundary (a resume point)
    pub resumable: bool,
    /// whether the buffer is stored
    pub has_replay: bool,
    /// sequence number of the buffer's first record
    pub replay_first_seq: u64,
    /// length of each stored buffer field
    pub replay_lens: BTreeMap<String, usize>,
}

type Field = (&'static str, fn(&SmalRecord) -> Vec<f32>);

const FIELDS: [Field; 19] = [
    ("n", |r| vec![r.n() as f32]),
    ("ids", |r| r.ids.iter().map(|&i| i as f32).collect()),
    ("obs", |r| r.obs.clone()),
    ("h", |r| r.extra.h.clone()),
    ("m", |r| r.extra.m.clone()),
    ("mbar", |r| r.extra.mbar.clone()),
    ("u", |r| r.u.clone()),
    ("logp", |r| r.logp.clone()),
    ("r", |r| r.r.clone()),
    ("done", |r| r.done.clone()),
    ("next_obs", |r| r.next_obs.clone()),
    ("next_h", |r| r.extra.next_h.clone()),
    ("next_mbar", |r| r.extra.next_mbar.clone()),
    ("v", |r| r.extra.v.clone()),
    ("h_src", |r| r.extra.h_src.clone()),
    ("g_src", |r| r.extra.g_src.clone()),
    ("gate_noise", |r| r.extra.gate_noise.clone()),
    // the previous step of an episode is always the previous record (seq − 1)
    ("prev", |r| vec![if r.prev.is_some() { 1.0 } else { 0.0 }]),
    ("last", |r| vec![if r.last { 1.0 } else { 0.0 }]),
];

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
    add_adam(&mut out, "agent", &s.agent, &tr.opt_agent)?;
    add_adam(&mut out, "graph", &s.graph, &tr.opt_graph)?;
    add_adam(&mut out, "critic", &s.critic, &tr.opt_critic)?;
    if let Some((rp, lens)) = replay {
        for (name, f) in FIELDS {
            let data: Vec<f32> = match lens {
                Some(l) => vec![0.0; l[name]],
                None => rp.records.iter().flat_map(f).collect(),
            };
            // one pad entry so no tensor is empty
            let mut row = data;
            row.push(0.0);
            out.add(
                &format!("replay.{name}"),
                DMatrix::from_row_slice(1, row.len(), &row),
            )?;
        }
    }
    Ok(out)
}

/// Serialises the trainer's full state (see the module docs).
pub fn to_bytes(tr: &Trainer, resumable: bool) -> Result<Vec<u8>> {
    let has_replay = tr.spec.algo.checkpoint_replay;
    let store = combined(tr, has_replay.then_some((&tr.replay, None)))?;
    let mut lens = BTreeMap::new();
    if has_replay {
        for (name, f) in FIELDS {
            lens.insert(
                name.to_string(),
                tr.replay.records.iter().map(|r| f(r).len()).sum(),
            );
        }
    }
    let meta = SmalMeta {
        run: tr.spec.clone(),
        counters: tr.counters.clone(),
        adam_t: [tr.opt_agent.t, tr.opt_graph.t, tr.opt_critic.t],
        resumable: resumable && has_replay,
        has_replay,
        replay_first_seq: tr.replay.first_seq,
        replay_lens: lens,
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
    if let Some(rng) = meta.rng {
        tr.rng = rng.restore()?;
    }
    tr.counters = sm.counters.clone();
    if sm.has_replay {
        let get = |name: &str| -> Vec<f32> {
            let m = store.value(store.id(&format!("replay.{name}")).expect("checked"));
            let v: Vec<f32> = m.iter().copied().collect();
            v[..v.len() - 1].to_vec()
        };
        let cols: BTreeMap<&str, Vec<f32>> = FIELDS.iter().map(|(n, _)| (*n, get(n))).collect();
        let d = tr.arch.dims.clone();
        let mut at: BTreeMap<&str, usize> = BTreeMap::new();
        let mut take = |name: &'static str, len: usize| -> Vec<f32> {
            let a = at.entry(name).or_insert(0);
            let out = cols[name][*a..*a + len].to_vec();
            *a += len;
            out
        };
        let count = cols["n"].len();
        let mut replay = SmalReplay::new(tr.replay.capacity);
        replay.first_seq = sm.replay_first_seq;
        for k in 0..count {
            let seq = sm.replay_first_seq + k as u64;
            let n = take("n", 1)[0] as usize;
            let prev = take("prev", 1)[0];
            let rec = SmalRecord {
                ids: take("ids", n).iter().map(|&x| x as u32).collect(),
                obs: take("obs", n * d.obs),
                u: take("u", n * d.act),
                logp: take("logp", n),
                r: take("r", n),
                done: take("done", n),
                next_obs: take("next_obs", n * d.obs),
                prev: (prev > 0.5).then(|| seq - 1),
                last: take("last", 1)[0] > 0.5,
                extra: SmalExtra {
                    h: take("h", n * d.h),
                    m: take("m", n * d.m),
                    mbar: take("mbar", n * d.m),
                    next_h: take("next_h", n * d.h),
                    next_mbar: take("next_mbar", n * d.m),
                    v: take("v", n * n),
                    h_src: take("h_src", n * d.h),
                    g_src: take("g_src", n * n),
                    gate_noise: take("gate_noise", n * n.saturating_sub(1)),
                },
            };
            replay.records.push_back(rec);
            replay.agents += n;
        }
        tr.replay = replay;
    }
    Ok(tr)
}

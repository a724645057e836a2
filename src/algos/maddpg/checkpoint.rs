//! MADDPG / C-MADDPG checkpoints: one safetensors file (through `nn::checkpoint`) holding
//!
//! - every group's parameters: `param.g{k}.{actor,critic,actor_target,critic_target}.*`
//!   (k = slot for MADDPG, 0 for C-MADDPG);
//! - each group's two Adam states: `param.opt.g{k}.{actor,critic}.{m,v}.*` (step counts in
//!   the metadata);
//! - the replay buffer, one row tensor per field: `param.replay.{n,ids,obs,u,r,done,next_obs,
//!   last}` (f32; ids and counts are exact below 2²⁴), when `checkpoint_replay` is on;
//! - one metadata key `"config"` with `"algo"` (`maddpg` or `cmaddpg`), the [`RunSpec`], the
//!   [`Counters`], the Adam step counts, the buffer's field lengths and whether the file is
//!   resumable (taken at an episode boundary), the observation normaliser's state (`norm`,
//!   exact f64 bits), plus the learner RNG's exact state.
//!
//! Episodes draw from streams seeded by (seed, episode index) and the OU state restarts with
//! each episode, so a checkpoint at an episode boundary needs no env state.

use std::collections::BTreeMap;
use std::path::Path;

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use super::train::{Counters, RunSpec, Trainer};
use super::Result;
use crate::algos::core::normalize::NormState;
use crate::algos::core::AlgoError;
use crate::algos::replay::Replay;
use crate::nn::checkpoint::{self as ck, RngState};
use crate::nn::optim::Adam;
use crate::nn::params::ParamStore;

/// What the metadata key holds besides the RNG.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MaddpgMeta {
    /// `maddpg` or `cmaddpg`
    pub algo: String,
    /// the run
    pub run: RunSpec,
    /// the loop's counters
    pub counters: Counters,
    /// Adam step counts of each group's (actor, critic)
    pub adam_t: Vec<[u64; 2]>,
    /// taken at an episode boundary with the buffer (a resume point)
    pub resumable: bool,
    /// whether the buffer is stored
    pub has_replay: bool,
    /// sequence number of the buffer's first record
    pub replay_first_seq: u64,
    /// length of each stored buffer field
    pub replay_lens: BTreeMap<String, usize>,
    /// the observation normaliser's state (exact bits; absent in files written before it)
    #[serde(default)]
    pub norm: NormState,
}

const ROLES: [&str; 4] = ["actor", "critic", "actor_target", "critic_target"];

fn role<'g, T: crate::nn::Scalar>(g: &'g super::networks::Group<T>, r: &str) -> &'g ParamStore<T> {
    match r {
        "actor" => &g.actor,
        "critic" => &g.critic,
        "actor_target" => &g.actor_target,
        _ => &g.critic_target,
    }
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

// the combined store: parameters, Adam state, buffer (values, or zeros of the stored lengths)
fn combined(tr: &Trainer, lens: Option<&BTreeMap<String, usize>>) -> Result<ParamStore<f32>> {
    let mut out = ParamStore::new();
    for (k, g) in tr.groups.iter().enumerate() {
        for r in ROLES {
            let s = role(g, r);
            for id in s.ids() {
                out.add(&format!("g{k}.{r}.{}", s.name(id)), s.value(id).clone())?;
            }
        }
        add_adam(&mut out, &format!("g{k}.actor"), &g.actor, &tr.opt_actor[k])?;
        add_adam(
            &mut out,
            &format!("g{k}.critic"),
            &g.critic,
            &tr.opt_critic[k],
        )?;
    }
    if tr.spec.algo.checkpoint_replay {
        tr.replay.add_to_store(&mut out, lens)?;
    }
    Ok(out)
}

/// Serialises the trainer's full state (see the module docs).
pub fn to_bytes(tr: &Trainer, resumable: bool) -> Result<Vec<u8>> {
    let has_replay = tr.spec.algo.checkpoint_replay;
    let store = combined(tr, None)?;
    let lens = if has_replay {
        tr.replay.column_lens()
    } else {
        BTreeMap::new()
    };
    let meta = MaddpgMeta {
        algo: tr.spec.algo_name().to_string(),
        run: tr.spec.clone(),
        counters: tr.counters.clone(),
        adam_t: tr
            .opt_actor
            .iter()
            .zip(&tr.opt_critic)
            .map(|(a, c)| [a.t, c.t])
            .collect(),
        resumable: resumable && has_replay,
        has_replay,
        replay_first_seq: tr.replay.first_seq,
        replay_lens: lens,
        norm: NormState::capture(tr.obs_norm.as_ref(), None),
    };
    let meta = crate::algos::core::run::checkpoint_meta(
        &meta,
        tr.counters.step,
        Some(RngState::capture(&tr.rng)),
    )?;
    Ok(ck::to_bytes(&store, None, &meta)?)
}

/// Reads only the MADDPG metadata of a checkpoint.
pub fn read_meta(path: &Path) -> Result<MaddpgMeta> {
    crate::algos::core::run::read_algo_meta(path, "a MADDPG")
}

fn restore_adam(
    a: &mut Adam<f32>,
    t: u64,
    prefix: &str,
    s: &ParamStore<f32>,
    src: &ParamStore<f32>,
) {
    a.t = t;
    if t == 0 {
        return;
    }
    for (kind, state) in [("m", &mut a.m), ("v", &mut a.v)] {
        *state = s
            .ids()
            .map(|id| {
                let name = format!("opt.{prefix}.{kind}.{}", s.name(id));
                src.value(src.id(&name).expect("checked by from_bytes"))
                    .clone()
            })
            .collect();
    }
}

/// Rebuilds a trainer from a checkpoint: env, networks, optimisers, RNG, counters, the
/// observation stats and (if stored) the buffer. With `obs_norm` on, a file without stats is
/// an error that names it.
pub fn restore(path: &Path) -> Result<Trainer> {
    let sm = read_meta(path)?;
    let mut tr = Trainer::new(sm.run.clone())?;
    if sm.adam_t.len() != tr.groups.len() {
        return Err(AlgoError::Checkpoint {
            path: path.to_path_buf(),
            message: format!(
                "{} optimiser groups, the model has {}",
                sm.adam_t.len(),
                tr.groups.len()
            ),
        });
    }
    let mut store = combined(&tr, sm.has_replay.then_some(&sm.replay_lens))?;
    let bytes = std::fs::read(path).map_err(|source| AlgoError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let meta = ck::from_bytes(&bytes, path, &mut store, None)?;
    for k in 0..tr.groups.len() {
        let g = &mut tr.groups[k];
        for r in ROLES {
            let dst = match r {
                "actor" => &mut g.actor,
                "critic" => &mut g.critic,
                "actor_target" => &mut g.actor_target,
                _ => &mut g.critic_target,
            };
            let ids: Vec<_> = dst.ids().collect();
            for id in ids {
                let name = format!("g{k}.{r}.{}", dst.name(id));
                let sid = store.id(&name).expect("checked by from_bytes");
                dst.value_mut(id).copy_from(store.value(sid));
            }
        }
        let (actor, critic) = (g.actor.clone(), g.critic.clone());
        let [ta, tc] = sm.adam_t[k];
        restore_adam(
            &mut tr.opt_actor[k],
            ta,
            &format!("g{k}.actor"),
            &actor,
            &store,
        );
        restore_adam(
            &mut tr.opt_critic[k],
            tc,
            &format!("g{k}.critic"),
            &critic,
            &store,
        );
    }
    if let Some(rng) = meta.rng {
        tr.rng = rng.restore()?;
    }
    tr.counters = sm.counters.clone();
    let dim = tr.env.spec().obs_dim;
    tr.obs_norm = sm.norm.restore_obs(tr.obs_norm.is_some(), dim, path)?;
    if sm.has_replay {
        let replay = Replay::<()>::from_store(tr.replay.capacity, sm.replay_first_seq, &store)
            .map_err(|message| AlgoError::Checkpoint {
                path: path.to_path_buf(),
                message,
            })?;
        tr.replay = replay;
    }
    Ok(tr)
}

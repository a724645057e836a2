//! The MADDPG / C-MADDPG training loop, read top to bottom: the trainer, `run`, the update and its
//! per-group steps, then acting and the episode machinery. One env; the run is a pure function of
//! (env, config, seed) whatever the thread count (the per-group updates run in parallel, but each
//! reads only shared inputs and writes only its own group, and all noise is drawn before them), and
//! a run resumed from a checkpoint continues bit for bit.
//!
//! Per env step (stage banners match `docs/algorithms/maddpg.md`): `act`, `env step`,
//! `store`, then every `update_every` steps after warm-up an update (`update: batch`,
//! `update: target actions`, per group `update: critic` and `update: actor`, `update:
//! targets`); then `log` and, at an episode boundary, `checkpoint`.

use std::borrow::Cow;
use std::time::Instant;

use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::config::{ActorMode, Clip, MaddpgConfig};
use super::losses::{
    actor_loss, critic_loss, critic_target, head_action, ActorCaches, ActorStats, CriticStats,
};
use super::networks::{build, Arch, Group};
use super::Result;
use crate::algos::core::memory::{self, RECORD_OVERHEAD};
use crate::algos::core::normalize::RunningStats;
use crate::algos::core::AlgoError;
use crate::algos::core::{Acting, EpisodeRow, Metrics, Observer, UpdateRow};
use crate::algos::replay::{Replay, StepRecord};
use crate::envs::vec::copy_seed;
use crate::envs::{registry, AgentId, MultiAgentEnv};
use crate::nn::init::standard_normal;
use crate::nn::mlp::MlpCache;
use crate::nn::optim::{clip_scales, Adam};
use crate::nn::params::ParamStore;
use crate::nn::scalar::ensure_shape;

/// What a MADDPG run is: env, its config, seed, budget and the MADDPG config
/// (`centralised` picks C-MADDPG).
pub type RunSpec = crate::algos::core::RunSpec<MaddpgConfig>;

impl RunSpec {
    /// `maddpg` or `cmaddpg`.
    pub fn algo_name(&self) -> &'static str {
        if self.algo.centralised {
            "cmaddpg"
        } else {
            "maddpg"
        }
    }
}

/// Counters that a checkpoint restores.
pub type Counters = crate::algos::core::Counters;

/// The columns of MADDPG's `updates.csv` between `step` and `sps` (means over groups).
pub const UPDATE_COLUMNS: [&str; 4] = ["critic_loss", "actor_loss", "entropy", "value"];

/// A MADDPG (or C-MADDPG) learner bound to one env.
pub struct Trainer {
    /// the run
    pub spec: RunSpec,
    /// the env
    pub env: Box<dyn MultiAgentEnv>,
    /// network shapes
    pub arch: Arch,
    /// parameters of every group (one per slot, or one for C-MADDPG)
    pub groups: Vec<Group<f32>>,
    /// Adam of each group's actor
    pub opt_actor: Vec<Adam<f32>>,
    /// Adam of each group's critic
    pub opt_critic: Vec<Adam<f32>>,
    /// the learner's RNG (batches and update noise); episodes have their own seeded streams
    pub rng: ChaCha8Rng,
    /// replay of joint transitions: one record per env step with every acting agent
    pub replay: Replay<()>,
    /// counters
    pub counters: Counters,
    /// running observation stats (`obs_norm`), shape (obs_dim,): updated with the observations
    /// acted on while training, frozen in evaluation; the replay holds raw observations, which
    /// each sampled batch normalises with the stats of its update
    pub obs_norm: Option<RunningStats>,
    ep: Episode,
    last_time: Option<(Instant, u64)>,
    /// per-group layer caches of the updates (derived, not checkpointed)
    work: Vec<GroupCaches>,
    /// the update's batch buffers (derived, not checkpointed)
    batch_buf: Batch,
}

impl Trainer {
    /// Builds the env and fresh networks; the networks' init is drawn from the run's seed.
    pub fn new(spec: RunSpec) -> Result<Self> {
        spec.algo.validate()?;
        let env_cfg = (!spec.env_toml.trim().is_empty()).then_some(spec.env_toml.as_str());
        let env = registry::make(&spec.env, env_cfg)?;
        let es = env.spec().clone();
        if spec.algo.centralised && !es.fixed_agents {
            return Err(AlgoError::config(
                "cmaddpg",
                format!(
                    "C-MADDPG needs a fixed set of agents, but on {} with this config agents \
                     leave or join during an episode (multiwalker: set terminate_on_fall = \
                     true; waterworld: remove [[schedule]]); or use maddpg",
                    spec.env
                ),
            ));
        }
        let mut init_rng = ChaCha8Rng::seed_from_u64(copy_seed(spec.seed, u64::MAX));
        let (arch, groups) = build::<f32, _>(
            &spec.algo,
            es.obs_dim,
            es.act_dim,
            es.max_agents,
            &mut init_rng,
        )?;
        let c = &spec.algo;
        // an agent transition's numbers (f32): o, o', u, log π, r, done
        let per_agent =
            4 * (2 * es.obs_dim + es.act_dim + 3) + RECORD_OVERHEAD / es.max_agents.max(1);
        memory::check("buffer", "agent transitions", c.buffer, per_agent)?;
        let g = groups.len();
        Ok(Self {
            env,
            arch,
            groups,
            opt_actor: (0..g).map(|_| Adam::new(c.lr_actor)).collect(),
            opt_critic: (0..g).map(|_| Adam::new(c.lr_critic)).collect(),
            rng: ChaCha8Rng::seed_from_u64(copy_seed(spec.seed, u64::MAX - 1)),
            replay: Replay::new(c.buffer),
            counters: Counters {
                next_ckpt: c.checkpoint_every as u64,
                ..Default::default()
            },
            obs_norm: c.obs_norm.then(|| RunningStats::new(es.obs_dim)),
            ep: Episode::default(),
            last_time: None,
            work: Vec::new(),
            batch_buf: Batch::default(),
            spec,
        })
    }

    /// Trains until `spec.steps` env steps, sending rows and checkpoints to `obs`. A final
    /// checkpoint is always written.
    pub fn run(&mut self, obs: &mut dyn Observer) -> Result<()> {
        let total = self.spec.steps;
        let cfg = self.arch.cfg.clone();
        self.last_time = Some((Instant::now(), self.counters.step));
        while self.counters.step < total {
            if !self.ep.running {
                self.start_episode(self.spec.seed)?;
            }
            // --- act, env step ---
            let (rec, done) = self.env_step(Acting::Train)?;
            // --- store ---
            self.replay.push(rec);
            self.counters.step += 1;
            let step = self.counters.step;
            // --- update ---
            if step >= cfg.warmup as u64 && step.is_multiple_of(cfg.update_every as u64) {
                let row = self.update()?;
                obs.update(&row)?;
            }
            obs.progress(step, total);
            // --- log ---
            if done {
                let row = self.finish_episode();
                obs.episode(&row)?;
                // --- checkpoint ---
                if obs.wants_checkpoints()
                    && self.counters.checkpoint_due(cfg.checkpoint_every as u64)
                {
                    let bytes = super::checkpoint::to_bytes(self, true)?;
                    obs.checkpoint(step, bytes, true)?;
                }
            }
        }
        if !obs.wants_checkpoints() {
            return Ok(());
        }
        let boundary = self.at_boundary();
        let bytes = super::checkpoint::to_bytes(self, boundary)?;
        obs.checkpoint(self.counters.step, bytes, boundary)?;
        Ok(())
    }

    /// One update: a critic and an actor step of every group on one batch, then the targets.
    fn update(&mut self) -> Result<UpdateRow> {
        let d = self.arch.dims.clone();
        let cfg = self.arch.cfg.clone();
        // --- update: batch --- one index for every agent
        let len = self.replay.len();
        let idx: Vec<usize> = (0..cfg.batch)
            .map(|_| self.rng.random_range(0..len))
            .collect();
        // the batch buffers are reused from update to update
        let mut b = std::mem::take(&mut self.batch_buf);
        self.batch_into(&idx, &mut b);
        let bsz = idx.len();
        // one noise stream per group and update, seeded from the learner's stream in group
        // order: the groups draw their noise in parallel, and the bits do not depend on the
        // thread count
        self.work.resize_with(d.groups, GroupCaches::default);
        for w in &mut self.work {
            w.rng = Some(ChaCha8Rng::seed_from_u64(self.rng.random()));
        }
        // --- update: target actions --- a' = μ'_g(o'), zero for slots absent next (groups in
        // parallel: each reads its own target actor and writes its own cache)
        let arch = &self.arch;
        let x_next = &b.x_next;
        let next_actions: Vec<DMatrix<f32>> = self
            .groups
            .par_iter()
            .zip(self.work.par_iter_mut())
            .enumerate()
            .map(|(g, (grp, work))| {
                let eps = update_noise(arch, bsz, work)?;
                actor_input_into(arch, g, x_next, &mut work.target_in);
                let p = arch.actor.predict(
                    &grp.actor_target,
                    &work.target_in,
                    &mut work.target_actor,
                )?;
                Ok(head_action(
                    cfg.actor,
                    p,
                    &eps,
                    cfg.actor == ActorMode::Tanh,
                ))
            })
            .collect::<Result<_>>()?;
        let act0 = d.slots * d.obs;
        for (g, a) in next_actions.iter().enumerate() {
            for (j, s) in self.arch.group_slots(g).enumerate() {
                for c in 0..bsz {
                    let alive = b.next_alive[(s, c)];
                    for q in 0..d.act {
                        b.x_next[(act0 + s * d.act + q, c)] = alive * a[(j * d.act + q, c)];
                    }
                }
            }
        }
        // per-group inputs, rewards, ends and masks
        let mut jobs = Vec::with_capacity(d.groups);
        for g in 0..d.groups {
            let (x, xn) = if cfg.local_q {
                let local = |m: &DMatrix<f32>| {
                    let mut o = DMatrix::zeros(d.critic_in, bsz);
                    o.rows_mut(0, d.obs).copy_from(&m.rows(g * d.obs, d.obs));
                    o.rows_mut(d.obs, d.act)
                        .copy_from(&m.rows(act0 + g * d.act, d.act));
                    o
                };
                (Cow::Owned(local(&b.x)), Cow::Owned(local(&b.x_next)))
            } else {
                (Cow::Borrowed(&b.x), Cow::Borrowed(&b.x_next))
            };
            let (r, done, mask) = if cfg.centralised {
                // team reward; the episode's end is every agent's
                let r: Vec<f32> = (0..bsz)
                    .map(|c| (0..d.slots).map(|s| b.r[(s, c)]).sum())
                    .collect();
                let done: Vec<f32> = (0..bsz)
                    .map(|c| {
                        let all = (0..d.slots)
                            .filter(|&s| b.acted[(s, c)] > 0.5)
                            .all(|s| b.done[(s, c)] > 0.5);
                        if all {
                            1.0
                        } else {
                            0.0
                        }
                    })
                    .collect();
                (
                    row_mat(&r),
                    row_mat(&done),
                    DMatrix::from_element(1, bsz, 1.0),
                )
            } else {
                (
                    b.r.rows(g, 1).into_owned(),
                    b.done.rows(g, 1).into_owned(),
                    b.acted.rows(g, 1).into_owned(),
                )
            };
            jobs.push(GroupJob {
                joint: &b.x,
                x,
                xn,
                r,
                done,
                mask,
            });
        }
        let arch = &self.arch;
        let stats: Vec<(CriticStats, ActorStats)> = self
            .groups
            .par_iter_mut()
            .zip(self.opt_actor.par_iter_mut())
            .zip(self.opt_critic.par_iter_mut())
            .zip(self.work.par_iter_mut())
            .zip(jobs.par_iter())
            .enumerate()
            .map(|(g, ((((grp, oa), oc), work), job))| {
                update_group(arch, g, grp, oa, oc, work, job)
            })
            .collect::<Result<_>>()?;
        drop(jobs);
        self.batch_buf = b;
        Ok(self.update_row(&stats))
    }

    fn update_row(&mut self, stats: &[(CriticStats, ActorStats)]) -> UpdateRow {
        let n = stats.len().max(1) as f64;
        let mean =
            |f: &dyn Fn(&(CriticStats, ActorStats)) -> f64| stats.iter().map(f).sum::<f64>() / n;
        let metrics = Metrics::from([
            ("critic_loss", mean(&|s| s.0.loss)),
            ("actor_loss", mean(&|s| s.1.loss)),
            ("entropy", mean(&|s| s.1.entropy)),
            ("value", mean(&|s| s.0.q)),
        ]);
        let sps =
            crate::algos::core::run::steps_per_second(&mut self.last_time, self.counters.step);
        let row = UpdateRow {
            update: self.counters.updates,
            step: self.counters.step,
            metrics,
            sps,
        };
        self.counters.updates += 1;
        row
    }

    /// Assembles the batch of the records `idx` (positions in the buffer).
    pub fn batch(&self, idx: &[usize]) -> Batch {
        let mut out = Batch::default();
        self.batch_into(idx, &mut out);
        out
    }

    /// [`Trainer::batch`] into `out`, reusing its buffers when the shapes match.
    pub fn batch_into(&self, idx: &[usize], out: &mut Batch) {
        let d = &self.arch.dims;
        let (m, b) = (d.slots, idx.len());
        let rows = d.slots * d.obs + d.slots * d.act + d.slots;
        let (act0, alive0) = (m * d.obs, m * d.obs + m * d.act);
        ensure_shape(&mut out.x, rows, b);
        ensure_shape(&mut out.x_next, rows, b);
        for (mat, r) in [
            (&mut out.acted, m),
            (&mut out.next_alive, m),
            (&mut out.r, m),
            (&mut out.done, m),
        ] {
            ensure_shape(mat, r, b);
            mat.as_mut_slice().fill(0.0);
        }
        let scale = self.arch.cfg.reward_scale.factor() as f32;
        let norm = self.obs_norm.as_ref();
        let mut present = vec![false; m];
        for (c, &k) in idx.iter().enumerate() {
            let rec = &self.replay.records[k];
            let x = &mut out.x.as_mut_slice()[c * rows..(c + 1) * rows];
            let xn = &mut out.x_next.as_mut_slice()[c * rows..(c + 1) * rows];
            present.fill(false);
            for (i, &id) in rec.ids.iter().enumerate() {
                let s = id as usize;
                present[s] = true;
                let (o, a) = (s * d.obs..(s + 1) * d.obs, i * d.obs..(i + 1) * d.obs);
                let stays = rec.done[i] < 0.5;
                match norm {
                    // raw in the replay, normalised with the current stats (the zeros of an
                    // agent that left stay zeros)
                    Some(st) => {
                        st.normalise_f32_into(&rec.obs[a.clone()], &mut x[o.clone()]);
                        if stays {
                            st.normalise_f32_into(&rec.next_obs[a], &mut xn[o]);
                        } else {
                            xn[o].copy_from_slice(&rec.next_obs[a]);
                        }
                    }
                    None => {
                        x[o.clone()].copy_from_slice(&rec.obs[a.clone()]);
                        xn[o].copy_from_slice(&rec.next_obs[a]);
                    }
                }
                x[act0 + s * d.act..act0 + (s + 1) * d.act]
                    .copy_from_slice(&rec.u[i * d.act..(i + 1) * d.act]);
                x[alive0 + s] = 1.0;
                // not terminated: alive in the next state (truncation bootstraps)
                xn[alive0 + s] = if stays { 1.0 } else { 0.0 };
                out.next_alive[(s, c)] = xn[alive0 + s];
                out.acted[(s, c)] = 1.0;
                out.r[(s, c)] = rec.r[i] * scale;
                out.done[(s, c)] = rec.done[i];
            }
            // empty slots: zero observation, action and flag (x_next's action rows are all
            // written by the target actors)
            for s in (0..m).filter(|&s| !present[s]) {
                x[s * d.obs..(s + 1) * d.obs].fill(0.0);
                xn[s * d.obs..(s + 1) * d.obs].fill(0.0);
                x[act0 + s * d.act..act0 + (s + 1) * d.act].fill(0.0);
                x[alive0 + s] = 0.0;
                xn[alive0 + s] = 0.0;
            }
        }
    }

    /// Resets the env for episode `counters.episode` with its own seed stream.
    pub(super) fn start_episode(&mut self, seed: u64) -> Result<()> {
        let step = self.env.reset(copy_seed(seed, self.counters.episode))?;
        let alive = step.alive.clone();
        self.check_ids(&alive)?;
        let d = &self.arch.dims;
        if self.arch.cfg.centralised && alive.len() != d.slots {
            return Err(self.fixed_n_error(format!(
                "an episode starts with {} of {} agents",
                alive.len(),
                d.slots
            )));
        }
        self.ep = Episode {
            running: true,
            rng: Some(ChaCha8Rng::seed_from_u64(copy_seed(
                seed ^ 0x00AD_D96E_5EED_0001,
                self.counters.episode,
            ))),
            ou: vec![0.0; d.slots * d.act],
            terms: vec![0.0; self.env.spec().reward_terms.len()],
            task: vec![0.0; self.env.spec().task_metrics.len()],
            ..Default::default()
        };
        self.counters.episode += 1;
        Ok(())
    }

    /// The tanh mode's OU noise scale at the current step.
    fn noise_scale(&self) -> f64 {
        let c = &self.arch.cfg;
        let frac = (1.0 - self.counters.step as f64 / c.noise_anneal_steps as f64).max(0.0);
        c.noise_final + (c.noise_scale - c.noise_final) * frac
    }

    /// The actions of the alive agents, (n_alive·act) row-major in alive order.
    /// Sampled (`sample`: the Gaussian modes' noise, the tanh mode's OU noise at the current
    /// scale) or deterministic.
    fn act(&mut self, alive: &[AgentId], obs: &[f64], sample: bool) -> Result<Vec<f64>> {
        let d = self.arch.dims.clone();
        let mode = self.arch.cfg.actor;
        let scale = self.noise_scale();
        let (theta, sigma) = (self.arch.cfg.ou_theta, self.arch.cfg.ou_sigma);
        let mut out = vec![0.0; alive.len() * d.act];
        // the groups that act, each with its input in its own (reused) buffer
        self.work.resize_with(d.groups, GroupCaches::default);
        let mut jobs: Vec<usize> = Vec::with_capacity(alive.len());
        if self.arch.cfg.centralised {
            let x = &mut self.work[0].act_in;
            ensure_shape(x, d.actor_in, 1);
            x.as_mut_slice().fill(0.0);
            for (k, &id) in alive.iter().enumerate() {
                let s = id as usize;
                let src = &obs[k * d.obs..(k + 1) * d.obs];
                for (dst, &v) in x.as_mut_slice()[s * d.obs..].iter_mut().zip(src) {
                    *dst = v as f32;
                }
                x[(d.slots * d.obs + s, 0)] = 1.0;
            }
            jobs.push(0);
        } else {
            for (k, &id) in alive.iter().enumerate() {
                let x = &mut self.work[id as usize].act_in;
                ensure_shape(x, d.obs, 1);
                let src = &obs[k * d.obs..(k + 1) * d.obs];
                for (dst, &v) in x.as_mut_slice().iter_mut().zip(src) {
                    *dst = v as f32;
                }
                jobs.push(id as usize);
            }
        }
        for g in jobs {
            let work = &mut self.work[g];
            let p = self
                .arch
                .actor
                .predict(&self.groups[g].actor, &work.act_in, &mut work.act)?;
            let rng = self.ep.rng.as_mut().expect("episode rng");
            let eps = match (mode, sample) {
                (ActorMode::Gaussian | ActorMode::Squashed, true) => {
                    DMatrix::from_fn(d.group_act, 1, |_, _| standard_normal(rng) as f32)
                }
                _ => DMatrix::zeros(d.group_act, 1),
            };
            let a = head_action(mode, p, &eps, !sample);
            for (k, &id) in alive.iter().enumerate() {
                let s = id as usize;
                let at = if self.arch.cfg.centralised {
                    s * d.act
                } else if s == g {
                    0
                } else {
                    continue;
                };
                for q in 0..d.act {
                    let mut v = a[(at + q, 0)] as f64;
                    if mode == ActorMode::Tanh && sample {
                        // OU exploration, clamped to the action box
                        let x = &mut self.ep.ou[s * d.act + q];
                        *x += theta * (0.0 - *x) + sigma * standard_normal(rng);
                        v = (v + scale * *x).clamp(-1.0, 1.0);
                    }
                    out[k * d.act + q] = v;
                }
            }
        }
        Ok(out)
    }

    /// One env step of the running episode; returns the record and whether the episode ended.
    pub(super) fn env_step(&mut self, acting: Acting) -> Result<(StepRecord<()>, bool)> {
        let d = self.arch.dims.clone();
        let last = self.env.last();
        let acted = last.alive.clone();
        let obs = last.obs.clone();
        // --- act --- on the normalised observations; the stats move only while training
        let obs_in = match &mut self.obs_norm {
            Some(st) => {
                if acting.learns() {
                    st.update(&obs);
                }
                Cow::Owned(st.normalise(&obs))
            }
            None => Cow::Borrowed(&obs[..]),
        };
        let actions = self.act(&acted, &obs_in, acting.samples())?;
        // --- env step ---
        let step = self.env.step(&actions)?.clone();
        self.check_ids(&step.alive)?;
        if self.arch.cfg.centralised && !step.done() {
            if let Some(k) = step.terminated.iter().position(|&t| t) {
                return Err(
                    self.fixed_n_error(format!("agent {} left at step {}", step.acted[k], step.t))
                );
            }
            if step.alive.len() != d.slots {
                return Err(self.fixed_n_error(format!(
                    "the alive set changed to {} agents at step {}",
                    step.alive.len(),
                    step.t
                )));
            }
        }
        // --- store: every agent that acted (raw observations), its next observation if it
        // stays ---
        let mut rec = StepRecord {
            ids: acted.clone(),
            obs: obs.iter().map(|&v| v as f32).collect(),
            u: actions.iter().map(|&v| v as f32).collect(),
            r: step.reward.iter().map(|&v| v as f32).collect(),
            done: step
                .terminated
                .iter()
                .map(|&t| if t { 1.0 } else { 0.0 })
                .collect(),
            last: step.done(),
            ..Default::default()
        };
        for (c, id) in acted.iter().enumerate() {
            match step
                .alive
                .iter()
                .position(|a| a == id)
                .filter(|_| !step.terminated[c])
            {
                Some(k) => rec
                    .next_obs
                    .extend(step.obs_row(k, d.obs).iter().map(|&v| v as f32)),
                None => rec.next_obs.extend(std::iter::repeat_n(0.0, d.obs)),
            }
        }
        // --- log: episode sums ---
        self.ep.t += 1;
        self.ep.team_return += step.team_reward;
        for (s, t) in self.ep.terms.iter_mut().zip(&step.terms) {
            *s += t;
        }
        for (s, t) in self.ep.task.iter_mut().zip(&step.task) {
            *s += t;
        }
        self.ep.faults += u64::from(step.blowup);
        self.ep.agents_seen.extend(acted.iter().copied());
        Ok((rec, step.done()))
    }

    pub(super) fn finish_episode(&mut self) -> EpisodeRow {
        self.ep.running = false;
        let agents = self.ep.agents_seen.len().max(1) as f64;
        EpisodeRow {
            episode: self.counters.episode - 1,
            step: self.counters.step,
            length: self.ep.t,
            team_return: self.ep.team_return,
            agent_return: self.ep.team_return / agents,
            terms: self.ep.terms.clone(),
            task: self.env.spec().episode_task(&self.ep.task, self.ep.t),
            physics_faults: self.ep.faults,
            edges: 0.0,
        }
    }

    fn check_ids(&self, ids: &[AgentId]) -> Result<()> {
        let m = self.arch.dims.slots;
        if let Some(id) = ids.iter().find(|&&i| i as usize >= m) {
            return Err(AlgoError::Config {
                key: "env".into(),
                message: format!("agent id {id} has no slot (max_agents = {m})"),
            });
        }
        Ok(())
    }

    fn fixed_n_error(&self, what: String) -> AlgoError {
        AlgoError::Config {
            key: "cmaddpg".into(),
            message: format!(
                "C-MADDPG needs a fixed set of agents, but on {} {what}; use maddpg",
                self.spec.env
            ),
        }
    }

    /// Whether the loop is at an episode boundary (no episode running).
    pub fn at_boundary(&self) -> bool {
        !self.ep.running
    }
}

/// The critic step, then the actor step on the updated critic (the official order); each
/// network's step also moves its target (`--- update: targets ---`).
#[allow(clippy::too_many_arguments)]
fn update_group(
    arch: &Arch,
    g: usize,
    grp: &mut Group<f32>,
    opt_actor: &mut Adam<f32>,
    opt_critic: &mut Adam<f32>,
    work: &mut GroupCaches,
    job: &GroupJob,
) -> Result<(CriticStats, ActorStats)> {
    let cfg = &arch.cfg;
    // --- update: critic --- y = r + γ(1 − done)·Q'(o', a')
    let y = critic_target(
        &arch.critic,
        &grp.critic_target,
        &job.xn,
        &job.r,
        &job.done,
        cfg.gamma,
        &mut work.target_critic,
    )?;
    // the gradients are zero here: fresh stores start so, and every step leaves them so
    let cs = critic_loss(
        &arch.critic,
        &mut grp.critic,
        &job.x,
        &y,
        &job.mask,
        &mut work.critic,
    )?;
    step(opt_critic, &mut grp.critic, &mut grp.critic_target, cfg)?;
    // --- update: actor --- −Q(o, a_1..μ_g(o)..a_N) + reg
    let eps = update_noise(arch, job.joint.ncols(), work)?;
    actor_input_into(arch, g, job.joint, &mut work.actor_in);
    let st = actor_loss(
        arch,
        &mut grp.actor,
        &grp.critic,
        &work.actor_in,
        &job.x,
        arch.action_rows(g),
        &eps,
        &job.mask,
        &mut work.actor,
    )?;
    step(opt_actor, &mut grp.actor, &mut grp.actor_target, cfg)?;
    Ok((cs, st))
}

/// One network's optimiser step: its gradients clipped as configured, Adam, and the polyak
/// move of its target, in one pass ([`Adam::step_fused`]); leaves the gradients zero for the
/// next loss. (A group's targets are read only by its own next update, so each moves its own
/// as soon as its network has stepped.)
fn step(
    opt: &mut Adam<f32>,
    store: &mut ParamStore<f32>,
    target: &mut ParamStore<f32>,
    cfg: &MaddpgConfig,
) -> Result<()> {
    let scales = match cfg.clip {
        Clip::Global => clip_scales(store, cfg.max_grad_norm, false)?,
        Clip::PerTensor => clip_scales(store, cfg.max_grad_norm, true)?,
        Clip::None => vec![1.0; store.len()],
    };
    // --- update: targets --- τ-average of the stepped network, in the same pass
    opt.step_fused(store, &scales, target, cfg.tau)?;
    Ok(())
}

/// One group's share of a batch (the joint inputs are shared unless the critics are local).
struct GroupJob<'a> {
    /// the joint input with the replayed actions (the actors read their inputs from it)
    joint: &'a DMatrix<f32>,
    /// the group's critic inputs, now and next
    x: Cow<'a, DMatrix<f32>>,
    xn: Cow<'a, DMatrix<f32>>,
    r: DMatrix<f32>,
    done: DMatrix<f32>,
    mask: DMatrix<f32>,
}

/// Group `g`'s actor input from a joint input `x` (critic layout) into `out`, (actor_in, B):
/// its own observation (MADDPG), or every observation and the alive flags (C-MADDPG).
fn actor_input_into(arch: &Arch, g: usize, x: &DMatrix<f32>, out: &mut DMatrix<f32>) {
    let d = &arch.dims;
    let rows = x.nrows();
    ensure_shape(out, d.actor_in, x.ncols());
    let cols = out
        .as_mut_slice()
        .chunks_exact_mut(d.actor_in)
        .zip(x.as_slice().chunks_exact(rows));
    if arch.cfg.centralised {
        let (obs, alive0) = (d.slots * d.obs, d.slots * d.obs + d.slots * d.act);
        for (dst, src) in cols {
            dst[..obs].copy_from_slice(&src[..obs]);
            dst[obs..].copy_from_slice(&src[alive0..alive0 + d.slots]);
        }
    } else {
        let at = g * d.obs;
        for (dst, src) in cols {
            dst.copy_from_slice(&src[at..at + d.obs]);
        }
    }
}

/// The next draw of a group's update noise: standard normal (group_act, B) in the gaussian and
/// squashed modes, zeros in the tanh mode (deterministic targets, no sampling in the actor loss).
fn update_noise(arch: &Arch, bsz: usize, work: &mut GroupCaches) -> Result<DMatrix<f32>> {
    let rows = arch.dims.group_act;
    if arch.cfg.actor == ActorMode::Tanh {
        return Ok(DMatrix::zeros(rows, bsz));
    }
    let rng = work.rng.as_mut().ok_or_else(|| AlgoError::Config {
        key: "maddpg".into(),
        message: "update noise drawn before the update seeded it".into(),
    })?;
    Ok(DMatrix::from_fn(rows, bsz, |_, _| {
        standard_normal(rng) as f32
    }))
}

/// The state of the running episode.
#[derive(Clone, Debug, Default)]
struct Episode {
    running: bool,
    rng: Option<ChaCha8Rng>,
    /// OU state per slot, (slots·act) (tanh mode)
    ou: Vec<f64>,
    t: usize,
    team_return: f64,
    terms: Vec<f64>,
    /// Σ over steps of each task metric ([`crate::envs::Step::task`]), shape (n_task,)
    task: Vec<f64>,
    /// steps whose physics blew up
    faults: u64,
    agents_seen: std::collections::BTreeSet<AgentId>,
}

/// One group's layer caches, kept between updates so steady updates reuse their buffers.
#[derive(Clone, Debug, Default)]
struct GroupCaches {
    target_actor: MlpCache<f32>,
    target_critic: MlpCache<f32>,
    critic: MlpCache<f32>,
    actor: ActorCaches<f32>,
    /// the group's actor input in the batch, (actor_in, B), and in the next step
    actor_in: DMatrix<f32>,
    target_in: DMatrix<f32>,
    /// the group's update noise: seeded from the learner's stream, so groups draw in parallel
    rng: Option<ChaCha8Rng>,
    /// the rollout's actor input, (actor_in, 1), and its pass
    act_in: DMatrix<f32>,
    act: MlpCache<f32>,
}

/// A sampled batch, laid out for every group (M slots, B samples, see [`super::networks`]).
#[derive(Clone, Debug, Default)]
pub struct Batch {
    /// joint critic input with the replayed actions (observations normalised by the current
    /// stats when `obs_norm` is on), (M·o + M·d + M, B)
    pub x: DMatrix<f32>,
    /// joint next input; the action rows are filled by the target actors, (same, B)
    pub x_next: DMatrix<f32>,
    /// each slot acted in the sampled step, (M, B)
    pub acted: DMatrix<f32>,
    /// each slot is alive in the next step, (M, B)
    pub next_alive: DMatrix<f32>,
    /// reward of each slot (times a fixed `reward_scale` factor), (M, B)
    pub r: DMatrix<f32>,
    /// each slot terminated, (M, B)
    pub done: DMatrix<f32>,
}

fn row_mat(v: &[f32]) -> DMatrix<f32> {
    DMatrix::from_row_slice(1, v.len(), v)
}

//! The SMAL training loop, read top to bottom: the trainer, `run`, the two updates (`ac`, `pg`) and
//! their batches, then the episode machinery (start, env step, finish, graph inference). One env,
//! one thread: the run is a pure function of (env, config, seed), and a run resumed from a
//! checkpoint continues bit for bit (checkpoints are taken at episode boundaries, with the replay
//! buffer and the RNG).
//!
//! Per env step (stage banners match `docs/algorithms/smal.md`): `rollout` (receive, act,
//! predict, graph), `store`, then every `update_every` steps after warm-up an `update` (ac) or,
//! when a rollout is full, an on-policy update (pg); the graph term joins the first update after
//! each multiple of `graph_schedule.train_every` (`graph update`); then `log` and, at an
//! episode boundary, `checkpoint`.

use std::time::Instant;

use nalgebra::DMatrix;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::config::{ActionBound, GraphKind, Learner, SmalConfig};
use super::losses::{critic_input, loss_with, Batch, LossCaches, LossStats};
use super::networks::{build, messages, shared_rewards, Arch, Layout, PolicyHead, Stores};
use super::Result;
use crate::algos::core::memory::{self, RECORD_OVERHEAD};
use crate::algos::core::normalize::{RewardScale, RunningStats};
use crate::algos::core::{Acting, EpisodeRow, Metrics, Observer, UpdateRow};
use crate::algos::replay::{Replay, StepRecord};
use crate::algos::returns::gae;
use crate::envs::vec::copy_seed;
use crate::envs::{registry, AgentId, MultiAgentEnv};
use crate::nn::dist::HardConcrete;
use crate::nn::init::standard_normal;
use crate::nn::mlp::MlpCache;
use crate::nn::optim::{clip_grad_norm, clip_grad_norm_joint, Adam};
use crate::nn::params::ParamStore;

/// What a SMAL run is: env, its config, seed, budget and the SMAL config.
pub type RunSpec = crate::algos::core::RunSpec<SmalConfig>;

/// SMAL's own counters, beside the common ones.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GraphCounters {
    /// graph (φ, ψ) steps done
    pub graph_updates: u64,
    /// a graph step is due at the next update
    pub graph_due: bool,
    /// exponentially smoothed team return (for the ε stop)
    pub smoothed: Option<f64>,
    /// the ε convergence stop fired
    pub converged: bool,
}

/// Counters that a checkpoint restores.
pub type Counters = crate::algos::core::Counters<GraphCounters>;

/// The columns of SMAL's `updates.csv` between `step` and `sps`.
pub const UPDATE_COLUMNS: [&str; 10] = [
    "critic_loss",
    "actor_loss",
    "graph_loss",
    "j2",
    "entropy",
    "value",
    "edges",
    "graph_step",
    "graph_grad_norm",
    "alpha",
];

/// A SMAL learner bound to one env.
pub struct Trainer {
    /// the run
    pub spec: RunSpec,
    /// the env
    pub env: Box<dyn MultiAgentEnv>,
    /// network shapes
    pub arch: Arch,
    /// parameters
    pub stores: Stores<f32>,
    /// Adam of π and f
    pub opt_agent: Adam<f32>,
    /// Adam of φ and ψ
    pub opt_graph: Adam<f32>,
    /// Adam of the critic (both critics with `twin_q`)
    pub opt_critic: Adam<f32>,
    /// Adam of log α (`ac` with `autotune`; never stepped otherwise)
    pub opt_alpha: Adam<f32>,
    /// the learner's RNG (batches and update noise); episodes have their own seeded streams
    pub rng: ChaCha8Rng,
    /// replay buffer (ac) or rollout buffer (pg)
    pub replay: SmalReplay,
    /// counters
    pub counters: Counters,
    graph_version: u64,
    v_cache: std::collections::HashMap<u64, (u64, Vec<f32>)>,
    ep: Episode,
    last_time: Option<(Instant, u64)>,
    /// running observation stats (`obs_norm`), updated while training, frozen in evaluation
    pub obs_norm: Option<RunningStats>,
    /// reward scale by the running return spread (`reward_scale`)
    pub reward_scale: Option<RewardScale>,
    /// per-shard parameter copies and layer caches of the updates (derived, not checkpointed)
    work: Vec<ShardWork>,
}

impl Trainer {
    /// Builds the env and fresh networks; the networks' init is drawn from the run's seed.
    pub fn new(spec: RunSpec) -> Result<Self> {
        spec.algo.validate()?;
        let env_cfg = (!spec.env_toml.trim().is_empty()).then_some(spec.env_toml.as_str());
        let env = registry::make(&spec.env, env_cfg)?;
        let es = env.spec().clone();
        let mut init_rng = ChaCha8Rng::seed_from_u64(copy_seed(spec.seed, u64::MAX));
        let (arch, stores) = build::<f32, _>(
            &spec.algo,
            es.obs_dim,
            es.act_dim,
            es.max_agents,
            &mut init_rng,
        )?;
        let c = &spec.algo;
        let capacity = match c.learner {
            Learner::Ac => c.buffer,
            Learner::Pg => usize::MAX,
        };
        // an agent transition's numbers (f32): o, o', u, log π, r, done, h, h', m, m̄, m̄' and
        // its row of the acted graph, the source graph and the gate noise
        let per_agent = 4 * (2 * es.obs_dim + es.act_dim + 3 + 2 * c.h_dim + 3 * c.m_dim)
            + 4 * 3 * es.max_agents;
        let per_agent = per_agent + RECORD_OVERHEAD / es.max_agents.max(1);
        match c.learner {
            Learner::Ac => memory::check("buffer", "agent transitions", c.buffer, per_agent)?,
            Learner::Pg => memory::check(
                "pg.rollout",
                "env steps",
                c.pg.rollout,
                per_agent * es.max_agents,
            )?,
        }
        let adam = |lr| Adam::with(lr, 0.9, 0.999, c.adam_eps);
        Ok(Self {
            env,
            arch,
            stores,
            opt_agent: adam(c.lr_policy),
            opt_graph: adam(c.lr_graph),
            opt_critic: adam(c.lr_critic),
            opt_alpha: adam(c.lr_alpha),
            rng: ChaCha8Rng::seed_from_u64(copy_seed(spec.seed, u64::MAX - 1)),
            replay: Replay::new(capacity),
            counters: Counters {
                next_ckpt: c.checkpoint_every as u64,
                ..Default::default()
            },
            graph_version: 0,
            v_cache: Default::default(),
            ep: Episode::default(),
            last_time: None,
            obs_norm: c.obs_norm.then(|| RunningStats::new(es.obs_dim)),
            // the ac learner keeps raw rewards (as SAC does): its entropy weight α is in reward units
            reward_scale: (c.reward_scale && c.learner == Learner::Pg)
                .then(|| RewardScale::new(es.max_agents, c.gamma)),
            work: Vec::new(),
            spec,
        })
    }

    /// Trains until `spec.steps` env steps (or the ε stop), sending rows and checkpoints to
    /// `obs`. A final checkpoint is always written.
    pub fn run(&mut self, obs: &mut dyn Observer) -> Result<()> {
        let total = self.spec.steps;
        let cfg = self.arch.cfg.clone();
        self.last_time = Some((Instant::now(), self.counters.step));
        while self.counters.step < total && !self.counters.extra.converged {
            if !self.ep.running {
                self.start_episode(self.spec.seed, Acting::Train)?;
            }
            // --- rollout ---
            let (rec, done) = self.env_step(Acting::Train)?;
            // --- store ---
            let seq = self.replay.push(rec);
            self.ep.prev_seq = Some(seq);
            self.counters.step += 1;
            let step = self.counters.step;
            if step.is_multiple_of(cfg.graph_schedule.train_every as u64)
                && cfg.graph == GraphKind::Learned
            {
                self.counters.extra.graph_due = true;
            }
            // --- update ---
            match cfg.learner {
                Learner::Ac => {
                    if step >= cfg.warmup as u64 && step.is_multiple_of(cfg.update_every as u64) {
                        let row = self.update_ac()?;
                        obs.update(&row)?;
                    }
                }
                Learner::Pg => {
                    if self.replay.len() >= cfg.pg.rollout {
                        let row = self.update_pg()?;
                        obs.update(&row)?;
                    }
                }
            }
            obs.progress(step, total);
            // --- log ---
            if done {
                let row = self.finish_episode();
                if cfg.epsilon > 0.0 {
                    let prev = self.counters.extra.smoothed;
                    let s = prev.map_or(row.team_return, |p| 0.9 * p + 0.1 * row.team_return);
                    self.counters.extra.smoothed = Some(s);
                    if prev.is_some_and(|p| (s - p).abs() < cfg.epsilon)
                        && step >= cfg.warmup as u64
                    {
                        self.counters.extra.converged = true;
                    }
                }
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

    /// One off-policy update (ac).
    fn update_ac(&mut self) -> Result<UpdateRow> {
        let seqs = self.replay.sample(self.arch.cfg.batch, &mut self.rng);
        let train_graph = self.counters.extra.graph_due;
        let b = self.batch(&seqs, train_graph)?;
        let shards = b.shards(self.arch.cfg.shards);
        if train_graph {
            self.take_graph_due();
        }
        let stats = self.step_on(&shards)?;
        // polyak targets (both critics with twin_q: one store)
        let tau = self.arch.cfg.tau as f32;
        let ids: Vec<_> = self.stores.critic.ids().collect();
        for id in ids {
            let src = self.stores.critic.value(id).clone();
            let dst = self.stores.target.value_mut(id);
            dst.zip_apply(&src, |t, s| *t = (1.0 - tau) * *t + tau * s);
        }
        Ok(self.update_row(stats, &b))
    }

    /// One on-policy update (pg) on the whole rollout, then the rollout is cleared.
    fn update_pg(&mut self) -> Result<UpdateRow> {
        let cfg = self.arch.cfg.clone();
        let seqs: Vec<u64> = (self.replay.first_seq..self.replay.next_seq()).collect();
        let train_graph = self.counters.extra.graph_due;
        let mut b = self.batch(&seqs, train_graph)?;
        if train_graph {
            self.take_graph_due();
        }
        // values of every state and next state with the current critic (stop-gradient)
        let mut c = MlpCache::default();
        let v = self
            .arch
            .critic
            .forward(
                &self.stores.critic,
                &critic_input(&b.obs, &b.h, &b.mbar, None),
                &mut c,
            )?
            .clone();
        let vn = self
            .arch
            .critic
            .forward(
                &self.stores.critic,
                &critic_input(&b.next_obs, &b.next_h, &b.next_mbar, None),
                &mut c,
            )?
            .clone();
        // the next-step inputs and the reparameterisation noise are the ac learner's: pg's
        // losses never read them, so its minibatches need not copy them
        let empty = || DMatrix::zeros(0, 0);
        b.next_obs = empty();
        b.next_h = empty();
        b.next_mbar = empty();
        b.eps_next = empty();
        b.eps_act = empty();
        b.eps_graph = empty();
        let rhat = shared_rewards(&b.layout, &b.r, &b.v, cfg.share_rewards);
        // each agent's next transition: the same id in the following record of the episode
        let cols = b.layout.cols();
        let mut next = vec![None; cols];
        for k in 0..b.layout.steps().saturating_sub(1) {
            let (r0, r1) = (
                self.replay.get(seqs[k]).expect("held"),
                self.replay.get(seqs[k + 1]).expect("held"),
            );
            if r1.prev != Some(seqs[k]) {
                continue;
            }
            for (i, id) in r0.ids.iter().enumerate() {
                if let Some(j) = r1.ids.iter().position(|x| x == id) {
                    next[b.layout.off[k] + i] = Some(b.layout.off[k + 1] + j);
                }
            }
        }
        let done: Vec<bool> = b.done.iter().map(|&x| x > 0.5).collect();
        let f64s =
            |m: &DMatrix<f32>, r: usize| m.row(r).iter().map(|&x| x as f64).collect::<Vec<_>>();
        let (adv, ret_s) = gae(
            &f64s(&rhat, 0),
            &done,
            &f64s(&v, 0),
            &f64s(&vn, 0),
            &next,
            cfg.gamma,
            cfg.pg.gae_lambda,
        );
        let (adv_r, ret_r) = gae(
            &f64s(&b.r, 0),
            &done,
            &f64s(&v, 1),
            &f64s(&vn, 1),
            &next,
            cfg.gamma,
            cfg.pg.gae_lambda,
        );
        let row_of = |x: Vec<f64>| {
            DMatrix::from_row_slice(1, cols, &x.iter().map(|&v| v as f32).collect::<Vec<_>>())
        };
        let minibatches = cfg.pg.minibatches.clamp(1, b.layout.steps().max(1));
        b.adv = if cfg.pg.norm_adv && minibatches == 1 {
            row_of(standardised(&adv))
        } else {
            row_of(adv)
        };
        b.ret_s = row_of(ret_s);
        b.ret_r = row_of(ret_r);
        let mut team = vec![0.0; cols];
        for (&off, &n) in b.layout.off.iter().zip(&b.layout.n) {
            let s: f64 = adv_r[off..off + n].iter().sum();
            team[off..off + n].iter_mut().for_each(|t| *t = s);
        }
        b.adv_team = row_of(team);
        if cfg.pg.clip_value {
            b.v_old = v;
        }
        // the annealing schedule, linear to 0 over the budget (CleanRL's for the rates; the
        // entropy bonus follows it, reaching 0 at `anneal_entropy_until` of the budget):
        // this update's fraction of the budget spent and left
        let total = self.spec.steps.max(1) as f64;
        let before = self.counters.step.saturating_sub(cfg.pg.rollout as u64);
        let done = before as f64 / total;
        let left = (1.0 - done).clamp(0.0, 1.0);
        if cfg.pg.anneal_lr {
            self.opt_agent.lr = cfg.lr_policy as f32 * left as f32;
            self.opt_critic.lr = cfg.lr_critic as f32 * left as f32;
        }
        b.entropy_coef = cfg.pg.annealed_entropy_coef(done);
        let epochs = if cfg.pg.clip > 0.0 { cfg.pg.epochs } else { 1 };
        let mut stats = LossStats::default();
        if minibatches == 1 {
            let mut shards = b.shards(cfg.shards);
            for e in 0..epochs {
                for s in &mut shards {
                    s.train_graph = train_graph && e == 0;
                }
                let s = self.step_on(&shards)?;
                if e == 0 {
                    stats = s;
                }
            }
        } else {
            // --- update: minibatches --- whole env steps, reshuffled every epoch
            let steps = b.layout.steps();
            let mut order: Vec<usize> = (0..steps).collect();
            for e in 0..epochs {
                order.shuffle(&mut self.rng);
                for i in 0..minibatches {
                    let ks = &order[i * steps / minibatches..(i + 1) * steps / minibatches];
                    let mut mb = b.select(ks);
                    if cfg.pg.norm_adv {
                        let a: Vec<f64> = mb.adv.iter().map(|&x| x as f64).collect();
                        let z = standardised(&a);
                        mb.adv = DMatrix::from_row_slice(
                            1,
                            z.len(),
                            &z.iter().map(|&x| x as f32).collect::<Vec<_>>(),
                        );
                    }
                    mb.train_graph = train_graph && e == 0 && i == 0;
                    let s = self.step_on(&mb.shards(cfg.shards))?;
                    if e == 0 && i == 0 {
                        stats = s;
                    }
                }
            }
        }
        b.train_graph = train_graph;
        self.replay.clear();
        Ok(self.update_row(stats, &b))
    }

    fn take_graph_due(&mut self) -> bool {
        let due = self.counters.extra.graph_due;
        if due {
            self.counters.extra.graph_due = false;
            self.counters.extra.graph_updates += 1;
            self.graph_version += 1;
        }
        due
    }

    /// Assembles a batch of the records `seqs`, drawing its noise from the learner RNG.
    fn batch(&mut self, seqs: &[u64], train_graph: bool) -> Result<Batch<f32>> {
        let d = self.arch.dims.clone();
        let v_share = self.current_edges(seqs)?;
        let recs: Vec<&SmalRecord> = seqs
            .iter()
            .map(|&s| self.replay.get(s).expect("held"))
            .collect();
        let ns: Vec<usize> = recs.iter().map(|r| r.n()).collect();
        let layout = Layout::from_counts(&ns);
        let cols = layout.cols();
        // one slice copy per record into the matrix's own buffer (an element-wise iterator
        // chain here cost about 8% of an `ac` run on Waterworld)
        let cat = |f: &dyn Fn(&SmalRecord) -> &Vec<f32>, rows: usize| {
            let mut data = Vec::with_capacity(rows * cols);
            for r in &recs {
                data.extend_from_slice(f(r));
            }
            data.truncate(rows * cols);
            DMatrix::from_vec(rows, cols, data)
        };
        let mut b = Batch {
            obs: cat(&|r| &r.obs, d.obs),
            h: cat(&|r| &r.extra.h, d.h),
            m: cat(&|r| &r.extra.m, d.m),
            mbar: cat(&|r| &r.extra.mbar, d.m),
            u: cat(&|r| &r.u, d.act),
            r: cat(&|r| &r.r, 1),
            done: cat(&|r| &r.done, 1),
            next_obs: cat(&|r| &r.next_obs, d.obs),
            next_h: cat(&|r| &r.extra.next_h, d.h),
            next_mbar: cat(&|r| &r.extra.next_mbar, d.m),
            h_src: cat(&|r| &r.extra.h_src, d.h),
            logp_old: cat(&|r| &r.logp, 1),
            v: recs
                .iter()
                .map(|r| DMatrix::from_row_slice(r.n(), r.n(), &r.extra.v))
                .collect(),
            g_src: recs
                .iter()
                .map(|r| DMatrix::from_row_slice(r.n(), r.n(), &r.extra.g_src))
                .collect(),
            v_share,
            train_graph,
            ..Default::default()
        };
        // the previous step's f input per agent, for truncated BPTT
        b.has_prev = vec![false; cols];
        b.prev_in = DMatrix::zeros(d.f_in(), cols);
        for (k, r) in recs.iter().enumerate() {
            let Some(prev) = r.prev.and_then(|p| self.replay.get(p)) else {
                continue;
            };
            for (i, id) in r.ids.iter().enumerate() {
                if let Some(j) = prev.ids.iter().position(|p| p == id) {
                    let c = layout.off[k] + i;
                    b.has_prev[c] = true;
                    let mut col = b.prev_in.column_mut(c);
                    let mut at = 0;
                    for (src, len) in [
                        (&prev.extra.h, d.h),
                        (&prev.extra.m, d.m),
                        (&prev.obs, d.obs),
                    ] {
                        for q in 0..len {
                            col[at + q] = src[j * len + q];
                        }
                        at += len;
                    }
                    let bound = self.arch.cfg.action_bound;
                    for q in 0..d.act {
                        col[at + q] = bound.apply(prev.u[j * d.act + q]);
                    }
                }
            }
        }
        b.gate_noise = Vec::with_capacity(recs.iter().map(|r| r.extra.gate_noise.len()).sum());
        for r in &recs {
            b.gate_noise.extend_from_slice(&r.extra.gate_noise);
        }
        let rng = &mut self.rng;
        let mut normal =
            |rows: usize| DMatrix::from_fn(rows, cols, |_, _| standard_normal(rng) as f32);
        b.eps_next = normal(d.act);
        b.eps_act = normal(d.act);
        b.eps_graph = normal(d.act);
        if self.arch.cfg.learner == Learner::Ac {
            // fresh gate noise for the graph term
            for u in b.gate_noise.iter_mut() {
                *u = HardConcrete::noise(&mut self.rng);
            }
        }
        b.layout = layout;
        Ok(b)
    }

    /// Fills `v_share` for the records: the current graph's deterministic edges, cached per
    /// graph version.
    fn current_edges(&mut self, seqs: &[u64]) -> Result<Vec<DMatrix<f32>>> {
        let d = self.arch.dims.clone();
        let mut stale: Vec<u64> = Vec::new();
        for &s in seqs {
            let fresh = self
                .v_cache
                .get(&s)
                .is_some_and(|(ver, _)| *ver == self.graph_version);
            if !fresh && !stale.contains(&s) {
                stale.push(s);
            }
        }
        // one record at a time, so a record's edges never depend on which others are stale
        for &s in &stale {
            let r = self.replay.get(s).expect("held");
            let n = r.n();
            let v = if self.arch.cfg.graph == GraphKind::Mean || n < 2 {
                Arch::dense(n)
            } else {
                let layout = Layout::from_counts(&[n]);
                let h_src = DMatrix::from_column_slice(d.h, n, &r.extra.h_src);
                let g_src = DMatrix::from_row_slice(n, n, &r.extra.g_src);
                self.arch
                    .infer_edges(
                        &self.stores.graph,
                        &layout,
                        &h_src,
                        std::slice::from_ref(&g_src),
                        None,
                    )?
                    .v
                    .swap_remove(0)
            };
            self.v_cache.insert(
                s,
                (self.graph_version, v.transpose().iter().copied().collect()),
            );
        }
        // drop cache entries of records that left the buffer
        let first = self.replay.first_seq;
        if self.v_cache.len() > 2 * self.replay.len() + 64 {
            self.v_cache.retain(|s, _| *s >= first);
        }
        Ok(seqs
            .iter()
            .map(|s| {
                let (_, v) = &self.v_cache[s];
                let n = (v.len() as f64).sqrt() as usize;
                DMatrix::from_row_slice(n, n, v)
            })
            .collect())
    }

    /// One gradient step of every group from a batch cut into `shards` (see
    /// [`Batch::shards`]): each shard's loss runs in parallel on its own copy of the parameters
    /// (a live one that takes the gradients and a frozen one for the stop-gradients), then the
    /// gradients are summed into `stores` in shard order.
    fn step_on(&mut self, shards: &[Batch<f32>]) -> Result<LossStats> {
        while self.work.len() < shards.len() {
            self.work.push(ShardWork {
                live: self.stores.clone(),
                frozen: self.stores.clone(),
                caches: LossCaches::default(),
            });
        }
        let (arch, stores) = (&self.arch, &self.stores);
        let results: Vec<Result<LossStats>> = self.work[..shards.len()]
            .par_iter_mut()
            .zip(shards.par_iter())
            .map(|(w, b)| {
                copy_for_loss(arch.cfg.learner, b.train_graph, stores, w)?;
                loss_with(arch, &mut w.live, &mut w.frozen, b, &mut w.caches)
            })
            .collect();
        let mut stats = LossStats::default();
        for s in [
            &mut self.stores.agent,
            &mut self.stores.graph,
            &mut self.stores.critic,
            &mut self.stores.alpha,
        ] {
            s.zero_grad();
        }
        for (w, r) in self.work.iter().zip(results) {
            stats.add(&r?);
            self.stores.agent.add_grads_from(&w.live.agent)?;
            self.stores.graph.add_grads_from(&w.live.graph)?;
            self.stores.critic.add_grads_from(&w.live.critic)?;
            self.stores.alpha.add_grads_from(&w.live.alpha)?;
        }
        self.arch.hold_log_std_weights(&mut self.stores.agent);
        if shards[0].train_graph {
            stats.graph_grad_norm = self.stores.graph.grad_norm() as f64;
        }
        // the α the losses read (before this step's change of log α); pg has none
        stats.alpha = match self.arch.cfg.learner {
            Learner::Ac if self.arch.learns_alpha() => {
                f64::from(self.arch.alpha(&self.stores.alpha))
            }
            Learner::Ac => self.arch.cfg.alpha,
            Learner::Pg => 0.0,
        };
        let clip = self.arch.cfg.max_grad_norm;
        if clip > 0.0 {
            if self.arch.cfg.clip_joint {
                clip_grad_norm_joint(&mut [&mut self.stores.agent, &mut self.stores.critic], clip)?;
            } else {
                clip_grad_norm(&mut self.stores.agent, clip)?;
                clip_grad_norm(&mut self.stores.critic, clip)?;
            }
            clip_grad_norm(&mut self.stores.graph, clip)?;
        }
        self.opt_agent.step(&mut self.stores.agent)?;
        self.opt_critic.step(&mut self.stores.critic)?;
        // log α is one scalar with its own rate: not clipped (CleanRL clips nothing)
        if self.arch.learns_alpha() {
            self.opt_alpha.step(&mut self.stores.alpha)?;
        }
        if shards[0].train_graph && self.arch.cfg.graph == GraphKind::Learned {
            self.opt_graph.step(&mut self.stores.graph)?;
        }
        Ok(stats)
    }

    fn update_row(&mut self, loss: LossStats, b: &Batch<f32>) -> UpdateRow {
        let edges =
            b.v.iter()
                .map(|v| self.arch.edge_count(v) as f64)
                .sum::<f64>()
                / b.v.len().max(1) as f64;
        let sps =
            crate::algos::core::run::steps_per_second(&mut self.last_time, self.counters.step);
        let metrics = Metrics::from([
            ("critic_loss", loss.critic),
            ("actor_loss", loss.actor),
            ("graph_loss", loss.graph),
            ("j2", loss.j2),
            ("entropy", loss.entropy),
            ("value", loss.value),
            ("edges", edges),
            ("graph_step", f64::from(u8::from(b.train_graph))),
            ("graph_grad_norm", loss.graph_grad_norm),
            ("alpha", loss.alpha),
        ]);
        let row = UpdateRow {
            update: self.counters.updates,
            step: self.counters.step,
            metrics,
            sps,
        };
        self.counters.updates += 1;
        row
    }

    /// Resets the env for episode `counters.episode` with its own seed stream.
    pub(super) fn start_episode(&mut self, seed: u64, acting: Acting) -> Result<()> {
        let step = self.env.reset(copy_seed(seed, self.counters.episode))?;
        let ids = step.alive.clone();
        let d = self.arch.dims.clone();
        let n = ids.len();
        self.ep = Episode {
            running: true,
            rng: Some(ChaCha8Rng::seed_from_u64(copy_seed(
                seed ^ 0x005E_ED0F_E915_0DE5,
                self.counters.episode,
            ))),
            ids,
            terms: vec![0.0; self.env.spec().reward_terms.len()],
            task: vec![0.0; self.env.spec().task_metrics.len()],
            ..Default::default()
        };
        self.ep.h = self.random_state(d.h, n);
        self.ep.m = self.random_state(d.m, n);
        // G_0 is all ones; the first graph is inferred from it at once
        self.ep.g_src = Arch::dense(n);
        self.ep.h_src = self.ep.h.clone();
        self.infer(acting.samples())?;
        self.ep.mbar = self.received(&self.ep.m, &self.ep.v);
        self.counters.episode += 1;
        Ok(())
    }

    /// One env step of the running episode; returns the record and whether the episode ended.
    pub(super) fn env_step(&mut self, acting: Acting) -> Result<(SmalRecord, bool)> {
        let d = self.arch.dims.clone();
        let cfg = self.arch.cfg.clone();
        let n = self.ep.ids.len();
        let od = self.env.spec().obs_dim;
        let mut obs64 = self.env.last().obs.clone();
        if let Some(st) = &mut self.obs_norm {
            if acting.learns() {
                st.update(&obs64);
            }
            obs64 = st.normalise(&obs64);
        }
        let obs = DMatrix::from_fn(od, n, |r, c| obs64[c * od + r] as f32);
        // --- rollout: act ---
        let layout = Layout::from_counts(&[n]);
        let x = self.arch.pi_input(&layout, &obs, &self.ep.h, &self.ep.mbar);
        let mut cache = MlpCache::default();
        let out = self
            .arch
            .pi
            .forward(&self.stores.agent, &x, &mut cache)?
            .clone();
        let eps = {
            let rng = self.ep.rng.as_mut().expect("episode rng");
            DMatrix::from_fn(d.act, n, |_, _| standard_normal(rng) as f32)
        };
        let head = PolicyHead::sample(&out, &eps, !acting.samples(), self.arch.cfg.log_std())?;
        let bound = self.arch.cfg.action_bound;
        let clipped;
        let a = match bound {
            ActionBound::Tanh => &head.dist.a,
            ActionBound::Clip => {
                clipped = head.dist.u.map(|u| bound.apply(u));
                &clipped
            }
        };
        let actions: Vec<f64> = a.iter().map(|&a| a as f64).collect();
        // --- rollout: predict ---
        let f_in = super::networks::vstack(&[&self.ep.h, &self.ep.m, &obs, a]);
        let mut fc = MlpCache::default();
        let fo = self
            .arch
            .f
            .forward(&self.stores.agent, &f_in, &mut fc)?
            .clone();
        let step = self.env.step(&actions)?.clone();
        // --- rollout: next state over the new alive set ---
        let acted: Vec<AgentId> = self.ep.ids.clone();
        let alive = step.alive.clone();
        let na = alive.len();
        let mut h_next = self.random_state(d.h, na);
        let mut m_next = self.random_state(d.m, na);
        for (k, id) in alive.iter().enumerate() {
            if let Some(c) = acted.iter().position(|a| a == id) {
                h_next.column_mut(k).copy_from(&fo.column(c).rows(0, d.h));
                m_next.column_mut(k).copy_from(&fo.column(c).rows(d.h, d.m));
            }
        }
        // --- rollout: graph ---
        let (v_acted, h_src, g_src, noise) = (
            self.ep.v.clone(),
            self.ep.h_src.clone(),
            self.ep.g_src.clone(),
            self.ep.gate_noise.clone(),
        );
        self.ep.since_infer += 1;
        let changed = alive != acted;
        if !step.done() && (changed || self.ep.since_infer >= cfg.graph_schedule.infer_every) {
            // ψ reads the previous graph, mapped onto the new ids (new agents: edges of 1)
            let g_prev = DMatrix::from_fn(na, na, |i, j| {
                if i == j {
                    return 0.0;
                }
                match (
                    acted.iter().position(|a| *a == alive[i]),
                    acted.iter().position(|a| *a == alive[j]),
                ) {
                    (Some(a), Some(b)) => v_acted[(a, b)],
                    _ => 1.0,
                }
            });
            self.ep.ids = alive.clone();
            self.ep.g_src = g_prev;
            self.ep.h_src = h_next.clone();
            self.infer(acting.samples())?;
            self.ep.since_infer = 0;
        } else {
            self.ep.ids = alive.clone();
        }
        let mbar_next = self.received(&m_next, &self.ep.v);
        // --- store: the transition of every agent that acted (rewards scaled when asked) ---
        let rewards = match (&mut self.reward_scale, acting.learns()) {
            (Some(rs), true) => {
                let slots: Vec<usize> = acted.iter().map(|&id| id as usize).collect();
                let done = self.counters.step as f64 / self.spec.steps.max(1) as f64;
                rs.scale(
                    &slots,
                    &step.reward,
                    &step.terminated,
                    cfg.reward_clip_at(done),
                )
            }
            _ => step.reward.clone(),
        };
        let mut rec = SmalRecord {
            ids: acted.clone(),
            prev: self.ep.prev_seq,
            last: step.done(),
            ..Default::default()
        };
        for (c, id) in acted.iter().enumerate() {
            rec.obs.extend(obs.column(c).iter());
            rec.extra.h.extend(x_col(&x, c, d.obs, d.h));
            rec.extra.m.extend(x_col(&f_in, c, d.h, d.m));
            rec.extra
                .mbar
                .extend(x.column(c).rows(d.obs + d.h, d.m).iter());
            rec.u.extend(head.dist.u.column(c).iter());
            rec.logp.push(head.dist.logp[(0, c)]);
            rec.r.push(rewards[c] as f32);
            rec.done.push(if step.terminated[c] { 1.0 } else { 0.0 });
            match alive
                .iter()
                .position(|a| a == id)
                .filter(|_| !step.terminated[c])
            {
                Some(k) => {
                    let row = step.obs_row(k, od);
                    match &self.obs_norm {
                        Some(st) => rec
                            .next_obs
                            .extend(st.normalise(row).iter().map(|&v| v as f32)),
                        None => rec.next_obs.extend(row.iter().map(|&v| v as f32)),
                    }
                    rec.extra.next_h.extend(h_next.column(k).iter());
                    rec.extra.next_mbar.extend(mbar_next.column(k).iter());
                }
                None => {
                    rec.next_obs.extend(std::iter::repeat_n(0.0, od));
                    rec.extra.next_h.extend(fo.column(c).rows(0, d.h).iter());
                    rec.extra.next_mbar.extend(std::iter::repeat_n(0.0, d.m));
                }
            }
        }
        rec.extra.v = v_acted.transpose().iter().copied().collect();
        rec.extra.h_src = h_src.iter().copied().collect();
        rec.extra.g_src = g_src.transpose().iter().copied().collect();
        rec.extra.gate_noise = noise;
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
        self.ep.edges += self.arch.edge_count(&v_acted) as f64;
        self.ep.agents_seen.extend(acted.iter().copied());
        self.ep.h = h_next;
        self.ep.m = m_next;
        self.ep.mbar = mbar_next;
        Ok((rec, step.done()))
    }

    /// The running episode's agents, their positions and edges v, as step `t` of a trace.
    pub(super) fn trace_step(&self, t: usize) -> crate::algos::core::TraceStep {
        let n = self.ep.ids.len();
        crate::algos::core::TraceStep {
            t,
            agents: self.ep.ids.clone(),
            positions: self.env.positions(),
            weights: (0..n * n)
                .map(|k| self.ep.v[(k / n, k % n)] as f64)
                .collect(),
            // columns are agents: column-major order is (n, message_dim) row-major
            messages: self.ep.m.iter().map(|&x| x as f64).collect(),
            received: self.ep.mbar.iter().map(|&x| x as f64).collect(),
            message_dim: self.ep.m.nrows(),
        }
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
            edges: self.ep.edges / self.ep.t.max(1) as f64,
        }
    }

    /// Infers the graph over the episode's current agents from (h_src, g_src), with the
    /// stochastic gate (`sample`) or the deterministic one.
    fn infer(&mut self, sample: bool) -> Result<()> {
        let n = self.ep.ids.len();
        if self.arch.cfg.graph == GraphKind::Mean || n < 2 {
            self.ep.v = Arch::dense(n);
            self.ep.gate_noise = vec![0.0; n * n.saturating_sub(1)];
            return Ok(());
        }
        let rng = self.ep.rng.as_mut().expect("episode rng");
        let noise: Vec<f32> = (0..n * (n - 1)).map(|_| HardConcrete::noise(rng)).collect();
        let layout = Layout::from_counts(&[n]);
        let ef = self.arch.infer_edges(
            &self.stores.graph,
            &layout,
            &self.ep.h_src,
            std::slice::from_ref(&self.ep.g_src),
            sample.then_some(noise.as_slice()),
        )?;
        self.ep.v = ef.v[0].clone();
        self.ep.gate_noise = noise;
        Ok(())
    }

    fn received(&self, m: &DMatrix<f32>, v: &DMatrix<f32>) -> DMatrix<f32> {
        if self.arch.cfg.share_messages {
            let layout = Layout::from_counts(&[m.ncols()]);
            messages(
                self.arch.cfg.message_norm,
                self.arch.cfg.mode,
                &layout,
                m,
                std::slice::from_ref(v),
            )
        } else {
            DMatrix::zeros(m.nrows(), m.ncols())
        }
    }

    fn random_state(&mut self, rows: usize, cols: usize) -> DMatrix<f32> {
        let std = self.arch.cfg.init_std;
        let rng = self.ep.rng.as_mut().expect("episode rng");
        DMatrix::from_fn(rows, cols, |_, _| (std * standard_normal(rng)) as f32)
    }

    /// Whether the loop is at an episode boundary (no episode running).
    pub fn at_boundary(&self) -> bool {
        !self.ep.running
    }
}

/// The state of the running episode.
#[derive(Clone, Debug, Default)]
struct Episode {
    running: bool,
    rng: Option<ChaCha8Rng>,
    ids: Vec<AgentId>,
    h: DMatrix<f32>,
    m: DMatrix<f32>,
    mbar: DMatrix<f32>,
    v: DMatrix<f32>,
    h_src: DMatrix<f32>,
    g_src: DMatrix<f32>,
    gate_noise: Vec<f32>,
    since_infer: usize,
    prev_seq: Option<u64>,
    t: usize,
    team_return: f64,
    terms: Vec<f64>,
    /// Σ over steps of each task metric ([`crate::envs::Step::task`]), shape (n_task,)
    task: Vec<f64>,
    /// steps whose physics blew up
    faults: u64,
    edges: f64,
    agents_seen: std::collections::BTreeSet<AgentId>,
}

/// One update shard's working set, kept between updates.
#[derive(Clone, Debug)]
struct ShardWork {
    live: Stores<f32>,
    frozen: Stores<f32>,
    caches: LossCaches<f32>,
}

/// SMAL's own part of a replay record: the recurrent state, messages and graph the agents
/// acted with. Flat `f32` rows, row-major per agent as the common fields; edge matrices (n, n)
/// row-major, `v[i·n + j]` the edge j → i.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SmalExtra {
    /// latent roles h as acted, (n, h)
    pub h: Vec<f32>,
    /// messages m as acted, (n, m)
    pub m: Vec<f32>,
    /// received messages m̄, (n, m)
    pub mbar: Vec<f32>,
    /// next h, (n, h)
    pub next_h: Vec<f32>,
    /// next received messages, (n, m)
    pub next_mbar: Vec<f32>,
    /// the acted graph, (n, n)
    pub v: Vec<f32>,
    /// the h the graph was inferred from, (n, h)
    pub h_src: Vec<f32>,
    /// the previous graph ψ read, (n, n)
    pub g_src: Vec<f32>,
    /// gate noise used when inferring, one per ordered pair, i-major, (n (n − 1),)
    pub gate_noise: Vec<f32>,
}

/// One SMAL step record.
pub type SmalRecord = StepRecord<SmalExtra>;

/// SMAL's replay (ac) or rollout (pg) buffer.
pub type SmalReplay = Replay<SmalExtra>;

/// Brings a shard's copies up to date for one loss pass: the current values of every store the
/// loss reads, and zero gradients in every live store whose gradients are summed afterwards.
/// `ac` reads all five stores in both copies. `pg` reads only the live π, f and critics, plus,
/// when the batch trains the graph, the live φ, ψ and the frozen π (the graph term); copying the
/// rest (the target critics are never read, the frozen copy only there) is skipped, which
/// leaves every value the loss reads, and so every bit of the run, as it was.
fn copy_for_loss(
    learner: Learner,
    train_graph: bool,
    stores: &Stores<f32>,
    w: &mut ShardWork,
) -> Result<()> {
    let (live, frozen) = (&mut w.live, &mut w.frozen);
    match learner {
        Learner::Ac => {
            for copy in [live, frozen] {
                for (dst, src) in [
                    (&mut copy.agent, &stores.agent),
                    (&mut copy.graph, &stores.graph),
                    (&mut copy.critic, &stores.critic),
                    (&mut copy.target, &stores.target),
                    (&mut copy.alpha, &stores.alpha),
                ] {
                    dst.copy_values_from(src)?;
                    dst.zero_grad();
                }
            }
        }
        Learner::Pg => {
            for (dst, src) in [
                (&mut live.agent, &stores.agent),
                (&mut live.critic, &stores.critic),
            ] {
                dst.copy_values_from(src)?;
                dst.zero_grad();
            }
            if train_graph {
                live.graph.copy_values_from(&stores.graph)?;
                frozen.agent.copy_values_from(&stores.agent)?;
                frozen.agent.zero_grad();
            }
            live.graph.zero_grad();
            live.alpha.zero_grad();
        }
    }
    Ok(())
}

/// `x` minus its mean, over its standard deviation (at least 1e-8).
fn standardised(x: &[f64]) -> Vec<f64> {
    let n = x.len().max(1) as f64;
    let mean = x.iter().sum::<f64>() / n;
    let std = (x.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / n)
        .sqrt()
        .max(1e-8);
    x.iter().map(|a| (a - mean) / std).collect()
}

fn x_col(m: &DMatrix<f32>, c: usize, at: usize, len: usize) -> Vec<f32> {
    m.column(c).rows(at, len).iter().copied().collect()
}

/// The parameter stores of a trainer in f32 (for tests and tools): agent, graph, critic,
/// target, alpha.
pub fn stores(tr: &Trainer) -> [&ParamStore<f32>; 5] {
    [
        &tr.stores.agent,
        &tr.stores.graph,
        &tr.stores.critic,
        &tr.stores.target,
        &tr.stores.alpha,
    ]
}

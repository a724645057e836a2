//! The PS-TRPO training loop, read top to bottom: the trainer, its loop (`run`, `iteration`,
//! `update_group`), then the episode machinery and the TRPO step's math. One env; the run is a pure
//! function of (env, config, seed) whatever the thread count (gradients, Fisher-vector products and
//! line-search losses are computed on fixed shards of 1024 samples in parallel and summed in shard
//! order), and a run resumed from a checkpoint continues bit for bit.
//!
//! One iteration (stage banners match `docs/algorithms/trpo.md`): `rollout` (whole episodes
//! until the batch holds `batch` agent-steps; each agent's trajectory is its own path), then
//! per group `update: advantages`, `update: surrogate gradient`, `update: conjugate
//! gradient`, `update: line search`, `update: baseline`; then `update: normaliser`, `log`
//! and, when due, `checkpoint`. Iteration boundaries are episode boundaries, so a checkpoint
//! needs no env state.
//!
//! `updates.csv` columns ([`UPDATE_COLUMNS`]), averaged over the groups that updated:
//! `baseline_mse` = the baseline's mean squared error on its targets before the refit;
//! `improvement` = the surrogate improvement L(θ_new) − L(θ_old) (0 when the step was
//! rejected); `kl` = the measured mean KL(π_old ‖ π_new); `backtracks` = line-search
//! backtracks k of the accepted step (`max_backtracks` when rejected); `accepted` = 1 when
//! every group's step was accepted; `entropy` = the policy's entropy; `value` = the mean
//! baseline value.

use std::borrow::Cow;
use std::collections::{BTreeMap, BTreeSet};
use std::ops::Range;
use std::time::Instant;

use nalgebra::{DMatrix, DVector};
use rand::{seq::SliceRandom, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::config::{Baseline, Sharing, TrpoConfig};
use super::losses::{entropy, kl, log_prob, policy_forward, surrogate, value_loss};
use super::networks::{build, Arch, Group};
use super::Result;
use crate::algos::core::memory::{self, RECORD_OVERHEAD};
use crate::algos::core::normalize::{RewardScale, RunningStats};
use crate::algos::core::AlgoError;
use crate::algos::core::{Acting, EpisodeRow, Metrics, Observer, UpdateRow};
use crate::algos::returns::gae;
use crate::envs::vec::copy_seed;
use crate::envs::{registry, AgentId, MultiAgentEnv, Step};
use crate::nn::dist::normal_rsample;
use crate::nn::flat::{
    conjugate_gradient, flat_grads, flat_params, gaussian_fisher_vector_product, set_flat_params,
};
use crate::nn::init::standard_normal;
use crate::nn::params::ParamStore;

/// What a PS-TRPO run is: env, its config, seed, budget and the TRPO config.
pub type RunSpec = crate::algos::core::RunSpec<TrpoConfig>;

/// PS-TRPO's own counter, beside the common ones.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AgentSteps {
    /// agent-steps taken (Σ over env steps of the agents that acted)
    pub agent_steps: u64,
}

/// Counters that a checkpoint restores (`updates` counts iterations).
pub type Counters = crate::algos::core::Counters<AgentSteps>;

/// The columns of PS-TRPO's `updates.csv` between `step` and `sps` (means over groups):
/// the baseline's regression error, the surrogate's improvement, the step's KL, line-search
/// backtracks, whether every group's step was accepted (1 or 0), policy entropy and the
/// baseline's mean value.
pub const UPDATE_COLUMNS: [&str; 7] = [
    "baseline_mse",
    "improvement",
    "kl",
    "backtracks",
    "accepted",
    "entropy",
    "value",
];

/// A PS-TRPO learner bound to one env.
pub struct Trainer {
    /// the run
    pub spec: RunSpec,
    /// the env
    pub env: Box<dyn MultiAgentEnv>,
    /// network shapes
    pub arch: Arch,
    /// every group's policy and baseline
    pub groups: Vec<Group>,
    /// the learner's RNG (value-function minibatches); episodes have their own streams
    pub rng: ChaCha8Rng,
    /// counters
    pub counters: Counters,
    /// whether the trainer sits at a complete iteration boundary (a resume point)
    pub clean: bool,
    /// running observation stats (`obs_norm`), shape (obs_dim,): frozen within an iteration,
    /// then updated with the observations it acted on, step by step; frozen in evaluation
    pub obs_norm: Option<RunningStats>,
    /// the running iteration's observations acted on, one entry per env step (n_alive × o),
    /// for the stats after its update (empty at every iteration boundary)
    pending_obs: Vec<Vec<f64>>,
    /// reward scale by the running return spread (`reward_scale = true`), one slot per agent
    /// id (centralised: one, the team's)
    pub reward_scale: Option<RewardScale>,
    /// finished paths of the running iteration, per group
    paths: Vec<Vec<Path>>,
    ep: Episode,
    last_time: Option<(Instant, u64)>,
}

impl Trainer {
    /// Builds the env and fresh networks; the networks' init is drawn from the run's seed.
    pub fn new(spec: RunSpec) -> Result<Self> {
        spec.algo.validate()?;
        let env_cfg = (!spec.env_toml.trim().is_empty()).then_some(spec.env_toml.as_str());
        let env = registry::make(&spec.env, env_cfg)?;
        let es = env.spec().clone();
        // an env step's numbers (f64 and f32 alike counted as 8 bytes): each agent's o, u,
        // log π, r, value, advantage and done
        let per_step = es.max_agents * 8 * (es.obs_dim + es.act_dim + 5);
        memory::check(
            "batch",
            "env steps",
            spec.algo.batch,
            per_step + RECORD_OVERHEAD,
        )?;
        if spec.algo.sharing == Sharing::Centralised && !es.fixed_agents {
            return Err(AlgoError::config(
                "sharing",
                format!(
                    "centralised TRPO needs a fixed set of agents, but on {} with this config \
                     agents leave or join during an episode; use sharing = \"shared\"",
                    spec.env
                ),
            ));
        }
        let mut init_rng = ChaCha8Rng::seed_from_u64(copy_seed(spec.seed, u64::MAX));
        let (arch, groups) = build(
            &spec.algo,
            es.obs_dim,
            es.act_dim,
            es.max_agents,
            &mut init_rng,
        )?;
        let g = groups.len();
        let c = &spec.algo;
        Ok(Self {
            obs_norm: c.obs_norm.then(|| RunningStats::new(es.obs_dim)),
            reward_scale: c
                .reward_scale
                .is_running()
                .then(|| RewardScale::new(reward_slots(c, es.max_agents), c.gamma)),
            pending_obs: Vec::new(),
            env,
            arch,
            groups,
            rng: ChaCha8Rng::seed_from_u64(copy_seed(spec.seed, u64::MAX - 1)),
            counters: Counters {
                next_ckpt: spec.algo.checkpoint_every as u64,
                ..Default::default()
            },
            clean: true,
            paths: vec![Vec::new(); g],
            ep: Episode::default(),
            last_time: None,
            spec,
        })
    }

    /// Trains until `spec.steps` env steps, sending rows and checkpoints to `obs`. A final
    /// checkpoint is always written (resumable when the last iteration was complete).
    pub fn run(&mut self, obs: &mut dyn Observer) -> Result<()> {
        self.last_time = Some((Instant::now(), self.counters.step));
        while self.counters.step < self.spec.steps {
            self.iteration(obs)?;
        }
        if !obs.wants_checkpoints() {
            return Ok(());
        }
        let bytes = super::checkpoint::to_bytes(self, self.clean)?;
        obs.checkpoint(self.counters.step, bytes, self.clean)?;
        Ok(())
    }

    /// One iteration: the rollout (whole episodes until `batch` agent-steps, or until the
    /// budget `spec.steps` cuts it), the update of every group, its row, and a checkpoint when
    /// due. Sets [`Trainer::clean`] to whether the batch was complete.
    pub fn iteration(&mut self, obs: &mut dyn Observer) -> Result<()> {
        let cfg = self.arch.cfg.clone();
        let total = self.spec.steps;
        // --- rollout ---
        let mut agent_steps = 0usize;
        let complete = loop {
            if !self.ep.running {
                if agent_steps >= cfg.batch {
                    break true;
                }
                if self.counters.step >= total {
                    break false;
                }
                self.start_episode(self.spec.seed)?;
            }
            if self.counters.step >= total {
                self.cut_open_paths();
                break false;
            }
            let (n, ended) = self.env_step(Acting::Train)?;
            self.counters.step += 1;
            self.counters.extra.agent_steps += n as u64;
            agent_steps += n;
            obs.progress(self.counters.step, total);
            if ended {
                // --- log ---
                let row = self.finish_episode();
                obs.episode(&row)?;
            }
        };
        self.clean = complete;
        // --- update ---
        let mut stats = Vec::new();
        for g in 0..self.groups.len() {
            let paths = std::mem::take(&mut self.paths[g]);
            if paths.is_empty() {
                continue;
            }
            stats.push(self.update_group(g, &paths)?);
        }
        // --- update: normaliser --- the iteration's observations, step by step, after the
        // update: a batch is normalised by one frozen transform, so its behaviour policy is
        // exactly π_old on the inputs the trust region is measured on
        if let Some(st) = &mut self.obs_norm {
            for rows in self.pending_obs.drain(..) {
                st.update(&rows);
            }
        }
        if !stats.is_empty() {
            // --- log ---
            let row = self.update_row(&stats);
            obs.update(&row)?;
        }
        // --- checkpoint ---
        let step = self.counters.step;
        if complete
            && obs.wants_checkpoints()
            && self.counters.checkpoint_due(cfg.checkpoint_every as u64)
        {
            let bytes = super::checkpoint::to_bytes(self, true)?;
            obs.checkpoint(step, bytes, true)?;
        }
        Ok(())
    }

    /// Steps 2–6 of an iteration for group `g` on its finished paths.
    pub fn update_group(&mut self, g: usize, paths: &[Path]) -> Result<StepStats> {
        let cfg = self.arch.cfg.clone();
        let d = self.arch.dims.clone();
        let b = GroupBatch::from_paths(paths, d.input, d.group_act);
        let n = b.r.len();
        // --- update: advantages --- baseline values, GAE per path, standardised
        let v = self.baseline_values(g, &b.x, &b.t)?;
        let v_last = self.baseline_values(g, &b.x_last, &b.t_last)?;
        let mut next_value = vec![0.0; n];
        for (nv, nx) in next_value.iter_mut().zip(&b.next) {
            if let Some(k) = *nx {
                *nv = v[k];
            }
        }
        for (k, &i) in b.last_of.iter().enumerate() {
            next_value[i] = v_last[k];
        }
        let (adv, ret) = gae(
            &b.r,
            &b.done,
            &v,
            &next_value,
            &b.next,
            cfg.gamma,
            cfg.lambda,
        );
        let adv_std = standardise(&adv);
        // --- update: surrogate gradient, conjugate gradient, line search ---
        let mut stats = {
            let prob = StepProblem::new(
                &self.arch,
                &self.groups[g].policy,
                &b.x,
                &b.u,
                &row(&adv_std),
            )?;
            let p = policy_forward(
                &self.arch.policy,
                self.arch.log_std,
                &self.groups[g].policy,
                &cols(&b.x, &(0..n.min(1))),
                cfg.min_std,
            )?;
            let h = entropy(&p);
            let mut s = trpo_step(&prob, &mut self.groups[g].policy)?;
            s.entropy = h;
            s
        };
        stats.value = v.iter().sum::<f64>() / n.max(1) as f64;
        // --- update: baseline ---
        match (&self.arch.value, cfg.baseline) {
            (Some(vm), Baseline::Mlp) => {
                // targets A + V (GAE), Adam epochs over shuffled minibatches
                stats.baseline_mse = ret
                    .iter()
                    .zip(&v)
                    .map(|(y, p)| (y - p).powi(2))
                    .sum::<f64>()
                    / n.max(1) as f64;
                let y = row(&ret);
                let mut idx: Vec<usize> = (0..n).collect();
                let grp = &mut self.groups[g];
                for _ in 0..cfg.vf_epochs {
                    idx.shuffle(&mut self.rng);
                    for mb in idx.chunks(cfg.vf_minibatch) {
                        let xs = b.x.select_columns(mb);
                        let ys = y.select_columns(mb);
                        grp.value.zero_grad();
                        value_loss(vm, &mut grp.value, &xs, &ys, mb.len() as f64, true)?;
                        grp.opt_value.step(&mut grp.value)?;
                    }
                }
            }
            _ => {
                // discounted returns, bootstrapped at truncation (GAE with λ = 1)
                let (_, disc) = gae(&b.r, &b.done, &v, &next_value, &b.next, cfg.gamma, 1.0);
                stats.baseline_mse = disc
                    .iter()
                    .zip(&v)
                    .map(|(y, p)| (y - p).powi(2))
                    .sum::<f64>()
                    / n.max(1) as f64;
                self.groups[g].linear.fit(&b.x, &b.t, &disc, cfg.ridge);
            }
        }
        Ok(stats)
    }

    fn update_row(&mut self, stats: &[StepStats]) -> UpdateRow {
        let n = stats.len().max(1) as f64;
        let mean = |f: &dyn Fn(&StepStats) -> f64| stats.iter().map(f).sum::<f64>() / n;
        let accepted = stats.iter().all(|s| s.accepted);
        let metrics = Metrics::from([
            ("baseline_mse", mean(&|s| s.baseline_mse)),
            ("improvement", mean(&|s| s.improvement)),
            ("kl", mean(&|s| s.kl)),
            ("backtracks", mean(&|s| s.backtracks as f64)),
            ("accepted", f64::from(u8::from(accepted))),
            ("entropy", mean(&|s| s.entropy)),
            ("value", mean(&|s| s.value)),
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

    /// The baseline's values at the recorded inputs x (input, B) with path times t (B).
    fn baseline_values(&self, g: usize, x: &DMatrix<f32>, t: &[usize]) -> Result<Vec<f64>> {
        let grp = &self.groups[g];
        Ok(match (&self.arch.value, self.arch.cfg.baseline) {
            (Some(vm), Baseline::Mlp) => {
                let mut cache = crate::nn::MlpCache::default();
                vm.forward(&grp.value, x, &mut cache)?
                    .iter()
                    .map(|&v| v as f64)
                    .collect()
            }
            _ => grp.linear.predict(x, t),
        })
    }

    /// Resets the env for episode `counters.episode` (seed stream `copy_seed(seed, episode)`).
    pub(super) fn start_episode(&mut self, seed: u64) -> Result<()> {
        let step = self.env.reset(copy_seed(seed, self.counters.episode))?;
        let alive = step.alive.clone();
        self.check_ids(&alive)?;
        if self.arch.cfg.sharing == Sharing::Centralised && alive.len() != self.arch.dims.slots {
            return Err(self.sharing_error(format!(
                "an episode starts with {} of {} agents",
                alive.len(),
                self.arch.dims.slots
            )));
        }
        self.ep = Episode {
            running: true,
            seed,
            terms: vec![0.0; self.env.spec().reward_terms.len()],
            task: vec![0.0; self.env.spec().task_metrics.len()],
            first_alive: alive,
            ..Default::default()
        };
        self.counters.episode += 1;
        Ok(())
    }

    /// One env step of the running episode; a training step appends to the open paths.
    /// Returns the number of agents that acted and whether the episode ended (env end or
    /// `max_path`).
    pub(super) fn env_step(&mut self, acting: Acting) -> Result<(usize, bool)> {
        let record = acting.learns();
        let d = self.arch.dims.clone();
        let cfg = self.arch.cfg.clone();
        let last = self.env.last();
        let acted = last.alive.clone();
        let obs = last.obs.clone();
        // --- rollout: act --- (the observation stats take these in after the update)
        if record && self.obs_norm.is_some() {
            self.pending_obs.push(obs.clone());
        }
        let (actions, recs) = self.act(&acted, &obs, acting.samples())?;
        // --- rollout: env step ---
        let step = self.env.step(&actions)?.clone();
        self.check_ids(&step.alive)?;
        self.ep.t += 1;
        let cut = self.ep.t >= cfg.max_path;
        let ended = step.done() || cut;
        let centralised = cfg.sharing == Sharing::Centralised;
        if centralised && !step.done() {
            if let Some(k) = step.terminated.iter().position(|&t| t) {
                return Err(
                    self.sharing_error(format!("agent {} left at step {}", step.acted[k], step.t))
                );
            }
            if step.alive != self.ep.first_alive {
                return Err(self.sharing_error(format!(
                    "the alive set changed to {} agents at step {}",
                    step.alive.len(),
                    step.t
                )));
            }
        }
        // --- rollout: store --- reward and end of every path that acted
        if record {
            let learned = self.learned_rewards(&acted, &step);
            for (key, x, u) in recs {
                let (reward, terminated, next_x) = if centralised {
                    let all = step.alive.is_empty();
                    let nx = self.inputs(&step.alive, &step.obs);
                    (learned[0], all, nx.into_iter().next().map(|j| j.1))
                } else {
                    let c = acted.iter().position(|&a| a == key).expect("acted");
                    let nx = step
                        .alive
                        .iter()
                        .position(|&a| a == key)
                        .map(|k| self.inputs(&[key], &step.obs[k * d.obs..(k + 1) * d.obs]));
                    (
                        learned[c],
                        step.terminated[c],
                        nx.and_then(|j| j.into_iter().next()).map(|j| j.1),
                    )
                };
                let path = self.ep.open.entry(key).or_default();
                path.x.extend_from_slice(&x);
                path.u.extend_from_slice(&u);
                path.r.push(reward);
                let end = match next_x {
                    _ if terminated => Some(PathEnd::Terminated),
                    // a non-finite observation (blow-up) cannot bootstrap
                    Some(nx) if nx.iter().any(|v| !v.is_finite()) => Some(PathEnd::Terminated),
                    Some(nx) if ended => Some(PathEnd::Truncated { x_last: nx }),
                    Some(_) => None,
                    None => Some(PathEnd::Terminated),
                };
                if let Some(e) = end {
                    let mut p = self.ep.open.remove(&key).expect("open path");
                    p.end = Some(e);
                    let g = self.group_of(key);
                    self.paths[g].push(p);
                }
            }
        }
        // --- log: episode sums ---
        self.ep.team_return += step.team_reward;
        for (s, t) in self.ep.terms.iter_mut().zip(&step.terms) {
            *s += t;
        }
        for (s, t) in self.ep.task.iter_mut().zip(&step.task) {
            *s += t;
        }
        self.ep.faults += u64::from(step.blowup);
        self.ep.agents_seen.extend(acted.iter().copied());
        Ok((acted.len(), ended))
    }

    /// The rewards the paths learn from: each acting agent's (centralised: the team's, one
    /// entry), divided by the running spread of its discounted return (`reward_scale = true`,
    /// which moves the scale) or times a fixed factor.
    fn learned_rewards(&mut self, acted: &[AgentId], step: &Step) -> Vec<f64> {
        let (slots, r, done) = if self.arch.cfg.sharing == Sharing::Centralised {
            (vec![0], vec![step.team_reward], vec![step.alive.is_empty()])
        } else {
            let slots = acted.iter().map(|&id| id as usize).collect();
            (slots, step.reward.clone(), step.terminated.clone())
        };
        match &mut self.reward_scale {
            Some(rs) => rs.scale(&slots, &r, &done, self.arch.cfg.reward_clip),
            None => {
                let f = self.arch.cfg.reward_scale.factor();
                r.iter().map(|x| x * f).collect()
            }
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
            edges: 0.0,
        }
    }

    /// Cuts every open path (the run's budget ends mid-episode): truncated, bootstrapped from
    /// the current observations.
    fn cut_open_paths(&mut self) {
        let last = self.env.last().clone();
        let keys: Vec<AgentId> = self.ep.open.keys().copied().collect();
        for key in keys {
            let mut p = self.ep.open.remove(&key).expect("open");
            let nx = if self.arch.cfg.sharing == Sharing::Centralised {
                self.inputs(&last.alive, &last.obs).into_iter().next()
            } else {
                let d = self.arch.dims.obs;
                last.alive.iter().position(|&a| a == key).and_then(|k| {
                    self.inputs(&[key], &last.obs[k * d..(k + 1) * d])
                        .into_iter()
                        .next()
                })
            };
            p.end = Some(match nx {
                Some((_, x, _)) if x.iter().all(|v| v.is_finite()) => {
                    PathEnd::Truncated { x_last: x }
                }
                _ => PathEnd::Terminated,
            });
            let g = self.group_of(key);
            self.paths[g].push(p);
        }
        self.ep.running = false;
    }

    /// Actions of the alive agents, (n_alive·act) row-major in alive order, and per input the
    /// (network input, sampled group action) to record.
    #[allow(clippy::type_complexity)]
    fn act(
        &mut self,
        alive: &[AgentId],
        obs: &[f64],
        sample: bool,
    ) -> Result<(Vec<f64>, Vec<(AgentId, Vec<f32>, Vec<f32>)>)> {
        let d = self.arch.dims.clone();
        let cfg = self.arch.cfg.clone();
        let mut out = vec![0.0; alive.len() * d.act];
        let mut rec = Vec::new();
        // one forward per group over its columns
        let jobs = self.inputs(alive, obs);
        let mut by_group: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
        for (j, (g, _, _)) in jobs.iter().enumerate() {
            by_group.entry(*g).or_default().push(j);
        }
        for (g, js) in by_group {
            let x = DMatrix::from_fn(d.input, js.len(), |r, c| jobs[js[c]].1[r]);
            let p = policy_forward(
                &self.arch.policy,
                self.arch.log_std,
                &self.groups[g].policy,
                &x,
                cfg.min_std,
            )?;
            for (c, &j) in js.iter().enumerate() {
                let (_, xin, ks) = &jobs[j];
                let mut u = vec![0.0f32; d.group_act];
                // the agents' own streams, in alive order (centralised: slot s → entries s·d..)
                for &k in ks {
                    let id = alive[k];
                    let at = if cfg.sharing == Sharing::Centralised {
                        id as usize * d.act
                    } else {
                        0
                    };
                    for q in 0..d.act {
                        let (m, ls) = (p.mean[(at + q, c)], p.log_std_col[(at + q, 0)]);
                        let eps = if sample {
                            standard_normal(self.agent_rng(id)) as f32
                        } else {
                            0.0
                        };
                        let a = normal_rsample(m, ls, eps);
                        u[at + q] = a;
                        out[k * d.act + q] = a as f64;
                    }
                }
                let key = self.path_key(alive[ks[0]]);
                rec.push((key, xin.clone(), u));
            }
        }
        Ok((out, rec))
    }

    /// The network inputs for the alive agents `alive` with raw observations `obs`
    /// (n_alive × o), normalised by the current stats when `obs_norm` is on (which this does
    /// not move); returns (group, x columns, the alive indices each column acts for).
    fn inputs(&self, alive: &[AgentId], obs: &[f64]) -> Vec<(usize, Vec<f32>, Vec<usize>)> {
        let d = &self.arch.dims;
        let cfg = &self.arch.cfg;
        let obs: Cow<[f64]> = match &self.obs_norm {
            Some(st) => Cow::Owned(st.normalise(obs)),
            None => Cow::Borrowed(obs),
        };
        match cfg.sharing {
            Sharing::Centralised => {
                let mut x = vec![0.0f32; d.input];
                for (k, &id) in alive.iter().enumerate() {
                    let s = id as usize;
                    for q in 0..d.obs {
                        x[s * d.obs + q] = obs[k * d.obs + q] as f32;
                    }
                    x[d.slots * d.obs + s] = 1.0;
                }
                vec![(0, x, (0..alive.len()).collect())]
            }
            Sharing::Shared | Sharing::Concurrent => alive
                .iter()
                .enumerate()
                .map(|(k, &id)| {
                    let mut x: Vec<f32> = obs[k * d.obs..(k + 1) * d.obs]
                        .iter()
                        .map(|&v| v as f32)
                        .collect();
                    if cfg.agent_id {
                        x.extend((0..d.slots).map(|s| if s == id as usize { 1.0 } else { 0.0 }));
                    }
                    let g = if cfg.sharing == Sharing::Concurrent {
                        id as usize
                    } else {
                        0
                    };
                    (g, x, vec![k])
                })
                .collect(),
        }
    }

    /// The key of an agent's open path: its id, or 0 for the centralised team path.
    fn path_key(&self, id: AgentId) -> AgentId {
        if self.arch.cfg.sharing == Sharing::Centralised {
            0
        } else {
            id
        }
    }

    fn group_of(&self, key: AgentId) -> usize {
        if self.arch.cfg.sharing == Sharing::Concurrent {
            key as usize
        } else {
            0
        }
    }

    /// The agent's noise stream in the running episode.
    fn agent_rng(&mut self, id: AgentId) -> &mut ChaCha8Rng {
        let (seed, ep) = (self.ep.seed, self.counters.episode - 1);
        self.ep.rngs.entry(id).or_insert_with(|| {
            ChaCha8Rng::seed_from_u64(copy_seed(
                copy_seed(seed ^ 0x7F90_5EED_0000_0001, ep),
                id as u64,
            ))
        })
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

    fn sharing_error(&self, what: String) -> AlgoError {
        AlgoError::Config {
            key: "sharing".into(),
            message: format!(
                "centralised TRPO needs a fixed set of agents, but on {} {what}; use sharing = \
                 \"shared\"",
                self.spec.env
            ),
        }
    }

    /// Drops the running episode (its open paths too): evaluation episodes leave nothing
    /// behind.
    pub(super) fn clear_episode(&mut self) {
        self.ep = Episode::default();
    }
}

/// The state of the running episode.
#[derive(Clone, Debug, Default)]
struct Episode {
    running: bool,
    /// the seed of the episode's streams (the run's seed while training, an evaluation's own)
    seed: u64,
    /// one noise stream per agent id, seeded by (`seed`, episode, id)
    rngs: BTreeMap<AgentId, ChaCha8Rng>,
    /// open paths by agent id (centralised: key 0)
    open: BTreeMap<AgentId, Path>,
    t: usize,
    team_return: f64,
    terms: Vec<f64>,
    /// Σ over steps of each task metric ([`crate::envs::Step::task`]), shape (n_task,)
    task: Vec<f64>,
    /// steps whose physics blew up
    faults: u64,
    agents_seen: BTreeSet<AgentId>,
    /// the alive set at the start (centralised checks it never changes)
    first_alive: Vec<AgentId>,
}

/// How a path ended.
#[derive(Clone, Debug, PartialEq)]
pub enum PathEnd {
    /// the agent terminated (left, fell, or the episode ended for it): no bootstrap
    Terminated,
    /// the path was cut (time limit, `max_path`, the run's budget): V(x_last) bootstraps
    Truncated {
        /// the network input after the last step, (input,)
        x_last: Vec<f32>,
    },
}

/// One agent's (or, centralised, the team's) trajectory.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Path {
    /// network inputs as acted on (normalised with the stats of their step when `obs_norm` is
    /// on), (len × input) row-major by step
    pub x: Vec<f32>,
    /// sampled actions, (len × group_act)
    pub u: Vec<f32>,
    /// the rewards learned from (scaled as `reward_scale` says), (len,)
    pub r: Vec<f64>,
    /// how it ended (`None` while open)
    pub end: Option<PathEnd>,
}

impl Path {
    /// Steps in the path.
    pub fn len(&self) -> usize {
        self.r.len()
    }
    /// True before the first step.
    pub fn is_empty(&self) -> bool {
        self.r.is_empty()
    }
}

/// Reward-scale slots: one per agent id, or one (the team's) when centralised.
pub fn reward_slots(cfg: &TrpoConfig, max_agents: usize) -> usize {
    if cfg.sharing == Sharing::Centralised {
        1
    } else {
        max_agents
    }
}

/// Samples per shard of the parallel loss, gradient and Fisher-vector computations.
pub const SHARD: usize = 1024;

/// What one group's TRPO step measured.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StepStats {
    /// the surrogate at θ_old
    pub surrogate_before: f64,
    /// L(θ_new) − L(θ_old) (0 when rejected)
    pub improvement: f64,
    /// mean KL(π_old ‖ π_new) (0 when rejected)
    pub kl: f64,
    /// backtracks k of the accepted step (`max_backtracks` when rejected)
    pub backtracks: usize,
    /// whether a step was taken
    pub accepted: bool,
    /// the policy's entropy per sample (before the step)
    pub entropy: f64,
    /// mean squared error of the baseline on its targets (before the refit)
    pub baseline_mse: f64,
    /// mean baseline value
    pub value: f64,
    /// CG iterations run
    pub cg_iterations: usize,
}

/// A group's batch, flattened from its paths (N transitions, K truncated ends).
#[derive(Clone, Debug)]
pub struct GroupBatch {
    /// the recorded inputs, (input, N)
    pub x: DMatrix<f32>,
    /// actions, (group_act, N)
    pub u: DMatrix<f32>,
    /// scaled rewards, (N,)
    pub r: Vec<f64>,
    /// time within the path, (N,)
    pub t: Vec<usize>,
    /// the agent terminated after this transition, (N,)
    pub done: Vec<bool>,
    /// index of the next transition of the same path, (N,)
    pub next: Vec<Option<usize>>,
    /// the inputs after each truncated end, (input, K)
    pub x_last: DMatrix<f32>,
    /// time index of each truncated end (its path's length), (K,)
    pub t_last: Vec<usize>,
    /// the transition each truncated end follows, (K,)
    pub last_of: Vec<usize>,
}

impl GroupBatch {
    /// Flattens finished paths (in order) into one batch.
    pub fn from_paths(paths: &[Path], input: usize, act: usize) -> Self {
        let n: usize = paths.iter().map(|p| p.len()).sum();
        let (mut x, mut u) = (Vec::with_capacity(n * input), Vec::with_capacity(n * act));
        let (mut r, mut t, mut done, mut next) = (vec![], vec![], vec![], vec![]);
        let (mut xl, mut tl, mut lo) = (vec![], vec![], vec![]);
        for p in paths {
            let at = r.len();
            x.extend_from_slice(&p.x);
            u.extend_from_slice(&p.u);
            r.extend_from_slice(&p.r);
            for k in 0..p.len() {
                t.push(k);
                let last = k + 1 == p.len();
                done.push(last && p.end == Some(PathEnd::Terminated));
                next.push((!last).then_some(at + k + 1));
            }
            if let Some(PathEnd::Truncated { x_last }) = &p.end {
                xl.extend_from_slice(x_last);
                tl.push(p.len());
                lo.push(at + p.len() - 1);
            }
        }
        Self {
            x: DMatrix::from_column_slice(input, n, &x),
            u: DMatrix::from_column_slice(act, n, &u),
            r,
            t,
            done,
            next,
            x_last: DMatrix::from_column_slice(input, tl.len(), &xl),
            t_last: tl,
            last_of: lo,
        }
    }
}

/// The inputs of one TRPO step of a policy on its batch (normalised x), in shards.
pub struct StepProblem<'a> {
    /// the shapes
    pub arch: &'a Arch,
    /// per shard: x (input, b), actions (d, b), logp_old (1, b), adv (1, b), mean_old (d, b)
    pub shards: Vec<Vec<DMatrix<f32>>>,
    /// per shard: the FVP's x (every `fvp_subsample`-th sample)
    pub fvp_shards: Vec<DMatrix<f32>>,
    /// log σ of π_old, (d, 1)
    pub log_std_old: DMatrix<f32>,
    /// samples N
    pub n: usize,
    /// FVP samples
    pub n_fvp: usize,
}

impl<'a> StepProblem<'a> {
    /// π_old's outputs on x (input, N) and the shards of the problem; adv (1, N) standardised.
    pub fn new(
        arch: &'a Arch,
        policy: &ParamStore<f32>,
        x: &DMatrix<f32>,
        u: &DMatrix<f32>,
        adv: &DMatrix<f32>,
    ) -> Result<Self> {
        let cfg = &arch.cfg;
        let n = x.ncols();
        let base = split(&[x, u, adv], n);
        let outs: Vec<(DMatrix<f32>, DMatrix<f32>, DMatrix<f32>)> = base
            .par_iter()
            .map(|s| {
                let p = policy_forward(&arch.policy, arch.log_std, policy, &s[0], cfg.min_std)?;
                let lp = log_prob(&p, &s[1])?;
                Ok((p.mean, lp, p.log_std_col))
            })
            .collect::<Result<_>>()?;
        let log_std_old = outs
            .first()
            .map(|o| o.2.clone())
            .unwrap_or_else(|| policy.value(arch.log_std).clone());
        let parts = base
            .into_iter()
            .zip(outs)
            .map(|(s, (mean, lp, _))| {
                let [x, u, a]: [DMatrix<f32>; 3] = s.try_into().expect("three parts");
                vec![x, u, lp, a, mean]
            })
            .collect();
        let k = cfg.fvp_subsample;
        let idx: Vec<usize> = (0..n).step_by(k).collect();
        let xf = x.select_columns(&idx);
        let fvp_shards = shards(idx.len()).iter().map(|r| cols(&xf, r)).collect();
        Ok(Self {
            arch,
            shards: parts,
            fvp_shards,
            log_std_old,
            n,
            n_fvp: idx.len(),
        })
    }

    /// The surrogate L at the store's parameters.
    pub fn surrogate(&self, store: &ParamStore<f32>) -> Result<f64> {
        let (a, c) = (self.arch, &self.arch.cfg);
        let parts = self
            .shards
            .par_iter()
            .map(|s| {
                let mut st = store.clone();
                surrogate(
                    &a.policy,
                    a.log_std,
                    &mut st,
                    &s[0],
                    &s[1],
                    &s[2],
                    &s[3],
                    c.entropy_coef,
                    c.min_std,
                    self.n as f64,
                    false,
                )
            })
            .collect::<Result<Vec<f64>>>()?;
        Ok(sum_in_order(parts))
    }

    /// ∇L at the store's parameters, flat.
    pub fn surrogate_grad(&self, store: &ParamStore<f32>) -> Result<DVector<f32>> {
        let (a, c) = (self.arch, &self.arch.cfg);
        let parts = self
            .shards
            .par_iter()
            .map(|s| {
                let mut st = store.clone();
                st.zero_grad();
                surrogate(
                    &a.policy,
                    a.log_std,
                    &mut st,
                    &s[0],
                    &s[1],
                    &s[2],
                    &s[3],
                    c.entropy_coef,
                    c.min_std,
                    self.n as f64,
                    true,
                )?;
                Ok(flat_grads(&st))
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(sum_vecs_in_order(parts, store.num_scalars()))
    }

    /// The mean KL(π_old ‖ π_θ) at the store's parameters.
    pub fn kl(&self, store: &ParamStore<f32>) -> Result<f64> {
        let (a, c) = (self.arch, &self.arch.cfg);
        let parts = self
            .shards
            .par_iter()
            .map(|s| {
                let mut st = store.clone();
                kl(
                    &a.policy,
                    a.log_std,
                    &mut st,
                    &s[0],
                    &s[4],
                    &self.log_std_old,
                    c.min_std,
                    self.n as f64,
                    false,
                )
            })
            .collect::<Result<Vec<f64>>>()?;
        Ok(sum_in_order(parts))
    }

    /// `(F + damping·I) v` at the store's parameters (Gauss-Newton form, FVP samples).
    pub fn fvp(
        &self,
        store: &ParamStore<f32>,
        v: &DVector<f32>,
    ) -> crate::nn::Result<DVector<f32>> {
        let a = self.arch;
        let parts = self
            .fvp_shards
            .par_iter()
            .map(|xs| {
                let w = xs.ncols() as f32 / self.n_fvp as f32;
                Ok(gaussian_fisher_vector_product(&a.policy, a.log_std, store, xs, v, 0.0)? * w)
            })
            .collect::<crate::nn::Result<Vec<_>>>()?;
        let mut out = sum_vecs_in_order(parts, v.len());
        out.axpy(a.cfg.cg_damping as f32, v, 1.0);
        Ok(out)
    }
}

/// One TRPO step of `store` on `prob` (steps 3–5 of `baselines.md` section 4): the surrogate
/// gradient, conjugate gradient on the damped Fisher, the step `sqrt(2δ / sᵀFs)·s` and the
/// backtracking line search. On rejection the parameters are left as they were.
pub fn trpo_step(prob: &StepProblem, store: &mut ParamStore<f32>) -> Result<StepStats> {
    let cfg = &prob.arch.cfg;
    // --- update: surrogate gradient ---
    let l_old = prob.surrogate(store)?;
    let g = prob.surrogate_grad(store)?;
    let mut stats = StepStats {
        surrogate_before: l_old,
        backtracks: cfg.max_backtracks,
        ..Default::default()
    };
    // --- update: conjugate gradient --- (F + damping·I) s = g
    let frozen = store.clone();
    let cg = conjugate_gradient(|v| prob.fvp(&frozen, v), &g, cfg.cg_iters, cfg.cg_tol);
    let cg = match cg {
        Ok(c) => c,
        // a direction of zero or negative curvature (only with zero damping): no step
        Err(crate::nn::NnError::InvalidArgument { what, .. }) if what == "conjugate_gradient" => {
            return Ok(stats)
        }
        Err(e) => return Err(e.into()),
    };
    stats.cg_iterations = cg.iterations;
    let s = cg.x;
    let shs = s.dot(&prob.fvp(&frozen, &s)?) as f64;
    if !(shs > 0.0 && shs.is_finite()) {
        return Ok(stats);
    }
    let full = &s * ((2.0 * cfg.max_kl / shs).sqrt() as f32);
    // --- update: line search --- θ + ratio^k·Δ, k = 0 … max_backtracks − 1
    let theta0 = flat_params(store);
    let limit = cfg.accept_kl_factor * cfg.max_kl;
    for k in 0..cfg.max_backtracks {
        let frac = cfg.backtrack_ratio.powi(k as i32) as f32;
        let theta = &theta0 + &full * frac;
        set_flat_params(store, &theta)?;
        let (l, d) = (prob.surrogate(store)?, prob.kl(store)?);
        if l.is_finite() && d.is_finite() && d <= limit && l > l_old {
            stats.improvement = l - l_old;
            stats.kl = d;
            stats.backtracks = k;
            stats.accepted = true;
            return Ok(stats);
        }
    }
    set_flat_params(store, &theta0)?;
    Ok(stats)
}

/// Column ranges of the fixed shards of a batch of `n` samples.
pub fn shards(n: usize) -> Vec<Range<usize>> {
    (0..n.div_ceil(SHARD))
        .map(|k| k * SHARD..((k + 1) * SHARD).min(n))
        .collect()
}

fn cols(m: &DMatrix<f32>, r: &Range<usize>) -> DMatrix<f32> {
    m.columns(r.start, r.len()).into_owned()
}

/// The shards' columns of every matrix in `ms`, shard by shard.
fn split(ms: &[&DMatrix<f32>], n: usize) -> Vec<Vec<DMatrix<f32>>> {
    shards(n)
        .iter()
        .map(|r| ms.iter().map(|m| cols(m, r)).collect())
        .collect()
}

fn sum_in_order(parts: Vec<f64>) -> f64 {
    parts.into_iter().fold(0.0, |a, b| a + b)
}

fn sum_vecs_in_order(parts: Vec<DVector<f32>>, len: usize) -> DVector<f32> {
    let mut out = DVector::zeros(len);
    for p in parts {
        out += p;
    }
    out
}

fn standardise(a: &[f64]) -> Vec<f64> {
    let n = a.len().max(1) as f64;
    let m = a.iter().sum::<f64>() / n;
    let sd = (a.iter().map(|v| (v - m).powi(2)).sum::<f64>() / n).sqrt();
    a.iter().map(|v| (v - m) / (sd + 1e-8)).collect()
}

fn row(v: &[f64]) -> DMatrix<f32> {
    DMatrix::from_iterator(1, v.len(), v.iter().map(|&x| x as f32))
}

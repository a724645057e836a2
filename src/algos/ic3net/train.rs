//! The IC3Net training loop, read top to bottom: the trainer, `run`, one `train_batch`, the episode
//! rollout and the update. One env; the run is a pure function of (env, config, seed) whatever the
//! thread count (episodes' gradients are computed in parallel and summed in episode order), and a
//! run resumed from a checkpoint continues bit for bit.
//!
//! Per update (stage banners match `docs/algorithms/ic3net.md`): `rollout` (whole episodes,
//! each with `act` and `env step`, until `batch_steps` env steps; the budget may cut the last
//! one), `returns` (Monte-Carlo, bootstrapped at truncation), `update` (per-episode loss and
//! BPTT in parallel, `update: sum` in episode order, RMSprop), `log` and `checkpoint` (at an
//! update boundary, which is always an episode boundary).

use std::time::Instant;

use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::config::Ic3netConfig;
use super::losses::{sequence_loss, LossCoefs, SeqStats, SeqStep};
use super::networks::{build, Net, StepCache, StepInput};
use super::Result;
use crate::algos::core::memory::{self, RECORD_OVERHEAD};
use crate::algos::core::normalize::{RewardScale, RunningStats};
use crate::algos::core::AlgoError;
use crate::algos::core::{
    Acting, EpisodeRow, EvalPolicy, Metrics, NullObserver, Observer, UpdateRow,
};
use crate::envs::vec::copy_seed;
use crate::envs::{registry, AgentId, MultiAgentEnv};
use crate::nn::activation::sigmoid;
use crate::nn::dist::normal_rsample;
use crate::nn::init::standard_normal;
use crate::nn::optim::RmsProp;
use crate::nn::params::ParamStore;

/// What an IC3Net run is: env, its config, seed, budget and the IC3Net config.
pub type RunSpec = crate::algos::core::RunSpec<Ic3netConfig>;

/// Counters that a checkpoint restores.
pub type Counters = crate::algos::core::Counters;

/// The columns of IC3Net's `updates.csv` between `step` and `sps`: the weighted value loss
/// and the policy loss per env step, entropy and value per agent-step, and the mean number of
/// ordered talking pairs per step (`links`).
pub const UPDATE_COLUMNS: [&str; 6] = [
    "total_loss",
    "value_loss",
    "policy_loss",
    "entropy",
    "value",
    "links",
];

/// An IC3Net learner bound to one env.
pub struct Trainer {
    /// the run
    pub spec: RunSpec,
    /// the env
    pub env: Box<dyn MultiAgentEnv>,
    /// the shared network's layers
    pub net: Net,
    /// its parameters
    pub params: ParamStore<f32>,
    /// RMSprop over `params`
    pub opt: RmsProp<f32>,
    /// counters
    pub counters: Counters,
    /// slots M (the env's `max_agents`)
    pub slots: usize,
    /// whether the state after the last update is a resume point (see [`Trainer::run`])
    pub at_resume_point: bool,
    /// running observation stats (`obs_norm`), shape (obs_dim,): updated with the observations
    /// acted on while training, frozen in evaluation
    pub obs_norm: Option<RunningStats>,
    /// reward scale by the running return spread (`reward_scale = true`), one slot per agent
    pub reward_scale: Option<RewardScale>,
    /// while [`crate::algos::core::Algorithm::eval_trace`] runs: each step's agents, gated
    /// comm weights and messages
    pub(super) trace: Option<Vec<crate::algos::core::TraceStep>>,
    last_time: Option<(Instant, u64)>,
    last_ckpt: Option<u64>,
}

impl Trainer {
    /// Builds the env and a fresh network; the init is drawn from the run's seed.
    pub fn new(spec: RunSpec) -> Result<Self> {
        spec.algo.validate()?;
        let env_cfg = (!spec.env_toml.trim().is_empty()).then_some(spec.env_toml.as_str());
        let env = registry::make(&spec.env, env_cfg)?;
        let es = env.spec().clone();
        // an env step's numbers (f64 and f32 alike counted as 8 bytes): each agent's o, u,
        // log π, r, value, advantage and done, and its recurrent state
        let per_step = es.max_agents * 8 * (es.obs_dim + es.act_dim + 5)
            + es.max_agents * 2 * 4 * spec.algo.hidden;
        memory::check(
            "batch_steps",
            "env steps",
            spec.algo.batch_steps,
            per_step + RECORD_OVERHEAD,
        )?;
        let mut init_rng = ChaCha8Rng::seed_from_u64(copy_seed(spec.seed, u64::MAX));
        let (net, mut params) =
            build::<f32, _>(es.obs_dim, es.act_dim, spec.algo.hidden, &mut init_rng)?;
        let c = &spec.algo;
        params.value_mut(net.log_std).fill(c.log_std_init as f32);
        let mut opt = RmsProp::with(c.lr, c.rms_alpha, c.rms_eps);
        // state allocated up front, so a checkpoint always holds it
        opt.v = params
            .ids()
            .map(|id| {
                let (r, k) = params.value(id).shape();
                DMatrix::zeros(r, k)
            })
            .collect();
        Ok(Self {
            env,
            net,
            params,
            opt,
            counters: Counters {
                next_ckpt: c.checkpoint_every as u64,
                ..Default::default()
            },
            slots: es.max_agents,
            at_resume_point: true,
            obs_norm: c.obs_norm.then(|| RunningStats::new(es.obs_dim)),
            reward_scale: c
                .reward_scale
                .is_running()
                .then(|| RewardScale::new(es.max_agents, c.gamma)),
            trace: None,
            last_time: None,
            last_ckpt: None,
            spec,
        })
    }

    /// Trains until `spec.steps` env steps, sending rows and checkpoints to `obs`. A final
    /// checkpoint is always written; it is a resume point only if the last batch was full and
    /// uncut (otherwise the newest earlier resumable one is).
    pub fn run(&mut self, obs: &mut dyn Observer) -> Result<()> {
        self.last_time = Some((Instant::now(), self.counters.step));
        while self.counters.step < self.spec.steps {
            self.train_batch(obs)?;
        }
        if !obs.wants_checkpoints() || self.last_ckpt == Some(self.counters.step) {
            return Ok(());
        }
        let bytes = super::checkpoint::to_bytes(self, self.at_resume_point)?;
        obs.checkpoint(self.counters.step, bytes, self.at_resume_point)?;
        self.last_ckpt = Some(self.counters.step);
        Ok(())
    }

    /// One iteration: collects a batch, updates once, logs, and checkpoints when due. Returns
    /// whether the state after it is a resume point (a full batch whose last episode the budget
    /// did not cut).
    pub fn train_batch(&mut self, obs: &mut dyn Observer) -> Result<bool> {
        let cfg = self.spec.algo.clone();
        let total = self.spec.steps;
        // --- rollout --- whole episodes until batch_steps env steps (the budget may cut one)
        let mut batch = Vec::new();
        let (mut n, mut cut) = (0usize, false);
        while n < cfg.batch_steps && self.counters.step < total {
            let ep = self.episode(
                self.spec.seed,
                total - self.counters.step,
                Acting::Train,
                obs,
            )?;
            n += ep.seq.len();
            cut |= ep.cut;
            // --- log: episode ---
            obs.episode(&ep.row)?;
            batch.push(ep.seq);
        }
        if batch.is_empty() {
            // the budget is spent: nothing to learn from
            return Ok(self.at_resume_point);
        }
        // --- update ---
        let row = self.update(&batch, n)?;
        // --- log: update ---
        obs.update(&row)?;
        let resumable = !cut && n >= cfg.batch_steps;
        self.at_resume_point = resumable;
        // --- checkpoint --- at an update boundary
        let step = self.counters.step;
        if resumable
            && obs.wants_checkpoints()
            && self.counters.checkpoint_due(cfg.checkpoint_every as u64)
        {
            let bytes = super::checkpoint::to_bytes(self, true)?;
            obs.checkpoint(step, bytes, true)?;
            self.last_ckpt = Some(step);
        }
        Ok(resumable)
    }

    /// Runs one episode (`counters.episode`, seeded from (`seed`, episode)) for at most
    /// `limit` env steps with the current parameters: sampled actions and gates, or (an
    /// evaluation with the mean policy) the Gaussian mean and the gate `sigmoid(ℓ) > 0.5`.
    /// Counts env steps into `counters.step` and reports progress to `obs`.
    fn episode(
        &mut self,
        seed: u64,
        limit: u64,
        acting: Acting,
        obs: &mut dyn Observer,
    ) -> Result<Collected> {
        let (m, od, ad, hd) = (self.slots, self.net.obs, self.net.act, self.net.hidden);
        let cfg = self.spec.algo.clone();
        let k = self.counters.episode;
        self.env.reset(copy_seed(seed, k))?;
        self.counters.episode += 1;
        let mut rng = ChaCha8Rng::seed_from_u64(copy_seed(seed ^ 0x1C3E_7000_5EED_0001, k));
        let n_terms = self.env.spec().reward_terms.len();
        let (mut h, mut c) = (DMatrix::<f32>::zeros(hd, m), DMatrix::<f32>::zeros(hd, m));
        let mut carried = vec![false; m];
        let mut gate_prev = vec![0.0f32; m];
        let mut cache = StepCache::default();
        let mut seq: Vec<SeqStep<f32>> = Vec::new();
        // per step: the learned (scaled) reward and terminated flag of each slot
        let mut rewards: Vec<Vec<f64>> = Vec::new();
        let mut ended: Vec<Vec<bool>> = Vec::new();
        let (mut team, mut terms, mut links) = (0.0, vec![0.0; n_terms], 0.0);
        let mut task = vec![0.0; self.env.spec().task_metrics.len()];
        let mut faults = 0u64;
        let mut seen = std::collections::BTreeSet::new();
        let log_std: Vec<f64> = (0..ad)
            .map(|r| self.params.value(self.net.log_std)[(r, 0)] as f64)
            .collect();
        let (cut, truncated, boot) = loop {
            let last = self.env.last();
            let (ids, mut o) = (last.alive.clone(), last.obs.clone());
            // normalised observations; the stats take these in first while training
            if let Some(st) = &mut self.obs_norm {
                if acting.learns() {
                    st.update(&o);
                }
                o = st.normalise(&o);
            }
            let mut alive = vec![false; m];
            let mut x = DMatrix::<f32>::zeros(od, m);
            for (r, &id) in ids.iter().enumerate() {
                let s = self.slot_of(id)?;
                alive[s] = true;
                for q in 0..od {
                    x[(q, s)] = o[r * od + q] as f32;
                }
            }
            let cont: Vec<bool> = (0..m).map(|s| alive[s] && carried[s]).collect();
            let gate_in: Vec<f32> = (0..m)
                .map(|s| if cont[s] { gate_prev[s] } else { 0.0 })
                .collect();
            // --- act ---
            let inp = StepInput {
                obs: &x,
                alive: &alive,
                cont: &cont,
                gate_in: &gate_in,
            };
            self.net.step(&self.params, &h, &c, &inp, &mut cache)?;
            if let Some(trace) = &mut self.trace {
                trace.push(trace_step(trace.len(), &ids, &h, &cont, &cache, &*self.env));
            }
            let mut action = DMatrix::<f32>::zeros(ad, m);
            let mut gate = vec![0.0f32; m];
            let mut flat = Vec::with_capacity(ids.len() * ad);
            for &id in &ids {
                let s = id as usize;
                for q in 0..ad {
                    let mu = cache.mean[(q, s)] as f64;
                    let a = if acting.samples() {
                        normal_rsample(mu, log_std[q], standard_normal(&mut rng))
                    } else {
                        mu
                    };
                    action[(q, s)] = a as f32;
                    flat.push(action[(q, s)] as f64);
                }
                let p = sigmoid(cache.logit[(0, s)] as f64);
                let talk = if acting.samples() {
                    rng.random::<f64>() < p
                } else {
                    p > 0.5
                };
                gate[s] = if talk { 1.0 } else { 0.0 };
            }
            links += cache.links as f64;
            h.copy_from(cache.h());
            c.copy_from(cache.c());
            // --- env step ---
            let step = self.env.step(&flat)?;
            // the rewards learned from: by the running return spread (which moves only while
            // training) or times a fixed factor
            let learned = match (&mut self.reward_scale, acting.learns()) {
                (Some(rs), true) => {
                    let slots: Vec<usize> = step.acted.iter().map(|&id| id as usize).collect();
                    rs.scale(&slots, &step.reward, &step.terminated, cfg.reward_clip)
                }
                _ => {
                    let f = cfg.reward_scale.factor();
                    step.reward.iter().map(|r| r * f).collect()
                }
            };
            let mut r_t = vec![0.0; m];
            let mut end_t = vec![false; m];
            for (j, &id) in step.acted.iter().enumerate() {
                let s = id as usize;
                r_t[s] = learned[j];
                end_t[s] = step.terminated[j];
            }
            team += step.team_reward;
            for (a, b) in terms.iter_mut().zip(&step.terms) {
                *a += b;
            }
            for (a, b) in task.iter_mut().zip(&step.task) {
                *a += b;
            }
            faults += u64::from(step.blowup);
            seen.extend(step.acted.iter().copied());
            let done = step.done();
            let (truncated, next_ids, next_obs) =
                (step.truncated, step.alive.clone(), step.obs.clone());
            carried = (0..m).map(|s| alive[s] && !end_t[s]).collect();
            gate_prev = gate.clone();
            rewards.push(r_t);
            ended.push(end_t);
            seq.push(SeqStep {
                obs: x,
                alive,
                cont,
                gate_in,
                action,
                gate,
                ret: vec![0.0; m],
            });
            self.counters.step += 1;
            obs.progress(self.counters.step, self.spec.steps);
            let cut = !done && seq.len() as u64 >= limit;
            if done || cut {
                // --- returns: bootstrap V(s_T) where the episode was cut, not ended ---
                let mut boot = vec![0.0; m];
                if (truncated || cut) && !next_ids.is_empty() {
                    let next_obs = match &self.obs_norm {
                        Some(st) => st.normalise(&next_obs),
                        None => next_obs,
                    };
                    let mut alive = vec![false; m];
                    let mut x = DMatrix::<f32>::zeros(od, m);
                    for (r, &id) in next_ids.iter().enumerate() {
                        let s = self.slot_of(id)?;
                        alive[s] = true;
                        for q in 0..od {
                            x[(q, s)] = next_obs[r * od + q] as f32;
                        }
                    }
                    let cont: Vec<bool> = (0..m).map(|s| alive[s] && carried[s]).collect();
                    let gate_in: Vec<f32> = (0..m)
                        .map(|s| if cont[s] { gate_prev[s] } else { 0.0 })
                        .collect();
                    let inp = StepInput {
                        obs: &x,
                        alive: &alive,
                        cont: &cont,
                        gate_in: &gate_in,
                    };
                    self.net.step(&self.params, &h, &c, &inp, &mut cache)?;
                    for s in (0..m).filter(|&s| cont[s]) {
                        boot[s] = cache.value[(0, s)] as f64;
                    }
                }
                break (cut, truncated || cut, boot);
            }
        };
        // --- returns --- G_t = r_t + γ G_{t+1} along each agent's own trajectory
        let t_len = seq.len();
        let mut next = vec![0.0f64; m];
        for t in (0..t_len).rev() {
            for s in 0..m {
                if !seq[t].alive[s] {
                    continue;
                }
                let later = if ended[t][s] {
                    0.0
                } else if t + 1 < t_len {
                    if seq[t + 1].cont[s] {
                        next[s]
                    } else {
                        0.0
                    }
                } else if truncated {
                    boot[s]
                } else {
                    0.0
                };
                let g = rewards[t][s] + cfg.gamma * later;
                next[s] = g;
                seq[t].ret[s] = g as f32;
            }
        }
        let agents = seen.len().max(1) as f64;
        let row = EpisodeRow {
            episode: k,
            step: self.counters.step,
            length: t_len,
            team_return: team,
            agent_return: team / agents,
            terms,
            task: self.env.spec().episode_task(&task, t_len),
            edges: links / t_len.max(1) as f64,
            physics_faults: faults,
        };
        Ok(Collected { seq, row, cut })
    }

    /// One RMSprop step on the batch's episodes (`n` env steps in all).
    fn update(&mut self, batch: &[Vec<SeqStep<f32>>], n: usize) -> Result<UpdateRow> {
        let cfg = &self.spec.algo;
        let coefs = LossCoefs {
            value_coef: cfg.value_coef,
            entropy_coef: cfg.entropy_coef,
            detach_gap: cfg.detach_gap,
            scale: 1.0 / n.max(1) as f64,
        };
        // --- update: loss and BPTT --- one episode per task
        let (net, params) = (&self.net, &self.params);
        let parts: Vec<(ParamStore<f32>, SeqStats)> = batch
            .par_iter()
            .map(|seq| {
                let mut s = params.clone();
                s.zero_grad();
                let st = sequence_loss(net, &mut s, seq, &coefs, None, true)?;
                Ok((s, st))
            })
            .collect::<Result<_>>()?;
        // --- update: sum --- in episode order, so the thread count does not matter
        self.params.zero_grad();
        let ids: Vec<_> = self.params.ids().collect();
        for (s, _) in &parts {
            for &id in &ids {
                *self.params.grad_mut(id) += s.grad(id);
            }
        }
        self.opt.step(&mut self.params)?;
        // --- log ---
        let mut sum = SeqStats::default();
        for (_, st) in &parts {
            sum.total += st.total;
            sum.policy_sum += st.policy_sum;
            sum.value_sq_sum += st.value_sq_sum;
            sum.entropy_sum += st.entropy_sum;
            sum.value_sum += st.value_sum;
            sum.agent_steps += st.agent_steps;
            sum.links_sum += st.links_sum;
            sum.steps += st.steps;
        }
        let (ns, na) = (n.max(1) as f64, sum.agent_steps.max(1) as f64);
        let metrics = Metrics::from([
            ("total_loss", sum.total),
            ("value_loss", cfg.value_coef * sum.value_sq_sum / ns),
            ("policy_loss", sum.policy_sum / ns),
            ("entropy", sum.entropy_sum / na),
            ("value", sum.value_sum / na),
            ("links", sum.links_sum / ns),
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
        Ok(row)
    }

    /// One evaluation episode with `policy` (the mean: Gaussian mean, gate `sigmoid(ℓ) >
    /// 0.5`) of the env stream `copy_seed(seed, counters.episode)`, recording nothing for
    /// training.
    pub(super) fn eval_row(&mut self, seed: u64, policy: EvalPolicy) -> Result<EpisodeRow> {
        Ok(self
            .episode(seed, u64::MAX, Acting::Eval(policy), &mut NullObserver)?
            .row)
    }

    fn slot_of(&self, id: AgentId) -> Result<usize> {
        let s = id as usize;
        if s >= self.slots {
            return Err(AlgoError::Config {
                key: "env".into(),
                message: format!("agent id {id} has no slot (max_agents = {})", self.slots),
            });
        }
        Ok(s)
    }
}

/// Step `t` of a trace: the alive agents (env order), the comm kernel as edge weights (agent
/// j's hidden state reaches agent i with weight K_ji = u_i·u_j/(n − 1)), the hidden states
/// sent (h of t − 1, zero for an agent that was not alive then) and the mean received.
fn trace_step(
    t: usize,
    ids: &[AgentId],
    h: &DMatrix<f32>,
    cont: &[bool],
    cache: &crate::algos::ic3net::networks::StepCache<f32>,
    env: &dyn MultiAgentEnv,
) -> crate::algos::core::TraceStep {
    let n = ids.len();
    let hd = h.nrows();
    let slot = |id: AgentId| id as usize;
    let mut messages = Vec::with_capacity(n * hd);
    let mut received = Vec::with_capacity(n * hd);
    for &id in ids {
        let s = slot(id);
        let sent = if cont[s] { 1.0 } else { 0.0 };
        messages.extend(h.column(s).iter().map(|&x| x as f64 * sent));
        received.extend(cache.msg.column(s).iter().map(|&x| x as f64));
    }
    crate::algos::core::TraceStep {
        t,
        agents: ids.to_vec(),
        positions: env.positions(),
        weights: (0..n * n)
            .map(|k| cache.k[(slot(ids[k % n]), slot(ids[k / n]))] as f64)
            .collect(),
        messages,
        received,
        message_dim: hd,
    }
}

/// One collected episode: its recorded steps (returns filled) and its metrics row.
struct Collected {
    seq: Vec<SeqStep<f32>>,
    row: EpisodeRow,
    /// the budget ended it before the env did
    cut: bool,
}

//! Tiny envs made for the learning tests (brax's `fast.py` idea): a step costs nanoseconds, and
//! each isolates one mechanism of SMAL.
//!
//! - [`Signal`] (`signal`): agent 0 (the speaker) sees a goal g ∈ {−1, +1} drawn at reset;
//!   the others (listeners) see nothing of it and are paid `−(a − 0.8 g)²` for their first
//!   action entry. Every agent gets the mean listener reward. Without messages the best a
//!   listener can do is a = 0 (reward −0.64 per step); with them it can reach 0 from the
//!   second step on (messages arrive one step later). Observation `[g, 1]` (speaker) or
//!   `[0, −1]` (listener); action size 1.
//! - [`Share`] (`share`): agent 0 (the helper) pays `−0.5 a²` for its action and every other
//!   agent (the receivers) gets `+2 a_helper / (n − 1)`; receivers pay `−0.1 a²` for their own.
//!   Alone, the helper's best action is 0; with shared rewards it is ≈ 1, and the team return
//!   is higher. Observation `[1]` (helper) or `[−1]` (receiver); action size 1.
//!
//! Both have fixed agents (ids 0..n), `episode_len` steps and one reward term (`task`), and
//! one task metric, a mean over the episode's steps: `listener_error` (signal: the listeners'
//! mean |a − 0.8 g| of the clipped first action entry; 0 is perfect) or `helper_action`
//! (share: the helper's clipped action; ≈ 1 is the team optimum).

use super::{check_actions, AgentId, EnvError, EnvSpec, MultiAgentEnv, Result, Step, TaskMetric};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Config of the fast envs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FastConfig {
    /// agents (≥ 2)
    pub n_agents: usize,
    /// steps per episode (≥ 1)
    pub episode_len: usize,
}

impl Default for FastConfig {
    fn default() -> Self {
        Self {
            n_agents: 2,
            episode_len: 4,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Task {
    Signal,
    Share,
}

/// The shared engine of the fast envs.
#[derive(Clone, Debug)]
pub struct Fast {
    task: Task,
    cfg: FastConfig,
    spec: EnvSpec,
    step: Step,
    goal: f64,
    running: bool,
    seed: u64,
}

/// The signalling task (see the module docs).
pub type Signal = Fast;
/// The reward-sharing task (see the module docs).
pub type Share = Fast;

impl Fast {
    fn new(task: Task, cfg: FastConfig) -> Result<Self> {
        if cfg.n_agents < 2 {
            return Err(EnvError::Config {
                key: "n_agents".into(),
                message: "must be ≥ 2".into(),
            });
        }
        if cfg.episode_len < 1 {
            return Err(EnvError::Config {
                key: "episode_len".into(),
                message: "must be ≥ 1".into(),
            });
        }
        let (name, obs_dim, metric) = match task {
            Task::Signal => ("signal", 2, "listener_error"),
            Task::Share => ("share", 1, "helper_action"),
        };
        let spec = EnvSpec {
            name: name.into(),
            obs_dim,
            act_dim: 1,
            max_agents: cfg.n_agents,
            dt: 1.0,
            max_steps: cfg.episode_len,
            reward_terms: vec!["task".into()],
            task_metrics: vec![TaskMetric::mean(metric, "action units")],
            state_dim: 1,
            fixed_agents: true,
        };
        Ok(Self {
            task,
            cfg,
            spec,
            step: Step::default(),
            goal: 0.0,
            running: false,
            seed: 0,
        })
    }

    /// The signalling env.
    pub fn signal(cfg: FastConfig) -> Result<Self> {
        Self::new(Task::Signal, cfg)
    }

    /// The reward-sharing env.
    pub fn share(cfg: FastConfig) -> Result<Self> {
        Self::new(Task::Share, cfg)
    }

    fn write_obs(&mut self) {
        self.step.obs.clear();
        for i in 0..self.cfg.n_agents {
            match self.task {
                Task::Signal if i == 0 => self.step.obs.extend([self.goal, 1.0]),
                Task::Signal => self.step.obs.extend([0.0, -1.0]),
                Task::Share if i == 0 => self.step.obs.push(1.0),
                Task::Share => self.step.obs.push(-1.0),
            }
        }
    }
}

impl MultiAgentEnv for Fast {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64) -> Result<&Step> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        self.seed = seed;
        self.goal = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        self.step.clear(1, 1);
        self.step.t = 0;
        self.step.alive = (0..self.cfg.n_agents as AgentId).collect();
        self.write_obs();
        self.running = true;
        Ok(&self.step)
    }

    fn step(&mut self, actions: &[f64]) -> Result<&Step> {
        if !self.running {
            return Err(EnvError::NotRunning);
        }
        let mut a = actions.to_vec();
        let alive = self.step.alive.clone();
        let clipped = check_actions(&mut a, &alive, 1)?;
        self.step.clear(1, 1);
        self.step.clipped_actions = clipped;
        self.step.t += 1;
        let n = self.cfg.n_agents;
        self.step.acted = alive;
        let rewards: Vec<f64> = match self.task {
            Task::Signal => {
                let r = a[1..]
                    .iter()
                    .map(|x| -(x - 0.8 * self.goal).powi(2))
                    .sum::<f64>()
                    / (n - 1) as f64;
                vec![r; n]
            }
            Task::Share => (0..n)
                .map(|i| {
                    if i == 0 {
                        -0.5 * a[0] * a[0]
                    } else {
                        2.0 * a[0] / (n - 1) as f64 - 0.1 * a[i] * a[i]
                    }
                })
                .collect(),
        };
        self.step.agent_terms = rewards;
        self.step.task[0] = match self.task {
            Task::Signal => {
                a[1..]
                    .iter()
                    .map(|x| (x - 0.8 * self.goal).abs())
                    .sum::<f64>()
                    / (n - 1) as f64
            }
            Task::Share => a[0],
        };
        self.step.finish_rewards(1);
        let end = self.step.t >= self.cfg.episode_len;
        self.step.terminated = vec![false; n];
        self.step.truncated = end;
        self.running = !end;
        self.write_obs();
        Ok(&self.step)
    }

    fn last(&self) -> &Step {
        &self.step
    }

    fn neighbours(&self) -> Vec<(AgentId, AgentId)> {
        Vec::new()
    }

    fn state(&self) -> Vec<f64> {
        vec![self.goal]
    }

    fn state_bytes(&self) -> Vec<u8> {
        let mut out = Vec::new();
        super::push_f64s(&mut out, &[self.goal, self.step.t as f64]);
        out.extend_from_slice(&self.seed.to_le_bytes());
        out
    }
}

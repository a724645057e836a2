//! [`Algorithm`]: a trainer bound to one env, as the run driver, the CLI and the conformance
//! tests see it, whatever the algorithm.

use super::{Counters, EpisodeRow, Observer, Result};

/// A trainer bound to one env: trains to its budget, evaluates, reports its counters.
pub trait Algorithm {
    /// The registry name (`smal`, `maddpg`, `cmaddpg`, `ic3net`, `trpo`).
    fn name(&self) -> &'static str;
    /// The env's reward-term names (columns `reward/<term>` of `episodes.csv`).
    fn reward_terms(&self) -> Vec<String>;
    /// The env's task-metric names (columns `task/<name>` of `episodes.csv`).
    fn task_metrics(&self) -> Vec<String>;
    /// The named scalars of each update, in order (the middle columns of `updates.csv`).
    fn update_columns(&self) -> Vec<&'static str>;
    /// A plain log line every this many env steps.
    fn log_every(&self) -> u64;
    /// Env steps, episodes and updates so far (the algorithm's own counters left out).
    fn counters(&self) -> Counters;
    /// Sets the total env-step budget (a resume may extend it).
    fn set_budget(&mut self, steps: u64);
    /// The env this trainer was built on: its name (or model path) and its TOML table as text
    /// (`""` for defaults), as given to [`crate::envs::registry::make`].
    fn env_source(&self) -> (String, String);
    /// Puts `env` in the trainer's place (a wrapper around a fresh env of the same source, such
    /// as [`crate::visual::Tap`]) and returns the env it held; refused unless both envs have
    /// the same spec.
    fn replace_env(
        &mut self,
        env: Box<dyn crate::envs::MultiAgentEnv>,
    ) -> Result<Box<dyn crate::envs::MultiAgentEnv>>;
    /// Trains to the run's budget, sending rows and checkpoints to `obs` (a final checkpoint
    /// is always written when `obs` wants checkpoints).
    fn train(&mut self, obs: &mut dyn Observer) -> Result<()>;
    /// Episode `k` of an evaluation with seed `seed` (env stream `copy_seed(seed, k)`), acting
    /// with `policy` (sampled actions and gates draw from a stream of (`seed`, `k`) too); the
    /// training state (counters, running episode, normalisers, noise streams) is left as it
    /// was.
    fn eval_episode(&mut self, seed: u64, k: u64, policy: EvalPolicy) -> Result<EpisodeRow>;
    /// Whether [`Algorithm::eval_trace`] records a graph (algorithms that infer one).
    fn records_graph(&self) -> bool {
        false
    }
    /// [`Algorithm::eval_episode`] with a record of every step: the agents, their positions
    /// ([`crate::envs::MultiAgentEnv::positions`]) and the edge weights they acted with (the
    /// data of Figure 6). Only algorithms with a graph have one; the default is an error.
    fn eval_trace(&mut self, seed: u64, k: u64, policy: EvalPolicy) -> Result<Traced> {
        let _ = (seed, k, policy);
        Err(super::AlgoError::config(
            "trace",
            format!(
                "{} infers no graph: only smal records graph traces",
                self.name()
            ),
        ))
    }
}

/// An evaluation episode's row and the record of its steps ([`Algorithm::eval_trace`]).
pub type Traced = (EpisodeRow, Vec<TraceStep>);

/// The policy an evaluation acts with.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum EvalPolicy {
    /// the deterministic policy: the Gaussian's mean (MADDPG: its actor's action), SMAL's
    /// deterministic gate, IC3Net's gate open where its probability is above 0.5
    #[default]
    Mean,
    /// the training distribution: sampled actions and gates (MADDPG: its exploration noise at
    /// the checkpoint's scale), as CleanRL's `ppo_eval.py` evaluates and as training episodes
    /// act
    Sample,
}

impl EvalPolicy {
    /// The policy's name in outputs: `mean` or `sample`.
    pub fn name(self) -> &'static str {
        match self {
            EvalPolicy::Mean => "mean",
            EvalPolicy::Sample => "sample",
        }
    }
}

/// How an episode's steps act, and whether they learn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Acting {
    /// a training episode: sampled actions; normalisers move, rewards are scaled, transitions
    /// are kept
    Train,
    /// an evaluation episode with this policy: nothing the trainer learns from changes
    Eval(EvalPolicy),
}

impl Acting {
    /// Whether the step learns (moves normalisers, scales rewards, keeps transitions).
    pub fn learns(self) -> bool {
        self == Acting::Train
    }

    /// Whether actions and gates are sampled (training, or a sampled evaluation).
    pub fn samples(self) -> bool {
        self != Acting::Eval(EvalPolicy::Mean)
    }
}

/// One step of an evaluation episode as [`Algorithm::eval_trace`] records it, before the
/// step's actions are applied.
#[derive(Clone, Debug, PartialEq)]
pub struct TraceStep {
    /// the step, from 0
    pub t: usize,
    /// the acting agents' ids, shape (n,)
    pub agents: Vec<crate::envs::AgentId>,
    /// their positions in the env's plane, shape (n,) or empty (an env without a plane)
    pub positions: Vec<[f64; 2]>,
    /// edge weights the agents act with, shape (n, n) row-major: `weights[i·n + j]` is the
    /// edge j → i (the weight of agent j's message to agent i)
    pub weights: Vec<f64>,
    /// the message each agent sends, shape (n, message_dim) row-major (empty without messages)
    pub messages: Vec<f64>,
    /// what each agent receives, the weighted sum over its in-edges, shape (n, message_dim)
    pub received: Vec<f64>,
    /// entries per message
    pub message_dim: usize,
}

/// The four common counters of any `Counters<X>`.
pub fn common<X>(c: &Counters<X>) -> Counters {
    Counters {
        step: c.step,
        episode: c.episode,
        updates: c.updates,
        next_ckpt: c.next_ckpt,
        extra: Default::default(),
    }
}

/// The [`Algorithm`] methods every trainer implements the same way, for a trainer with fields
/// `env` (the env), `spec` (its [`super::RunSpec`], whose config has `log_every`) and
/// `counters` (a [`Counters`]) and a method `run(&mut self, &mut dyn Observer)`; `$columns` is
/// its update-metrics list. Used inside `impl Algorithm for Trainer { … }`.
macro_rules! common_algorithm_methods {
    ($columns:expr) => {
        fn reward_terms(&self) -> Vec<String> {
            self.env.spec().reward_terms.clone()
        }
        fn task_metrics(&self) -> Vec<String> {
            self.env.spec().task_names()
        }
        fn update_columns(&self) -> Vec<&'static str> {
            $columns.to_vec()
        }
        fn log_every(&self) -> u64 {
            self.spec.algo.log_every as u64
        }
        fn counters(&self) -> crate::algos::core::Counters {
            crate::algos::core::algorithm::common(&self.counters)
        }
        fn set_budget(&mut self, steps: u64) {
            self.spec.steps = steps;
        }
        fn env_source(&self) -> (String, String) {
            (self.spec.env.clone(), self.spec.env_toml.clone())
        }
        fn replace_env(
            &mut self,
            env: Box<dyn crate::envs::MultiAgentEnv>,
        ) -> super::Result<Box<dyn crate::envs::MultiAgentEnv>> {
            if env.spec() != self.env.spec() {
                return Err(crate::algos::core::AlgoError::config(
                    "env",
                    format!(
                        "the replacement env ({}) differs from the run's ({})",
                        env.spec().name,
                        self.env.spec().name
                    ),
                ));
            }
            Ok(std::mem::replace(&mut self.env, env))
        }
        fn train(&mut self, obs: &mut dyn crate::algos::core::Observer) -> super::Result<()> {
            self.run(obs)
        }
    };
}
pub(crate) use common_algorithm_methods;

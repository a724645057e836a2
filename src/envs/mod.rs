//! Multi-agent environments on one contract, in the spirit of PettingZoo's parallel API.
//!
//! Every env implements [`MultiAgentEnv`]: stable agent ids (`u32`, never reused within an
//! episode) and an alive set that may change mid-episode; one continuous box observation and
//! action space per agent (every action box is [−1, 1]); `reset(seed)` and `step(actions)` that
//! fill one reused [`Step`] (no allocation per step in steady state); named reward terms; named
//! task metrics ([`TaskMetric`]: what the task itself achieved, such as food captured or metres
//! walked, apart from the reward); and join/leave events. The episode is a pure function of
//! (config, seed, actions).
//!
//! Conventions (`../shared/spec/environments.md` section 0):
//! - actions are one row per alive agent, in alive order, row-major, shape (n_alive, act_dim);
//!   a non-finite entry is [`EnvError::BadAction`]; finite entries outside [−1, 1] are clipped and
//!   counted in [`Step::clipped_actions`];
//! - `reward` and `terminated` are given for every agent alive at the start of the step
//!   ([`Step::acted`]); an agent that leaves reports `terminated = true` on its last step;
//! - after `truncated`, or when no agent is alive, only `reset` is valid.
//!
//! A neighbour structure per env ([`MultiAgentEnv::neighbours`]) says which agents are
//! physically adjacent; it is for experiments and is never fed to SMAL's graph.

use crate::agents::AgentsError;
use crate::mujoco::MjError;
pub mod waterworld;

/// A stable agent id, unique within an episode.
pub type AgentId = u32;

/// Errors of the environments.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    /// An env name that the registry does not know.
    #[error("unknown env {name:?}: valid names are {valid}, or a path to an MJCF/URDF model file")]
    UnknownEnv {
        /// the name given
        name: String,
        /// the valid names, comma-separated
        valid: String,
    },
    /// A config key is unknown, of the wrong type or holds an impossible value.
    #[error("env config: {key}: {message}")]
    Config {
        /// the offending key (dotted path)
        key: String,
        /// what is wrong
        message: String,
    },
    /// An action vector of the wrong length.
    #[error("actions: expected {expected} values ({agents} agents × {act_dim}), got {got}")]
    ActionLength {
        /// n_alive · act_dim
        expected: usize,
        /// values supplied
        got: usize,
        /// agents alive
        agents: usize,
        /// action size per agent
        act_dim: usize,
    },
    /// A NaN or infinite action entry; nothing was passed to the simulator.
    #[error("action of agent {agent} entry {index} is not finite ({value})")]
    BadAction {
        /// the agent's id
        agent: AgentId,
        /// entry within the agent's action
        index: usize,
        /// the value
        value: f64,
    },
    /// `step` called after the episode ended (or before the first reset).
    #[error("the episode has ended: call reset before step")]
    NotRunning,
    /// The simulator failed.
    #[error(transparent)]
    Mujoco(#[from] MjError),
    /// The robot's agents could not be derived.
    #[error(transparent)]
    Agents(#[from] AgentsError),
    /// A URDF robot could not be converted.
    #[error(transparent)]
    Urdf(#[from] crate::urdf::UrdfError),
}

impl From<crate::models::ModelsError> for EnvError {
    fn from(e: crate::models::ModelsError) -> Self {
        use crate::models::ModelsError as M;
        match e {
            M::Mujoco(e) => EnvError::Mujoco(e),
            M::Urdf(e) => EnvError::Urdf(e),
            M::Agents(e) => EnvError::Agents(e),
        }
    }
}

/// Result type of the environments.
pub type Result<T> = std::result::Result<T, EnvError>;

/// How the per-step values of a task metric ([`Step::task`]) make the episode's value.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Aggregate {
    /// Σ over the episode's steps (a count, a distance)
    Sum,
    /// Σ over the episode's steps / episode length (a mean speed)
    Mean,
}

/// A task metric: a per-step quantity of the task itself (not a reward), aggregated over an
/// episode into one number, the `task/<name>` column of `episodes.csv`. The per-step values
/// carry everything the aggregate needs, so no env state is read at episode end (trainers
/// reset envs as soon as an episode ends).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TaskMetric {
    /// name, without the `task/` prefix (`captures`, `forward_speed`, …)
    pub name: String,
    /// unit of the episode's value (`m/s`, `m`, `count`, …)
    pub unit: String,
    /// how the per-step values aggregate over the episode
    pub aggregate: Aggregate,
}

impl TaskMetric {
    /// A metric summed over the episode's steps.
    pub fn sum(name: &str, unit: &str) -> Self {
        Self {
            name: name.into(),
            unit: unit.into(),
            aggregate: Aggregate::Sum,
        }
    }

    /// A metric averaged over the episode's steps.
    pub fn mean(name: &str, unit: &str) -> Self {
        Self {
            name: name.into(),
            unit: unit.into(),
            aggregate: Aggregate::Mean,
        }
    }
}

/// What an env is, independent of its state.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct EnvSpec {
    /// env name (`waterworld`, `multiant`, …, or the model file for a generic robot)
    pub name: String,
    /// observation size per agent
    pub obs_dim: usize,
    /// action size per agent; every action box is [−1, 1]
    pub act_dim: usize,
    /// the largest number of agent ids an episode can use
    pub max_agents: usize,
    /// seconds of simulated time per env step
    pub dt: f64,
    /// episode length in env steps (truncation)
    pub max_steps: usize,
    /// names of the reward terms, without the `reward/` prefix, in the order of [`Step::terms`]
    pub reward_terms: Vec<String>,
    /// the task metrics, in the order of [`Step::task`] (may be empty)
    pub task_metrics: Vec<TaskMetric>,
    /// size of the centralised state ([`MultiAgentEnv::state`])
    pub state_dim: usize,
    /// every episode starts with all `max_agents` agents and none leaves or joins before the
    /// episode ends for all of them (what C-MADDPG and centralised TRPO need)
    pub fixed_agents: bool,
}

impl EnvSpec {
    /// Names of the task metrics, without the `task/` prefix, in [`Step::task`] order.
    pub fn task_names(&self) -> Vec<String> {
        self.task_metrics.iter().map(|m| m.name.clone()).collect()
    }

    /// The episode's task metrics from the sums over its steps of [`Step::task`] (shape
    /// (n_task,)) and its length in env steps: the sum itself, or sum / length for a mean.
    pub fn episode_task(&self, sums: &[f64], length: usize) -> Vec<f64> {
        self.task_metrics
            .iter()
            .zip(sums)
            .map(|(m, &s)| match m.aggregate {
                Aggregate::Sum => s,
                Aggregate::Mean => s / length.max(1) as f64,
            })
            .collect()
    }
}

/// The result of `reset` or `step`, owned and reused by the env.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Step {
    /// env steps taken in this episode (0 after reset)
    pub t: usize,
    /// agents alive at the start of the step (those that acted), in id order; empty after reset
    pub acted: Vec<AgentId>,
    /// raw reward of each agent in `acted`
    pub reward: Vec<f64>,
    /// whether each agent in `acted` terminated (left, fell, or the episode ended for it)
    pub terminated: Vec<bool>,
    /// per-agent reward terms, shape (acted.len(), n_terms) row-major; each row sums to `reward`
    pub agent_terms: Vec<f64>,
    /// Σ over agents of each reward term, shape (n_terms,)
    pub terms: Vec<f64>,
    /// Σ `reward`
    pub team_reward: f64,
    /// this step's value of each task metric, shape (n_task,) in [`EnvSpec::task_metrics`]
    /// order (units there); zeros after reset and on a blow-up step
    pub task: Vec<f64>,
    /// the episode was cut: max_steps reached, or the physics blew up
    pub truncated: bool,
    /// agents alive now, in id order
    pub alive: Vec<AgentId>,
    /// observation of each agent in `alive`, shape (alive.len(), obs_dim) row-major
    pub obs: Vec<f64>,
    /// agents that left in this step
    pub left: Vec<AgentId>,
    /// agents that joined in this step (they have no reward yet)
    pub joined: Vec<AgentId>,
    /// action entries outside [−1, 1] that were clipped in this step
    pub clipped_actions: usize,
    /// the physics blew up in this step (bad qpos/qvel/qacc): the episode was truncated
    pub blowup: bool,
}

impl Step {
    /// Whether only `reset` is valid now.
    pub fn done(&self) -> bool {
        self.truncated || self.alive.is_empty()
    }

    /// The observation row of the `k`-th alive agent.
    pub fn obs_row(&self, k: usize, obs_dim: usize) -> &[f64] {
        &self.obs[k * obs_dim..(k + 1) * obs_dim]
    }

    /// Clears the per-step fields, keeping the buffers; `terms` and `task` become zeros of
    /// length `n_terms` and `n_task`.
    pub fn clear(&mut self, n_terms: usize, n_task: usize) {
        self.acted.clear();
        self.reward.clear();
        self.terminated.clear();
        self.agent_terms.clear();
        self.terms.clear();
        self.terms.resize(n_terms, 0.0);
        self.task.clear();
        self.task.resize(n_task, 0.0);
        self.team_reward = 0.0;
        self.truncated = false;
        self.left.clear();
        self.joined.clear();
        self.clipped_actions = 0;
        self.blowup = false;
    }

    /// Closes a step in which every acting agent shares one fate (a robot): all terminate
    /// together (they leave, and no observation follows), or the episode is truncated by a
    /// blow-up or at `max_steps`. The caller observes afterwards unless `terminated`.
    pub fn end_together(&mut self, terminated: bool, blowup: bool, max_steps: usize) {
        let n = self.acted.len();
        self.terminated.clear();
        self.terminated.resize(n, terminated);
        self.blowup = blowup;
        self.truncated = blowup || (!terminated && self.t >= max_steps);
        if terminated {
            self.left.extend_from_slice(&self.acted);
            self.alive.clear();
            self.obs.clear();
        }
    }

    /// Fills `reward`, `terms` and `team_reward` from `agent_terms` (each agent's reward is the
    /// sum of its terms).
    pub fn finish_rewards(&mut self, n_terms: usize) {
        self.reward.clear();
        self.terms.clear();
        self.terms.resize(n_terms, 0.0);
        for row in self.agent_terms.chunks(n_terms.max(1)) {
            let mut r = 0.0;
            for (k, v) in row.iter().enumerate() {
                r += v;
                self.terms[k] += v;
            }
            self.reward.push(r);
        }
        self.team_reward = self.reward.iter().sum();
    }
}

/// Which MuJoCo actuator each action entry drives, for envs made of a robot.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ActuatorMap {
    /// actuator names in the model's actuator order, shape (nu,); an unnamed actuator is named
    /// after the joint it drives, else `actuator<k>`
    pub names: Vec<String>,
    /// per agent id: the actuator index of each of its action slots, in slot order (slots past
    /// the end are padding, ignored by the env), shape (max_agents,) of (≤ act_dim,)
    pub slots: Vec<Vec<usize>>,
}

/// A cooperative multi-agent environment.
pub trait MultiAgentEnv: Send {
    /// What the env is.
    fn spec(&self) -> &EnvSpec;

    /// Starts an episode; the episode is a pure function of (config, seed, actions).
    fn reset(&mut self, seed: u64) -> Result<&Step>;

    /// Advances one env step with one action row per alive agent, shape (n_alive, act_dim).
    fn step(&mut self, actions: &[f64]) -> Result<&Step>;

    /// The last result of `reset` or `step`.
    fn last(&self) -> &Step;

    /// Pairs of physically adjacent alive agents (i < j), for experiments only.
    fn neighbours(&self) -> Vec<(AgentId, AgentId)>;

    /// The centralised state, shape (state_dim,).
    fn state(&self) -> Vec<f64>;

    /// The full simulator state in canonical form plus the RNG position, for bitwise checks.
    fn state_bytes(&self) -> Vec<u8>;

    /// Positions of the alive agents in the env's plane, in the order of [`Step::alive`],
    /// shape (n_alive,) of `[x, y]` in the env's units, for figures (Figure 6); empty where the
    /// env has no such plane (the default).
    fn positions(&self) -> Vec<[f64; 2]> {
        Vec::new()
    }

    /// The actuator behind each action slot of each agent, for envs made of a MuJoCo robot
    /// (so actions can be named and given in the model's actuator order); `None` otherwise
    /// (the default).
    fn actuators(&self) -> Option<ActuatorMap> {
        None
    }

    /// What the env shows of itself now, for recordings and videos ([`crate::visual`]): its
    /// MuJoCo simulation, or its plane of discs; `None` for an env with nothing to draw (the
    /// default).
    fn view(&self) -> Option<View<'_>> {
        None
    }
}

/// What an env shows of itself at one moment ([`MultiAgentEnv::view`]).
pub enum View<'a> {
    /// a MuJoCo simulation (Multi-Ant, Multi-Walker, generic robots)
    Mujoco(MujocoView<'a>),
    /// discs in a square plane (Waterworld)
    Plane(PlaneView),
}

/// A MuJoCo env as a viewer sees it.
pub struct MujocoView<'a> {
    /// the simulation state (and through it the model)
    pub data: &'a crate::mujoco::Data<std::sync::Arc<crate::mujoco::Model>>,
    /// the body a camera follows (the robot's root, Multi-Walker's package)
    pub root: usize,
    /// for each alive agent, in [`Step::alive`] order, its bodies: its graph edges attach at
    /// the mean of their centres of mass, shape (n_alive, bodies of the agent)
    pub agent_bodies: Vec<Vec<usize>>,
}

/// A plane env as a viewer sees it: the square `[0, size]²` and the discs in it.
#[derive(Clone, Debug, PartialEq)]
pub struct PlaneView {
    /// side of the square arena, env units
    pub size: f64,
    /// every object, agents first in [`Step::alive`] order
    pub discs: Vec<Disc>,
}

/// One object of a [`PlaneView`].
#[derive(Clone, Debug, PartialEq)]
pub struct Disc {
    /// what it is: `pursuer`, `food`, `poison` or `obstacle` (Waterworld)
    pub kind: &'static str,
    /// the agent id for agents, else the object's index within its kind
    pub index: usize,
    /// centre, env units, shape (2,)
    pub centre: [f64; 2],
    /// radius, env units
    pub radius: f64,
}

/// Checks and clips an action buffer in place: length n_alive · act_dim, finite entries;
/// returns the number of entries clipped into [−1, 1].
pub fn check_actions(actions: &mut [f64], alive: &[AgentId], act_dim: usize) -> Result<usize> {
    let expected = alive.len() * act_dim;
    if actions.len() != expected {
        return Err(EnvError::ActionLength {
            expected,
            got: actions.len(),
            agents: alive.len(),
            act_dim,
        });
    }
    let mut clipped = 0;
    for (k, a) in actions.iter_mut().enumerate() {
        if !a.is_finite() {
            return Err(EnvError::BadAction {
                agent: alive[k / act_dim],
                index: k % act_dim,
                value: *a,
            });
        }
        if *a > 1.0 || *a < -1.0 {
            *a = a.clamp(-1.0, 1.0);
            clipped += 1;
        }
    }
    Ok(clipped)
}

/// Appends the little-endian bytes of `values` to `out` (for `state_bytes`).
pub fn push_f64s(out: &mut Vec<u8>, values: &[f64]) {
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

pub mod fast;
pub mod generic;
pub mod multiant;
pub mod multiwalker;
pub mod registry;
mod robot;
pub mod rollout;
pub mod vec;

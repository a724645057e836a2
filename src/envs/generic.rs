//! The generic robot env: any MJCF (or URDF-derived MJCF) file with actuators becomes a
//! multi-agent env through the agent partition (`../shared/spec/environments.md` section 4).
//!
//! Options come from the optional sidecar `<stem>.agents.toml` beside the model
//! ([`crate::agents::Sidecar`]: partition, neighbours, frame_skip, max_steps, forward_axis,
//! ctrl_cost_weight, healthy_z_range, healthy_reward, reset_noise).
//!
//! - **Observation** of agent i: its joints' qpos and qvel, each neighbour's joint qpos, then the
//!   root's free-joint `qpos[2:7]` and `qvel[0:6]` (nothing for a fixed base); smaller agents are
//!   zero-padded to the largest.
//! - **Action**: [−1, 1] per actuator, mapped linearly onto its ctrlrange; padded entries of
//!   agents with fewer actuators are ignored.
//! - **Reward**: the root body's forward velocity (Δ xpos along `forward_axis` / dt) plus the
//!   healthy term (with `healthy_z_range` set) split equally, minus the agent's own control cost
//!   `ctrl_cost_weight·Σa²`. Terms `forward`, `healthy`, `ctrl`. Unhealthy ends the episode.
//! - **Task metrics**: Multi-Ant's ([`super::multiant::task_metrics`], shared by the robot
//!   envs) for the root body along `forward_axis`: `forward_speed`, its mean velocity over the
//!   episode, m/s (per step Δxpos/dt, averaged), and `distance`, its displacement, m (per step
//!   Δxpos, summed); 0 on a blow-up step.

use super::robot::{Robot, N_TASK, TASK_DISTANCE, TASK_FORWARD_SPEED};
use super::{check_actions, AgentId, EnvError, EnvSpec, MultiAgentEnv, Result, Step};
use crate::agents::{Neighbours, Partition, Sidecar};
use crate::models::Source;
use crate::mujoco::{JointType, Model};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

/// Names of the reward terms, in `Step::terms` order.
pub const REWARD_TERMS: [&str; 3] = ["forward", "healthy", "ctrl"];

/// The generic robot env.
pub struct Generic {
    spec: EnvSpec,
    sidecar: Sidecar,
    robot: Robot,
    /// per agent: qpos addresses of its joints
    own_qpos: Vec<Vec<usize>>,
    /// per agent: dof addresses of its joints
    own_dof: Vec<Vec<usize>>,
    /// per agent: indices of the agents it observes
    obs_neighbours: Vec<Vec<usize>>,
    /// adjacency pairs (i < j)
    pairs: Vec<(AgentId, AgentId)>,
    /// qpos / dof address of the root's free joint, if it has one
    root_free: Option<(usize, usize)>,
    /// the root body id
    root: usize,
    /// 0, 1 or 2 for x, y, z
    axis: usize,
    rng: ChaCha8Rng,
    step: Step,
    actions: Vec<f64>,
    running: bool,
}

impl Generic {
    /// Loads a model (a path, or a bundled name) and its sidecar, and builds the env.
    pub fn open(model: &str) -> Result<Self> {
        let source = Source::resolve(model)?;
        let loaded = Arc::new(source.load()?);
        let sidecar = match source.sidecar()? {
            Some((path, text)) => {
                let s = Sidecar::parse(&path, &text)?;
                let partition = Partition::for_model(&loaded, Some((&s, &path)))?;
                (s, partition)
            }
            None => (Sidecar::default(), Partition::derive(&loaded)?),
        };
        Self::new(loaded, sidecar.0, sidecar.1)
    }

    /// Builds the env from a loaded model, its options and its partition.
    pub fn new(model: Arc<Model>, sidecar: Sidecar, partition: Partition) -> Result<Self> {
        let n = partition.agents.len();
        let mut own_qpos = Vec::with_capacity(n);
        let mut own_dof = Vec::with_capacity(n);
        for agent in &partition.agents {
            let mut q = Vec::new();
            let mut v = Vec::new();
            for &j in &agent.joints {
                let t = model.jnt_type(j);
                let qa = model.jnt_qposadr()[j] as usize;
                let da = model.jnt_dofadr()[j] as usize;
                q.extend(qa..qa + t.nq());
                v.extend(da..da + t.nv());
            }
            own_qpos.push(q);
            own_dof.push(v);
        }
        let bad = |message: String| EnvError::Config {
            key: "neighbours".into(),
            message,
        };
        let mut pairs: Vec<(AgentId, AgentId)> = match &sidecar.neighbours {
            Neighbours::Named(s) if s == "all" => (0..n)
                .flat_map(|i| (i + 1..n).map(move |j| (i as AgentId, j as AgentId)))
                .collect(),
            Neighbours::Named(s) if s == "ring" => (0..n)
                .filter(|_| n > 1)
                .map(|i| {
                    let j = (i + 1) % n;
                    (i.min(j) as AgentId, i.max(j) as AgentId)
                })
                .collect(),
            Neighbours::Named(_) => vec![],
            Neighbours::Pairs(p) => {
                let mut out = Vec::new();
                for &[i, j] in p {
                    if i >= n || j >= n || i == j {
                        return Err(bad(format!("pair [{i}, {j}] is not two of the {n} agents")));
                    }
                    out.push((i.min(j) as AgentId, i.max(j) as AgentId));
                }
                out
            }
        };
        pairs.sort_unstable();
        pairs.dedup();
        let obs_neighbours: Vec<Vec<usize>> = (0..n)
            .map(|i| {
                pairs
                    .iter()
                    .filter_map(|&(a, b)| {
                        if a as usize == i {
                            Some(b as usize)
                        } else if b as usize == i {
                            Some(a as usize)
                        } else {
                            None
                        }
                    })
                    .collect()
            })
            .collect();
        let root = partition.root;
        let root_free = (0..model.njnt())
            .find(|&j| {
                model.jnt_bodyid()[j] as usize == root && model.jnt_type(j) == JointType::Free
            })
            .map(|j| {
                (
                    model.jnt_qposadr()[j] as usize,
                    model.jnt_dofadr()[j] as usize,
                )
            });
        let obs_dim = (0..n)
            .map(|i| {
                own_qpos[i].len()
                    + own_dof[i].len()
                    + obs_neighbours[i]
                        .iter()
                        .map(|&j| own_qpos[j].len())
                        .sum::<usize>()
            })
            .max()
            .unwrap_or(0)
            + if root_free.is_some() { 11 } else { 0 };
        let axis = match sidecar.forward_axis.as_str() {
            "y" => 1,
            "z" => 2,
            _ => 0,
        };
        let robot = Robot::new(model.clone(), partition, sidecar.frame_skip)?;
        let spec = EnvSpec {
            name: model.path().display().to_string(),
            obs_dim,
            act_dim: robot.act_dim,
            max_agents: n,
            dt: robot.dt(),
            max_steps: sidecar.max_steps,
            reward_terms: REWARD_TERMS.iter().map(|s| s.to_string()).collect(),
            task_metrics: super::robot::task_metrics(),
            state_dim: model.nq() + model.nv(),
            fixed_agents: true,
        };
        Ok(Generic {
            spec,
            sidecar,
            robot,
            own_qpos,
            own_dof,
            obs_neighbours,
            pairs,
            root_free,
            root,
            axis,
            rng: ChaCha8Rng::seed_from_u64(0),
            step: Step::default(),
            actions: Vec::new(),
            running: false,
        })
    }

    /// The options in force.
    pub fn options(&self) -> &Sidecar {
        &self.sidecar
    }

    /// The agent partition.
    pub fn partition(&self) -> &Partition {
        &self.robot.partition
    }

    /// The simulation state (for tests and experiments).
    pub fn data(&self) -> &crate::mujoco::Data<Arc<Model>> {
        &self.robot.data
    }

    /// The root body id (whose position `forward_speed` and `distance` follow).
    pub fn root(&self) -> usize {
        self.root
    }

    fn root_pos(&self, axis: usize) -> f64 {
        self.robot.data.xpos()[3 * self.root + axis]
    }

    fn healthy(&self) -> bool {
        let finite = self.robot.finite();
        match self.sidecar.healthy_z_range {
            Some([lo, hi]) => finite && (lo..=hi).contains(&self.root_pos(2)),
            None => finite,
        }
    }

    fn observe(&mut self) {
        let d = &self.robot.data;
        let (qpos, qvel) = (d.qpos(), d.qvel());
        let obs_dim = self.spec.obs_dim;
        let tail = if self.root_free.is_some() { 11 } else { 0 };
        let obs = &mut self.step.obs;
        obs.clear();
        for i in 0..self.own_qpos.len() {
            let start = obs.len();
            obs.extend(self.own_qpos[i].iter().map(|&a| qpos[a]));
            obs.extend(self.own_dof[i].iter().map(|&a| qvel[a]));
            for &j in &self.obs_neighbours[i] {
                obs.extend(self.own_qpos[j].iter().map(|&a| qpos[a]));
            }
            obs.resize(start + obs_dim - tail, 0.0);
            if let Some((qa, da)) = self.root_free {
                obs.extend_from_slice(&qpos[qa + 2..qa + 7]);
                obs.extend_from_slice(&qvel[da..da + 6]);
            }
        }
    }
}

impl MultiAgentEnv for Generic {
    fn view(&self) -> Option<crate::envs::View<'_>> {
        let agents = &self.robot.partition.agents;
        let agent_bodies = self
            .step
            .alive
            .iter()
            .filter_map(|&id| agents.get(id as usize).map(|a| a.bodies.clone()))
            .collect();
        Some(crate::envs::View::Mujoco(crate::envs::MujocoView {
            data: &self.robot.data,
            root: self.root,
            agent_bodies,
        }))
    }

    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64) -> Result<&Step> {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.robot.reset(&mut self.rng, self.sidecar.reset_noise)?;
        self.step.clear(REWARD_TERMS.len(), N_TASK);
        self.step.t = 0;
        self.step.alive.clear();
        self.step.alive.extend(0..self.own_qpos.len() as AgentId);
        self.observe();
        self.running = true;
        Ok(&self.step)
    }

    fn step(&mut self, actions: &[f64]) -> Result<&Step> {
        if !self.running {
            return Err(EnvError::NotRunning);
        }
        let n = self.own_qpos.len();
        let act_dim = self.spec.act_dim;
        self.actions.clear();
        self.actions.extend_from_slice(actions);
        let clipped = check_actions(&mut self.actions, &self.step.alive, act_dim)?;
        let n_terms = REWARD_TERMS.len();
        self.step.clear(n_terms, N_TASK);
        self.step.clipped_actions = clipped;
        self.step.t += 1;
        self.step.acted.extend(0..n as AgentId);

        // --- physics ---
        let before = self.root_pos(self.axis);
        let blowup = self.robot.apply(&self.actions)?;

        // --- rewards ---
        let healthy = self.healthy();
        let moved = self.root_pos(self.axis) - before;
        let forward = moved / self.spec.dt;
        let healthy_r = match (self.sidecar.healthy_z_range, healthy) {
            (Some(_), true) => self.sidecar.healthy_reward,
            _ => 0.0,
        };
        let nf = n as f64;
        for (i, agent) in self.robot.partition.agents.iter().enumerate() {
            let a = &self.actions[i * act_dim..i * act_dim + agent.actuators.len()];
            let ctrl = -self.sidecar.ctrl_cost_weight * a.iter().map(|x| x * x).sum::<f64>();
            let row = if blowup {
                [0.0; 3]
            } else {
                [forward / nf, healthy_r / nf, ctrl]
            };
            self.step.agent_terms.extend_from_slice(&row);
        }
        if !blowup {
            self.step.task[TASK_FORWARD_SPEED] = forward;
            self.step.task[TASK_DISTANCE] = moved;
        }
        self.step.finish_rewards(n_terms);

        // --- termination ---
        let terminated = !blowup && !healthy;
        self.step
            .end_together(terminated, blowup, self.sidecar.max_steps);
        if !terminated {
            self.observe();
        }
        self.running = !self.step.done();
        Ok(&self.step)
    }

    fn last(&self) -> &Step {
        &self.step
    }

    fn neighbours(&self) -> Vec<(AgentId, AgentId)> {
        self.pairs.clone()
    }

    fn state(&self) -> Vec<f64> {
        self.robot.state()
    }

    fn state_bytes(&self) -> Vec<u8> {
        self.robot.state_bytes(&self.rng)
    }
}

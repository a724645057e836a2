//! The MuJoCo side shared by every robot env (Multi-Ant, the generic env): one shared model,
//! one data, the agent partition, actions mapped onto actuators, frame skip, reset noise and
//! blow-up detection. Observations and rewards are the envs' own.

use crate::agents::Partition;
use crate::envs::{ActuatorMap, EnvError, Result, TaskMetric};
use crate::mujoco::{Data, MjError, Model, ObjType};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::sync::Arc;

/// Index of `forward_speed` (the torso's velocity along the forward axis over the step,
/// Δx/dt, m/s) in [`crate::envs::Step::task`].
pub const TASK_FORWARD_SPEED: usize = 0;
/// Index of `distance` (the torso's displacement along the forward axis in the step, m) in
/// [`crate::envs::Step::task`].
pub const TASK_DISTANCE: usize = 1;
/// Number of task metrics of a robot env.
pub const N_TASK: usize = 2;

/// The task metrics of a robot walking along an axis (Multi-Ant, the generic env), in
/// [`crate::envs::Step::task`] order: `forward_speed` (m/s, the mean over the episode's steps
/// of Δx/dt, so it equals the torso's displacement / (length·dt)) and `distance` (m, the sum
/// of Δx, the torso's displacement over the episode).
pub fn task_metrics() -> Vec<TaskMetric> {
    vec![
        TaskMetric::mean("forward_speed", "m/s"),
        TaskMetric::sum("distance", "m"),
    ]
}

/// A robot in MuJoCo, split into agents.
pub struct Robot {
    /// the compiled model, shared read-only
    pub model: Arc<Model>,
    /// this env's simulation state
    pub data: Data<Arc<Model>>,
    /// which actuators, joints and bodies each agent owns
    pub partition: Partition,
    /// physics steps per env step
    pub frame_skip: usize,
    /// action entries per agent (the largest agent's actuator count; smaller agents are padded)
    pub act_dim: usize,
    /// middle of each actuator's ctrlrange, shape (nu,)
    ctrl_center: Vec<f64>,
    /// half width of each actuator's ctrlrange, shape (nu,)
    ctrl_half: Vec<f64>,
    /// reset configuration, shape (nq,)
    init_qpos: Vec<f64>,
}

impl Robot {
    /// Wraps a model and its partition; every actuator must have a ctrlrange.
    pub fn new(model: Arc<Model>, partition: Partition, frame_skip: usize) -> Result<Self> {
        let nu = model.nu();
        let range = model.actuator_ctrlrange();
        let mut ctrl_center = vec![0.0; nu];
        let mut ctrl_half = vec![0.0; nu];
        for a in 0..nu {
            if model.actuator_ctrllimited()[a] == 0 {
                return Err(EnvError::Mujoco(MjError::Load {
                    path: model.path().to_path_buf(),
                    message: format!(
                        "actuator {:?} has no ctrlrange: smal maps actions in [-1, 1] onto it, \
                         so give it ctrllimited=\"true\" ctrlrange=\"lo hi\"",
                        model.label(ObjType::Actuator, a)
                    ),
                }));
            }
            ctrl_center[a] = 0.5 * (range[2 * a] + range[2 * a + 1]);
            ctrl_half[a] = 0.5 * (range[2 * a + 1] - range[2 * a]);
        }
        let act_dim = partition
            .agents
            .iter()
            .map(|a| a.actuators.len())
            .max()
            .unwrap_or(0);
        let init_qpos = model.qpos0().to_vec();
        let data = Data::new(model.clone())?;
        Ok(Robot {
            model,
            data,
            partition,
            frame_skip: frame_skip.max(1),
            act_dim,
            ctrl_center,
            ctrl_half,
            init_qpos,
        })
    }

    /// The actuator behind each agent's action slots (agent ids are partition indices). An
    /// unnamed actuator is named after the joint it drives (Gymnasium's files name none), else
    /// `actuator<k>`; a name taken twice becomes `actuator<k>` the second time.
    pub fn actuator_map(&self) -> ActuatorMap {
        let m = &self.model;
        let mut names: Vec<String> = Vec::with_capacity(m.nu());
        for a in 0..m.nu() {
            let own = m
                .name(ObjType::Actuator, a)
                .ok()
                .flatten()
                .map(str::to_string);
            let joint = || {
                let j = m.actuator_trnid()[2 * a];
                (m.actuator_trntype()[a] <= 1 && j >= 0)
                    .then(|| {
                        m.name(ObjType::Joint, j as usize)
                            .ok()
                            .flatten()
                            .map(str::to_string)
                    })
                    .flatten()
            };
            let name = own
                .or_else(joint)
                .filter(|n| !names.contains(n))
                .unwrap_or_else(|| format!("actuator{a}"));
            names.push(name);
        }
        ActuatorMap {
            names,
            slots: self
                .partition
                .agents
                .iter()
                .map(|a| a.actuators.clone())
                .collect(),
        }
    }

    /// Seconds per env step.
    pub fn dt(&self) -> f64 {
        self.model.timestep() * self.frame_skip as f64
    }

    /// Resets as Gymnasium does: qpos = init + U(−noise, noise), qvel = noise·N(0, 1) per entry,
    /// then `mj_forward`. `noise = 0` gives the model's initial state exactly.
    pub fn reset(&mut self, rng: &mut ChaCha8Rng, noise: f64) -> Result<()> {
        self.data.reset()?;
        let nq = self.model.nq();
        for i in 0..nq {
            let u: f64 = if noise > 0.0 {
                rng.random_range(-noise..noise)
            } else {
                0.0
            };
            self.data.qpos_mut()[i] = self.init_qpos[i] + u;
        }
        for v in self.data.qvel_mut().iter_mut() {
            let n: f64 = if noise > 0.0 {
                rng.sample(StandardNormal)
            } else {
                0.0
            };
            *v = noise * n;
        }
        self.data.forward()?;
        Ok(())
    }

    /// Maps clipped actions, shape (n_agents, act_dim), onto ctrl, steps `frame_skip` times and
    /// computes `cfrc_ext`. Returns whether the physics blew up (MuJoCo's bad qpos/qvel/qacc
    /// counters rose, or the state is no longer finite).
    pub fn apply(&mut self, actions: &[f64]) -> Result<bool> {
        let act_dim = self.act_dim;
        {
            let ctrl = self.data.ctrl_mut();
            for (k, agent) in self.partition.agents.iter().enumerate() {
                for (slot, &a) in agent.actuators.iter().enumerate() {
                    ctrl[a] = self.ctrl_center[a] + self.ctrl_half[a] * actions[k * act_dim + slot];
                }
            }
        }
        let before = self.data.warnings();
        self.data.step(self.frame_skip)?;
        self.data.rne_post_constraint()?;
        Ok(self.data.warnings().blew_up_since(&before) || !self.finite())
    }

    /// Whether qpos and qvel are finite.
    pub fn finite(&self) -> bool {
        self.data.qpos().iter().all(|v| v.is_finite())
            && self.data.qvel().iter().all(|v| v.is_finite())
    }

    /// The centralised state: qpos then qvel, shape (nq + nv,).
    pub fn state(&self) -> Vec<f64> {
        let mut s = self.data.qpos().to_vec();
        s.extend_from_slice(self.data.qvel());
        s
    }

    /// Canonical bytes of the simulator state: qpos, qvel, act, qacc_warmstart, ctrl,
    /// xfrc_applied, time, then the env RNG's word position.
    pub fn state_bytes(&self, rng: &ChaCha8Rng) -> Vec<u8> {
        let mut out = Vec::new();
        let d = &self.data;
        for part in [
            d.qpos(),
            d.qvel(),
            d.act(),
            d.qacc_warmstart(),
            d.ctrl(),
            d.xfrc_applied(),
        ] {
            crate::envs::push_f64s(&mut out, part);
        }
        crate::envs::push_f64s(&mut out, &[d.time()]);
        out.extend_from_slice(&rng.get_word_pos().to_le_bytes());
        out
    }
}

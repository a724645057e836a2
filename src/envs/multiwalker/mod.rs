//! Multi-Walker: planar MJCF walkers carrying a package over rough terrain
//! (`../shared/spec/environments.md` 2.2, PettingZoo multiwalker_v9 semantics on MuJoCo).
//!
//! The scene is generated in Rust ([`walker_mjcf`]) and loaded through the VFS. Each walker is
//! an agent (id = walker index) with a 31-dim observation and 4 actions (hip_L, knee_L, hip_R,
//! knee_R in [−1, 1]); the Box2D motor is emulated before every substep ([`motor`]), the lidar
//! is `mj_ray` ([`lidar`]), the terrain PettingZoo's grass algorithm ([`terrain`]) written into
//! a heightfield. A walker whose hull touches the terrain or another hull falls: it pays
//! fall_reward (and terminate_reward unless terminate_on_fall) once, leaves the alive set and,
//! with remove_on_fall, is parked out of the scene. The package touching the terrain ends the
//! episode with terminate_reward for every walker alive at the step's start.
//!
//! Reward terms (per agent, summing to its reward): `forward` (package progress, 130/30 per
//! metre × forward_reward), `angle` (change of −5|hull angle|), `fall`, `terminate`.
//!
//! Task metrics (in this order, each summed over the episode): `package_distance`, the
//! package's forward x displacement, m (per step the same Δx the `forward` term pays for, so
//! the episode's value is its x at the end minus its x at reset); `falls`, walkers that fell
//! (hull on the terrain or on another hull; each walker falls at most once); `package_dropped`,
//! 1 if the package touched the terrain (which ends the episode), else 0. A blow-up step counts
//! nothing, like its rewards.
//!
//! A neighbour (observation entries 24–27) exists while it is in the scene: a fallen walker
//! that is not removed still counts, as in PettingZoo; [`MultiAgentEnv::neighbours`] lists
//! only pairs of acting walkers.
//!
//! Where we depart from the spec or from Box2D, because of MuJoCo 2.2.2:
//! - contacts and joint limits are soft, the motor is the explicit feedback of [`motor`]
//!   (`k = motor_gain·M_jj/h` as specified; see its stability note);
//! - the lidar re-casts past an own leg from where the ray *leaves* that leg's box, with the
//!   hull still excluded, rather than from just past the hit with the leg excluded: `mj_ray`
//!   excludes one body only, so the spec's rule could stop inside another own leg (the four
//!   boxes overlap under the hull) or re-hit the hull; ours needs at most 4 re-casts and never
//!   reports the walker's own body;
//! - `hfield_data` is `f32`: terrain heights are stored to ≈ 1e-6 m;
//! - `mj_step` computes positions and contacts before integrating, so the contacts read after
//!   a substep are those of the state at its start, and the lidar after the step sees the
//!   geometry of the last substep's start (≤ 5 ms old); no extra `mj_forward` per step;
//! - a parked walker also has its qpos reset to the parked pose before every substep (not
//!   only qvel and ctrl zeroed), so it does not drift under gravity;
//! - a walker that falls is parked at the end of that step, so the same step's observations
//!   already show it absent (PettingZoo destroys it after observing);
//! - on a physics blow-up the step's rewards are 0 and nobody terminates (the episode is
//!   truncated, [`Step::blowup`] set); MuJoCo has already reset the data.

pub mod config;
pub mod constants;
pub mod lidar;
pub mod model;
pub mod motor;
pub mod terrain;

pub use config::{MultiWalkerConfig, TerrainMode};
pub use model::{build_model, walker_mjcf, write_terrain};

use crate::envs::{
    check_actions, push_f64s, AgentId, EnvError, EnvSpec, MultiAgentEnv, Result, Step, TaskMetric,
};
use crate::mujoco::{sys, Data, Model, ObjType};
use constants::*;
use lidar::{OwnBox, RayHit};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::sync::Arc;
use std::time::Instant;

/// Names of the reward terms, in the order of [`Step::terms`].
pub const REWARD_TERMS: [&str; 4] = ["forward", "angle", "fall", "terminate"];
const N_TERMS: usize = REWARD_TERMS.len();

/// Index of `package_distance` (the package's x displacement in the step, m) in [`Step::task`].
pub const TASK_PACKAGE_DISTANCE: usize = 0;
/// Index of `falls` (walkers that fell in the step, count) in [`Step::task`].
pub const TASK_FALLS: usize = 1;
/// Index of `package_dropped` (1 if the package touched the terrain in the step) in
/// [`Step::task`].
pub const TASK_PACKAGE_DROPPED: usize = 2;
const N_TASK: usize = 3;

/// The task metrics, in [`Step::task`] order, each summed over the episode:
/// `package_distance` (m), `falls` (count), `package_dropped` (0 or 1).
pub fn task_metrics() -> Vec<TaskMetric> {
    vec![
        TaskMetric::sum("package_distance", "m"),
        TaskMetric::sum("falls", "count"),
        TaskMetric::sum("package_dropped", "0/1"),
    ]
}

/// What a geom is, for contact classification.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Role {
    Terrain,
    Hull(usize),
    /// walker, part in [thigh_L, shin_L, thigh_R, shin_R]
    Leg(usize, usize),
    Package,
    Other,
}

/// Ids of one walker, resolved once from the MJCF names.
#[derive(Clone, Debug)]
struct WalkerIds {
    hull_body: usize,
    /// qpos addresses: x, z, root, hip_L, knee_L, hip_R, knee_R
    qpos: [usize; 7],
    /// dof addresses, same order
    dof: [usize; 7],
    /// actuators in action order
    act: [usize; 4],
    /// leg boxes in [thigh_L, shin_L, thigh_R, shin_R] order
    legs: [OwnBox; 4],
}

/// Ids of the package.
#[derive(Clone, Debug)]
struct PackageIds {
    /// qpos addresses: x, z, angle
    qpos: [usize; 3],
    /// dof addresses: x, z, angle
    dof: [usize; 3],
}

fn resolve(model: &Model, n: usize) -> Result<(Vec<WalkerIds>, PackageIds, Vec<Role>)> {
    let joint = |name: &str| -> Result<(usize, usize)> {
        let j = model.id(ObjType::Joint, name)?;
        Ok((
            model.jnt_qposadr()[j] as usize,
            model.jnt_dofadr()[j] as usize,
        ))
    };
    let mut roles = vec![Role::Other; model.ngeom()];
    roles[model.id(ObjType::Geom, TERRAIN)?] = Role::Terrain;
    roles[model.id(ObjType::Geom, PACKAGE)?] = Role::Package;
    let mut walkers = Vec::with_capacity(n);
    for i in 0..n {
        let mut qpos = [0; 7];
        let mut dof = [0; 7];
        let names = [
            indexed(HULL_X, i),
            indexed(HULL_Z, i),
            indexed(ROOT, i),
            indexed(JOINTS[0], i),
            indexed(JOINTS[1], i),
            indexed(JOINTS[2], i),
            indexed(JOINTS[3], i),
        ];
        for (k, name) in names.iter().enumerate() {
            (qpos[k], dof[k]) = joint(name)?;
        }
        let mut act = [0; 4];
        for (k, j) in JOINTS.iter().enumerate() {
            act[k] = model.id(ObjType::Actuator, &indexed(j, i))?;
        }
        let parts = [
            (THIGH[0], THIGH_W),
            (SHIN[0], SHIN_W),
            (THIGH[1], THIGH_W),
            (SHIN[1], SHIN_W),
        ];
        let mut legs = [OwnBox {
            geom: 0,
            half: [0.0; 3],
        }; 4];
        for (k, (name, width)) in parts.iter().enumerate() {
            let g = model.id(ObjType::Geom, &indexed(name, i))?;
            roles[g] = Role::Leg(i, k);
            legs[k] = OwnBox {
                geom: g,
                half: [width / 2.0, HALF_Y, LEG_H / 2.0],
            };
        }
        roles[model.id(ObjType::Geom, &indexed(HULL, i))?] = Role::Hull(i);
        walkers.push(WalkerIds {
            hull_body: model.id(ObjType::Body, &indexed(HULL, i))?,
            qpos,
            dof,
            act,
            legs,
        });
    }
    let (px, pxd) = joint(PACKAGE_X)?;
    let (pz, pzd) = joint(PACKAGE_Z)?;
    let (pr, prd) = joint(PACKAGE_ROT)?;
    let package = PackageIds {
        qpos: [px, pz, pr],
        dof: [pxd, pzd, prd],
    };
    if model.nu() != ACT_DIM * n {
        return Err(EnvError::Config {
            key: "n_walkers".into(),
            message: format!(
                "the model has {} actuators, not {}",
                model.nu(),
                ACT_DIM * n
            ),
        });
    }
    Ok((walkers, package, roles))
}

/// 2-D rotation by the counter-clockwise angle `a` of the point (x, z).
fn rot(a: f64, (x, z): (f64, f64)) -> (f64, f64) {
    let (s, c) = a.sin_cos();
    (x * c - z * s, x * s + z * c)
}

/// Depth of the lowest foot point below the hull origin in the start pose (hull level, hips
/// 0, knees −0.1), m (positive).
pub fn start_foot_drop() -> f64 {
    let mut lowest: f64 = 0.0;
    for phi in THIGH_REF {
        let hip = (0.0, HIP_Z);
        let knee = {
            let d = rot(phi, (0.0, -LEG_H));
            (hip.0 + d.0, hip.1 + d.1)
        };
        let psi = phi + KNEE_START;
        for (origin, angle, half_w) in [(hip, phi, THIGH_W / 2.0), (knee, psi, SHIN_W / 2.0)] {
            for sx in [-1.0, 1.0] {
                let d = rot(angle, (sx * half_w, -LEG_H));
                lowest = lowest.min(origin.1 + d.1);
            }
        }
    }
    -lowest
}

/// The Multi-Walker env (see the module docs).
pub struct MultiWalker {
    config: MultiWalkerConfig,
    spec: EnvSpec,
    /// the model: shared read-only (fixed terrain) or this env's private copy (per episode)
    model: Arc<Model>,
    /// always `Some` outside `reset`
    data: Option<Data<Arc<Model>>>,
    walkers: Vec<WalkerIds>,
    package: PackageIds,
    roles: Vec<Role>,
    groups: [u8; sys::mjNGROUP as usize],
    /// terrain heights of this episode, m, shape (terrain_length,)
    terrain: Vec<f64>,
    /// terrain heights in the model now (to skip rewriting a fixed terrain)
    terrain_in_model: Option<Vec<f64>>,
    /// heights set by [`MultiWalker::fix_terrain`], used at every reset
    terrain_fixed: Option<Vec<f64>>,
    rng: ChaCha8Rng,
    step: Step,
    running: bool,
    t: usize,
    /// walker acting now
    alive: Vec<bool>,
    /// walker fell (sticky)
    fallen: Vec<bool>,
    /// walker parked out of the scene
    removed: Vec<bool>,
    /// walker fell in this step
    fell_now: Vec<bool>,
    game_over: bool,
    /// shin contact flags, [left, right] per walker
    shin_contact: Vec<[bool; 2]>,
    lidar: Vec<[RayHit; LIDAR_RAYS]>,
    /// −5|hull angle| at the previous step, per walker
    prev_shaping: Vec<f64>,
    prev_package_x: f64,
    /// start pose (hull x, z, angle, joints) of each walker, for parking
    start_pose: Vec<[f64; 7]>,
    /// actions per walker (0 when not acting), shape (n, 4)
    actions: Vec<f64>,
    /// copy of the caller's actions, clipped
    action_buf: Vec<f64>,
    /// the initial hull forces are still applied (first step of the episode)
    initial_force: bool,
    blowups: usize,
    /// hull centre of mass (x, z) in the body frame, m
    hull_com: (f64, f64),
}

impl MultiWalker {
    /// Builds the env: validates `config`, generates and compiles the model.
    pub fn new(config: MultiWalkerConfig) -> Result<Self> {
        let model = Arc::new(Self::shared_model(&config)?);
        Self::with_model(config, model)
    }

    /// The model `config` uses, to share between envs: with a fixed terrain its heights are
    /// written; with per-episode terrain each env makes its own copy at its first reset.
    pub fn shared_model(config: &MultiWalkerConfig) -> Result<Model> {
        let mut model = build_model(config)?;
        if let TerrainMode::Fixed { seed } = config.terrain {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            write_terrain(&mut model, &terrain::grass(config.terrain_length, &mut rng))?;
        }
        Ok(model)
    }

    /// Builds the env on a model from [`MultiWalker::shared_model`] for the same config.
    pub fn with_model(config: MultiWalkerConfig, model: Arc<Model>) -> Result<Self> {
        config.validate()?;
        let n = config.n_walkers;
        let (walkers, package, roles) = resolve(&model, n)?;
        let terrain_in_model = match config.terrain {
            TerrainMode::Fixed { seed } => {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                Some(terrain::grass(config.terrain_length, &mut rng))
            }
            TerrainMode::PerEpisode => None,
        };
        let data = Data::new(model.clone())?;
        let spec = EnvSpec {
            name: "multiwalker".into(),
            obs_dim: OBS_DIM,
            act_dim: ACT_DIM,
            max_agents: n,
            dt: ENV_DT,
            max_steps: config.max_cycles,
            reward_terms: REWARD_TERMS.iter().map(|s| s.to_string()).collect(),
            task_metrics: task_metrics(),
            state_dim: OWN_DIM * n + 3,
            // a fallen walker leaves unless a fall ends the whole episode
            fixed_agents: config.terminate_on_fall,
        };
        let mut groups = [0u8; sys::mjNGROUP as usize];
        groups[GROUP_TERRAIN] = 1;
        groups[GROUP_WALKERS] = 1;
        Ok(Self {
            spec,
            model,
            data: Some(data),
            walkers,
            package,
            roles,
            groups,
            terrain: vec![0.0; config.terrain_length],
            terrain_in_model,
            terrain_fixed: None,
            rng: ChaCha8Rng::seed_from_u64(0),
            step: Step::default(),
            running: false,
            t: 0,
            alive: vec![false; n],
            fallen: vec![false; n],
            removed: vec![false; n],
            fell_now: vec![false; n],
            game_over: false,
            shin_contact: vec![[false; 2]; n],
            lidar: vec![[RayHit::default(); LIDAR_RAYS]; n],
            prev_shaping: vec![0.0; n],
            prev_package_x: 0.0,
            start_pose: vec![[0.0; 7]; n],
            actions: vec![0.0; ACT_DIM * n],
            action_buf: Vec::with_capacity(ACT_DIM * n),
            initial_force: false,
            blowups: 0,
            hull_com: model::hull_mass_props().com,
            config,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &MultiWalkerConfig {
        &self.config
    }

    /// The simulation state (for tests and experiments).
    pub fn data(&self) -> &Data<Arc<Model>> {
        self.data.as_ref().expect("data exists outside reset")
    }

    fn data_mut(&mut self) -> &mut Data<Arc<Model>> {
        self.data.as_mut().expect("data exists outside reset")
    }

    /// The model the data runs on (the private copy with this episode's terrain, if any).
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Terrain heights of this episode, m, shape (terrain_length,), at x_i = i·14/30 m.
    pub fn terrain(&self) -> &[f64] {
        &self.terrain
    }

    /// Package length L, m (8n/1.75).
    pub fn package_length(&self) -> f64 {
        model::package_length(self.config.n_walkers)
    }

    /// Whether walker `i` is acting now.
    pub fn is_alive(&self, i: usize) -> bool {
        self.alive.get(i).copied().unwrap_or(false)
    }

    /// Whether walker `i` has fallen in this episode.
    pub fn has_fallen(&self, i: usize) -> bool {
        self.fallen.get(i).copied().unwrap_or(false)
    }

    /// Physics blow-ups since the env was built.
    pub fn blowups(&self) -> usize {
        self.blowups
    }

    /// The last lidar reading of walker `i` (fractions and geoms hit), shape (10,).
    pub fn lidar(&self, i: usize) -> &[RayHit; LIDAR_RAYS] {
        &self.lidar[i]
    }

    /// Walker `i`'s hull origin (x, z), m.
    pub fn hull_position(&self, i: usize) -> (f64, f64) {
        let q = self.data().qpos();
        let w = &self.walkers[i];
        (q[w.qpos[0]], q[w.qpos[1]])
    }

    /// Package centre (x, z), m, and angle, rad.
    pub fn package_pose(&self) -> (f64, f64, f64) {
        let q = self.data().qpos();
        let p = &self.package.qpos;
        (q[p[0]], q[p[1]], q[p[2]])
    }

    // --- test-only scene setters ---

    /// Fixes the terrain heights (m, shape (terrain_length,)) for every later reset, or goes
    /// back to the configured terrain with `None`; takes effect at the next reset. For tests
    /// and experiments (e.g. [`terrain::flat`]).
    pub fn fix_terrain(&mut self, heights: Option<Vec<f64>>) -> Result<()> {
        if let Some(h) = &heights {
            let inside = |v: &f64| v.is_finite() && (0.0..=TERRAIN_Z_TOP).contains(v);
            if h.len() != self.config.terrain_length || !h.iter().all(inside) {
                return Err(EnvError::Config {
                    key: "terrain".into(),
                    message: format!(
                        "need {} heights in [0, {TERRAIN_Z_TOP:.4}] m, got {}",
                        self.config.terrain_length,
                        h.len()
                    ),
                });
            }
        }
        self.terrain_fixed = heights;
        Ok(())
    }

    /// Poses walker `i`: hull origin (x, z) m and angle rad, joints [hip_L, knee_L, hip_R,
    /// knee_R] rad, velocities zero; then recomputes the derived state and the observations.
    /// For tests and experiments (call after `reset`).
    pub fn pose_walker(&mut self, i: usize, hull: [f64; 3], joints: [f64; 4]) -> Result<()> {
        if i >= self.walkers.len() {
            return Err(EnvError::Config {
                key: "walker".into(),
                message: format!("no walker {i}"),
            });
        }
        let w = self.walkers[i].clone();
        let d = self.data_mut();
        let pose = [
            hull[0], hull[1], hull[2], joints[0], joints[1], joints[2], joints[3],
        ];
        for (k, v) in pose.into_iter().enumerate() {
            d.qpos_mut()[w.qpos[k]] = v;
            d.qvel_mut()[w.dof[k]] = 0.0;
        }
        d.forward()?;
        self.prev_shaping[i] = -ANGLE_SHAPING * hull[2].abs();
        self.refresh();
        Ok(())
    }

    /// Places the package: centre (x, z) m, angle rad, velocity zero; then recomputes the
    /// derived state and the observations. For tests and experiments (call after `reset`).
    pub fn place_package(&mut self, x: f64, z: f64, angle: f64) -> Result<()> {
        let p = self.package.clone();
        let d = self.data_mut();
        for (k, v) in [x, z, angle].into_iter().enumerate() {
            d.qpos_mut()[p.qpos[k]] = v;
            d.qvel_mut()[p.dof[k]] = 0.0;
        }
        d.forward()?;
        self.prev_package_x = x;
        self.refresh();
        Ok(())
    }

    /// Recomputes contact flags, lidar and observations from the current derived state.
    fn refresh(&mut self) {
        self.read_shin_contacts();
        self.write_observations();
    }

    // --- episode ---

    /// Puts this episode's terrain into the model (rebuilding the data on the private copy).
    fn install_terrain(&mut self) -> Result<()> {
        if self.terrain_in_model.as_deref() == Some(&self.terrain[..]) {
            return self.data_mut().reset().map_err(Into::into);
        }
        // the data holds a handle to the model: drop it to write the heightfield
        self.data = None;
        if Arc::get_mut(&mut self.model).is_none() {
            self.model = Arc::new(self.model.try_clone()?);
        }
        let written = match Arc::get_mut(&mut self.model) {
            Some(m) => write_terrain(m, &self.terrain),
            None => Err(EnvError::Config {
                key: "terrain".into(),
                message: "the model copy is shared".into(),
            }),
        };
        // the data always comes back, even when writing failed
        self.data = Some(Data::new(self.model.clone())?);
        written?;
        self.terrain_in_model = Some(self.terrain.clone());
        Ok(())
    }

    fn reset_episode(&mut self, seed: u64) -> Result<()> {
        let n = self.config.n_walkers;
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        // --- terrain ---
        self.terrain = match (&self.terrain_fixed, self.config.terrain) {
            (Some(h), _) => h.clone(),
            (None, TerrainMode::PerEpisode) => {
                terrain::grass(self.config.terrain_length, &mut self.rng)
            }
            (None, TerrainMode::Fixed { seed }) => {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                terrain::grass(self.config.terrain_length, &mut rng)
            }
        };
        self.install_terrain()?;
        // --- initial pose ---
        let drop = start_foot_drop();
        let hull_top = HULL_POLY.iter().map(|p| p.1).fold(f64::MIN, f64::max);
        let mut top = f64::MIN;
        let mut mean_x = 0.0;
        for i in 0..n {
            let x = terrain::vertex_x(WALKER_SPACING * (i + 1));
            let ground =
                terrain::max_height(&self.terrain, x - CLEARANCE_WINDOW, x + CLEARANCE_WINDOW);
            let z = ground + FOOT_CLEARANCE + drop;
            self.start_pose[i] = [x, z, 0.0, 0.0, KNEE_START, 0.0, KNEE_START];
            top = top.max(z + hull_top);
            mean_x += x / n as f64;
        }
        let package_z = top + PACKAGE_LIFT + PACKAGE_H / 2.0;
        let forces: Vec<f64> = (0..n)
            .map(|_| self.rng.random_range(-INIT_FORCE..INIT_FORCE))
            .collect();
        let walkers = self.walkers.clone();
        let package = self.package.clone();
        let poses = self.start_pose.clone();
        let d = self.data_mut();
        for ((w, pose), force) in walkers.iter().zip(&poses).zip(&forces) {
            for (&adr, &v) in w.qpos.iter().zip(pose) {
                d.qpos_mut()[adr] = v;
            }
            d.xfrc_applied_mut()[6 * w.hull_body] = *force;
        }
        for (k, v) in [mean_x, package_z, 0.0].into_iter().enumerate() {
            d.qpos_mut()[package.qpos[k]] = v;
        }
        d.forward()?;
        // --- flags ---
        self.alive.fill(true);
        self.fallen.fill(false);
        self.removed.fill(false);
        self.fell_now.fill(false);
        self.game_over = false;
        self.initial_force = true;
        self.t = 0;
        for (prev, pose) in self.prev_shaping.iter_mut().zip(&poses) {
            *prev = -ANGLE_SHAPING * pose[2].abs();
        }
        self.prev_package_x = mean_x;
        // --- result ---
        self.step.clear(N_TERMS, N_TASK);
        self.step.t = 0;
        self.refresh();
        self.running = true;
        Ok(())
    }

    /// Writes the motor torques of the acting walkers into ctrl, parks the removed ones and
    /// leaves the fallen ones limp.
    fn apply_controls(&mut self) {
        let h = self.model.timestep();
        let gain = self.config.motor_gain;
        let Some(d) = self.data.as_mut() else { return };
        for (i, w) in self.walkers.iter().enumerate() {
            if self.removed[i] {
                for k in 0..7 {
                    d.qpos_mut()[w.qpos[k]] = self.start_pose[i][k] + park_offset(i, k);
                    d.qvel_mut()[w.dof[k]] = 0.0;
                }
                for &a in &w.act {
                    d.ctrl_mut()[a] = 0.0;
                }
            } else if !self.alive[i] {
                for &a in &w.act {
                    d.ctrl_mut()[a] = 0.0;
                }
            } else {
                let actions = &self.actions[ACT_DIM * i..ACT_DIM * (i + 1)];
                for (j, (&a, &speed)) in actions.iter().zip(&SPEEDS).enumerate() {
                    let dof = w.dof[3 + j];
                    let m_jj = d.qm()[self.model.dof_madr()[dof] as usize];
                    let k = motor::feedback_gain(gain, m_jj, h);
                    let tau = motor::motor_torque(a, speed, d.qvel()[dof], k);
                    d.ctrl_mut()[w.act[j]] = tau;
                }
            }
        }
    }

    /// Reads the contacts of the last substep: falls (hull on terrain or on another hull) and
    /// game over (package on terrain).
    fn read_contacts(&mut self) {
        let Some(d) = self.data.as_ref() else { return };
        for (g1, g2) in d.contact_geoms() {
            let (r1, r2) = (self.roles[g1], self.roles[g2]);
            match (r1, r2) {
                (Role::Terrain, Role::Hull(i)) | (Role::Hull(i), Role::Terrain) => {
                    self.fell_now[i] |= self.alive[i];
                }
                (Role::Hull(i), Role::Hull(j)) => {
                    self.fell_now[i] |= self.alive[i];
                    self.fell_now[j] |= self.alive[j];
                }
                (Role::Terrain, Role::Package) | (Role::Package, Role::Terrain) => {
                    self.game_over = true;
                }
                _ => {}
            }
        }
    }

    /// Shin contact flags = the shin has an active contact now.
    fn read_shin_contacts(&mut self) {
        for f in self.shin_contact.iter_mut() {
            *f = [false; 2];
        }
        let Some(d) = self.data.as_ref() else { return };
        for (g1, g2) in d.contact_geoms() {
            for g in [g1, g2] {
                if let Role::Leg(i, part) = self.roles[g] {
                    if part % 2 == 1 {
                        self.shin_contact[i][part / 2] = true;
                    }
                }
            }
        }
    }

    /// Own features of walker `i` (observation entries 0–23) into `out`, shape (24,).
    fn own_features(&self, i: usize, out: &mut [f64]) {
        let d = self.data();
        let (q, v) = (d.qpos(), d.qvel());
        let w = &self.walkers[i];
        let angle = q[w.qpos[2]];
        let omega = v[w.dof[2]];
        // centre-of-mass velocity: origin velocity + ω × r_COM (counter-clockwise ω)
        let com = self.hull_com;
        let r = rot(angle, com);
        let vx = v[w.dof[0]] - omega * r.1;
        let vz = v[w.dof[1]] + omega * r.0;
        out[0] = angle;
        out[1] = OBS_OMEGA * omega;
        out[2] = OBS_VX * vx;
        out[3] = OBS_VZ * vz;
        for side in 0..2 {
            let o = 4 + 5 * side;
            let (hip, knee) = (3 + 2 * side, 4 + 2 * side);
            out[o] = q[w.qpos[hip]];
            out[o + 1] = v[w.dof[hip]] / SPEED_HIP;
            out[o + 2] = q[w.qpos[knee]] + 1.0;
            out[o + 3] = v[w.dof[knee]] / SPEED_KNEE;
            out[o + 4] = if self.shin_contact[i][side] { 1.0 } else { 0.0 };
        }
        for k in 0..LIDAR_RAYS {
            out[14 + k] = self.lidar[i][k].fraction;
        }
    }

    /// Casts the lidar of every acting walker and fills `step.alive` and `step.obs`.
    fn write_observations(&mut self) {
        let n = self.config.n_walkers;
        // --- lidar ---
        if let Some(d) = self.data.as_ref() {
            for i in 0..n {
                if !self.alive[i] {
                    continue;
                }
                let w = &self.walkers[i];
                let b = w.hull_body;
                let x = d.xpos();
                let origin = [x[3 * b], x[3 * b + 1], x[3 * b + 2]];
                lidar::scan(d, origin, b, &w.legs, &self.groups, &mut self.lidar[i]);
            }
        }
        // --- observations ---
        let len = self.package_length();
        let (px, pz, pa) = self.package_pose();
        let mut obs = std::mem::take(&mut self.step.obs);
        obs.clear();
        self.step.alive.clear();
        let mut row = [0.0; OBS_DIM];
        for i in 0..n {
            if !self.alive[i] {
                continue;
            }
            self.own_features(i, &mut row[..OWN_DIM]);
            let (xi, zi) = self.hull_position(i);
            let sp = self.config.position_noise;
            for (slot, j) in [(24, i.wrapping_sub(1)), (26, i + 1)] {
                if j < n && !self.removed[j] {
                    let (xj, zj) = self.hull_position(j);
                    row[slot] = (xj - xi) / len + sp * self.normal();
                    row[slot + 1] = (zj - zi) / len + sp * self.normal();
                } else {
                    row[slot] = 0.0;
                    row[slot + 1] = 0.0;
                }
            }
            row[28] = (px - xi) / len + sp * self.normal();
            row[29] = (pz - zi) / len + sp * self.normal();
            row[30] = pa + self.config.angle_noise * self.normal();
            obs.extend_from_slice(&row);
            self.step.alive.push(i as AgentId);
        }
        self.step.obs = obs;
    }

    fn normal(&mut self) -> f64 {
        self.rng.sample::<f64, _>(StandardNormal)
    }

    /// Removes walker `i` from the scene (parked pose, zero velocity).
    fn park(&mut self, i: usize) {
        let w = self.walkers[i].clone();
        let pose = self.start_pose[i];
        let d = self.data_mut();
        for (k, v) in pose.into_iter().enumerate() {
            d.qpos_mut()[w.qpos[k]] = v + park_offset(i, k);
            d.qvel_mut()[w.dof[k]] = 0.0;
        }
        for &a in &w.act {
            d.ctrl_mut()[a] = 0.0;
        }
    }

    fn step_episode(&mut self, actions: &[f64]) -> Result<()> {
        let n = self.config.n_walkers;
        // --- actions ---
        let mut buf = std::mem::take(&mut self.action_buf);
        buf.clear();
        buf.extend_from_slice(actions);
        let clipped = check_actions(&mut buf, &self.step.alive, ACT_DIM);
        let clipped = match clipped {
            Ok(c) => c,
            Err(e) => {
                self.action_buf = buf;
                return Err(e);
            }
        };
        self.actions.fill(0.0);
        for (k, &id) in self.step.alive.iter().enumerate() {
            let i = id as usize;
            self.actions[ACT_DIM * i..ACT_DIM * (i + 1)]
                .copy_from_slice(&buf[ACT_DIM * k..ACT_DIM * (k + 1)]);
        }
        self.action_buf = buf;
        let mut acted = std::mem::take(&mut self.step.acted);
        acted.clear();
        acted.extend_from_slice(&self.step.alive);
        self.step.clear(N_TERMS, N_TASK);
        self.step.acted = acted;
        self.step.clipped_actions = clipped;
        // --- physics: motor, substep, contacts ---
        self.fell_now.fill(false);
        let before = self.data().warnings();
        let mut blowup = false;
        for _ in 0..self.config.substeps {
            self.apply_controls();
            if let Err(e) = self.data_mut().step(1) {
                self.running = false;
                return Err(e.into());
            }
            if self.data().warnings().blew_up_since(&before) {
                blowup = true;
                break;
            }
            self.read_contacts();
        }
        if self.initial_force {
            self.data_mut().xfrc_applied_mut().fill(0.0);
            self.initial_force = false;
        }
        self.t += 1;
        self.step.t = self.t;
        if blowup {
            self.blowups += 1;
            self.running = false;
            self.step.truncated = true;
            self.step.blowup = true;
            for _ in 0..self.step.acted.len() {
                self.step.agent_terms.extend_from_slice(&[0.0; N_TERMS]);
                self.step.terminated.push(false);
            }
            self.step.finish_rewards(N_TERMS);
            self.write_observations();
            return Ok(());
        }
        // --- falls: leave, park ---
        let mut parked = false;
        for i in 0..n {
            if self.fell_now[i] {
                self.fallen[i] = true;
                self.alive[i] = false;
                if self.config.remove_on_fall {
                    self.removed[i] = true;
                    self.park(i);
                    parked = true;
                }
            }
        }
        if parked {
            self.data_mut().forward()?;
        }
        self.read_shin_contacts();
        // --- rewards ---
        let c = &self.config;
        let (pkg_x, _, _) = self.package_pose();
        let moved = pkg_x - self.prev_package_x;
        let forward = c.forward_reward * FORWARD_SHAPING * moved;
        self.prev_package_x = pkg_x;
        let n_fell = self.fell_now.iter().filter(|&&f| f).count();
        self.step.task[TASK_PACKAGE_DISTANCE] = moved;
        self.step.task[TASK_FALLS] = n_fell as f64;
        self.step.task[TASK_PACKAGE_DROPPED] = f64::from(u8::from(self.game_over));
        let any_fell = n_fell > 0;
        let failed = self.game_over || pkg_x < 0.0 || (c.terminate_on_fall && any_fell);
        let success = pkg_x > (c.terrain_length as f64 - SUCCESS_MARGIN as f64) * TERRAIN_STEP;
        let ended = failed || success;
        for k in 0..self.step.acted.len() {
            let i = self.step.acted[k] as usize;
            let w = &self.walkers[i];
            let angle = self.data().qpos()[w.qpos[2]];
            let shaping = -ANGLE_SHAPING * angle.abs();
            let angle_term = shaping - self.prev_shaping[i];
            self.prev_shaping[i] = shaping;
            let (mut fall, mut terminate) = (0.0, 0.0);
            if self.fell_now[i] {
                fall = c.fall_reward;
                if !c.terminate_on_fall {
                    terminate += c.terminate_reward;
                }
            }
            if failed {
                terminate += c.terminate_reward;
            }
            self.step
                .agent_terms
                .extend_from_slice(&[forward, angle_term, fall, terminate]);
            self.step.terminated.push(self.fell_now[i] || ended);
        }
        if c.shared_reward && !self.step.acted.is_empty() {
            let m = self.step.acted.len();
            let mut mean = [0.0; N_TERMS];
            for row in self.step.agent_terms.chunks(N_TERMS) {
                for (t, v) in row.iter().enumerate() {
                    mean[t] += v / m as f64;
                }
            }
            for row in self.step.agent_terms.chunks_mut(N_TERMS) {
                row.copy_from_slice(&mean);
            }
        }
        self.step.finish_rewards(N_TERMS);
        // --- who leaves, end of episode ---
        if ended {
            self.alive.fill(false);
        }
        for k in 0..self.step.acted.len() {
            if self.step.terminated[k] {
                self.step.left.push(self.step.acted[k]);
            }
        }
        if !self.alive.iter().any(|&a| a) {
            self.running = false;
        } else if self.t >= self.config.max_cycles {
            self.step.truncated = true;
            self.running = false;
        }
        self.write_observations();
        Ok(())
    }
}

/// Offset of the parked pose of walker `i` from its start pose, entry `k` (x only: parked at
/// x = −50 − 10i m).
fn park_offset(i: usize, k: usize) -> f64 {
    if k == 0 {
        -50.0 - 10.0 * i as f64 - terrain::vertex_x(WALKER_SPACING * (i + 1))
    } else {
        0.0
    }
}

impl MultiAgentEnv for MultiWalker {
    fn view(&self) -> Option<crate::envs::View<'_>> {
        let data = self.data.as_ref()?;
        // the camera follows the package the walkers carry; edges attach to the hulls
        let root = self
            .model
            .id(crate::mujoco::ObjType::Body, constants::PACKAGE)
            .unwrap_or(0);
        let agent_bodies = self
            .step
            .alive
            .iter()
            .filter_map(|&id| self.walkers.get(id as usize).map(|w| vec![w.hull_body]))
            .collect();
        Some(crate::envs::View::Mujoco(crate::envs::MujocoView {
            data,
            root,
            agent_bodies,
        }))
    }

    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64) -> Result<&Step> {
        self.running = false;
        self.reset_episode(seed)?;
        Ok(&self.step)
    }

    fn step(&mut self, actions: &[f64]) -> Result<&Step> {
        if !self.running {
            return Err(EnvError::NotRunning);
        }
        self.step_episode(actions)?;
        Ok(&self.step)
    }

    fn last(&self) -> &Step {
        &self.step
    }

    fn neighbours(&self) -> Vec<(AgentId, AgentId)> {
        (0..self.config.n_walkers.saturating_sub(1))
            .filter(|&i| self.alive[i] && self.alive[i + 1])
            .map(|i| (i as AgentId, (i + 1) as AgentId))
            .collect()
    }

    /// Own features (observation entries 0–23) of every walker (zeros for walkers not
    /// acting), then package x, z (m) and angle (rad); shape (24n + 3,).
    fn state(&self) -> Vec<f64> {
        let n = self.config.n_walkers;
        let mut out = vec![0.0; OWN_DIM * n + 3];
        for i in 0..n {
            if self.alive[i] {
                self.own_features(i, &mut out[OWN_DIM * i..OWN_DIM * (i + 1)]);
            }
        }
        let (x, z, a) = self.package_pose();
        out[OWN_DIM * n..].copy_from_slice(&[x, z, a]);
        out
    }

    /// qpos, qvel, act, qacc_warmstart, time, ctrl, xfrc_applied, terrain heights, the flags
    /// (alive, fallen, removed, shin contacts, game over), t, the shaping memory and the RNG
    /// word position, little-endian.
    fn state_bytes(&self) -> Vec<u8> {
        let d = self.data();
        let mut out = Vec::new();
        for a in [d.qpos(), d.qvel(), d.act(), d.qacc_warmstart()] {
            push_f64s(&mut out, a);
        }
        push_f64s(&mut out, &[d.time()]);
        push_f64s(&mut out, d.ctrl());
        push_f64s(&mut out, d.xfrc_applied());
        push_f64s(&mut out, &self.terrain);
        for i in 0..self.config.n_walkers {
            out.push(self.alive[i] as u8);
            out.push(self.fallen[i] as u8);
            out.push(self.removed[i] as u8);
            out.push(self.shin_contact[i][0] as u8);
            out.push(self.shin_contact[i][1] as u8);
        }
        out.push(self.game_over as u8);
        out.push(self.running as u8);
        out.extend_from_slice(&(self.t as u64).to_le_bytes());
        push_f64s(&mut out, &self.prev_shaping);
        push_f64s(&mut out, &[self.prev_package_x]);
        out.extend_from_slice(&self.rng.get_word_pos().to_le_bytes());
        out
    }
}

/// Env steps per second of the default Multi-Walker with uniform random actions on one
/// thread, over `steps` steps (resetting with seeds `seed`, `seed + 1`, … when an episode
/// ends), for `smal bench envs`.
pub fn bench_steps_per_sec(steps: usize, seed: u64) -> f64 {
    let Ok(mut env) = MultiWalker::new(MultiWalkerConfig::default()) else {
        return 0.0;
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    let mut episode = seed;
    if env.reset(episode).is_err() {
        return 0.0;
    }
    let mut actions = Vec::with_capacity(ACT_DIM * env.spec.max_agents);
    let start = Instant::now();
    for _ in 0..steps {
        let alive = env.last().alive.len();
        actions.clear();
        actions.extend((0..ACT_DIM * alive).map(|_| rng.random_range(-1.0..1.0)));
        let done = match env.step(&actions) {
            Ok(s) => s.done(),
            Err(_) => true,
        };
        if done {
            episode += 1;
            if env.reset(episode).is_err() {
                return 0.0;
            }
        }
    }
    steps as f64 / start.elapsed().as_secs_f64().max(1e-12)
}

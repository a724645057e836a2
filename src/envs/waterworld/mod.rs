//! Waterworld in pure Rust: PettingZoo `waterworld_v4` semantics with its bugs fixed, per
//! `../shared/spec/environments.md` section 1.2.
//!
//! Pursuers (the agents, radius r) move in the unit square `[0, 1]²` among food (radius 2r),
//! poison (radius 0.75r) and circular obstacles (radius R_o). There is no physics engine: each
//! env step adds the clipped action to the pursuers' velocities, then moves every object along
//! straight lines for `substeps` parts of `dt = 1/fps`, reflecting off walls and obstacles at
//! the exact time of impact ([`physics`]). After every substep, food overlapped by at least
//! `n_coop` pursuers is captured and poison touched by a pursuer is hit; both respawn. Each
//! pursuer then reads K world-frame range sensors ([`sensors`]).
//!
//! Spawns are drawn by rejection sampling; if 100 000 draws in a row land inside obstacles,
//! `reset` or `step` returns [`EnvError::Config`] naming `obstacle_radius` (the obstacles leave
//! no room), and the env must be reset.
//!
//! Not here: rendering, the MADRL variant (described in the spec only), any learning code.
//!
//! Observation of pursuer i, shape (8K + 2,) = (242,) with speed features (5K + 2 without):
//! blocks of K `[obstacle_dist, wall_dist, food_dist, food_speed, poison_dist, poison_speed,
//! pursuer_dist, pursuer_speed]` (without speed features `[obstacle_dist, wall_dist,
//! food_dist, poison_dist, pursuer_dist]`), then `E_i ≥ 1` and `P_i ≥ 1` as 0/1 (a food item
//! overlaps it at the end of the step; it hit poison in the step). Values lie in [−√2, √2].
//!
//! Actions: shape (2,) per pursuer in [−1, 1] (an acceleration direction and size).
//!
//! Reward terms (in this order): `food`, `encounter`, `poison`, `thrust`. With
//! `x_i = (food_reward·F_i, encounter_reward·E_i, poison_reward·P_i, thrust_penalty·‖a_i‖)`
//! each term of agent i is `lr·x_ik + (1 − lr)·mean_j x_jk` (mean over the pursuers that acted),
//! so the terms sum to `r_i = lr·(b_i + p_i) + (1 − lr)·mean_j(b_j + p_j)` of the spec.
//!
//! Task metrics (in this order, both summed over the episode): `captures`, food items captured
//! (one per item caught, however many pursuers took part), and `poison_hits`, poison contacts
//! (one per pursuer and item), so `reward/poison = poison_reward · poison_hits` and, with
//! `n_coop = 1` and one pursuer, `reward/food = food_reward · captures`.

pub mod config;
pub mod physics;
pub mod sensors;

pub use config::{ScheduleEntry, WaterworldConfig};

use crate::envs::Step;
use crate::envs::{
    check_actions, push_f64s, AgentId, EnvError, EnvSpec, MultiAgentEnv, Result, TaskMetric,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sensors::{Channel, Rays};

/// The names of the reward terms, in [`Step::terms`] order.
pub const REWARD_TERMS: [&str; 4] = ["food", "encounter", "poison", "thrust"];

/// Index of `captures` (food items captured in the step, count) in [`Step::task`].
pub const TASK_CAPTURES: usize = 0;
/// Index of `poison_hits` (pursuer × poison contacts in the step, count) in [`Step::task`].
pub const TASK_POISON_HITS: usize = 1;
/// Number of task metrics.
const N_TASK: usize = 2;

/// The task metrics, in [`Step::task`] order: `captures` and `poison_hits`, counts summed over
/// the episode.
pub fn task_metrics() -> Vec<TaskMetric> {
    vec![
        TaskMetric::sum("captures", "count"),
        TaskMetric::sum("poison_hits", "count"),
    ]
}

/// Action size per pursuer (an acceleration in x and y).
pub const ACT_DIM: usize = 2;

/// Rejection-sampling attempts per spawn before the free space is declared empty.
const SPAWN_ATTEMPTS: usize = 100_000;

/// The kinds of objects in the arena, for the scene accessors.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ObjectKind {
    /// the agents, radius r, in alive (id) order
    Pursuer,
    /// food ("evaders"), radius 2r
    Food,
    /// poison, radius 0.75r
    Poison,
    /// static circular obstacles, radius R_o (no velocities)
    Obstacle,
}

/// Counters of the last step and of the episode, beyond what [`Step`] carries.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct WaterworldMetrics {
    /// objects that had more than [`physics::MANY_EVENTS`] reflections in one substep, last step
    pub many_reflections: usize,
    /// the same, summed over the episode
    pub many_reflections_total: usize,
    /// food items captured in the last step
    pub captures: usize,
    /// poison hits (pursuer × item) in the last step
    pub poison_hits: usize,
}

/// The Waterworld env (spec 1.2). See the module docs for the spaces and rewards.
#[derive(Clone, Debug)]
pub struct Waterworld {
    cfg: WaterworldConfig,
    spec: EnvSpec,
    rng: ChaCha8Rng,
    running: bool,
    /// env steps taken in this episode
    t: usize,
    /// the next unused pursuer id
    next_id: AgentId,
    /// the next schedule entry to apply
    sched: usize,
    /// alive pursuer ids, in id order, shape (n_alive,)
    ids: Vec<AgentId>,
    /// pursuer centres, units, shape (n_alive,)
    p_pos: Vec<[f64; 2]>,
    /// pursuer velocities, units/s, shape (n_alive,)
    p_vel: Vec<[f64; 2]>,
    /// food centres, units, shape (n_evaders,)
    f_pos: Vec<[f64; 2]>,
    /// food velocities, units/s, shape (n_evaders,)
    f_vel: Vec<[f64; 2]>,
    /// poison centres, units, shape (n_poisons,)
    q_pos: Vec<[f64; 2]>,
    /// poison velocities, units/s, shape (n_poisons,)
    q_vel: Vec<[f64; 2]>,
    /// obstacle centres, units, shape (n_obstacles,)
    o_pos: Vec<[f64; 2]>,
    /// F_i: food captured by each alive pursuer in the step, shape (n_alive,)
    n_food: Vec<u32>,
    /// E_i: food overlapping each alive pursuer at the end of the step, shape (n_alive,)
    n_enc: Vec<u32>,
    /// P_i: poison hit by each alive pursuer in the step, shape (n_alive,)
    n_poison: Vec<u32>,
    /// ‖a_i‖ after scaling and the disc clip, units/s, shape (n_alive,)
    thrust: Vec<f64>,
    /// per-pursuer overlap marks of one item, shape (n_alive,)
    touching: Vec<bool>,
    /// the checked and clipped actions of the step, shape (n_alive·2,)
    actions: Vec<f64>,
    /// a scratch channel, shape (K,)
    scratch: Vec<f64>,
    rays: Rays,
    metrics: WaterworldMetrics,
    step: Step,
}

impl Waterworld {
    /// Builds the env from a validated config; call [`MultiAgentEnv::reset`] before stepping.
    pub fn new(config: WaterworldConfig) -> Result<Self> {
        config.validate()?;
        let max_agents = config.max_agents();
        let k = config.n_sensors;
        let spec = EnvSpec {
            name: "waterworld".to_string(),
            obs_dim: config.obs_dim(),
            act_dim: ACT_DIM,
            max_agents,
            dt: 1.0 / config.fps,
            max_steps: config.max_cycles,
            reward_terms: REWARD_TERMS.iter().map(|s| s.to_string()).collect(),
            task_metrics: task_metrics(),
            state_dim: 4 * max_agents
                + 4 * (config.n_evaders + config.n_poisons)
                + 2 * config.n_obstacles,
            // a schedule makes pursuers leave and join
            fixed_agents: config.schedule.is_empty(),
        };
        let cap = max_agents;
        let step = Step {
            acted: Vec::with_capacity(cap),
            reward: Vec::with_capacity(cap),
            terminated: Vec::with_capacity(cap),
            agent_terms: Vec::with_capacity(cap * REWARD_TERMS.len()),
            terms: vec![0.0; REWARD_TERMS.len()],
            task: vec![0.0; N_TASK],
            alive: Vec::with_capacity(cap),
            obs: Vec::with_capacity(cap * spec.obs_dim),
            left: Vec::with_capacity(cap),
            joined: Vec::with_capacity(cap),
            ..Step::default()
        };
        Ok(Self {
            rays: Rays::new(k, config.sensor_range),
            spec,
            rng: ChaCha8Rng::seed_from_u64(0),
            running: false,
            t: 0,
            next_id: 0,
            sched: 0,
            ids: Vec::with_capacity(cap),
            p_pos: Vec::with_capacity(cap),
            p_vel: Vec::with_capacity(cap),
            f_pos: Vec::with_capacity(config.n_evaders),
            f_vel: Vec::with_capacity(config.n_evaders),
            q_pos: Vec::with_capacity(config.n_poisons),
            q_vel: Vec::with_capacity(config.n_poisons),
            o_pos: Vec::with_capacity(config.n_obstacles),
            n_food: Vec::with_capacity(cap),
            n_enc: Vec::with_capacity(cap),
            n_poison: Vec::with_capacity(cap),
            thrust: Vec::with_capacity(cap),
            touching: Vec::with_capacity(cap),
            actions: Vec::with_capacity(cap * ACT_DIM),
            scratch: vec![0.0; k],
            metrics: WaterworldMetrics::default(),
            step,
            cfg: config,
        })
    }

    /// The config the env was built with.
    pub fn config(&self) -> &WaterworldConfig {
        &self.cfg
    }

    /// Counters of the last step and the episode.
    pub fn metrics(&self) -> &WaterworldMetrics {
        &self.metrics
    }

    /// The radius of one kind of object, units.
    pub fn radius_of(&self, kind: ObjectKind) -> f64 {
        match kind {
            ObjectKind::Pursuer => self.cfg.radius,
            ObjectKind::Food => self.cfg.food_radius(),
            ObjectKind::Poison => self.cfg.poison_radius(),
            ObjectKind::Obstacle => self.cfg.obstacle_radius,
        }
    }

    /// Centres of one kind of object, units, shape (n,); pursuers in alive (id) order.
    pub fn positions(&self, kind: ObjectKind) -> &[[f64; 2]] {
        match kind {
            ObjectKind::Pursuer => &self.p_pos,
            ObjectKind::Food => &self.f_pos,
            ObjectKind::Poison => &self.q_pos,
            ObjectKind::Obstacle => &self.o_pos,
        }
    }

    /// Velocities of one kind of object, units/s, shape (n,); empty for obstacles.
    pub fn velocities(&self, kind: ObjectKind) -> &[[f64; 2]] {
        match kind {
            ObjectKind::Pursuer => &self.p_vel,
            ObjectKind::Food => &self.f_vel,
            ObjectKind::Poison => &self.q_vel,
            ObjectKind::Obstacle => &[],
        }
    }

    /// For tests and experiments: puts the alive pursuer `id` at `pos` (units) with velocity
    /// `vel` (units/s). Observations are not recomputed (see [`Self::refresh_obs`]).
    ///
    /// # Panics
    /// If `id` is not alive.
    pub fn place_pursuer(&mut self, id: AgentId, pos: [f64; 2], vel: [f64; 2]) {
        let k = self
            .ids
            .iter()
            .position(|&x| x == id)
            .unwrap_or_else(|| panic!("pursuer {id} is not alive (alive: {:?})", self.ids));
        self.p_pos[k] = pos;
        self.p_vel[k] = vel;
    }

    /// For tests and experiments: puts food item `i` at `pos` (units) with velocity `vel`
    /// (units/s). Panics if `i ≥ n_evaders`.
    pub fn place_food(&mut self, i: usize, pos: [f64; 2], vel: [f64; 2]) {
        self.f_pos[i] = pos;
        self.f_vel[i] = vel;
    }

    /// For tests and experiments: puts poison item `i` at `pos` (units) with velocity `vel`
    /// (units/s). Panics if `i ≥ n_poisons`.
    pub fn place_poison(&mut self, i: usize, pos: [f64; 2], vel: [f64; 2]) {
        self.q_pos[i] = pos;
        self.q_vel[i] = vel;
    }

    /// For tests and experiments: moves obstacle `i` to `pos` (units). Panics if
    /// `i ≥ n_obstacles`.
    pub fn place_obstacle(&mut self, i: usize, pos: [f64; 2]) {
        self.o_pos[i] = pos;
    }

    /// For tests and experiments: moves every food and poison item to `pos` (units) at rest,
    /// out of the way of a scripted scene (e.g. a corner far from the pursuers).
    pub fn park_items(&mut self, pos: [f64; 2]) {
        for (p, v) in self.f_pos.iter_mut().zip(&mut self.f_vel) {
            *p = pos;
            *v = [0.0, 0.0];
        }
        for (p, v) in self.q_pos.iter_mut().zip(&mut self.q_vel) {
            *p = pos;
            *v = [0.0, 0.0];
        }
    }

    /// For tests and experiments: recomputes the observations of the current scene into
    /// [`Step::obs`] (the E/P flags keep the last step's values) and returns the step.
    pub fn refresh_obs(&mut self) -> &Step {
        self.observe();
        &self.step
    }

    /// Draws a centre uniformly in `[ρ, 1 − ρ]²`, rejected while within R_o + ρ of an obstacle.
    fn spawn_pos(&mut self, rho: f64) -> Result<[f64; 2]> {
        let reach = self.cfg.obstacle_radius + rho;
        let reach2 = reach * reach;
        let span = 1.0 - 2.0 * rho;
        for _ in 0..SPAWN_ATTEMPTS {
            let x = rho + span * self.rng.random::<f64>();
            let y = rho + span * self.rng.random::<f64>();
            let free = self.o_pos.iter().all(|o| {
                let dx = x - o[0];
                let dy = y - o[1];
                dx * dx + dy * dy > reach2
            });
            if free {
                return Ok([x, y]);
            }
        }
        Err(EnvError::Config {
            key: "obstacle_radius".to_string(),
            message: format!(
                "no free space to spawn an object of radius {rho} after {SPAWN_ATTEMPTS} tries"
            ),
        })
    }

    /// A velocity with components U(−speed, speed), units/s.
    fn spawn_vel(&mut self, speed: f64) -> [f64; 2] {
        let vx = speed * (2.0 * self.rng.random::<f64>() - 1.0);
        let vy = speed * (2.0 * self.rng.random::<f64>() - 1.0);
        [vx, vy]
    }

    /// Adds a pursuer with the next unused id, spawned as at reset (velocity 0).
    fn add_pursuer(&mut self) -> Result<AgentId> {
        let pos = self.spawn_pos(self.cfg.radius)?;
        let id = self.next_id;
        self.next_id += 1;
        self.ids.push(id);
        self.p_pos.push(pos);
        self.p_vel.push([0.0, 0.0]);
        self.n_food.push(0);
        self.n_enc.push(0);
        self.n_poison.push(0);
        self.thrust.push(0.0);
        self.touching.push(false);
        Ok(id)
    }

    /// Removes the pursuer with the highest id and returns its id.
    fn remove_pursuer(&mut self) -> Option<AgentId> {
        let id = self.ids.pop()?;
        self.p_pos.pop();
        self.p_vel.pop();
        self.n_food.pop();
        self.n_enc.pop();
        self.n_poison.pop();
        self.thrust.pop();
        self.touching.pop();
        Some(id)
    }

    /// Moves everything for one substep of `h` seconds; counts objects with many reflections.
    fn move_all(&mut self, h: f64) {
        let ro = self.cfg.obstacle_radius;
        let mut many = 0;
        let groups = [
            (&mut self.p_pos, &mut self.p_vel, self.cfg.radius),
            (&mut self.f_pos, &mut self.f_vel, 2.0 * self.cfg.radius),
            (&mut self.q_pos, &mut self.q_vel, 0.75 * self.cfg.radius),
        ];
        for (pos, vel, rho) in groups {
            for (p, v) in pos.iter_mut().zip(vel.iter_mut()) {
                if physics::advance(p, v, rho, h, &self.o_pos, ro) > physics::MANY_EVENTS {
                    many += 1;
                }
            }
        }
        self.metrics.many_reflections += many;
    }

    /// Capture and poison rules at the end of a substep; `last` also counts encounters E_i.
    fn contacts(&mut self, last: bool) -> Result<()> {
        let r = self.cfg.radius;
        let food_reach2 = (r + self.cfg.food_radius()).powi(2);
        let poison_reach2 = (r + self.cfg.poison_radius()).powi(2);
        // food: capture with ≥ n_coop overlapping pursuers, each paid once for the item
        for j in 0..self.f_pos.len() {
            let c = self.f_pos[j];
            let mut count = 0;
            for (t, p) in self.touching.iter_mut().zip(&self.p_pos) {
                let (dx, dy) = (p[0] - c[0], p[1] - c[1]);
                *t = dx * dx + dy * dy < food_reach2;
                count += usize::from(*t);
            }
            if count == 0 {
                continue;
            }
            let captured = count >= self.cfg.n_coop;
            for (i, &t) in self.touching.iter().enumerate() {
                if t {
                    if last {
                        self.n_enc[i] += 1;
                    }
                    if captured {
                        self.n_food[i] += 1;
                    }
                }
            }
            if captured {
                self.metrics.captures += 1;
                self.f_pos[j] = self.spawn_pos(self.cfg.food_radius())?;
                self.f_vel[j] = self.spawn_vel(self.cfg.evader_speed);
            }
        }
        // poison: every overlapping pursuer is hit once for the item, which respawns
        for j in 0..self.q_pos.len() {
            let c = self.q_pos[j];
            let mut hit = false;
            for (i, p) in self.p_pos.iter().enumerate() {
                let (dx, dy) = (p[0] - c[0], p[1] - c[1]);
                if dx * dx + dy * dy < poison_reach2 {
                    self.n_poison[i] += 1;
                    self.metrics.poison_hits += 1;
                    hit = true;
                }
            }
            if hit {
                self.q_pos[j] = self.spawn_pos(self.cfg.poison_radius())?;
                self.q_vel[j] = self.spawn_vel(self.cfg.poison_speed);
            }
        }
        Ok(())
    }

    /// Fills `step.alive` and `step.obs` from the current scene.
    fn observe(&mut self) {
        let od = self.spec.obs_dim;
        let k = self.cfg.n_sensors;
        let n = self.ids.len();
        self.step.alive.clear();
        self.step.alive.extend_from_slice(&self.ids);
        self.step.obs.clear();
        self.step.obs.resize(n * od, 0.0);
        let v_max = self.cfg.pursuer_speed;
        let obstacles = Channel {
            pos: &self.o_pos,
            vel: None,
            radius: self.cfg.obstacle_radius,
            inv_speed_scale: 1.0 / v_max,
            skip: None,
        };
        let food = Channel {
            pos: &self.f_pos,
            vel: Some(&self.f_vel),
            radius: self.cfg.food_radius(),
            inv_speed_scale: 1.0 / (self.cfg.evader_speed + v_max),
            skip: None,
        };
        let poison = Channel {
            pos: &self.q_pos,
            vel: Some(&self.q_vel),
            radius: self.cfg.poison_radius(),
            inv_speed_scale: 1.0 / (self.cfg.poison_speed + v_max),
            skip: None,
        };
        let scratch = &mut self.scratch;
        for (i, row) in self.step.obs.chunks_exact_mut(od).enumerate() {
            let p = self.p_pos[i];
            let v = self.p_vel[i];
            let pursuers = Channel {
                pos: &self.p_pos,
                vel: Some(&self.p_vel),
                radius: self.cfg.radius,
                inv_speed_scale: 1.0 / (2.0 * v_max),
                skip: Some(i),
            };
            let (blocks, flags) = row.split_at_mut(od - 2);
            let mut b = blocks.chunks_exact_mut(k);
            let mut next = || b.next().expect("obs blocks");
            let obst = next();
            sensors::sense(&self.rays, p, v, &obstacles, obst, scratch);
            sensors::walls(&self.rays, p, next());
            if self.cfg.speed_features {
                let (d, s) = (next(), next());
                sensors::sense(&self.rays, p, v, &food, d, s);
                let (d, s) = (next(), next());
                sensors::sense(&self.rays, p, v, &poison, d, s);
                let (d, s) = (next(), next());
                sensors::sense(&self.rays, p, v, &pursuers, d, s);
            } else {
                sensors::sense(&self.rays, p, v, &food, next(), scratch);
                sensors::sense(&self.rays, p, v, &poison, next(), scratch);
                sensors::sense(&self.rays, p, v, &pursuers, next(), scratch);
            }
            flags[0] = if self.n_enc[i] >= 1 { 1.0 } else { 0.0 };
            flags[1] = if self.n_poison[i] >= 1 { 1.0 } else { 0.0 };
        }
    }
}

impl MultiAgentEnv for Waterworld {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64) -> Result<&Step> {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.running = false;
        self.t = 0;
        self.next_id = 0;
        self.sched = 0;
        self.metrics = WaterworldMetrics::default();
        while self.remove_pursuer().is_some() {}
        // obstacles first, then pursuers, food, poison
        self.o_pos.clear();
        match &self.cfg.obstacle_coord {
            Some(coords) => self.o_pos.extend_from_slice(coords),
            None => {
                let ro = self.cfg.obstacle_radius;
                for _ in 0..self.cfg.n_obstacles {
                    let x = ro + (1.0 - 2.0 * ro) * self.rng.random::<f64>();
                    let y = ro + (1.0 - 2.0 * ro) * self.rng.random::<f64>();
                    self.o_pos.push([x, y]);
                }
            }
        }
        for _ in 0..self.cfg.n_pursuers {
            self.add_pursuer()?;
        }
        self.f_pos.clear();
        self.f_vel.clear();
        for _ in 0..self.cfg.n_evaders {
            let p = self.spawn_pos(self.cfg.food_radius())?;
            let v = self.spawn_vel(self.cfg.evader_speed);
            self.f_pos.push(p);
            self.f_vel.push(v);
        }
        self.q_pos.clear();
        self.q_vel.clear();
        for _ in 0..self.cfg.n_poisons {
            let p = self.spawn_pos(self.cfg.poison_radius())?;
            let v = self.spawn_vel(self.cfg.poison_speed);
            self.q_pos.push(p);
            self.q_vel.push(v);
        }
        self.step.clear(REWARD_TERMS.len(), N_TASK);
        self.step.t = 0;
        self.observe();
        self.running = true;
        Ok(&self.step)
    }

    fn step(&mut self, actions: &[f64]) -> Result<&Step> {
        if !self.running {
            return Err(EnvError::NotRunning);
        }
        // --- check the actions before touching any state ---
        self.actions.clear();
        self.actions.extend_from_slice(actions);
        let clipped = check_actions(&mut self.actions, &self.ids, ACT_DIM)?;
        let n_terms = REWARD_TERMS.len();
        self.step.clear(n_terms, N_TASK);
        self.step.clipped_actions = clipped;
        self.step.acted.extend_from_slice(&self.ids);
        self.metrics.many_reflections = 0;
        self.metrics.captures = 0;
        self.metrics.poison_hits = 0;

        // --- velocity increment: a disc of radius max_accel, then the per-axis speed box ---
        let max_accel = self.cfg.pursuer_max_accel;
        let v_max = self.cfg.pursuer_speed;
        for (i, a) in self.actions.chunks_exact(ACT_DIM).enumerate() {
            let mut ax = max_accel * a[0];
            let mut ay = max_accel * a[1];
            let mut norm = (ax * ax + ay * ay).sqrt();
            if norm > max_accel {
                let s = max_accel / norm;
                ax *= s;
                ay *= s;
                norm = max_accel;
            }
            self.thrust[i] = norm;
            let v = &mut self.p_vel[i];
            v[0] = (v[0] + ax).clamp(-v_max, v_max);
            v[1] = (v[1] + ay).clamp(-v_max, v_max);
        }
        self.n_food.fill(0);
        self.n_enc.fill(0);
        self.n_poison.fill(0);

        // --- substeps: motion with reflections, then capture and poison ---
        let substeps = self.cfg.substeps;
        let h = self.spec.dt / substeps as f64;
        for s in 0..substeps {
            self.move_all(h);
            self.contacts(s + 1 == substeps)?;
        }
        self.metrics.many_reflections_total += self.metrics.many_reflections;
        self.step.task[TASK_CAPTURES] = self.metrics.captures as f64;
        self.step.task[TASK_POISON_HITS] = self.metrics.poison_hits as f64;

        // --- rewards: local terms, mixed with the mean by local_ratio ---
        let n = self.ids.len();
        let lr = self.cfg.local_ratio;
        let raw =
            |i: usize, cfg: &WaterworldConfig, f: &[u32], e: &[u32], p: &[u32], th: &[f64]| {
                [
                    cfg.food_reward * f64::from(f[i]),
                    cfg.encounter_reward * f64::from(e[i]),
                    cfg.poison_reward * f64::from(p[i]),
                    cfg.thrust_penalty * th[i],
                ]
            };
        let mut mean = [0.0; 4];
        if lr < 1.0 {
            for i in 0..n {
                let x = raw(
                    i,
                    &self.cfg,
                    &self.n_food,
                    &self.n_enc,
                    &self.n_poison,
                    &self.thrust,
                );
                for (m, v) in mean.iter_mut().zip(x) {
                    *m += v;
                }
            }
            for m in &mut mean {
                *m /= n as f64;
            }
        }
        for i in 0..n {
            let x = raw(
                i,
                &self.cfg,
                &self.n_food,
                &self.n_enc,
                &self.n_poison,
                &self.thrust,
            );
            for (v, m) in x.into_iter().zip(mean) {
                let term = if lr < 1.0 { lr * v + (1.0 - lr) * m } else { v };
                self.step.agent_terms.push(term);
            }
        }
        self.step.finish_rewards(n_terms);
        self.step.terminated.resize(n, false);
        self.t += 1;
        self.step.t = self.t;

        // --- schedule: remove the highest ids, or add the next unused ids ---
        if let Some(entry) = self.cfg.schedule.get(self.sched) {
            if entry.after_step == self.t {
                let target = entry.n_pursuers;
                self.sched += 1;
                while self.ids.len() > target {
                    let id = self.remove_pursuer().expect("a pursuer to remove");
                    self.step.terminated[self.ids.len()] = true;
                    self.step.left.push(id);
                }
                self.step.left.reverse();
                while self.ids.len() < target {
                    let id = self.add_pursuer()?;
                    self.step.joined.push(id);
                }
            }
        }

        // --- truncation and observations ---
        if self.t >= self.cfg.max_cycles {
            self.step.truncated = true;
            self.running = false;
        }
        self.observe();
        Ok(&self.step)
    }

    fn last(&self) -> &Step {
        &self.step
    }

    /// Pairs of alive pursuers (ids, i < j) whose centres are at most 2·sensor_range apart, so
    /// that their sensor discs overlap.
    fn neighbours(&self) -> Vec<(AgentId, AgentId)> {
        let lim = 2.0 * self.cfg.sensor_range;
        let lim2 = lim * lim;
        let mut out = Vec::new();
        for i in 0..self.ids.len() {
            for j in i + 1..self.ids.len() {
                let (a, b) = (self.p_pos[i], self.p_pos[j]);
                let d2 = (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
                if d2 <= lim2 {
                    out.push((self.ids[i], self.ids[j]));
                }
            }
        }
        out
    }

    /// The centralised state, shape (state_dim,) with
    /// state_dim = 4·max_agents + 4·n_evaders + 4·n_poisons + 2·n_obstacles: for each pursuer id 0..max_agents `[x, y, vx, vy]` (zeros for ids not
    /// alive), then each food item `[x, y, vx, vy]`, each poison item `[x, y, vx, vy]`, each
    /// obstacle `[x, y]`; units and units/s.
    /// The pursuers' centres in the unit square, in the order of the alive ids.
    fn positions(&self) -> Vec<[f64; 2]> {
        self.p_pos.clone()
    }

    /// The unit square with every pursuer (by id), food item, poison item and obstacle.
    fn view(&self) -> Option<crate::envs::View<'_>> {
        let mut discs = Vec::new();
        for (k, &id) in self.ids.iter().enumerate() {
            discs.push(crate::envs::Disc {
                kind: "pursuer",
                index: id as usize,
                centre: self.p_pos[k],
                radius: self.radius_of(ObjectKind::Pursuer),
            });
        }
        for (kind, label) in [
            (ObjectKind::Food, "food"),
            (ObjectKind::Poison, "poison"),
            (ObjectKind::Obstacle, "obstacle"),
        ] {
            let radius = self.radius_of(kind);
            for (i, &centre) in self.positions(kind).iter().enumerate() {
                discs.push(crate::envs::Disc {
                    kind: label,
                    index: i,
                    centre,
                    radius,
                });
            }
        }
        Some(crate::envs::View::Plane(crate::envs::PlaneView {
            size: 1.0,
            discs,
        }))
    }

    fn state(&self) -> Vec<f64> {
        let mut s = vec![0.0; self.spec.state_dim];
        for (k, &id) in self.ids.iter().enumerate() {
            let o = 4 * id as usize;
            s[o..o + 2].copy_from_slice(&self.p_pos[k]);
            s[o + 2..o + 4].copy_from_slice(&self.p_vel[k]);
        }
        let mut o = 4 * self.spec.max_agents;
        for (p, v) in self
            .f_pos
            .iter()
            .zip(&self.f_vel)
            .chain(self.q_pos.iter().zip(&self.q_vel))
        {
            s[o..o + 2].copy_from_slice(p);
            s[o + 2..o + 4].copy_from_slice(v);
            o += 4;
        }
        for p in &self.o_pos {
            s[o..o + 2].copy_from_slice(p);
            o += 2;
        }
        s
    }

    /// Little-endian bytes of: t, next id, schedule position, running flag (u64 each); the
    /// alive ids (u32 each, preceded by their count); pursuer, food, poison positions and
    /// velocities and obstacle positions (f64); E_i, P_i, F_i (u32 each); then the RNG seed
    /// (32 bytes), stream (u64) and word position (u128).
    fn state_bytes(&self) -> Vec<u8> {
        let mut out = Vec::new();
        for v in [
            self.t as u64,
            u64::from(self.next_id),
            self.sched as u64,
            u64::from(self.running),
            self.ids.len() as u64,
        ] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for id in &self.ids {
            out.extend_from_slice(&id.to_le_bytes());
        }
        for arr in [
            &self.p_pos,
            &self.p_vel,
            &self.f_pos,
            &self.f_vel,
            &self.q_pos,
            &self.q_vel,
            &self.o_pos,
        ] {
            for p in arr.iter() {
                push_f64s(&mut out, p);
            }
        }
        for c in self.n_enc.iter().chain(&self.n_poison).chain(&self.n_food) {
            out.extend_from_slice(&c.to_le_bytes());
        }
        out.extend_from_slice(&self.rng.get_seed());
        out.extend_from_slice(&self.rng.get_stream().to_le_bytes());
        out.extend_from_slice(&self.rng.get_word_pos().to_le_bytes());
        out
    }
}

/// Env steps per second of the default Waterworld (4 pursuers) with uniform random actions in
/// [−1, 1], on the calling thread: `steps` steps from `reset(seed)`, resetting at truncation
/// (the reset time is counted; drawing the actions too, from a ChaCha8 stream of `seed`).
/// Build in release mode for meaningful numbers.
pub fn bench_steps_per_sec(steps: usize, seed: u64) -> f64 {
    let mut env =
        Waterworld::new(WaterworldConfig::default()).expect("the default config is valid");
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_ac71_0000_0001);
    let mut actions = vec![0.0; env.spec().max_agents * ACT_DIM];
    let mut n_alive = env.reset(seed).expect("reset").alive.len();
    let mut sink = 0.0;
    let start = std::time::Instant::now();
    for _ in 0..steps {
        let a = &mut actions[..n_alive * ACT_DIM];
        for x in a.iter_mut() {
            *x = 2.0 * rng.random::<f64>() - 1.0;
        }
        let step = env.step(a).expect("step");
        sink += step.team_reward;
        n_alive = step.alive.len();
        if step.done() {
            n_alive = env.reset(seed.wrapping_add(1)).expect("reset").alive.len();
        }
    }
    let secs = start.elapsed().as_secs_f64();
    std::hint::black_box(sink);
    steps as f64 / secs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reset_shapes_and_state_layout() {
        let mut env = Waterworld::new(WaterworldConfig::default()).unwrap();
        let step = env.reset(1).unwrap();
        assert_eq!(step.alive, vec![0, 1, 2, 3]);
        assert_eq!(step.obs.len(), 4 * 242);
        let s = env.state();
        assert_eq!(s.len(), env.spec().state_dim);
        assert_eq!(&s[0..2], &env.positions(ObjectKind::Pursuer)[0]);
        let o = 4 * 4 + 4 * 15;
        assert_eq!(&s[o..o + 2], &[0.5, 0.5]);
    }

    #[test]
    fn steady_state_steps_do_not_grow_buffers() {
        let mut env = Waterworld::new(WaterworldConfig::default()).unwrap();
        env.reset(3).unwrap();
        let a = vec![0.3; 8];
        env.step(&a).unwrap();
        let caps = (env.step.obs.capacity(), env.step.agent_terms.capacity());
        let ptr = env.step.obs.as_ptr();
        for _ in 0..100 {
            env.step(&a).unwrap();
        }
        assert_eq!(
            caps,
            (env.step.obs.capacity(), env.step.agent_terms.capacity())
        );
        assert_eq!(ptr, env.step.obs.as_ptr());
    }

    #[test]
    fn speed_features_off_gives_5k_plus_2() {
        let cfg = WaterworldConfig {
            speed_features: false,
            ..Default::default()
        };
        let mut env = Waterworld::new(cfg).unwrap();
        assert_eq!(env.spec().obs_dim, 152);
        let step = env.step(&[0.0; 8]);
        assert!(matches!(step, Err(EnvError::NotRunning)));
        let step = env.reset(0).unwrap();
        assert_eq!(step.obs.len(), 4 * 152);
        assert!(step.obs.iter().all(|x| x.is_finite()));
    }
}

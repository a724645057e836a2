//! Waterworld (spec 1.2 of `../shared/spec/environments.md`): sensors, capture, poison,
//! thrust, reflections, spawning, determinism, variable N, config and action errors, and the
//! task metrics (captures, poison hits).

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use smal::envs::rollout::{rollout, Policy};
use smal::envs::waterworld::{
    ObjectKind, ScheduleEntry, Waterworld, WaterworldConfig, TASK_CAPTURES, TASK_POISON_HITS,
};
use smal::envs::{EnvError, MultiAgentEnv};
use std::f64::consts::PI;

const K: usize = 30;
const OBS: usize = 8 * K + 2;
// observation blocks (speed features on)
const OBSTACLE: usize = 0;
const WALL: usize = K;
const FOOD: usize = 2 * K;
const FOOD_SPEED: usize = 3 * K;
const PURSUER: usize = 6 * K;
const PURSUER_SPEED: usize = 7 * K;
// reward terms
const T_FOOD: usize = 0;
const T_ENC: usize = 1;
const T_POISON: usize = 2;
const T_THRUST: usize = 3;

fn ray(k: usize) -> [f64; 2] {
    let th = 2.0 * PI * k as f64 / K as f64;
    [th.cos(), th.sin()]
}

fn random_actions(rng: &mut ChaCha8Rng, n: usize, scale: f64) -> Vec<f64> {
    (0..2 * n)
        .map(|_| scale * (2.0 * rng.random::<f64>() - 1.0))
        .collect()
}

/// An arena without obstacles, for scripted sensor scenes.
fn open_config() -> WaterworldConfig {
    WaterworldConfig {
        n_pursuers: 2,
        n_coop: 1,
        n_evaders: 2,
        n_poisons: 1,
        n_obstacles: 0,
        obstacle_coord: Some(vec![]),
        ..Default::default()
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

#[test]
fn food_on_a_ray_reads_its_distance_and_speed() {
    let mut env = Waterworld::new(open_config()).unwrap();
    env.reset(0).unwrap();
    env.park_items([0.95, 0.95]);
    env.place_pursuer(1, [0.9, 0.05], [0.0, 0.0]);
    let p = [0.3, 0.3];
    let v = [0.05, -0.02];
    env.place_pursuer(0, p, v);
    // food (radius 0.03) centred 0.12 along ray 3, moving with u
    let s = ray(3);
    let c = [p[0] + 0.12 * s[0], p[1] + 0.12 * s[1]];
    let u = [0.02, -0.03];
    env.place_food(0, c, u);
    let obs = env.refresh_obs().obs_row(0, OBS).to_vec();

    let scale = 0.1 + 0.2; // evader_speed + pursuer_speed
    let speed_on = |k: usize| {
        let s = ray(k);
        (s[0] * (u[0] - v[0]) + s[1] * (u[1] - v[1])) / scale
    };
    assert!((obs[FOOD + 3] - 0.6).abs() < 1e-12, "{}", obs[FOOD + 3]);
    assert!((obs[FOOD_SPEED + 3] - speed_on(3)).abs() < 1e-12);
    // rays 2 and 4 are 2π/30 off: perpendicular distance 0.12·sin(0.209) = 0.0249 < 0.03,
    // so they see the centre's projection 0.12·cos(0.209)
    let side = 0.12 * (2.0 * PI / 30.0).cos() / 0.2;
    for k in [2, 4] {
        assert!(
            (obs[FOOD + k] - side).abs() < 1e-12,
            "ray {k}: {}",
            obs[FOOD + k]
        );
        assert!((obs[FOOD_SPEED + k] - speed_on(k)).abs() < 1e-12);
    }
    // every other ray misses: 1.0 and speed 0
    for k in (0..K).filter(|k| ![2, 3, 4].contains(k)) {
        assert_eq!(obs[FOOD + k], 1.0, "ray {k}");
        assert_eq!(obs[FOOD_SPEED + k], 0.0, "ray {k}");
    }
    // nothing else in range: obstacles, walls, poison, pursuers read 1 / 0; no flags
    assert!(obs[OBSTACLE..OBSTACLE + K].iter().all(|&x| x == 1.0));
    assert!(obs[WALL..WALL + K].iter().all(|&x| x == 1.0));
    assert!(obs[PURSUER..PURSUER + K].iter().all(|&x| x == 1.0));
    assert!(obs[PURSUER_SPEED..PURSUER_SPEED + K]
        .iter()
        .all(|&x| x == 0.0));
    assert_eq!(&obs[OBS - 2..], &[0.0, 0.0]);

    // a nearer food item on the same ray wins
    let c1 = [p[0] + 0.05 * s[0], p[1] + 0.05 * s[1]];
    env.place_food(1, c1, [0.0, 0.0]);
    let obs = env.refresh_obs().obs_row(0, OBS).to_vec();
    assert!((obs[FOOD + 3] - 0.25).abs() < 1e-12);
    assert!((obs[FOOD_SPEED + 3] - (-(s[0] * v[0] + s[1] * v[1]) / scale)).abs() < 1e-12);
}

#[test]
fn other_pursuer_on_a_ray_reads_distance_and_relative_speed() {
    let mut env = Waterworld::new(open_config()).unwrap();
    env.reset(0).unwrap();
    env.park_items([0.95, 0.95]);
    let p = [0.5, 0.5];
    let v = [0.1, 0.0];
    env.place_pursuer(0, p, v);
    // pursuer 1 straight along ray 0 (+x) at 0.1, moving at (−0.1, 0.05)
    env.place_pursuer(1, [0.6, 0.5], [-0.1, 0.05]);
    let obs = env.refresh_obs().obs_row(0, OBS).to_vec();
    assert!((obs[PURSUER] - 0.5).abs() < 1e-12);
    // s·(u − v)/(2V) = (−0.1 − 0.1)/0.4
    assert!((obs[PURSUER_SPEED] - (-0.5)).abs() < 1e-12);
}

#[test]
fn wall_channel_follows_the_spec_formula() {
    let mut env = Waterworld::new(open_config()).unwrap();
    env.reset(0).unwrap();
    env.park_items([0.5, 0.5]);
    env.place_pursuer(1, [0.5, 0.3], [0.0, 0.0]);
    env.place_pursuer(0, [0.05, 0.9], [0.0, 0.0]);
    let obs = env.refresh_obs().obs_row(0, OBS).to_vec();
    let w = &obs[WALL..WALL + K];
    // ray 0 (+x) ends at (0.25, 0.9): inside
    assert_eq!(w[0], 1.0);
    // ray 5 (60°): y reaches 0.9 + 0.1732 > 1, fraction (1 − 0.9)/(0.2 sin 60°)
    assert!(
        (w[5] - 0.1 / (0.2 * (PI / 3.0).sin())).abs() < 1e-12,
        "{}",
        w[5]
    );
    // ray 10 (120°): x leaves first, (0 − 0.05)/(0.2 cos 120°) = 0.5
    assert!((w[10] - 0.5).abs() < 1e-12, "{}", w[10]);
    // ray 15 (180°): (0 − 0.05)/(−0.2) = 0.25; the y axis (|R sin π| ≤ 1e-8) counts 1
    assert!((w[15] - 0.25).abs() < 1e-12, "{}", w[15]);
    // ray 25 (300°): y goes down to 0.727, x to 0.15: inside
    assert_eq!(w[25], 1.0);
}

/// Default config (4 pursuers) with every item parked in a corner and the pursuers at rest.
fn capture_scene(n_coop: usize) -> Waterworld {
    let cfg = WaterworldConfig {
        n_coop,
        ..Default::default()
    };
    let mut env = Waterworld::new(cfg).unwrap();
    env.reset(5).unwrap();
    env.park_items([0.97, 0.03]);
    for (id, p) in [[0.8, 0.8], [0.2, 0.8], [0.8, 0.25], [0.65, 0.15]]
        .into_iter()
        .enumerate()
    {
        env.place_pursuer(id as u32, p, [0.0, 0.0]);
    }
    env
}

#[test]
fn capture_needs_n_coop_pursuers() {
    let food_at = [0.2, 0.2];
    for n_coop in 1..=3 {
        for overlapping in [n_coop, n_coop - 1] {
            if overlapping == 0 {
                continue;
            }
            let mut env = capture_scene(n_coop);
            env.place_food(0, food_at, [0.0, 0.0]);
            // pursuers 0.. overlapping-1 within r + 2r = 0.045 of the food
            for id in 0..overlapping {
                let a = 2.0 * PI * id as f64 / 3.0;
                let p = [food_at[0] + 0.02 * a.cos(), food_at[1] + 0.02 * a.sin()];
                env.place_pursuer(id as u32, p, [0.0, 0.0]);
            }
            let step = env.step(&[0.0; 8]).unwrap().clone();
            let captured = overlapping >= n_coop;
            for id in 0..4 {
                let row = &step.agent_terms[4 * id..4 * id + 4];
                let (food, enc) = if id < overlapping {
                    (if captured { 10.0 } else { 0.0 }, 0.01)
                } else {
                    (0.0, 0.0)
                };
                assert_eq!(
                    row,
                    &[food, enc, 0.0, 0.0],
                    "n_coop {n_coop}, {overlapping} on"
                );
                assert!((step.reward[id] - food - enc).abs() < 1e-15);
                // the encounter flag is set for the overlapping pursuers
                let flag = if id < overlapping { 1.0 } else { 0.0 };
                assert_eq!(step.obs_row(id, OBS)[OBS - 2], flag);
            }
            let moved = env.positions(ObjectKind::Food)[0] != food_at;
            assert_eq!(moved, captured, "a captured item respawns, else it stays");
            assert_eq!(env.metrics().captures, usize::from(captured));
            // one capture however many pursuers took part
            assert_eq!(step.task[TASK_CAPTURES], f64::from(u8::from(captured)));
            assert_eq!(step.task[TASK_POISON_HITS], 0.0);
            assert_eq!(
                step.terms[0],
                10.0 * (captured as usize * overlapping) as f64
            );
        }
    }
}

#[test]
fn poison_hit_pays_once_and_respawns() {
    let mut env = capture_scene(2);
    let at = [0.8, 0.8];
    env.place_poison(0, at, [0.0, 0.0]);
    let step = env.step(&[0.0; 8]).unwrap().clone();
    assert_eq!(&step.agent_terms[0..4], &[0.0, 0.0, -1.0, 0.0]);
    assert_eq!(step.reward[0], -1.0);
    assert_eq!(step.obs_row(0, OBS)[OBS - 1], 1.0);
    assert_eq!(step.obs_row(1, OBS)[OBS - 1], 0.0);
    assert_ne!(env.positions(ObjectKind::Poison)[0], at);
    assert_eq!(env.metrics().poison_hits, 1);
    assert_eq!(step.task[TASK_POISON_HITS], 1.0);
    assert_eq!(step.task[TASK_CAPTURES], 0.0);
    // the next step has no hit
    let step = env.step(&[0.0; 8]).unwrap();
    assert_eq!(step.agent_terms[T_POISON], 0.0);
    assert_eq!(step.obs_row(0, OBS)[OBS - 1], 0.0);
}

#[test]
fn task_metrics_count_each_capture_once_and_every_poison_hit() {
    // one pursuer capturing alone: each capture pays food_reward exactly once, so the food term
    // counts the captures; every poison hit pays poison_reward
    let cfg = WaterworldConfig {
        n_pursuers: 1,
        n_coop: 1,
        n_evaders: 20,
        n_poisons: 20,
        max_cycles: 200,
        ..Default::default()
    };
    let mut env = Waterworld::new(cfg.clone()).unwrap();
    assert_eq!(env.spec().task_names(), vec!["captures", "poison_hits"]);
    let eps = rollout(&mut env, &Policy::Random, 3, 4, None).unwrap();
    let (mut captures, mut hits) = (0.0, 0.0);
    for e in &eps {
        let (c, h) = (e.task[TASK_CAPTURES], e.task[TASK_POISON_HITS]);
        assert_eq!((c.fract(), h.fract()), (0.0, 0.0), "counts");
        assert!(
            (e.term_returns[T_FOOD] - cfg.food_reward * c).abs() < 1e-9,
            "{e:?}"
        );
        assert!(
            (e.term_returns[T_POISON] - cfg.poison_reward * h).abs() < 1e-9,
            "{e:?}"
        );
        captures += c;
        hits += h;
    }
    assert!(
        captures > 0.0 && hits > 0.0,
        "{captures} captures, {hits} hits"
    );

    // 4 pursuers with mixed rewards: a capture pays every one of its ≥ n_coop pursuers, so
    // the food term is at least n_coop · food_reward per capture (the scripted scenes of
    // `capture_needs_n_coop_pursuers` count one capture for several pursuers); the per-step
    // counts are the env's own
    let cfg = WaterworldConfig {
        n_coop: 1,
        n_evaders: 20,
        n_poisons: 20,
        local_ratio: 0.5,
        ..Default::default()
    };
    let mut env = Waterworld::new(cfg.clone()).unwrap();
    env.reset(8).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let (mut food, mut poison, mut captures, mut hits) = (0.0, 0.0, 0.0, 0.0);
    loop {
        let a = random_actions(&mut rng, 4, 1.0);
        let step = env.step(&a).unwrap().clone();
        assert_eq!(step.task[TASK_CAPTURES], env.metrics().captures as f64);
        assert_eq!(
            step.task[TASK_POISON_HITS],
            env.metrics().poison_hits as f64
        );
        food += step.terms[T_FOOD];
        poison += step.terms[T_POISON];
        captures += step.task[TASK_CAPTURES];
        hits += step.task[TASK_POISON_HITS];
        if step.done() {
            break;
        }
    }
    assert!(captures > 0.0, "some captures in 500 steps");
    assert!(food >= cfg.n_coop as f64 * cfg.food_reward * captures - 1e-9);
    assert!((poison - cfg.poison_reward * hits).abs() < 1e-9);
}

#[test]
fn local_ratio_mixes_each_term_with_the_mean() {
    let cfg = WaterworldConfig {
        local_ratio: 0.25,
        ..Default::default()
    };
    let mut env = Waterworld::new(cfg).unwrap();
    env.reset(5).unwrap();
    env.park_items([0.97, 0.03]);
    env.place_food(0, [0.2, 0.2], [0.0, 0.0]);
    env.place_pursuer(0, [0.21, 0.2], [0.0, 0.0]);
    env.place_pursuer(1, [0.19, 0.2], [0.0, 0.0]);
    env.place_pursuer(2, [0.8, 0.8], [0.0, 0.0]);
    env.place_pursuer(3, [0.2, 0.8], [0.0, 0.0]);
    // pursuer 3 thrusts with ‖a‖ = 0.5·0.6 = 0.3
    let step = env.step(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.6, 0.0]).unwrap();
    let raw = [10.01, 10.01, 0.0, -0.15];
    let mean: f64 = raw.iter().sum::<f64>() / 4.0;
    for (i, x) in raw.iter().enumerate() {
        let want = 0.25 * x + 0.75 * mean;
        assert!((step.reward[i] - want).abs() < 1e-12, "{i}");
        let row: f64 = step.agent_terms[4 * i..4 * i + 4].iter().sum();
        assert!((row - step.reward[i]).abs() < 1e-12);
        let thrust = if i == 3 { -0.15 } else { 0.0 };
        let want_t = 0.25 * thrust + 0.75 * (-0.15 / 4.0);
        assert!((step.agent_terms[4 * i + T_THRUST] - want_t).abs() < 1e-12);
    }
    // mixing keeps the team sums of every term
    assert!((step.terms[T_FOOD] - 20.0).abs() < 1e-12);
    assert!((step.terms[T_ENC] - 0.02).abs() < 1e-12);
    assert!((step.terms[T_THRUST] + 0.15).abs() < 1e-12);
    assert!((step.team_reward - raw.iter().sum::<f64>()).abs() < 1e-12);
}

#[test]
fn thrust_term_is_the_penalty_times_the_clipped_action_norm_once_per_agent() {
    let mut env = Waterworld::new(WaterworldConfig::default()).unwrap();
    env.reset(9).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let (mut sum_term, mut sum_norm) = (0.0, 0.0);
    for _ in 0..200 {
        // entries up to ±1.5: some are clipped to the box, many vectors to the disc
        let a = random_actions(&mut rng, 4, 1.5);
        let step = env.step(&a).unwrap();
        sum_term += step.terms[T_THRUST];
        for row in a.chunks(2) {
            let ax = 0.5 * row[0].clamp(-1.0, 1.0);
            let ay = 0.5 * row[1].clamp(-1.0, 1.0);
            let n = (ax * ax + ay * ay).sqrt().min(0.5);
            sum_norm += n;
        }
        for i in 0..4 {
            let t = step.agent_terms[4 * i + T_THRUST];
            assert!((-0.25..=0.0).contains(&t), "{t}");
        }
    }
    assert!(
        (sum_term - (-0.5) * sum_norm).abs() < 1e-9,
        "{sum_term} vs {sum_norm}"
    );
}

/// Every object inside the square (centre in [ρ, 1 − ρ]²) and outside every obstacle.
fn assert_inside(env: &Waterworld, when: &str) {
    let obstacles = env.positions(ObjectKind::Obstacle).to_vec();
    let ro = env.radius_of(ObjectKind::Obstacle);
    for kind in [ObjectKind::Pursuer, ObjectKind::Food, ObjectKind::Poison] {
        let rho = env.radius_of(kind);
        for (j, p) in env.positions(kind).iter().enumerate() {
            for x in p {
                assert!(
                    *x >= rho - 1e-12 && *x <= 1.0 - rho + 1e-12,
                    "{when}: {kind:?} {j} at {p:?} is outside the square"
                );
            }
            for o in &obstacles {
                assert!(
                    dist(*p, *o) >= ro + rho - 1e-9,
                    "{when}: {kind:?} {j} at {p:?} is inside the obstacle at {o:?}"
                );
            }
        }
    }
}

fn speeds(env: &Waterworld, kind: ObjectKind) -> Vec<f64> {
    let v = env.velocities(kind);
    v.iter()
        .map(|v| (v[0] * v[0] + v[1] * v[1]).sqrt())
        .collect()
}

#[test]
fn reflections_keep_everything_inside_and_keep_speed() {
    let configs = [
        WaterworldConfig::default(),
        WaterworldConfig {
            n_obstacles: 3,
            obstacle_radius: 0.12,
            obstacle_coord: None,
            evader_speed: 0.4,
            poison_speed: 0.4,
            substeps: 2,
            ..Default::default()
        },
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let sqrt2 = 2f64.sqrt();
    for (c, cfg) in configs.into_iter().enumerate() {
        let mut env = Waterworld::new(cfg).unwrap();
        let (mut kept, mut flips) = (0usize, 0usize);
        for episode in 0..3 {
            env.reset(100 + episode).unwrap();
            assert_inside(&env, "reset");
            loop {
                let before_v = env.velocities(ObjectKind::Food).to_vec();
                let before = [
                    speeds(&env, ObjectKind::Food),
                    speeds(&env, ObjectKind::Poison),
                ];
                let a = random_actions(&mut rng, 4, 1.0);
                let step = env.step(&a).unwrap();
                assert_eq!(step.obs.len(), 4 * OBS);
                for x in &step.obs {
                    assert!(x.is_finite() && x.abs() <= sqrt2 + 1e-12, "obs {x}");
                }
                assert!(step.terminated.iter().all(|t| !t));
                let (done, t) = (step.done(), step.t);
                let respawned = env.metrics().captures + env.metrics().poison_hits > 0;
                assert_inside(&env, &format!("config {c} step {t}"));
                if !respawned {
                    let after = [
                        speeds(&env, ObjectKind::Food),
                        speeds(&env, ObjectKind::Poison),
                    ];
                    for (b, a) in before.iter().flatten().zip(after.iter().flatten()) {
                        assert!((a - b).abs() < 1e-12, "speed {b} became {a}");
                        kept += 1;
                    }
                }
                for (b, a) in before_v.iter().zip(env.velocities(ObjectKind::Food)) {
                    flips += usize::from(b[0] * a[0] < 0.0 || b[1] * a[1] < 0.0);
                }
                if done {
                    break;
                }
            }
        }
        assert!(kept > 10_000, "config {c}: speed checked {kept} times");
        assert!(flips > 50, "config {c}: only {flips} reflections happened");
    }
}

#[test]
fn nothing_spawns_inside_an_obstacle() {
    let cfg = WaterworldConfig {
        n_obstacles: 4,
        obstacle_radius: 0.15,
        obstacle_coord: None,
        ..Default::default()
    };
    let mut env = Waterworld::new(cfg).unwrap();
    for seed in 0..500 {
        env.reset(seed).unwrap();
        assert_inside(&env, &format!("reset {seed}"));
    }
    // the default obstacle, with respawns during episodes
    let mut env = Waterworld::new(WaterworldConfig::default()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for seed in 0..300 {
        env.reset(seed).unwrap();
        assert_inside(&env, &format!("reset {seed}"));
        for _ in 0..5 {
            let a = random_actions(&mut rng, 4, 1.0);
            env.step(&a).unwrap();
            assert_inside(&env, "step");
        }
    }
}

/// One episode's obs, rewards, flags and state bytes, with actions from `action_seed`.
fn trajectory(env: &mut Waterworld, seed: u64, action_seed: u64) -> Vec<Vec<u8>> {
    let mut rng = ChaCha8Rng::seed_from_u64(action_seed);
    let mut out = Vec::new();
    let step = env.reset(seed).unwrap();
    let mut bytes = Vec::new();
    smal::envs::push_f64s(&mut bytes, &step.obs);
    bytes.extend(env.state_bytes());
    out.push(bytes);
    loop {
        let n = env.last().alive.len();
        let a = random_actions(&mut rng, n, 1.2);
        let step = env.step(&a).unwrap();
        let mut bytes = Vec::new();
        smal::envs::push_f64s(&mut bytes, &step.obs);
        smal::envs::push_f64s(&mut bytes, &step.reward);
        smal::envs::push_f64s(&mut bytes, &step.agent_terms);
        bytes.extend(step.terminated.iter().map(|&t| u8::from(t)));
        bytes.extend(step.alive.iter().flat_map(|id| id.to_le_bytes()));
        bytes.push(u8::from(step.truncated));
        let done = step.done();
        bytes.extend(env.state_bytes());
        out.push(bytes);
        if done {
            return out;
        }
    }
}

#[test]
fn reset_seed_gives_bitwise_identical_trajectories() {
    let cfg = WaterworldConfig {
        obstacle_coord: None,
        schedule: vec![
            ScheduleEntry {
                after_step: 100,
                n_pursuers: 6,
            },
            ScheduleEntry {
                after_step: 300,
                n_pursuers: 3,
            },
        ],
        ..Default::default()
    };
    let mut a = Waterworld::new(cfg.clone()).unwrap();
    let mut b = Waterworld::new(cfg).unwrap();
    let first = trajectory(&mut a, 11, 1);
    assert_eq!(first.len(), 501);
    // a fresh env, and the same env after history, reproduce it bitwise
    assert_eq!(first, trajectory(&mut b, 11, 1));
    assert_eq!(first, trajectory(&mut a, 11, 1));
    // another seed differs from the start (spawns), other actions later
    let other = trajectory(&mut a, 12, 1);
    assert_ne!(first[0], other[0]);
    let other_actions = trajectory(&mut a, 11, 2);
    assert_eq!(first[0], other_actions[0]);
    assert_ne!(first[1], other_actions[1]);
}

/// (acted, alive, joined, left, terminated) of one step.
type Expected<'a> = (&'a [u32], &'a [u32], &'a [u32], &'a [u32], &'a [bool]);

#[test]
fn schedule_adds_and_removes_pursuers() {
    let cfg = WaterworldConfig {
        schedule: vec![
            ScheduleEntry {
                after_step: 3,
                n_pursuers: 6,
            },
            ScheduleEntry {
                after_step: 5,
                n_pursuers: 2,
            },
            ScheduleEntry {
                after_step: 7,
                n_pursuers: 3,
            },
        ],
        max_cycles: 10,
        ..Default::default()
    };
    let mut env = Waterworld::new(cfg).unwrap();
    assert_eq!(env.spec().max_agents, 7);
    assert_eq!(env.spec().state_dim, 4 * 7 + 4 * 15 + 2);
    let step = env.reset(3).unwrap();
    assert_eq!(step.alive, vec![0, 1, 2, 3]);
    assert!(step.joined.is_empty() && step.acted.is_empty());
    let actions = |n: usize| vec![0.1; 2 * n];
    for t in 1..=10 {
        let n = env.last().alive.len();
        let step = env.step(&actions(n)).unwrap().clone();
        assert_eq!(step.t, t);
        assert_eq!(step.reward.len(), step.acted.len());
        assert_eq!(step.terminated.len(), step.acted.len());
        assert_eq!(step.obs.len(), step.alive.len() * OBS);
        assert!(step.obs.iter().all(|x| x.is_finite()));
        let (acted, alive, joined, left, terminated): Expected = match t {
            3 => (
                &[0, 1, 2, 3],
                &[0, 1, 2, 3, 4, 5],
                &[4, 5],
                &[],
                &[false; 4],
            ),
            4 => (
                &[0, 1, 2, 3, 4, 5],
                &[0, 1, 2, 3, 4, 5],
                &[],
                &[],
                &[false; 6],
            ),
            5 => (
                &[0, 1, 2, 3, 4, 5],
                &[0, 1],
                &[],
                &[2, 3, 4, 5],
                &[false, false, true, true, true, true],
            ),
            6 => (&[0, 1], &[0, 1], &[], &[], &[false; 2]),
            7 => (&[0, 1], &[0, 1, 6], &[6], &[], &[false; 2]),
            8..=10 => (&[0, 1, 6], &[0, 1, 6], &[], &[], &[false; 3]),
            _ => (&[0, 1, 2, 3], &[0, 1, 2, 3], &[], &[], &[false; 4]),
        };
        assert_eq!(step.acted, acted, "t {t}");
        assert_eq!(step.alive, alive, "t {t}");
        assert_eq!(step.joined, joined, "t {t}");
        assert_eq!(step.left, left, "t {t}");
        assert_eq!(step.terminated, terminated, "t {t}");
        assert_eq!(step.truncated, t == 10);
        if t == 3 || t == 7 {
            // joiners start at rest
            for v in &env.velocities(ObjectKind::Pursuer)[acted.len()..] {
                assert_eq!(*v, [0.0, 0.0]);
            }
        }
        // the state has zeros in the slots of ids not alive
        let s = env.state();
        for id in 0..7u32 {
            let slot = &s[4 * id as usize..4 * id as usize + 4];
            if !alive.contains(&id) {
                assert_eq!(slot, &[0.0; 4]);
            }
        }
    }
    assert!(env.last().done());
    assert!(matches!(env.step(&actions(3)), Err(EnvError::NotRunning)));
}

fn config_key(r: Result<WaterworldConfig, EnvError>) -> String {
    match r {
        Err(EnvError::Config { key, .. }) => key,
        other => panic!("expected a config error, got {other:?}"),
    }
}

#[test]
fn config_errors_name_the_key() {
    let bad = WaterworldConfig {
        n_coop: 5,
        ..Default::default()
    };
    match Waterworld::new(bad) {
        Err(EnvError::Config { key, .. }) => assert_eq!(key, "n_coop"),
        other => panic!("{:?}", other.map(|_| ())),
    }
    let from = WaterworldConfig::from_toml;
    assert_eq!(config_key(from("n_pursuers = 2\nn_coop = 3\n")), "n_coop");
    assert_eq!(config_key(from("n_pursuerz = 4\n")), "n_pursuerz");
    assert_eq!(config_key(from("sensor_range = \"far\"\n")), "sensor_range");
    assert_eq!(config_key(from("n_sensors = 2.5\n")), "n_sensors");
    assert_eq!(config_key(from("n_pursuers = 0\n")), "n_pursuers");
    assert_eq!(config_key(from("n_sensors = 0\n")), "n_sensors");
    assert_eq!(config_key(from("radius = -0.1\n")), "radius");
    assert_eq!(config_key(from("evader_speed = -1.0\n")), "evader_speed");
    assert_eq!(config_key(from("local_ratio = 1.5\n")), "local_ratio");
    assert_eq!(config_key(from("n_obstacles = 2\n")), "obstacle_coord");
    assert_eq!(
        config_key(from(
            "[[schedule]]\nafter_step = 5\nn_pursuers = 3\n[[schedule]]\nafter_step = 5\nn_pursuers = 2\n"
        )),
        "schedule[1].after_step"
    );
    assert_eq!(
        config_key(from("[[schedule]]\nafter_step = 5\nn_pursuers = 0\n")),
        "schedule[0].n_pursuers"
    );
    // a valid file parses, with the defaults elsewhere
    let c =
        from("n_pursuers = 6\nobstacle_coord = [[0.3, 0.7]]\nspeed_features = false\n").unwrap();
    assert_eq!(c.n_pursuers, 6);
    assert_eq!(c.obstacle_coord, Some(vec![[0.3, 0.7]]));
    assert_eq!(c.n_coop, 2);
    assert_eq!(c.obs_dim(), 5 * 30 + 2);
}

#[test]
fn bad_actions_are_refused_and_out_of_box_actions_clipped() {
    let mut env = Waterworld::new(WaterworldConfig::default()).unwrap();
    env.reset(1).unwrap();
    let mut a = vec![0.0; 8];
    a[5] = f64::NAN;
    match env.step(&a) {
        Err(EnvError::BadAction { agent, index, .. }) => assert_eq!((agent, index), (2, 1)),
        other => panic!("{:?}", other.map(|_| ())),
    }
    a[5] = f64::NEG_INFINITY;
    assert!(matches!(
        env.step(&a),
        Err(EnvError::BadAction { agent: 2, .. })
    ));
    match env.step(&[0.0; 7]) {
        Err(EnvError::ActionLength {
            expected,
            got,
            agents,
            ..
        }) => assert_eq!((expected, got, agents), (8, 7, 4)),
        other => panic!("{:?}", other.map(|_| ())),
    }
    // nothing happened: still at t = 0
    assert_eq!(env.last().t, 0);

    // out-of-box entries are clipped, counted, and act as their clipped values
    let mut twin = env.clone();
    let wild = [3.0, -0.2, -7.0, 1.0, 0.5, 1.0001, 0.0, 0.0];
    let tame = [1.0, -0.2, -1.0, 1.0, 0.5, 1.0, 0.0, 0.0];
    let s1 = env.step(&wild).unwrap().clone();
    let s2 = twin.step(&tame).unwrap().clone();
    assert_eq!(s1.clipped_actions, 3);
    assert_eq!(s2.clipped_actions, 0);
    assert_eq!(s1.obs, s2.obs);
    assert_eq!(s1.reward, s2.reward);
    assert_eq!(env.state_bytes(), twin.state_bytes());
}

#[test]
fn velocity_update_clips_to_the_disc_then_the_per_axis_box() {
    let mut env = Waterworld::new(open_config()).unwrap();
    env.reset(0).unwrap();
    env.park_items([0.95, 0.95]);
    env.place_pursuer(0, [0.5, 0.5], [0.0, 0.0]);
    env.place_pursuer(1, [0.2, 0.2], [0.15, 0.0]);
    // a = (1, 1): 0.5·(1, 1) → disc (0.354, 0.354) → box (0.2, 0.2);
    // a = (−0.1, 0.2): (−0.05, 0.1) added to (0.15, 0) → (0.1, 0.1)
    env.step(&[1.0, 1.0, -0.1, 0.2]).unwrap();
    let v = env.velocities(ObjectKind::Pursuer);
    assert_eq!(v[0], [0.2, 0.2]);
    assert!((v[1][0] - 0.1).abs() < 1e-15 && (v[1][1] - 0.1).abs() < 1e-15);
    let p = env.positions(ObjectKind::Pursuer);
    assert!((p[0][0] - (0.5 + 0.2 / 15.0)).abs() < 1e-12);
    // thrust of pursuer 0 is the disc radius: −0.5·0.5
    assert!((env.last().agent_terms[T_THRUST] + 0.25).abs() < 1e-15);
}

#[test]
fn truncation_at_max_cycles_and_neighbours() {
    let cfg = WaterworldConfig {
        max_cycles: 7,
        ..Default::default()
    };
    let mut env = Waterworld::new(cfg).unwrap();
    env.reset(2).unwrap();
    for t in 1..=7 {
        let step = env.step(&[0.0; 8]).unwrap();
        assert_eq!(step.truncated, t == 7);
        assert!(step.terminated.iter().all(|x| !x));
    }
    assert!(matches!(env.step(&[0.0; 8]), Err(EnvError::NotRunning)));
    env.reset(2).unwrap();
    // 0–1 at 0.35 (≤ 2R = 0.4), 1–2 at 0.45, 2–3 at 0.1
    env.place_pursuer(0, [0.1, 0.1], [0.0, 0.0]);
    env.place_pursuer(1, [0.45, 0.1], [0.0, 0.0]);
    env.place_pursuer(2, [0.9, 0.1], [0.0, 0.0]);
    env.place_pursuer(3, [0.9, 0.2], [0.0, 0.0]);
    assert_eq!(env.neighbours(), vec![(0, 1), (2, 3)]);
}

#[test]
fn obstacle_channel_and_wall_bounce_of_a_pursuer() {
    let mut env = Waterworld::new(WaterworldConfig::default()).unwrap();
    env.reset(0).unwrap();
    env.park_items([0.03, 0.97]);
    for id in 1..4 {
        env.place_pursuer(id, [0.9, 0.1 + 0.2 * id as f64], [0.0, 0.0]);
    }
    // obstacle (0.5, 0.5), R_o 0.1: its centre 0.15 along ray 0 from (0.35, 0.5)
    let v = [0.06, 0.0];
    env.place_pursuer(0, [0.35, 0.5], v);
    let obs = env.refresh_obs().obs_row(0, OBS).to_vec();
    assert!((obs[OBSTACLE] - 0.75).abs() < 1e-12);
    // pursuer 0 moving right at 0.2 from 0.005 before the obstacle's contact line
    // (x = 0.5 − 0.1 − 0.015 = 0.385): hits after 0.025 s and comes back 0.2·(1/15 − 0.025)
    env.place_pursuer(0, [0.38, 0.5], [0.2, 0.0]);
    env.step(&[0.0; 8]).unwrap();
    let p = env.positions(ObjectKind::Pursuer)[0];
    let v = env.velocities(ObjectKind::Pursuer)[0];
    assert!(
        (p[0] - (0.385 - 0.2 * (1.0 / 15.0 - 0.025))).abs() < 1e-12,
        "{p:?}"
    );
    assert!((v[0] + 0.2).abs() < 1e-12 && v[1].abs() < 1e-12, "{v:?}");
}

/// Prints the single-core throughput of the default config; run with
/// `cargo test --release --test waterworld -- --ignored --nocapture`.
#[test]
#[ignore]
fn bench_steps_per_sec() {
    let _ = smal::envs::waterworld::bench_steps_per_sec(20_000, 0);
    let sps = smal::envs::waterworld::bench_steps_per_sec(200_000, 1);
    println!("waterworld default config, random actions: {sps:.0} env steps/s");
}

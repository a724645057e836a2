//! Multi-Walker: scripted scenes (package down, a fall), the collision set, the lidar, the
//! tabled masses, the motor, observations, determinism, bad input and the task metrics
//! (package_distance, falls, package_dropped)
//! (`../shared/spec/environments.md` 2.2 and 7). Run with `cargo test --release --test
//! multiwalker`.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use smal::envs::multiwalker::constants::*;
use smal::envs::multiwalker::*;
use smal::envs::{EnvError, MultiAgentEnv, Step};
use smal::mujoco::ObjType;

const FLAT: f64 = 3.0;

fn env_with(config: MultiWalkerConfig) -> MultiWalker {
    MultiWalker::new(config).expect("build multiwalker")
}

/// An env on flat terrain at height FLAT, reset with `seed`.
fn flat_env(config: MultiWalkerConfig, seed: u64) -> MultiWalker {
    let len = config.terrain_length;
    let mut env = env_with(config);
    env.fix_terrain(Some(terrain::flat(len, FLAT))).unwrap();
    env.reset(seed).unwrap();
    env
}

fn zeros(env: &MultiWalker) -> Vec<f64> {
    vec![0.0; ACT_DIM * env.last().alive.len()]
}

fn random_actions(env: &MultiWalker, rng: &mut ChaCha8Rng) -> Vec<f64> {
    (0..ACT_DIM * env.last().alive.len())
        .map(|_| rng.random_range(-1.0..1.0))
        .collect()
}

fn term(step: &Step, row: usize, name: &str) -> f64 {
    let k = REWARD_TERMS.iter().position(|t| *t == name).unwrap();
    step.agent_terms[row * REWARD_TERMS.len() + k]
}

fn row_of(step: &Step, id: u32) -> usize {
    step.acted.iter().position(|&a| a == id).unwrap()
}

/// The walker index of a geom's name (`thigh_L_3` → 3), `None` for terrain and package.
fn walker_of(name: &str) -> Option<usize> {
    name.rsplit('_').next().and_then(|s| s.parse().ok())
}

#[test]
fn package_touching_ground_ends_episode_with_terminate_reward() {
    let config = MultiWalkerConfig::default();
    let mut env = flat_env(config.clone(), 1);
    // the package lies on the ground, 1 cm deep, away from every hull
    let (x, _, _) = env.package_pose();
    env.place_package(x, FLAT + PACKAGE_H / 2.0 - 0.01, 0.0)
        .unwrap();
    let step = env.step(&zeros(&env)).unwrap().clone();
    assert_eq!(step.acted, vec![0, 1, 2, 3]);
    for row in 0..4 {
        assert_eq!(term(&step, row, "terminate"), config.terminate_reward);
        assert_eq!(term(&step, row, "fall"), 0.0);
        assert!(step.terminated[row]);
    }
    assert!(step.alive.is_empty() && step.obs.is_empty());
    assert_eq!(step.left, vec![0, 1, 2, 3]);
    assert!(!step.truncated && step.done());
    let sum: f64 = step.agent_terms.iter().sum();
    assert_eq!(step.team_reward, sum);
    // task metrics: the package dropped, nobody fell
    assert_eq!(step.task[TASK_PACKAGE_DROPPED], 1.0);
    assert_eq!(step.task[TASK_FALLS], 0.0);
    assert!(matches!(env.step(&[]), Err(EnvError::NotRunning)));
}

/// Turns walker 1 upside down with its hull 5 cm into the ground: it falls on the first step.
fn topple_walker_1(env: &mut MultiWalker) {
    let (x, _) = env.hull_position(1);
    let top = HULL_POLY.iter().map(|p| p.1).fold(f64::MIN, f64::max);
    env.pose_walker(
        1,
        [x, FLAT + top - 0.05, std::f64::consts::PI],
        [0.0, -0.1, 0.0, -0.1],
    )
    .unwrap();
}

#[test]
fn fallen_walker_leaves_and_its_penalty_is_paid_once() {
    for remove_on_fall in [true, false] {
        let config = MultiWalkerConfig {
            remove_on_fall,
            ..Default::default()
        };
        let mut env = flat_env(config.clone(), 2);
        assert_eq!(env.neighbours(), vec![(0, 1), (1, 2), (2, 3)]);
        topple_walker_1(&mut env);
        let step = env.step(&zeros(&env)).unwrap().clone();
        let r1 = row_of(&step, 1);
        assert_eq!(term(&step, r1, "fall"), config.fall_reward);
        assert_eq!(term(&step, r1, "terminate"), config.terminate_reward);
        assert!(step.terminated[r1]);
        assert_eq!(step.task[TASK_FALLS], 1.0);
        assert_eq!(step.task[TASK_PACKAGE_DROPPED], 0.0);
        assert_eq!(step.left, vec![1]);
        assert_eq!(step.alive, vec![0, 2, 3]);
        assert_eq!(step.obs.len(), 3 * OBS_DIM);
        assert!(!step.done());
        for id in [0, 2, 3] {
            let r = row_of(&step, id);
            assert_eq!(term(&step, r, "fall"), 0.0);
            assert_eq!(term(&step, r, "terminate"), 0.0);
            assert!(!step.terminated[r]);
        }
        assert!(env.has_fallen(1) && !env.is_alive(1));
        assert_eq!(env.neighbours(), vec![(2, 3)]);
        // walker 0's right neighbour is gone only when removed
        let obs0 = step.obs_row(0, OBS_DIM);
        assert_eq!(obs0[26] == 0.0 && obs0[27] == 0.0, remove_on_fall);
        if remove_on_fall {
            let (x, _) = env.hull_position(1);
            assert!((x - (-60.0)).abs() < 1e-9, "parked at x = {x}");
        }
        // later steps: walker 1 never acts again and no penalty comes back
        let mut falls = 0;
        for _ in 0..15 {
            let step = env.step(&zeros(&env)).unwrap();
            assert!(!step.acted.contains(&1) && !step.alive.contains(&1));
            for r in 0..step.acted.len() {
                if term(step, r, "fall") != 0.0 {
                    falls += 1;
                }
            }
            if step.done() {
                break;
            }
        }
        assert_eq!(falls, 0, "no other walker fell in this scene");
        if remove_on_fall {
            let (x, _) = env.hull_position(1);
            assert!((x - (-60.0)).abs() < 1e-9, "still parked at x = {x}");
        }
    }
}

#[test]
fn hulls_touching_each_other_both_fall() {
    let mut env = flat_env(MultiWalkerConfig::default(), 13);
    let (x0, z0) = env.hull_position(0);
    // walker 1's hull overlaps walker 0's by 0.6 m
    env.pose_walker(1, [x0 + 1.5, z0, 0.0], [0.0, -0.1, 0.0, -0.1])
        .unwrap();
    let step = env.step(&zeros(&env)).unwrap();
    assert_eq!(step.left, vec![0, 1]);
    assert_eq!(step.alive, vec![2, 3]);
    assert_eq!(step.task[TASK_FALLS], 2.0, "two walkers fell");
}

#[test]
fn task_metrics_follow_the_package_and_count_falls_once() {
    let config = MultiWalkerConfig {
        max_cycles: 150,
        ..Default::default()
    };
    let mut env = env_with(config);
    assert_eq!(
        env.spec().task_names(),
        vec!["package_distance", "falls", "package_dropped"]
    );
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let (mut moved_total, mut fell_total) = (0.0, 0.0);
    for seed in [1, 2, 3] {
        let step = env.reset(seed).unwrap();
        assert_eq!(step.task, vec![0.0; 3]);
        let (x0, _, _) = env.package_pose();
        let mut sums = [0.0; 3];
        let mut len = 0;
        loop {
            let a = random_actions(&env, &mut rng);
            let step = env.step(&a).unwrap();
            assert!(!step.blowup);
            for (s, v) in sums.iter_mut().zip(&step.task) {
                *s += v;
            }
            len += 1;
            if step.done() {
                break;
            }
        }
        let task = env.spec().episode_task(&sums, len);
        let (x1, _, _) = env.package_pose();
        // package_distance is the package body's x moved since reset
        assert!(
            (task[TASK_PACKAGE_DISTANCE] - (x1 - x0)).abs() < 1e-9,
            "seed {seed}: {} vs {}",
            task[TASK_PACKAGE_DISTANCE],
            x1 - x0
        );
        // falls: each walker that fell, once
        let fallen = (0..4).filter(|&i| env.has_fallen(i)).count();
        assert_eq!(task[TASK_FALLS], fallen as f64, "seed {seed}");
        assert!(task[TASK_PACKAGE_DROPPED] == 0.0 || task[TASK_PACKAGE_DROPPED] == 1.0);
        moved_total += (x1 - x0).abs();
        fell_total += task[TASK_FALLS];
    }
    assert!(moved_total > 1e-3, "the package moved");
    assert!(fell_total > 0.0, "random walkers fall");
}

#[test]
fn a_fall_ends_everything_when_terminate_on_fall() {
    let config = MultiWalkerConfig {
        terminate_on_fall: true,
        shared_reward: true,
        ..Default::default()
    };
    let mut env = flat_env(config.clone(), 3);
    topple_walker_1(&mut env);
    let step = env.step(&zeros(&env)).unwrap().clone();
    assert!(step.terminated.iter().all(|&t| t) && step.done());
    // shared: every row is the mean; the faller's −10 and everybody's −100 are shared
    for r in 0..4 {
        assert_eq!(step.reward[r], step.reward[0]);
        assert!((term(&step, r, "fall") - config.fall_reward / 4.0).abs() < 1e-12);
        assert!((term(&step, r, "terminate") - config.terminate_reward).abs() < 1e-12);
    }
}

#[test]
fn contacts_come_only_from_the_listed_pairs() {
    let config = MultiWalkerConfig::default();
    let xml = walker_mjcf(&config);
    let n = config.n_walkers;
    assert_eq!(
        xml.matches("<pair ").count(),
        5 * n + n + n * (n - 1) / 2 + 1
    );
    assert!(xml.contains(r#"<geom contype="0" conaffinity="0"/>"#));
    let mut env = env_with(config);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut seen = 0;
    for episode in 0..3 {
        env.reset(100 + episode).unwrap();
        for _ in 0..150 {
            let a = random_actions(&env, &mut rng);
            let done = env.step(&a).unwrap().done();
            let m = env.model();
            for c in env.data().contacts() {
                let a = m.label(ObjType::Geom, c.geom1);
                let b = m.label(ObjType::Geom, c.geom2);
                let kind = |s: &str| s.rsplit_once('_').map(|p| p.0.to_string());
                let (ka, kb) = (kind(&a), kind(&b));
                let allowed = match (a.as_str(), b.as_str()) {
                    ("terrain", g) | (g, "terrain") => {
                        g == "package"
                            || matches!(
                                kind(g).as_deref(),
                                Some("hull" | "thigh_L" | "thigh_R" | "shin_L" | "shin_R")
                            )
                    }
                    ("package", g) | (g, "package") => kind(g).as_deref() == Some("hull"),
                    _ => {
                        ka.as_deref() == Some("hull")
                            && kb.as_deref() == Some("hull")
                            && walker_of(&a) != walker_of(&b)
                    }
                };
                assert!(allowed, "contact {a} – {b} is not a listed pair");
                seen += 1;
            }
            if done {
                break;
            }
        }
    }
    assert!(seen > 100, "only {seen} contacts seen");
}

#[test]
fn lidar_sees_flat_ground_and_never_its_own_body_or_the_package() {
    // one walker high above flat ground, the package right below it
    let config = MultiWalkerConfig {
        n_walkers: 1,
        terrain_length: 80,
        ..Default::default()
    };
    let mut env = flat_env(config, 4);
    let (x, _) = env.hull_position(0);
    let height = 3.0;
    env.pose_walker(0, [x, FLAT + height, 0.0], [0.0, -0.1, 0.0, -0.1])
        .unwrap();
    env.place_package(x, FLAT + 0.5, 0.0).unwrap();
    let terrain_geom = env.model().id(ObjType::Geom, "terrain").unwrap();
    let obs = env.last().obs_row(0, OBS_DIM).to_vec();
    for k in 0..LIDAR_RAYS {
        let dist = height / (LIDAR_STEP * k as f64).cos();
        let hit = env.lidar(0)[k];
        if dist <= LIDAR_RANGE {
            assert!(
                (obs[14 + k] - dist / LIDAR_RANGE).abs() < 1e-5,
                "ray {k}: {} vs {}",
                obs[14 + k],
                dist / LIDAR_RANGE
            );
            assert_eq!(hit.geom, Some(terrain_geom), "ray {k}");
        } else {
            assert_eq!(obs[14 + k], 1.0, "ray {k}");
            assert_eq!(hit.geom, None);
        }
    }
    // random episodes with four walkers: no ray ever reports its own body or the package
    let mut env = env_with(MultiWalkerConfig::default());
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let mut hits_other_walker = 0;
    for episode in 0..3 {
        env.reset(episode).unwrap();
        for _ in 0..120 {
            let a = random_actions(&env, &mut rng);
            let step = env.step(&a).unwrap().clone();
            for &id in &step.alive {
                let i = id as usize;
                for hit in env.lidar(i) {
                    let Some(g) = hit.geom else { continue };
                    let name = env.model().label(ObjType::Geom, g);
                    assert_ne!(name, "package");
                    assert_ne!(walker_of(&name), Some(i), "walker {i} sees its own {name}");
                    if walker_of(&name).is_some() {
                        hits_other_walker += 1;
                    }
                }
            }
            if step.done() {
                break;
            }
        }
    }
    // neighbours are 4.67 m apart, inside the 5.33 m range: some rays see them
    println!("rays on other walkers: {hits_other_walker}");
}

#[test]
fn masses_inertias_and_model_options_as_tabled() {
    let config = MultiWalkerConfig::default();
    let env = env_with(config.clone());
    let m = env.model();
    let near = |a: f64, b: f64, what: &str| {
        assert!(
            (a - b).abs() <= 1e-5 * b.abs().max(1.0),
            "{what}: {a} vs {b}"
        );
    };
    let l = 8.0 * config.n_walkers as f64 / 1.75;
    let h = 1.0 / 3.0;
    let pm = 1.52381 * config.n_walkers as f64;
    for (body, mass, iyy) in [
        ("hull_2", 5.42222, 1.99940),
        ("thigh_L_2", 0.302222, 0.034140),
        ("shin_R_2", 0.241778, 0.026796),
        ("package", pm, pm * (l * l + h * h) / 12.0),
    ] {
        let b = m.id(ObjType::Body, body).unwrap();
        near(m.body_mass()[b], mass, body);
        near(m.body_inertia()[3 * b + 1], iyy, body);
    }
    near(pm, l / 3.0, "package mass = L/3");
    let b = m.id(ObjType::Body, "hull_0").unwrap();
    let com = &m.body_ipos()[3 * b..3 * b + 3];
    near(com[0], -0.020036, "hull com x");
    near(com[2], -0.005647, "hull com z");
    assert_eq!(com[1], 0.0);
    near(m.timestep(), 0.005, "timestep");
    assert_eq!(m.gravity(), [0.0, 0.0, -10.0]);
    assert_eq!(m.integrator(), smal::mujoco::Integrator::Euler);
    assert_eq!(m.nu(), 4 * config.n_walkers);
    // motors in action order, gear 1, ±80
    for (k, j) in JOINTS.iter().enumerate() {
        let a = m.id(ObjType::Actuator, &indexed(j, 1)).unwrap();
        assert_eq!(a, ACT_DIM + k);
        assert_eq!(m.actuator_gear()[6 * a], 1.0);
        assert_eq!(&m.actuator_ctrlrange()[2 * a..2 * a + 2], &[-80.0, 80.0]);
    }
    // groups 0 terrain, 1 walkers, 2 package; every geom visible to mj_ray
    for g in 0..m.ngeom() {
        let name = m.label(ObjType::Geom, g);
        let group = match name.as_str() {
            "terrain" => 0,
            "package" => 2,
            _ => 1,
        };
        assert_eq!(m.geom_group()[g], group, "{name}");
        assert!(m.geom_rgba()[4 * g + 3] > 0.0, "{name} is invisible");
    }
    // a Data is small and the limits keep 2x headroom over long random rollouts
    assert!(m.nstack() <= 100_000 && m.nbuffer() < 200_000);
    let mut env = env_with(config);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let (mut con, mut efc, mut stack) = (0, 0, 0);
    for episode in 0..4 {
        env.reset(episode).unwrap();
        for _ in 0..200 {
            let a = random_actions(&env, &mut rng);
            if env.step(&a).unwrap().done() {
                break;
            }
        }
        let d = env.data();
        con = con.max(d.maxuse_con());
        efc = efc.max(d.maxuse_efc());
        stack = stack.max(d.maxuse_stack());
    }
    let m = env.model();
    assert!(2 * con < m.nconmax(), "contacts {con} of {}", m.nconmax());
    assert!(2 * efc < m.njmax(), "constraints {efc} of {}", m.njmax());
    assert!(2 * stack < m.nstack(), "stack {stack} of {}", m.nstack());
}

#[test]
fn motor_torque_is_bounded_and_a_free_joint_reaches_its_target_speed() {
    // the formula
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    for _ in 0..1000 {
        let a: f64 = rng.random_range(-1.0..1.0);
        let qd: f64 = rng.random_range(-20.0..20.0);
        let k: f64 = rng.random_range(0.0..500.0);
        let tau = motor::motor_torque(a, SPEED_HIP, qd, k);
        assert!(tau.abs() <= 80.0 * a.abs() + 1e-12);
    }
    assert_eq!(motor::motor_torque(0.0, SPEED_HIP, 3.0, 100.0), 0.0);
    // in the air: hip_L full, knee_R at 0.3 backwards, hip_R at 0.01, knee_L limp
    let config = MultiWalkerConfig {
        n_walkers: 1,
        terrain_length: 80,
        ..Default::default()
    };
    let mut env = flat_env(config, 5);
    let (x, _) = env.hull_position(0);
    env.pose_walker(0, [x, FLAT + 10.0, 0.0], [0.0, -0.8, 0.0, -0.1])
        .unwrap();
    env.place_package(x + 10.0, FLAT + 30.0, 0.0).unwrap();
    let act = [1.0, 0.0, 0.01, -0.3];
    let dofs: Vec<usize> = JOINTS
        .iter()
        .map(|j| {
            let id = env.model().id(ObjType::Joint, &indexed(j, 0)).unwrap();
            env.model().jnt_dofadr()[id] as usize
        })
        .collect();
    for _ in 0..5 {
        let step = env.step(&act).unwrap();
        assert!(!step.done());
        let ctrl = env.data().ctrl();
        for j in 0..4 {
            assert!(
                ctrl[j].abs() <= 80.0 * act[j].abs() + 1e-12,
                "motor {j}: {}",
                ctrl[j]
            );
        }
        assert_eq!(ctrl[1], 0.0, "a = 0 is limp");
        assert!(
            (ctrl[2].abs() - 0.8).abs() < 1e-12,
            "a small budget saturates"
        );
    }
    let qvel = env.data().qvel();
    let hip_l = qvel[dofs[0]];
    let knee_r = qvel[dofs[3]];
    assert!(
        (hip_l - SPEED_HIP).abs() < 0.02 * SPEED_HIP,
        "hip_L speed {hip_l}"
    );
    assert!(
        (knee_r + SPEED_KNEE).abs() < 0.02 * SPEED_KNEE,
        "knee_R speed {knee_r}"
    );
}

#[test]
fn observations_have_31_finite_entries_over_random_episodes() {
    let config = MultiWalkerConfig::default();
    let mut env = env_with(config.clone());
    assert_eq!(env.spec().obs_dim, 31);
    assert_eq!(env.spec().act_dim, 4);
    assert_eq!(env.spec().state_dim, 24 * config.n_walkers + 3);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for episode in 0..3 {
        let step = env.reset(20 + episode).unwrap();
        assert_eq!(step.alive, vec![0, 1, 2, 3]);
        assert_eq!(step.obs.len(), 4 * 31);
        for _ in 0..200 {
            let a = random_actions(&env, &mut rng);
            let step = env.step(&a).unwrap().clone();
            assert_eq!(step.obs.len(), step.alive.len() * OBS_DIM);
            assert!(step.obs.iter().all(|v| v.is_finite()));
            assert_eq!(step.reward.len(), step.acted.len());
            assert_eq!(
                step.agent_terms.len(),
                step.acted.len() * REWARD_TERMS.len()
            );
            for (r, row) in step.agent_terms.chunks(REWARD_TERMS.len()).enumerate() {
                assert_eq!(row.iter().sum::<f64>(), step.reward[r]);
            }
            assert!(step.left.iter().all(|id| step.acted.contains(id)));
            let state = env.state();
            assert_eq!(state.len(), 24 * config.n_walkers + 3);
            assert!(state.iter().all(|v| v.is_finite()));
            if step.done() {
                break;
            }
        }
    }
}

#[test]
fn terrain_follows_the_grass_algorithm_and_the_walkers_start_clear() {
    let config = MultiWalkerConfig::default();
    let mut env = env_with(config.clone());
    for seed in 0..5 {
        env.reset(seed).unwrap();
        let t = env.terrain().to_vec();
        assert_eq!(t.len(), config.terrain_length);
        assert!(t[..=20].iter().all(|&y| y == TERRAIN_HEIGHT));
        assert!(t.iter().all(|&y| y > 2.5 && y < 4.2), "{t:?}");
        // the heightfield holds the same chain
        let h = env.model().hfield_data(0).unwrap();
        for (c, &y) in t.iter().enumerate() {
            assert!((h[c] as f64 * TERRAIN_Z_TOP - y).abs() < 1e-5);
            assert_eq!(h[c], h[config.terrain_length + c]);
        }
        // nothing touches at the start
        assert_eq!(env.data().ncon(), 0);
    }
    // fixed terrain: the same chain for every seed; per episode: a new one
    let fixed = MultiWalkerConfig {
        terrain: TerrainMode::Fixed { seed: 5 },
        ..Default::default()
    };
    let mut a = env_with(fixed);
    a.reset(1).unwrap();
    let t1 = a.terrain().to_vec();
    a.reset(2).unwrap();
    assert_eq!(t1, a.terrain());
    env.reset(1).unwrap();
    let p1 = env.terrain().to_vec();
    env.reset(2).unwrap();
    assert_ne!(p1, env.terrain());
}

fn run_recorded(env: &mut MultiWalker, seed: u64, steps: usize) -> (Vec<u64>, Vec<u8>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 99);
    let mut bits: Vec<u64> = env
        .reset(seed)
        .unwrap()
        .obs
        .iter()
        .map(|v| v.to_bits())
        .collect();
    let mut bytes = env.state_bytes();
    for _ in 0..steps {
        let a = random_actions(env, &mut rng);
        let step = env.step(&a).unwrap();
        bits.extend(step.obs.iter().chain(&step.reward).map(|v| v.to_bits()));
        bits.extend(step.terminated.iter().map(|&t| t as u64));
        let done = step.done();
        bytes.extend(env.state_bytes());
        if done {
            break;
        }
    }
    (bits, bytes)
}

#[test]
fn same_seed_and_actions_are_bitwise_equal_and_another_seed_differs() {
    let config = MultiWalkerConfig::default();
    let mut a = env_with(config.clone());
    let mut b = env_with(config.clone());
    let ra = run_recorded(&mut a, 42, 80);
    // b has some history first
    run_recorded(&mut b, 7, 30);
    let rb = run_recorded(&mut b, 42, 80);
    assert!(ra == rb, "same seed and actions differ");
    let rc = run_recorded(&mut b, 43, 80);
    assert!(
        ra.0 != rc.0 && ra.1 != rc.1,
        "another seed gives the same episode"
    );
    // shared fixed terrain too
    let fixed = MultiWalkerConfig {
        terrain: TerrainMode::Fixed { seed: 3 },
        ..config
    };
    let mut c = env_with(fixed.clone());
    let mut d = env_with(fixed);
    assert!(run_recorded(&mut c, 5, 40) == run_recorded(&mut d, 5, 40));
}

#[test]
fn config_validation_names_the_key() {
    let key_of = |r: Result<MultiWalkerConfig, EnvError>| match r {
        Err(EnvError::Config { key, .. }) => key,
        other => panic!("expected a config error, got {other:?}"),
    };
    let check = |c: MultiWalkerConfig| match c.validate() {
        Err(EnvError::Config { key, .. }) => key,
        other => panic!("expected a config error, got {other:?}"),
    };
    let d = MultiWalkerConfig::default;
    assert_eq!(
        check(MultiWalkerConfig {
            n_walkers: 0,
            ..d()
        }),
        "n_walkers"
    );
    assert_eq!(check(MultiWalkerConfig { substeps: 0, ..d() }), "substeps");
    assert_eq!(
        check(MultiWalkerConfig {
            max_cycles: 0,
            ..d()
        }),
        "max_cycles"
    );
    assert_eq!(
        check(MultiWalkerConfig {
            terrain_length: 30,
            ..d()
        }),
        "terrain_length"
    );
    assert_eq!(
        check(MultiWalkerConfig {
            n_walkers: 20,
            ..d()
        }),
        "terrain_length"
    );
    assert_eq!(
        check(MultiWalkerConfig {
            motor_gain: 0.0,
            ..d()
        }),
        "motor_gain"
    );
    assert_eq!(
        check(MultiWalkerConfig {
            position_noise: -1.0,
            ..d()
        }),
        "position_noise"
    );
    assert_eq!(
        check(MultiWalkerConfig {
            fall_reward: f64::NAN,
            ..d()
        }),
        "fall_reward"
    );
    assert!(matches!(
        MultiWalker::new(MultiWalkerConfig { n_walkers: 0, ..d() }),
        Err(EnvError::Config { key, .. }) if key == "n_walkers"
    ));
    // TOML: unknown keys, wrong types, impossible values
    assert_eq!(key_of(MultiWalkerConfig::from_toml("bogus = 1")), "bogus");
    assert_eq!(
        key_of(MultiWalkerConfig::from_toml("n_walkers = \"four\"")),
        "n_walkers"
    );
    assert_eq!(
        key_of(MultiWalkerConfig::from_toml("substeps = 0")),
        "substeps"
    );
    assert_eq!(
        key_of(MultiWalkerConfig::from_toml("terrain = \"rocky\"")),
        "terrain"
    );
    assert_eq!(
        key_of(MultiWalkerConfig::from_toml(
            "terrain = { seed = 1, rocks = 2 }"
        )),
        "terrain"
    );
    assert_eq!(
        key_of(MultiWalkerConfig::from_toml(
            "max_cycles = 10\nshared_reward = 3"
        )),
        "shared_reward"
    );
    let c = MultiWalkerConfig::from_toml("n_walkers = 3\nterrain = { seed = 9 }").unwrap();
    assert_eq!(c.n_walkers, 3);
    assert_eq!(c.terrain, TerrainMode::Fixed { seed: 9 });
    let c = MultiWalkerConfig::from_toml("terrain = \"per_episode\"").unwrap();
    assert_eq!(c, MultiWalkerConfig::default());
    // round trip
    let text = toml::to_string(&MultiWalkerConfig {
        terrain: TerrainMode::Fixed { seed: 4 },
        ..d()
    })
    .unwrap();
    assert_eq!(
        MultiWalkerConfig::from_toml(&text).unwrap().terrain,
        TerrainMode::Fixed { seed: 4 }
    );
}

#[test]
fn non_finite_actions_are_refused_before_mujoco() {
    let mut env = env_with(MultiWalkerConfig::default());
    env.reset(1).unwrap();
    let before = env.state_bytes();
    let mut a = zeros(&env);
    a[6] = f64::NAN;
    match env.step(&a) {
        Err(EnvError::BadAction { agent, index, .. }) => assert_eq!((agent, index), (1, 2)),
        other => panic!("expected BadAction, got {other:?}"),
    }
    a[6] = f64::INFINITY;
    assert!(matches!(env.step(&a), Err(EnvError::BadAction { .. })));
    assert!(matches!(
        env.step(&a[..5]),
        Err(EnvError::ActionLength { .. })
    ));
    assert_eq!(
        before,
        env.state_bytes(),
        "a refused action changed the state"
    );
    // out-of-box entries are clipped and counted
    let mut a = zeros(&env);
    a[0] = 3.0;
    a[5] = -2.0;
    assert_eq!(env.step(&a).unwrap().clipped_actions, 2);
}

#[test]
fn a_blow_up_truncates_and_the_next_reset_is_clean() {
    let config = MultiWalkerConfig::default();
    let mut env = env_with(config.clone());
    env.reset(6).unwrap();
    // a hull 1e11 m away is a bad qpos for MuJoCo
    env.pose_walker(2, [1e11, 5.0, 0.0], [0.0; 4]).unwrap();
    let step = env.step(&zeros(&env)).unwrap();
    assert!(step.blowup && step.truncated && step.done());
    assert!(step.obs.iter().all(|v| v.is_finite()));
    assert_eq!(env.blowups(), 1);
    let mut fresh = env_with(config);
    fresh.reset(6).unwrap();
    env.reset(6).unwrap();
    assert_eq!(env.state_bytes(), fresh.state_bytes());
    assert_eq!(env.last(), fresh.last());
}

#[test]
fn bench_runs() {
    let sps = bench_steps_per_sec(200, 1);
    println!("multiwalker: {sps:.0} env steps/s");
    assert!(sps > 0.0);
}

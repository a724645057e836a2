//! Multi-Ant: local rewards add up to Ant-v5's reward (recomputed here from the state), the
//! observation index map, contact costs, the ring-ant generator.

mod common;

use smal::envs::multiant::{ring_ant_mjcf, MultiAnt, MultiAntConfig, RewardMode};
use smal::envs::MultiAgentEnv;

fn actions(t: usize, n: usize) -> Vec<f64> {
    (0..2 * n)
        .map(|j| (0.37 * t as f64 + 1.3 * j as f64).sin())
        .collect()
}

#[test]
fn local_rewards_sum_to_the_ant_v5_formula() {
    let mut env = MultiAnt::new(MultiAntConfig::default()).unwrap();
    env.reset(3).unwrap();
    let dt = env.spec().dt;
    assert!((dt - 0.05).abs() < 1e-15);
    let mut checked = 0;
    for t in 0..300 {
        let x0 = env.data().xpos()[3 * env.torso()];
        let a = actions(t, 4);
        let step = env.step(&a).unwrap().clone();
        let d = env.data();
        // Ant-v5, recomputed from the state
        let forward = (d.xpos()[3 * env.torso()] - x0) / dt;
        let z = d.qpos()[2];
        let healthy = (0.2..=1.0).contains(&z) && d.qpos().iter().all(|v| v.is_finite());
        let ctrl: f64 = 0.5 * a.iter().map(|v| v * v).sum::<f64>();
        let contact: f64 = 5e-4
            * d.cfrc_ext()
                .iter()
                .map(|f| f.clamp(-1.0, 1.0).powi(2))
                .sum::<f64>();
        let v5 = forward + if healthy { 1.0 } else { 0.0 } - ctrl - contact;
        let sum: f64 = step.reward.iter().sum();
        assert!((sum - v5).abs() < 1e-9, "t {t}: {sum} vs {v5}");
        assert!((step.team_reward - v5).abs() < 1e-9);
        // each agent's terms add up to its reward
        for (i, r) in step.reward.iter().enumerate() {
            let row: f64 = step.agent_terms[4 * i..4 * i + 4].iter().sum();
            assert!((row - r).abs() < 1e-12);
        }
        checked += 1;
        if step.done() {
            break;
        }
    }
    assert!(checked > 10);
}

#[test]
fn team_mode_pays_everyone_the_team_reward() {
    let cfg = MultiAntConfig {
        reward_mode: RewardMode::Team,
        ..MultiAntConfig::default()
    };
    let mut env = MultiAnt::new(cfg).unwrap();
    let mut local = MultiAnt::new(MultiAntConfig::default()).unwrap();
    env.reset(1).unwrap();
    local.reset(1).unwrap();
    for t in 0..20 {
        let s = env.step(&actions(t, 4)).unwrap().clone();
        let l = local.step(&actions(t, 4)).unwrap().clone();
        for r in &s.reward {
            assert!((r - l.team_reward).abs() < 1e-12);
        }
    }
}

#[test]
fn observation_index_map() {
    let mut env = MultiAnt::new(MultiAntConfig::default()).unwrap();
    assert_eq!(env.spec().obs_dim, 42);
    env.reset(5).unwrap();
    let step = env.step(&actions(0, 4)).unwrap().clone();
    let d = env.data();
    let (q, v, c) = (d.qpos(), d.qvel(), d.cfrc_ext());
    let clip = |x: f64| x.clamp(-1.0, 1.0);
    // leg 1 (front_left_leg): hip_1 qpos 7 / dof 6, ankle_1 qpos 8 / dof 7, bodies 2, 3, 4
    let o = step.obs_row(0, 42);
    assert_eq!(o[0], q[8]);
    assert_eq!(o[1], v[7]);
    for (k, b) in [2usize, 3, 4].iter().enumerate() {
        for f in 0..6 {
            assert_eq!(o[2 + 6 * k + f], clip(c[6 * b + f]));
        }
    }
    assert_eq!((o[20], o[21]), (q[7], v[6]));
    for f in 0..6 {
        assert_eq!(o[22 + f], clip(c[6 + f]));
    }
    // the other three hips in ascending leg number
    assert_eq!(&o[28..31], &[q[9], q[11], q[13]]);
    assert_eq!(&o[31..36], &q[2..7]);
    assert_eq!(&o[36..42], &v[0..6]);
    // leg 4 (right_back_leg) observes hips 1, 2, 3
    let o4 = step.obs_row(3, 42);
    assert_eq!((o4[0], o4[20]), (q[14], q[13]));
    assert_eq!(&o4[28..31], &[q[7], q[9], q[11]]);
}

#[test]
fn obsk_changes_the_observation_size() {
    for (k, dim) in [(0, 39), (1, 42), (2, 45)] {
        let env = MultiAnt::new(MultiAntConfig {
            agent_obsk: k,
            ..MultiAntConfig::default()
        })
        .unwrap();
        assert_eq!(env.spec().obs_dim, dim);
    }
}

#[test]
fn contact_cost_is_paid_once_feet_touch() {
    let mut env = MultiAnt::new(MultiAntConfig {
        reset_noise_scale: 0.0,
        ..MultiAntConfig::default()
    })
    .unwrap();
    env.reset(0).unwrap();
    let mut contact = 0.0;
    for _ in 0..40 {
        let s = env.step(&[0.0; 8]).unwrap();
        contact += s.terms[3];
    }
    assert!(contact < 0.0, "contact term {contact}");
}

#[test]
fn zero_reset_noise_gives_the_initial_state_exactly() {
    let mut env = MultiAnt::new(MultiAntConfig {
        reset_noise_scale: 0.0,
        ..MultiAntConfig::default()
    })
    .unwrap();
    env.reset(11).unwrap();
    assert_eq!(env.data().qpos(), env.model().qpos0());
    assert!(env.data().qvel().iter().all(|&v| v == 0.0));
}

#[test]
fn ring_ant_generator_matches_the_committed_file() {
    let committed = std::fs::read_to_string(common::root().join("models/ring_ant_10.xml")).unwrap();
    assert_eq!(ring_ant_mjcf(10), committed);
}

#[test]
fn ring_ants_of_any_size_work() {
    for legs in [3, 4, 6, 10] {
        let mut env = MultiAnt::new(MultiAntConfig {
            legs: Some(legs),
            ..MultiAntConfig::default()
        })
        .unwrap();
        assert_eq!(env.spec().max_agents, legs);
        assert_eq!(env.spec().obs_dim, 41, "legs {legs}");
        env.reset(2).unwrap();
        for t in 0..50 {
            let s = env.step(&actions(t, legs)).unwrap();
            assert!(s.obs.iter().all(|v| v.is_finite()));
            if s.done() {
                break;
            }
        }
    }
}

#[test]
fn bad_legs_are_refused_naming_the_key() {
    let e = MultiAnt::new(MultiAntConfig {
        legs: Some(2),
        ..MultiAntConfig::default()
    })
    .err()
    .unwrap();
    assert!(e.to_string().contains("legs"), "{e}");
}

#[test]
fn a_blow_up_truncates_is_counted_and_does_not_leak_into_the_next_episode() {
    let mut env = MultiAnt::new(MultiAntConfig::default()).unwrap();
    env.reset(4).unwrap();
    env.step(&[0.1; 8]).unwrap();
    env.data_mut().qvel_mut()[6] = f64::NAN;
    let s = env.step(&[0.1; 8]).unwrap().clone();
    assert!(s.blowup && s.truncated, "{s:?}");
    assert!(s.reward.iter().all(|&r| r == 0.0));
    assert!(s.obs.iter().all(|v| v.is_finite()));
    // the next episode is the same as a fresh env's
    let mut fresh = MultiAnt::new(MultiAntConfig::default()).unwrap();
    let a = env.reset(9).unwrap().clone();
    let b = fresh.reset(9).unwrap().clone();
    assert_eq!(a, b);
    for _ in 0..30 {
        let x = env.step(&[0.3; 8]).unwrap().clone();
        let y = fresh.step(&[0.3; 8]).unwrap().clone();
        assert_eq!(x, y);
        assert!(!x.blowup);
    }
    assert_eq!(env.state_bytes(), fresh.state_bytes());
}

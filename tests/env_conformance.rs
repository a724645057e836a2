//! One conformance test over every env (`ALL_ENVS`) and a generic model: shapes, finiteness,
//! agent-id bookkeeping, bad actions, truncation, seeding and thread-count independence.

mod common;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use smal::envs::registry::{make, ALL_ENVS};
use smal::envs::vec::VecEnv;
use smal::envs::{EnvError, MultiAgentEnv};

/// Every env under test: the registry's and the generic env on the bundled ant file.
fn all() -> Vec<String> {
    let mut v: Vec<String> = ALL_ENVS.iter().map(|s| s.to_string()).collect();
    v.push(common::ant_path().display().to_string());
    v
}

/// Runs one episode with seeded random actions; returns (obs bits, reward bits, state bytes)
/// per step, checking the contract along the way.
fn episode(
    env: &mut dyn MultiAgentEnv,
    seed: u64,
    zero: bool,
) -> Vec<(Vec<u64>, Vec<u64>, Vec<u8>)> {
    let spec = env.spec().clone();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xAC7);
    let first = env.reset(seed).unwrap().clone();
    assert_eq!(
        first.obs.len(),
        first.alive.len() * spec.obs_dim,
        "{}",
        spec.name
    );
    assert!(first.obs.iter().all(|v| v.is_finite()), "{}", spec.name);
    assert!(first.alive.windows(2).all(|w| w[0] < w[1]));
    assert_eq!(
        first.task,
        vec![0.0; spec.task_metrics.len()],
        "{}: task metrics are zeros after reset",
        spec.name
    );
    let mut seen: Vec<u32> = first.alive.clone();
    let mut alive = first.alive.clone();
    let mut out = vec![(bits(&first.obs), vec![], env.state_bytes())];
    for t in 1..=spec.max_steps {
        let actions: Vec<f64> = (0..alive.len() * spec.act_dim)
            .map(|_| {
                if zero {
                    0.0
                } else {
                    rng.random_range(-1.0..=1.0)
                }
            })
            .collect();
        let s = env.step(&actions).unwrap().clone();
        let name = &spec.name;
        assert_eq!(s.t, t);
        assert_eq!(s.acted, alive, "{name}: acted = alive at the start");
        assert_eq!(s.reward.len(), s.acted.len());
        assert_eq!(s.terminated.len(), s.acted.len());
        assert_eq!(s.agent_terms.len(), s.acted.len() * spec.reward_terms.len());
        assert_eq!(s.terms.len(), spec.reward_terms.len());
        assert_eq!(s.task.len(), spec.task_metrics.len(), "{name} t {t}");
        assert!(s.task.iter().all(|v| v.is_finite()), "{name} t {t}");
        assert!(s.reward.iter().all(|r| r.is_finite()), "{name} t {t}");
        assert!((s.team_reward - s.reward.iter().sum::<f64>()).abs() < 1e-9);
        assert_eq!(s.obs.len(), s.alive.len() * spec.obs_dim, "{name} t {t}");
        assert!(s.obs.iter().all(|v| v.is_finite()), "{name} t {t}");
        assert!(s.alive.windows(2).all(|w| w[0] < w[1]));
        assert!(s.alive.len() <= spec.max_agents);
        for id in &s.left {
            assert!(alive.contains(id), "{name}: left {id} was not alive");
            let k = s.acted.iter().position(|a| a == id).unwrap();
            assert!(s.terminated[k], "{name}: {id} left without terminated");
        }
        for id in &s.joined {
            assert!(!seen.contains(id), "{name}: joined id {id} reused");
            seen.push(*id);
        }
        assert_eq!(s.clipped_actions, 0);
        out.push((bits(&s.obs), bits(&s.reward), env.state_bytes()));
        if s.done() {
            if !s.alive.is_empty() {
                assert!(s.truncated);
            }
            if s.truncated && !s.blowup {
                assert_eq!(
                    t, spec.max_steps,
                    "{name}: truncated early without a blow-up"
                );
            }
            assert!(matches!(env.step(&actions), Err(EnvError::NotRunning)));
            return out;
        }
        assert!(t < spec.max_steps, "{name}: not truncated at max_steps");
        alive = s.alive.clone();
    }
    out
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn every_env_keeps_the_contract_over_random_and_zero_episodes() {
    for name in all() {
        let mut env = make(&name, None).unwrap_or_else(|e| panic!("{name}: {e}"));
        let spec = env.spec().clone();
        assert!(
            spec.obs_dim > 0 && spec.act_dim > 0 && spec.max_agents > 0,
            "{name}"
        );
        assert!(spec.dt > 0.0 && spec.max_steps > 0);
        assert!(
            !spec.task_metrics.is_empty(),
            "{name} names its task metrics"
        );
        for seed in [1, 2] {
            episode(env.as_mut(), seed, false);
        }
        episode(env.as_mut(), 3, true);
    }
}

#[test]
fn same_seed_same_bits_other_seed_differs_and_history_does_not_matter() {
    for name in all() {
        let mut a = make(&name, None).unwrap();
        let mut b = make(&name, None).unwrap();
        let ea = episode(a.as_mut(), 7, false);
        // b has a history first
        episode(b.as_mut(), 99, false);
        let eb = episode(b.as_mut(), 7, false);
        assert_eq!(ea, eb, "{name}: same seed, different bits");
        let ec = episode(b.as_mut(), 8, false);
        assert_ne!(ea, ec, "{name}: another seed gave the same episode");
    }
}

#[test]
fn bad_actions_are_errors_and_out_of_box_actions_are_clipped() {
    for name in all() {
        let mut env = make(&name, None).unwrap();
        let spec = env.spec().clone();
        let alive = env.reset(0).unwrap().alive.clone();
        let n = alive.len() * spec.act_dim;
        match env.step(&vec![0.0; n + 1]) {
            Err(EnvError::ActionLength { expected, got, .. }) => {
                assert_eq!((expected, got), (n, n + 1))
            }
            other => panic!("{name}: {:?}", other.map(|_| ())),
        }
        let mut a = vec![0.0; n];
        a[n - 1] = f64::NAN;
        match env.step(&a) {
            Err(EnvError::BadAction { agent, index, .. }) => {
                assert_eq!(agent, *alive.last().unwrap());
                assert_eq!(index, spec.act_dim - 1);
            }
            other => panic!("{name}: {:?}", other.map(|_| ())),
        }
        let mut a = vec![0.0; n];
        a[0] = 3.0;
        a[n - 1] = -2.0;
        let s = env.step(&a).unwrap();
        assert_eq!(s.clipped_actions, 2, "{name}");
    }
}

#[test]
fn thread_count_does_not_change_results() {
    for name in all() {
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut v = VecEnv::make(&name, None, 3).unwrap();
                v.reset(5).unwrap();
                let mut rng = ChaCha8Rng::seed_from_u64(1);
                let mut trace = Vec::new();
                for _ in 0..60 {
                    let actions: Vec<Vec<f64>> = v
                        .envs()
                        .iter()
                        .map(|e| {
                            let n = e.last().alive.len() * e.spec().act_dim;
                            (0..n).map(|_| rng.random_range(-1.0..=1.0)).collect()
                        })
                        .collect();
                    v.step(&actions).unwrap();
                    trace.push(v.envs().iter().map(|e| e.state_bytes()).collect::<Vec<_>>());
                }
                trace
            })
        };
        assert_eq!(run(1), run(2), "{name}");
    }
}

#[test]
fn unknown_env_lists_the_valid_names() {
    let e = make("watreworld", None).err().unwrap();
    let s = e.to_string();
    for name in ALL_ENVS {
        assert!(s.contains(name), "{s}");
    }
}

#[test]
fn config_errors_name_the_key() {
    let e = make("multiant", Some("legs = 2\n")).err().unwrap();
    assert!(
        matches!(&e, EnvError::Config { key, .. } if key == "legs"),
        "{e}"
    );
    let e = make("multiant", Some("frame_skp = 4\n")).err().unwrap();
    assert!(
        matches!(&e, EnvError::Config { key, .. } if key == "frame_skp"),
        "{e}"
    );
    let e = make("multiant", Some("max_steps = \"long\"\n"))
        .err()
        .unwrap();
    assert!(
        matches!(&e, EnvError::Config { key, .. } if key == "max_steps"),
        "{e}"
    );
}

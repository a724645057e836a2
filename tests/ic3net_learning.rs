//! IC3Net learns the tiny `signal` env in seconds and beats a uniform random policy by a fixed
//! margin, at fixed seeds, evaluated (deterministically) on the same episode seeds.
//!
//! `signal` (3 agents, 4 steps): the listeners cannot see the goal, so without messages their
//! best action is 0 (team return −7.68); uniform random actions give ≈ −11.7; with messages
//! (which arrive one step later, and not before the first gates are sampled) a listener can
//! reach reward 0 from the second step on. At this seed IC3Net learns to talk (the gates open)
//! and beats the best policy without messages too; at other seeds it may settle on silence,
//! which still beats random (the gate is trained by REINFORCE alone, with C = 0 at init).

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use smal::algos::ic3net::{evaluate, Ic3netConfig, RunSpec, Trainer};
use smal::algos::smal::train::NullObserver;
use smal::envs::registry;
use smal::envs::vec::copy_seed;

const ENV: &str = "n_agents = 3\nepisode_len = 4";
const EVAL_SEED: u64 = 999;
const EPISODES: usize = 40;

fn random_return() -> f64 {
    let mut e = registry::make("signal", Some(ENV)).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut total = 0.0;
    for k in 0..EPISODES {
        e.reset(copy_seed(EVAL_SEED, k as u64)).unwrap();
        loop {
            let n = e.last().alive.len() * e.spec().act_dim;
            let a: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let s = e.step(&a).unwrap();
            total += s.team_reward;
            if s.done() {
                break;
            }
        }
    }
    total / EPISODES as f64
}

fn trained(steps: u64) -> (f64, f64) {
    let spec = RunSpec {
        env: "signal".into(),
        env_toml: ENV.into(),
        seed: 1,
        steps,
        ic3net: Ic3netConfig {
            hidden: 64,
            batch_steps: 400,
            lr: 3e-3,
            ..Default::default()
        },
    };
    let mut tr = Trainer::new(spec).unwrap();
    tr.run(&mut NullObserver).unwrap();
    let ev = evaluate(&mut tr, EPISODES, EVAL_SEED).unwrap();
    (ev.return_mean, ev.edges_mean)
}

#[test]
fn ic3net_beats_random_on_signal() {
    let r = random_return();
    let (t, edges) = trained(20_000);
    eprintln!("signal: random {r:.3}, ic3net {t:.3} (talking pairs per step {edges:.2})");
    assert!(t > r + 3.0, "ic3net {t} vs random {r}");
    // messages: better than the silent optimum −7.68, with open gates
    assert!(t > -6.0 && edges > 1.0, "ic3net {t}, talking pairs {edges}");
}

#[test]
fn ic3net_run_does_not_depend_on_the_thread_count() {
    let run = |threads: usize| {
        let spec = RunSpec {
            env: "signal".into(),
            env_toml: ENV.into(),
            seed: 4,
            steps: 1200,
            ic3net: Ic3netConfig {
                hidden: 16,
                batch_steps: 200,
                ..Default::default()
            },
        };
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut tr = Trainer::new(spec).unwrap();
            tr.run(&mut NullObserver).unwrap();
            assert_eq!(tr.counters.updates, 6);
            smal::algos::ic3net::checkpoint::to_bytes(&tr, true).unwrap()
        })
    };
    let one = run(1);
    assert!(one == run(3), "1 and 3 threads give different checkpoints");
}

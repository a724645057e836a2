//! MADDPG and C-MADDPG learn the tiny test envs in seconds and beat a uniform random policy by
//! a fixed margin, at fixed seeds, evaluated on the same episode seeds.
//!
//! - `signal` (3 agents, 4 steps): the listeners cannot see the goal, so without messages
//!   their best action is 0 (team return −7.68); uniform random actions give ≈ −11.7.
//! - `share` (3 agents, 4 steps): only a team reward pays the helper to act (team return 6 at
//!   a_helper = 1); random ≈ −0.9; MADDPG's local rewards give ≈ 0.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use smal::algos::maddpg::config::{ActorMode, MaddpgConfig};
use smal::algos::maddpg::{evaluate, RunSpec, Trainer};
use smal::algos::smal::train::NullObserver;
use smal::envs::registry;
use smal::envs::vec::copy_seed;

const ENV: &str = "n_agents = 3\nepisode_len = 4";
const EVAL_SEED: u64 = 999;
const EPISODES: usize = 40;

fn random_return(env: &str) -> f64 {
    let mut e = registry::make(env, Some(ENV)).unwrap();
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

fn trained_return(env: &str, cfg: MaddpgConfig, steps: u64) -> f64 {
    let spec = RunSpec {
        env: env.into(),
        env_toml: ENV.into(),
        seed: 1,
        steps,
        maddpg: MaddpgConfig {
            hidden: 32,
            warmup: 200,
            batch: 64,
            update_every: 4,
            buffer: 20_000,
            ..cfg
        },
    };
    let mut tr = Trainer::new(spec).unwrap();
    tr.run(&mut NullObserver).unwrap();
    evaluate(&mut tr, EPISODES, EVAL_SEED).unwrap().return_mean
}

#[test]
fn maddpg_gaussian_beats_random_on_signal() {
    let (r, t) = (
        random_return("signal"),
        trained_return("signal", MaddpgConfig::default(), 3000),
    );
    eprintln!("signal: random {r:.3}, maddpg gaussian {t:.3}");
    assert!(t > r + 3.0, "maddpg {t} vs random {r}");
}

#[test]
fn maddpg_tanh_beats_random_on_signal() {
    let cfg = MaddpgConfig {
        actor: ActorMode::Tanh,
        noise_anneal_steps: 3000,
        ..Default::default()
    };
    let (r, t) = (random_return("signal"), trained_return("signal", cfg, 3000));
    eprintln!("signal: random {r:.3}, maddpg tanh {t:.3}");
    assert!(t > r + 3.0, "maddpg tanh {t} vs random {r}");
}

#[test]
fn cmaddpg_team_reward_beats_random_and_maddpg_on_share() {
    let r = random_return("share");
    let c = trained_return(
        "share",
        MaddpgConfig {
            centralised: true,
            ..Default::default()
        },
        3000,
    );
    let m = trained_return("share", MaddpgConfig::default(), 3000);
    eprintln!("share: random {r:.3}, maddpg {m:.3}, cmaddpg {c:.3}");
    assert!(c > r + 4.0, "cmaddpg {c} vs random {r}");
    // the helper acts only under the team reward
    assert!(c > m + 4.0, "cmaddpg {c} vs maddpg {m}");
}

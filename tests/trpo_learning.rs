//! PS-TRPO learns the tiny test envs in seconds and beats a uniform random policy by a fixed
//! margin, at fixed seeds, evaluated (Gaussian mean) on the same episode seeds.
//!
//! - `signal` (3 agents, 4 steps): without messages a listener's best action is 0 (team
//!   return −7.68); uniform random actions give ≈ −11.7.
//! - `share` (3 agents, 4 steps): only a team reward pays the helper to act (team return 6 at
//!   a_helper = 1); random ≈ −0.4 at these seeds; local rewards (shared, concurrent) give ≈ 0; the
//!   centralised policy on the team reward learns to help.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use smal::algos::smal::train::NullObserver;
use smal::algos::trpo::config::{Sharing, TrpoConfig};
use smal::algos::trpo::{evaluate, RunSpec, Trainer};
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

fn trained_return(env: &str, cfg: TrpoConfig, steps: u64) -> f64 {
    let spec = RunSpec {
        env: env.into(),
        env_toml: ENV.into(),
        seed: 1,
        steps,
        trpo: TrpoConfig {
            hidden: 32,
            batch: 480,
            ..cfg
        },
    };
    let mut tr = Trainer::new(spec).unwrap();
    tr.run(&mut NullObserver).unwrap();
    evaluate(&mut tr, EPISODES, EVAL_SEED).unwrap().return_mean
}

#[test]
fn ps_trpo_beats_random_on_signal() {
    let (r, t) = (
        random_return("signal"),
        trained_return("signal", TrpoConfig::default(), 8000),
    );
    eprintln!("signal: random {r:.3}, ps-trpo {t:.3}");
    assert!(t > r + 3.0, "trpo {t} vs random {r}");
}

#[test]
fn trpo_baselines_preset_beats_random_on_signal() {
    let (r, t) = (
        random_return("signal"),
        trained_return("signal", TrpoConfig::trpo_baselines(), 8000),
    );
    eprintln!("signal: random {r:.3}, trpo_baselines {t:.3}");
    assert!(t > r + 3.0, "trpo_baselines {t} vs random {r}");
}

#[test]
fn centralised_team_reward_beats_random_and_shared_on_share() {
    let r = random_return("share");
    let c = trained_return(
        "share",
        TrpoConfig {
            sharing: Sharing::Centralised,
            ..Default::default()
        },
        8000,
    );
    let s = trained_return("share", TrpoConfig::default(), 8000);
    let k = trained_return(
        "share",
        TrpoConfig {
            sharing: Sharing::Concurrent,
            ..Default::default()
        },
        8000,
    );
    eprintln!("share: random {r:.3}, shared {s:.3}, concurrent {k:.3}, centralised {c:.3}");
    assert!(c > r + 4.0, "centralised {c} vs random {r}");
    // the helper acts only under the team reward
    assert!(c > s + 4.0, "centralised {c} vs shared {s}");
    // local rewards: nobody pays for the others, so everyone drifts towards staying still
    // (≈ 0); within this budget that only just beats random (the clear margins are the
    // centralised ones above and the signal tests)
    assert!(s > r && k > r, "shared {s} / concurrent {k} vs random {r}");
}

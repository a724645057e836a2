//! Learning tests on the tiny envs of `envs::fast`, seconds each: messages carry information
//! that one agent alone cannot have, shared rewards pay an agent for helping another, and the
//! sparsity penalty λ removes edges.

use smal::algos::core::{evaluate, NullObserver};
use smal::algos::smal::config::{GraphSchedule, SmalConfig};
use smal::algos::smal::{RunSpec, Trainer};

const SEEDS: [u64; 3] = [1, 2, 3];

fn small(steps: u64) -> SmalConfig {
    SmalConfig {
        hidden: 32,
        h_dim: 4,
        m_dim: 4,
        g_dim: 8,
        warmup: 200,
        update_every: 2,
        batch: 64,
        buffer: 20_000,
        lr_policy: 3e-3,
        lr_critic: 3e-3,
        gamma: 0.5,
        checkpoint_every: (steps as usize) * 10,
        checkpoint_replay: false,
        // the thresholds below were set for the replay learner
        learner: smal::algos::smal::config::Learner::Ac,
        ..Default::default()
    }
}

// trains and returns (mean eval return, mean eval edges)
fn train(env: &str, env_toml: &str, cfg: SmalConfig, seed: u64, steps: u64) -> (f64, f64) {
    let spec = RunSpec {
        env: env.into(),
        env_toml: env_toml.into(),
        seed,
        steps,
        algo: cfg,
    };
    let mut tr = Trainer::new(spec).expect("trainer");
    tr.run(&mut NullObserver).expect("train");
    let ev = evaluate(&mut tr, 50, 1000 + seed).expect("eval");
    (ev.return_mean, ev.edges_mean)
}

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

#[test]
fn messages_solve_the_signalling_task() {
    let steps = 6000;
    let (mut with, mut without) = (Vec::new(), Vec::new());
    for s in SEEDS {
        with.push(train("signal", "", small(steps), s, steps).0);
        let cfg = SmalConfig {
            share_messages: false,
            ..small(steps)
        };
        without.push(train("signal", "", cfg, s, steps).0);
    }
    eprintln!("signal: with messages {with:?}, without {without:?}");
    // 4 steps of −0.64 without information; with messages only the first step must guess
    assert!(
        mean(&with) > mean(&without) + 1.0,
        "with {with:?} without {without:?}"
    );
    for (w, o) in with.iter().zip(&without) {
        assert!(w > o, "every seed: with {w} without {o}");
    }
}

#[test]
fn shared_rewards_pay_the_helper() {
    let steps = 3000;
    let (mut with, mut without) = (Vec::new(), Vec::new());
    for s in SEEDS {
        with.push(train("share", "", small(steps), s, steps).0);
        let cfg = SmalConfig {
            share_rewards: false,
            ..small(steps)
        };
        without.push(train("share", "", cfg, s, steps).0);
    }
    eprintln!("share: with shared rewards {with:?}, without {without:?}");
    // per step ≈ 1.5 with sharing (helper acts ≈ 1) and ≈ 0 without
    assert!(
        mean(&with) > mean(&without) + 2.0,
        "with {with:?} without {without:?}"
    );
    for (w, o) in with.iter().zip(&without) {
        assert!(w > o, "every seed: with {w} without {o}");
    }
}

#[test]
fn sparsity_penalty_removes_edges() {
    let steps = 3000;
    let env = "n_agents = 3";
    let graph = GraphSchedule {
        infer_every: 1,
        train_every: 4,
    };
    let (mut dense, mut sparse) = (Vec::new(), Vec::new());
    for s in SEEDS {
        let cfg = SmalConfig {
            graph_schedule: graph.clone(),
            ..small(steps)
        };
        dense.push(train("signal", env, cfg, s, steps).1);
        let cfg = SmalConfig {
            graph_schedule: graph.clone(),
            lambda: 1.0,
            ..small(steps)
        };
        sparse.push(train("signal", env, cfg, s, steps).1);
    }
    eprintln!("edges: lambda 0 {dense:?}, lambda 1 {sparse:?}");
    for (d, s) in dense.iter().zip(&sparse) {
        assert!(s < d, "every seed: lambda 1 gives {s} edges, lambda 0 {d}");
    }
    assert!(
        mean(&sparse) < 0.5 * mean(&dense),
        "{sparse:?} vs {dense:?}"
    );
}

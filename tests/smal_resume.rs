//! A run interrupted and resumed from its last resumable checkpoint gives the same metrics and
//! the same final parameters as a run straight through, bit for bit (single thread).

use smal::algos::smal::config::{GraphSchedule, Learner};
use smal::algos::smal::run::{train_in_dir, Quiet};
use smal::algos::smal::train::stores;
use smal::algos::smal::{RunSpec, SmalConfig};

fn spec(learner: Learner, steps: u64) -> RunSpec {
    RunSpec {
        env: "signal".into(),
        env_toml: "n_agents = 3\nepisode_len = 5".into(),
        seed: 7,
        steps,
        smal: SmalConfig {
            learner,
            hidden: 16,
            h_dim: 3,
            m_dim: 3,
            g_dim: 4,
            warmup: 50,
            update_every: 5,
            batch: 32,
            buffer: 2000,
            checkpoint_every: 100,
            graph_schedule: GraphSchedule {
                infer_every: 2,
                train_every: 30,
            },
            pg: smal::algos::smal::config::PgConfig {
                rollout: 40,
                ..Default::default()
            },
            ..Default::default()
        },
    }
}

// every column but the wall-clock speed
fn strip_sps(text: &str) -> String {
    text.lines()
        .map(|l| l.rsplit_once(',').map_or(l, |(a, _)| a).to_string())
        .collect::<Vec<_>>()
        .join("\n")
}

fn check(learner: Learner) {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("straight"), tmp.path().join("resumed"));
    let full = spec(learner, 430);
    let tr_a = train_in_dir(&a, Some((&full, "")), None, &mut Quiet).unwrap();
    // interrupted at 260 (mid-episode: the final checkpoint there is not a resume point)
    let part = spec(learner, 263);
    train_in_dir(&b, Some((&part, "")), None, &mut Quiet).unwrap();
    let tr_b = train_in_dir(&b, None, Some(Some(430)), &mut Quiet).unwrap();
    assert_eq!(tr_a.counters, tr_b.counters);
    let ep_a = std::fs::read_to_string(a.join("episodes.csv")).unwrap();
    let ep_b = std::fs::read_to_string(b.join("episodes.csv")).unwrap();
    assert!(ep_a.lines().count() > 50);
    assert_eq!(ep_a, ep_b);
    let up_a = std::fs::read_to_string(a.join("updates.csv")).unwrap();
    let up_b = std::fs::read_to_string(b.join("updates.csv")).unwrap();
    assert!(up_a.lines().count() > 5);
    assert_eq!(strip_sps(&up_a), strip_sps(&up_b));
    for (sa, sb) in stores(&tr_a).iter().zip(stores(&tr_b).iter()) {
        for id in sa.ids() {
            let (x, y) = (sa.value(id), sb.value(id));
            assert!(
                x.iter()
                    .zip(y.iter())
                    .all(|(p, q)| p.to_bits() == q.to_bits()),
                "{} differs",
                sa.name(id)
            );
        }
    }
}

#[test]
fn resumed_ac_run_equals_straight_run() {
    check(Learner::Ac);
}

#[test]
fn resumed_pg_run_equals_straight_run() {
    check(Learner::Pg);
}

//! A run interrupted and resumed from its last resumable checkpoint gives the same metrics and
//! the same final parameters as a run straight through, bit for bit; and a run's bits do not
//! depend on the thread count (the update shards are fixed by the config).

use smal::algos::smal::config::{GraphSchedule, Learner};
use smal::algos::smal::run::{train_in_dir, Quiet};
use smal::algos::smal::train::stores;
use smal::algos::smal::{RunSpec, SmalConfig};

mod common;
use common::{on_threads, strip_sps};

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

#[test]
fn a_run_is_the_same_on_1_and_3_threads() {
    for learner in [Learner::Ac, Learner::Pg] {
        let run = |threads: usize| {
            let mut s = spec(learner, 300);
            s.smal.shards = 3;
            let (tr, up) = on_threads(threads, |dir| {
                let tr = train_in_dir(dir, Some((&s, "")), None, &mut Quiet).unwrap();
                (
                    tr,
                    std::fs::read_to_string(dir.join("updates.csv")).unwrap(),
                )
            });
            let bits: Vec<u32> = stores(&tr)
                .iter()
                .flat_map(|st| {
                    st.ids()
                        .flat_map(|id| st.value(id).iter().map(|x| x.to_bits()).collect::<Vec<_>>())
                        .collect::<Vec<_>>()
                })
                .collect();
            (strip_sps(&up), bits)
        };
        let (u1, b1) = run(1);
        let (u3, b3) = run(3);
        assert!(u1.lines().count() > 5);
        assert_eq!(u1, u3, "{learner:?}");
        assert!(
            b1 == b3,
            "{learner:?}: parameters differ between 1 and 3 threads"
        );
    }
}

//! A MADDPG (or C-MADDPG) run interrupted and resumed from its last resumable checkpoint gives
//! the same metrics and the same final parameters as a run straight through, bit for bit.

use smal::algos::maddpg::config::{ActorMode, MaddpgConfig};
use smal::algos::maddpg::{train_in_dir, RunSpec, Trainer};
use smal::algos::run::Quiet;

mod common;
use common::{on_threads, strip_sps};

fn spec(cfg: &MaddpgConfig, steps: u64) -> RunSpec {
    RunSpec {
        env: "signal".into(),
        env_toml: "n_agents = 3\nepisode_len = 5".into(),
        seed: 7,
        steps,
        maddpg: MaddpgConfig {
            hidden: 16,
            warmup: 50,
            update_every: 5,
            batch: 32,
            buffer: 2000,
            checkpoint_every: 100,
            ..cfg.clone()
        },
    }
}

fn params(tr: &Trainer) -> Vec<(String, Vec<u32>)> {
    let mut out = Vec::new();
    for (k, g) in tr.groups.iter().enumerate() {
        for (role, s) in [
            ("actor", &g.actor),
            ("critic", &g.critic),
            ("actor_target", &g.actor_target),
            ("critic_target", &g.critic_target),
        ] {
            for id in s.ids() {
                out.push((
                    format!("g{k}.{role}.{}", s.name(id)),
                    s.value(id).iter().map(|v| v.to_bits()).collect(),
                ));
            }
        }
    }
    out
}

fn check(cfg: MaddpgConfig) {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("straight"), tmp.path().join("resumed"));
    let tr_a = train_in_dir(&a, Some((&spec(&cfg, 430), "")), None, &mut Quiet).unwrap();
    // interrupted at 263 (mid-episode: the final checkpoint there is not a resume point)
    train_in_dir(&b, Some((&spec(&cfg, 263), "")), None, &mut Quiet).unwrap();
    let tr_b = train_in_dir(&b, None, Some(Some(430)), &mut Quiet).unwrap();
    assert_eq!(tr_a.counters, tr_b.counters);
    let ep_a = std::fs::read_to_string(a.join("episodes.csv")).unwrap();
    let ep_b = std::fs::read_to_string(b.join("episodes.csv")).unwrap();
    assert!(ep_a.lines().count() > 50);
    assert_eq!(ep_a, ep_b);
    let up_a = std::fs::read_to_string(a.join("updates.csv")).unwrap();
    let up_b = std::fs::read_to_string(b.join("updates.csv")).unwrap();
    assert!(up_a.lines().count() > 50);
    assert_eq!(strip_sps(&up_a), strip_sps(&up_b));
    let (pa, pb) = (params(&tr_a), params(&tr_b));
    assert_eq!(pa.len(), pb.len());
    for ((na, va), (_, vb)) in pa.iter().zip(&pb) {
        assert!(va == vb, "{na} differs");
    }
    // and the run moved: the actors are no longer their init
    let fresh = params(&Trainer::new(spec(&cfg, 430)).unwrap());
    assert!(pa.iter().zip(&fresh).any(|((_, x), (_, y))| x != y));
}

#[test]
fn resumed_maddpg_run_equals_straight_run() {
    check(MaddpgConfig::default());
}

#[test]
fn resumed_cmaddpg_tanh_run_equals_straight_run() {
    check(MaddpgConfig {
        centralised: true,
        actor: ActorMode::Tanh,
        ..Default::default()
    });
}

#[test]
fn a_maddpg_run_is_the_same_on_1_and_3_threads() {
    // the groups update in parallel, each with its own noise stream seeded in group order
    let run = |threads: usize| {
        let s = spec(&MaddpgConfig::default(), 300);
        on_threads(threads, |dir| {
            let tr = train_in_dir(dir, Some((&s, "")), None, &mut Quiet).unwrap();
            let up = std::fs::read_to_string(dir.join("updates.csv")).unwrap();
            (strip_sps(&up), params(&tr))
        })
    };
    let (u1, p1) = run(1);
    let (u3, p3) = run(3);
    assert!(u1.lines().count() > 20);
    assert_eq!(u1, u3);
    for ((name, a), (_, b)) in p1.iter().zip(&p3) {
        assert!(a == b, "{name} differs between 1 and 3 threads");
    }
}

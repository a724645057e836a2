//! Bitwise determinism of MuJoCo through the safe layer: replay, threads, snapshots.

mod common;

use common::{ant_path, bits, ctrl};
use smal::mujoco::{Data, Model};
use std::sync::Arc;

/// Steps `steps` times with the deterministic control; returns (qpos, qvel) bits per step.
fn rollout(
    data: &mut Data<impl std::ops::Deref<Target = Model>>,
    start: usize,
    steps: usize,
) -> Vec<(Vec<u64>, Vec<u64>)> {
    let nu = data.model().nu();
    let mut out = Vec::with_capacity(steps);
    for i in start..start + steps {
        let c: Vec<f64> = (0..nu).map(|j| ctrl(i, j)).collect();
        data.step_with_ctrl(&c, 1).expect("step");
        out.push((bits(data.qpos()), bits(data.qvel())));
    }
    out
}

#[test]
fn library_is_2_2_2() {
    smal::mujoco::init().expect("init");
    assert_eq!(smal::mujoco::library_version(), 222);
    assert_eq!(smal::mujoco::sys::mjVERSION_HEADER, 222);
    assert_eq!(smal::mujoco::library_version_string(), "2.2.2");
}

#[test]
fn same_controls_give_the_same_bits() {
    let model = Model::load(ant_path()).unwrap();
    let mut a = Data::new(&model).unwrap();
    let mut b = Data::new(&model).unwrap();
    let ra = rollout(&mut a, 0, 2000);
    let rb = rollout(&mut b, 0, 2000);
    assert_eq!(ra, rb);
    // the ant really moved: the trajectory is not trivially constant
    assert_ne!(ra[0], ra[1999]);
    // a reset and a replay on a used data match a fresh one
    a.reset().unwrap();
    assert_eq!(rollout(&mut a, 0, 2000), ra);
}

#[test]
fn threads_with_own_data_match_the_serial_run() {
    let model = Arc::new(Model::load(ant_path()).unwrap());
    let mut serial = Data::new(model.clone()).unwrap();
    let expected = rollout(&mut serial, 0, 1500);
    let handles: Vec<_> = (0..2)
        .map(|_| {
            let m = model.clone();
            std::thread::spawn(move || {
                let mut d = Data::new(m).unwrap();
                rollout(&mut d, 0, 1500)
            })
        })
        .collect();
    for h in handles {
        assert_eq!(h.join().unwrap(), expected);
    }
}

#[test]
fn snapshot_restore_replays_exactly() {
    let model = Model::load(ant_path()).unwrap();
    let mut d = Data::new(&model).unwrap();
    rollout(&mut d, 0, 300);
    let snap = d.snapshot().unwrap();
    let first = rollout(&mut d, 300, 500);
    d.restore(&snap).unwrap();
    let second = rollout(&mut d, 300, 500);
    assert_eq!(first, second);
    // a clone continues identically too
    d.restore(&snap).unwrap();
    let mut c = d.try_clone().unwrap();
    assert_eq!(rollout(&mut c, 300, 200), first[..200].to_vec());
}

#[test]
fn copying_only_positions_is_not_enough_but_warmstart_is() {
    // qacc_warmstart is part of the state: copying qpos, qvel, act, time and the warm start
    // into a fresh data reproduces the run bitwise
    let model = Model::load(ant_path()).unwrap();
    let mut d = Data::new(&model).unwrap();
    rollout(&mut d, 0, 400);
    let mut e = Data::new(&model).unwrap();
    e.qpos_mut().copy_from_slice(d.qpos());
    e.qvel_mut().copy_from_slice(d.qvel());
    e.act_mut().copy_from_slice(d.act());
    e.qacc_warmstart_mut().copy_from_slice(d.qacc_warmstart());
    e.set_time(d.time());
    assert_eq!(rollout(&mut d, 400, 300), rollout(&mut e, 400, 300));
}

#[test]
fn bundled_models_stay_within_their_buffers() {
    // the <size> limits of every bundled model keep >= 2x headroom over a long random rollout
    for name in smal::models::bundled_models() {
        let model = smal::models::Source::Bundled(name).load().unwrap();
        let mut d = Data::new(&model).unwrap();
        let nu = model.nu();
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        for i in 0..20_000 {
            let c: Vec<f64> = (0..nu)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    (x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
                })
                .collect();
            d.step_with_ctrl(&c, 1).unwrap();
            if i % 1000 == 999 && d.qpos()[2] < 0.3 {
                d.reset().unwrap();
            }
        }
        let (s, c, e) = (d.maxuse_stack(), d.maxuse_con(), d.maxuse_efc());
        assert!(
            s * 2 < model.nstack(),
            "{name}: stack {s} of {}",
            model.nstack()
        );
        assert!(
            c * 2 < model.nconmax(),
            "{name}: contacts {c} of {}",
            model.nconmax()
        );
        assert!(
            e * 2 < model.njmax(),
            "{name}: constraints {e} of {}",
            model.njmax()
        );
        let w = d.warnings();
        assert_eq!((w.contact_full, w.constraint_full), (0, 0), "{name}");
        eprintln!("{name}: stack {s}, contacts {c}, constraints {e}");
    }
}

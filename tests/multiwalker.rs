//! Multi-Walker tests.

use smal::envs::multiwalker::*;
use smal::envs::MultiAgentEnv;

#[test]
#[ignore]
fn explore() {
    let mut env = MultiWalker::new(MultiWalkerConfig::default()).unwrap();
    let m = env.model();
    println!(
        "nstack {} nbuffer {} ngeom {} nbody {}",
        m.nstack(),
        m.nbuffer(),
        m.ngeom(),
        m.nbody()
    );
    println!("mass {:?}", m.body_mass());
    println!("inertia {:?}", m.body_inertia());
    let s = env.reset(1).unwrap();
    println!("obs0 {:?}", &s.obs[..31]);
    let mut maxc = 0;
    let mut maxe = 0;
    let mut maxs = 0;
    for ep in 0..5u64 {
        env.reset(ep).unwrap();
        let mut ret = 0.0;
        for t in 0..500 {
            let n = env.last().alive.len();
            let a: Vec<f64> = (0..4 * n)
                .map(|k| ((t * 7 + k * 13 + ep as usize) as f64).sin())
                .collect();
            let s = env.step(&a).unwrap();
            ret += s.team_reward;
            if s.done() {
                println!(
                    "ep {ep} ended t={} alive {:?} left {:?} trunc {} rew {:?}",
                    s.t, s.alive, s.left, s.truncated, s.reward
                );
                break;
            }
        }
        let d = env.data();
        maxc = maxc.max(d.maxuse_con());
        maxe = maxe.max(d.maxuse_efc());
        maxs = maxs.max(d.maxuse_stack());
        println!("ep {ep} return {ret} pkg {:?}", env.package_pose());
    }
    println!("maxuse con {maxc} efc {maxe} stack {maxs}");
    // zero actions
    env.reset(3).unwrap();
    for t in 0..100 {
        let n = env.last().alive.len();
        let s = env.step(&vec![0.0; 4 * n]).unwrap().clone();
        if t % 10 == 0 || s.done() {
            println!(
                "zero t={} alive {:?} hull0 {:?} pkg {:?} ncon {}",
                s.t,
                s.alive,
                env.hull_position(0),
                env.package_pose(),
                env.data().ncon()
            );
        }
        if s.done() {
            break;
        }
    }
    println!("sps {}", bench_steps_per_sec(2000, 1));
}

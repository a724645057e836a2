//! Finite differences (f64, central) of the whole IC3Net episode loss w.r.t. every parameter
//! group: encoder, comm matrix C, LSTM, mean head, log σ, gate head and value head. A tiny
//! instance: 4 slots, 6 steps, gates open so messages flow, agent 2 leaves after step 2 and
//! agent 3 joins at step 2 (h = 0, gate 0). BPTT is not truncated here (the finite differences
//! see the full dependence); a second test shows that truncation cuts it.

use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use smal::algos::ic3net::losses::{advantages, sequence_loss, LossCoefs, SeqStep};
use smal::algos::ic3net::networks::{build, Net};
use smal::nn::gradcheck::{compare, numeric_param_gradient, STEP};
use smal::nn::params::ParamStore;

const M: usize = 4;
const T: usize = 6;

fn rand_mat(r: usize, c: usize, s: f64, rng: &mut ChaCha8Rng) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.random_range(-s..s))
}

fn alive(s: usize, t: usize) -> bool {
    match s {
        2 => t <= 2,
        3 => t >= 2,
        _ => true,
    }
}

fn instance() -> (Net, ParamStore<f64>, Vec<SeqStep<f64>>) {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (od, ad, hd) = (3, 2, 5);
    let (net, mut store) = build::<f64, _>(od, ad, hd, &mut rng).unwrap();
    // C starts at zero: give it values so the messages reach the loss
    *store.value_mut(net.comm) = rand_mat(hd, hd, 0.8, &mut rng);
    *store.value_mut(net.log_std) = rand_mat(ad, 1, 0.4, &mut rng);
    let mut seq = Vec::new();
    let mut gate_prev = [0.0; M];
    for t in 0..T {
        let al: Vec<bool> = (0..M).map(|s| alive(s, t)).collect();
        let cont: Vec<bool> = (0..M).map(|s| al[s] && t > 0 && alive(s, t - 1)).collect();
        let gate_in: Vec<f64> = (0..M)
            .map(|s| if cont[s] { gate_prev[s] } else { 0.0 })
            .collect();
        let mut obs = rand_mat(od, M, 1.0, &mut rng);
        let mut action = rand_mat(ad, M, 1.0, &mut rng);
        // mostly talking, one silent agent at some steps
        let gate: Vec<f64> = (0..M)
            .map(|s| if al[s] && (s + t) % 4 != 1 { 1.0 } else { 0.0 })
            .collect();
        let mut ret: Vec<f64> = (0..M).map(|_| rng.random_range(-2.0..2.0)).collect();
        for s in (0..M).filter(|&s| !al[s]) {
            obs.column_mut(s).fill(0.0);
            action.column_mut(s).fill(0.0);
            ret[s] = 0.0;
        }
        gate_prev.copy_from_slice(&gate);
        seq.push(SeqStep {
            obs,
            alive: al,
            cont,
            gate_in,
            action,
            gate,
            ret,
        });
    }
    (net, store, seq)
}

const COEFS: LossCoefs = LossCoefs {
    value_coef: 0.5,
    entropy_coef: 0.1,
    detach_gap: 1000,
    scale: 1.0 / T as f64,
};

fn grads(
    net: &Net,
    store: &ParamStore<f64>,
    seq: &[SeqStep<f64>],
    c: &LossCoefs,
) -> ParamStore<f64> {
    let mut s = store.clone();
    s.zero_grad();
    sequence_loss(net, &mut s, seq, c, None, true).unwrap();
    s
}

#[test]
fn ic3net_loss_matches_finite_differences_for_every_parameter_group() {
    let (net, store, seq) = instance();
    // communication really happens at some step
    let links: usize = {
        let mut s = store.clone();
        let st = sequence_loss(&net, &mut s, &seq, &COEFS, None, false).unwrap();
        st.links_sum as usize
    };
    assert!(links > 0, "no agent pair talked");
    let analytic = grads(&net, &store, &seq, &COEFS);
    // the advantages are constants of the loss (stop-gradient): fix them at these parameters
    let adv = advantages(&net, &store, &seq).unwrap();
    let mut probe = store.clone();
    let mut groups = std::collections::BTreeSet::new();
    for id in store.ids() {
        let name = store.name(id).to_string();
        let a = analytic.grad(id).clone();
        assert!(a.iter().any(|&x| x != 0.0), "{name} has a zero gradient");
        let n = numeric_param_gradient(&mut probe, id, STEP, |s| {
            let mut s = s.clone();
            sequence_loss(&net, &mut s, &seq, &COEFS, Some(&adv), false)
                .unwrap()
                .total
        });
        let worst = compare(&name, a.as_slice(), n.as_slice(), 1e-6).unwrap();
        eprintln!("{name}: worst relative error {worst:e}");
        groups.insert(name.split('.').next().unwrap().to_string());
    }
    let want = [
        "comm", "encoder", "gate", "log_std", "lstm", "mean", "value",
    ];
    assert_eq!(groups.into_iter().collect::<Vec<_>>(), want);
}

#[test]
fn absent_slots_do_not_change_the_loss() {
    let (net, store, mut seq) = instance();
    let mut s = store.clone();
    let before = sequence_loss(&net, &mut s, &seq, &COEFS, None, false)
        .unwrap()
        .total;
    // garbage in the columns of absent agents (agent 2 after it left, 3 before it joined)
    for st in &mut seq {
        for k in (0..M).filter(|&k| !st.alive[k]) {
            st.obs.column_mut(k).fill(7.0);
            st.action.column_mut(k).fill(-3.0);
            st.ret[k] = 100.0;
            st.gate[k] = 1.0;
        }
    }
    let after = sequence_loss(&net, &mut s, &seq, &COEFS, None, false)
        .unwrap()
        .total;
    assert_eq!(before.to_bits(), after.to_bits());
}

#[test]
fn truncated_bptt_cuts_the_gradient_through_time() {
    let (net, store, seq) = instance();
    let full = grads(&net, &store, &seq, &COEFS);
    let cut = grads(
        &net,
        &store,
        &seq,
        &LossCoefs {
            detach_gap: 1,
            ..COEFS
        },
    );
    let w_hh = store.id("lstm.w_hh").unwrap();
    let comm = store.id("comm.weight").unwrap();
    // with every step detached, h^{t−1} is a constant: w_hh and C still get gradients from the
    // step they act in, but not the ones that flowed back through time
    assert!(full.grad(w_hh) != cut.grad(w_hh));
    assert!(full.grad(comm) != cut.grad(comm));
    // the heads see the same forward values, and their gradients do not go through time
    let mean = store.id("mean.weight").unwrap();
    assert_eq!(full.grad(mean), cut.grad(mean));
}

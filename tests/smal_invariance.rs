//! Relabelling the agents permutes every output and changes nothing else: the received
//! messages, the inferred edges and g, the shared rewards, and the loss with its gradients.

use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use smal::algos::smal::config::SmalConfig;
use smal::algos::smal::losses::{loss, Batch};
use smal::algos::smal::networks::{build, messages, shared_rewards, Layout};

const P: [usize; 4] = [2, 0, 3, 1];

fn rand_mat(r: usize, c: usize, rng: &mut ChaCha8Rng) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.random_range(-1.0..1.0))
}

// column k of the result is column P[k] of x
fn pcols(x: &DMatrix<f64>) -> DMatrix<f64> {
    DMatrix::from_fn(x.nrows(), x.ncols(), |r, c| x[(r, P[c])])
}

fn pgraph(v: &DMatrix<f64>) -> DMatrix<f64> {
    DMatrix::from_fn(4, 4, |i, j| v[(P[i], P[j])])
}

fn close(a: &DMatrix<f64>, b: &DMatrix<f64>) {
    assert_eq!(a.shape(), b.shape());
    for (x, y) in a.iter().zip(b.iter()) {
        assert!((x - y).abs() < 1e-12, "{a} vs {b}");
    }
}

#[test]
fn relabelling_agents_permutes_every_output() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    // the replay learner's loss (the batch below carries its fields)
    let cfg = SmalConfig {
        hidden: 16,
        learner: smal::algos::smal::config::Learner::Ac,
        ..Default::default()
    };
    let (arch, stores) = build::<f64, _>(&cfg, 3, 2, 4, &mut rng).unwrap();
    let d = arch.dims.clone();
    let layout = Layout::from_counts(&[4]);
    let h = rand_mat(d.h, 4, &mut rng);
    let m = rand_mat(d.m, 4, &mut rng);
    let g_src = DMatrix::from_fn(4, 4, |i, j| {
        if i == j {
            0.0
        } else {
            rng.random_range(0.1..1.0)
        }
    });
    let noise: Vec<f64> = (0..12).map(|_| rng.random_range(0.1..0.9)).collect();
    // the noise of pair (i, j) must follow the agents
    let pairs = layout.pairs();
    let pnoise: Vec<f64> = pairs
        .iter()
        .map(|&(_, i, j)| {
            noise[pairs
                .iter()
                .position(|&(_, a, b)| a == P[i] && b == P[j])
                .unwrap()]
        })
        .collect();
    let e = arch
        .infer_edges(
            &stores.graph,
            &layout,
            &h,
            std::slice::from_ref(&g_src),
            Some(&noise),
        )
        .unwrap();
    let ep = arch
        .infer_edges(
            &stores.graph,
            &layout,
            &pcols(&h),
            &[pgraph(&g_src)],
            Some(&pnoise),
        )
        .unwrap();
    close(&pgraph(&e.v[0]), &ep.v[0]);
    close(&e.g, &ep.g);
    let mb = messages(cfg.message_norm, cfg.mode, &layout, &m, &e.v);
    let mbp = messages(cfg.message_norm, cfg.mode, &layout, &pcols(&m), &ep.v);
    close(&pcols(&mb), &mbp);
    let r = rand_mat(1, 4, &mut rng);
    close(
        &pcols(&shared_rewards(&layout, &r, &e.v, true)),
        &shared_rewards(&layout, &pcols(&r), &ep.v, true),
    );
    // the loss of a permuted batch is the same, and so are its gradients
    let b = Batch {
        obs: rand_mat(d.obs, 4, &mut rng),
        h: h.clone(),
        m: m.clone(),
        mbar: mb.clone(),
        u: rand_mat(d.act, 4, &mut rng),
        r: r.clone(),
        done: DMatrix::zeros(1, 4),
        next_obs: rand_mat(d.obs, 4, &mut rng),
        next_h: rand_mat(d.h, 4, &mut rng),
        next_mbar: rand_mat(d.m, 4, &mut rng),
        v: e.v.clone(),
        v_share: e.v.clone(),
        h_src: h.clone(),
        g_src: vec![g_src.clone()],
        has_prev: vec![true, false, true, true],
        prev_in: rand_mat(d.f_in(), 4, &mut rng),
        eps_next: rand_mat(d.act, 4, &mut rng),
        eps_act: rand_mat(d.act, 4, &mut rng),
        eps_graph: rand_mat(d.act, 4, &mut rng),
        gate_noise: noise.clone(),
        train_graph: true,
        layout: layout.clone(),
        ..Default::default()
    };
    let bp = Batch {
        obs: pcols(&b.obs),
        h: pcols(&b.h),
        m: pcols(&b.m),
        mbar: pcols(&b.mbar),
        u: pcols(&b.u),
        r: pcols(&b.r),
        done: pcols(&b.done),
        next_obs: pcols(&b.next_obs),
        next_h: pcols(&b.next_h),
        next_mbar: pcols(&b.next_mbar),
        v: vec![pgraph(&b.v[0])],
        v_share: vec![pgraph(&b.v_share[0])],
        h_src: pcols(&b.h_src),
        g_src: vec![pgraph(&g_src)],
        has_prev: P.iter().map(|&k| b.has_prev[k]).collect(),
        prev_in: pcols(&b.prev_in),
        eps_next: pcols(&b.eps_next),
        eps_act: pcols(&b.eps_act),
        eps_graph: pcols(&b.eps_graph),
        gate_noise: pnoise,
        ..b.clone()
    };
    let run = |b: &Batch<f64>| {
        let (mut live, mut frozen) = (stores.clone(), stores.clone());
        let l = loss(&arch, &mut live, &mut frozen, b).unwrap();
        (l, live)
    };
    let ((l1, s1), (l2, s2)) = (run(&b), run(&bp));
    assert!((l1.total - l2.total).abs() < 1e-12, "{l1:?} vs {l2:?}");
    // the learning defaults' twin critics and learned α are part of it
    assert!(arch.critic2.is_some() && s1.alpha.len() == 1);
    for (a, b) in [
        (&s1.agent, &s2.agent),
        (&s1.graph, &s2.graph),
        (&s1.critic, &s2.critic),
        (&s1.alpha, &s2.alpha),
    ] {
        for id in a.ids() {
            close(a.grad(id), b.grad(id));
        }
    }
}

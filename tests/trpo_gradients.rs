//! Finite differences (f64, central, relative error < 1e-6) of the PS-TRPO losses w.r.t. every
//! parameter group (each layer's weight and bias, log σ): the surrogate (with an entropy
//! term), the KL(π_old ‖ π_θ) and the value-function loss, for ReLU and tanh networks; the
//! sum of shard results equals the pooled batch; the Gauss-Newton Fisher-vector product
//! against finite differences of ∇KL at θ_old; conjugate gradient solves a small SPD system
//! and the damped Fisher system.

use nalgebra::{DMatrix, DVector};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use smal::algos::trpo::config::{Act, TrpoConfig};
use smal::algos::trpo::losses::{kl, log_prob, policy_forward, surrogate, value_loss};
use smal::algos::trpo::networks::{build_policy, build_value, dims, Dims};
use smal::nn::flat::{
    conjugate_gradient, flat_grads, flat_params, gaussian_fisher_vector_product, set_flat_params,
};
use smal::nn::gradcheck::{compare, numeric_param_gradient, STEP};
use smal::nn::mlp::Mlp;
use smal::nn::params::{ParamId, ParamStore};

const TOL: f64 = 1e-6;
const B: usize = 9;

fn rand_mat(r: usize, c: usize, s: f64, rng: &mut ChaCha8Rng) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.random_range(-s..s))
}

struct Setup {
    mlp: Mlp,
    ls: ParamId,
    store: ParamStore<f64>,
    d: Dims,
    cfg: TrpoConfig,
    rng: ChaCha8Rng,
}

fn setup(act: Act) -> Setup {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let cfg = TrpoConfig {
        hidden: 5,
        activation: act,
        ..Default::default()
    };
    // 3 observation entries, 2 action entries
    let d = dims(&cfg, 3, 2, 4);
    let (mlp, ls, mut store) = build_policy::<f64, _>(&cfg, &d, &mut rng).unwrap();
    // a non-trivial log σ
    *store.value_mut(ls) = rand_mat(d.group_act, 1, 0.5, &mut rng);
    Setup {
        mlp,
        ls,
        store,
        d,
        cfg,
        rng,
    }
}

fn check_all(
    name: &str,
    store: &ParamStore<f64>,
    analytic: &ParamStore<f64>,
    mut f: impl FnMut(&ParamStore<f64>) -> f64,
) {
    let mut probe = store.clone();
    for id in store.ids() {
        let a = analytic.grad(id).clone();
        assert!(
            a.iter().any(|&x| x != 0.0),
            "{name}: {} has a zero gradient",
            store.name(id)
        );
        let n = numeric_param_gradient(&mut probe, id, STEP, &mut f);
        let err = compare(
            &format!("{name}: {}", store.name(id)),
            a.as_slice(),
            n.as_slice(),
            TOL,
        )
        .unwrap();
        eprintln!("{name}: {} max rel err {err:.2e}", store.name(id));
    }
}

#[test]
fn surrogate_gradient_matches_finite_differences() {
    for act in [Act::Relu, Act::Tanh] {
        let Setup {
            mlp,
            ls,
            store,
            d,
            cfg,
            mut rng,
        } = setup(act);
        let x = rand_mat(d.input, B, 1.5, &mut rng);
        // actions near the policy, an old log-prob a little off, advantages of both signs
        let p = policy_forward(&mlp, ls, &store, &x, cfg.min_std).unwrap();
        let u = &p.mean + rand_mat(d.group_act, B, 1.0, &mut rng);
        let lp = log_prob(&p, &u).unwrap();
        let logp_old = &lp + rand_mat(1, B, 0.3, &mut rng);
        let adv = rand_mat(1, B, 1.0, &mut rng);
        let f = |s: &ParamStore<f64>| {
            let mut s = s.clone();
            surrogate(
                &mlp,
                ls,
                &mut s,
                &x,
                &u,
                &logp_old,
                &adv,
                0.1,
                cfg.min_std,
                B as f64,
                false,
            )
            .unwrap()
        };
        let mut g = store.clone();
        g.zero_grad();
        let v = surrogate(
            &mlp,
            ls,
            &mut g,
            &x,
            &u,
            &logp_old,
            &adv,
            0.1,
            cfg.min_std,
            B as f64,
            true,
        )
        .unwrap();
        assert_eq!(
            v.to_bits(),
            f(&store).to_bits(),
            "value independent of grad"
        );
        check_all(&format!("surrogate {act:?}"), &store, &g, f);
    }
}

#[test]
fn kl_gradient_matches_finite_differences() {
    for act in [Act::Relu, Act::Tanh] {
        let Setup {
            mlp,
            ls,
            store,
            d,
            cfg,
            mut rng,
        } = setup(act);
        let x = rand_mat(d.input, B, 1.5, &mut rng);
        // π_old: the same network at other parameters
        let mut old = store.clone();
        let theta = flat_params(&old);
        let shift = DVector::from_fn(theta.len(), |_, _| rng.random_range(-0.2..0.2));
        set_flat_params(&mut old, &(theta + shift)).unwrap();
        let po = policy_forward(&mlp, ls, &old, &x, cfg.min_std).unwrap();
        let f = |s: &ParamStore<f64>| {
            let mut s = s.clone();
            kl(
                &mlp,
                ls,
                &mut s,
                &x,
                &po.mean,
                &po.log_std_col,
                cfg.min_std,
                B as f64,
                false,
            )
            .unwrap()
        };
        assert!(f(&store) > 1e-3, "π_old differs from π_θ");
        let mut g = store.clone();
        g.zero_grad();
        kl(
            &mlp,
            ls,
            &mut g,
            &x,
            &po.mean,
            &po.log_std_col,
            cfg.min_std,
            B as f64,
            true,
        )
        .unwrap();
        check_all(&format!("kl {act:?}"), &store, &g, f);
    }
}

#[test]
fn value_loss_gradient_matches_finite_differences() {
    for act in [Act::Relu, Act::Tanh] {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let cfg = TrpoConfig {
            hidden: 5,
            activation: act,
            ..Default::default()
        };
        let d = dims(&cfg, 3, 2, 4);
        let (mlp, store) = build_value::<f64, _>(&cfg, &d, &mut rng).unwrap();
        let x = rand_mat(d.input, B, 1.5, &mut rng);
        let y = rand_mat(1, B, 2.0, &mut rng);
        let f = |s: &ParamStore<f64>| {
            let mut s = s.clone();
            value_loss(&mlp, &mut s, &x, &y, B as f64, false).unwrap().0
        };
        let mut g = store.clone();
        g.zero_grad();
        value_loss(&mlp, &mut g, &x, &y, B as f64, true).unwrap();
        check_all(&format!("value {act:?}"), &store, &g, f);
    }
}

#[test]
fn shard_sums_equal_the_pooled_batch() {
    let Setup {
        mlp,
        ls,
        store,
        d,
        cfg,
        mut rng,
    } = setup(Act::Tanh);
    let x = rand_mat(d.input, B, 1.5, &mut rng);
    let p = policy_forward(&mlp, ls, &store, &x, cfg.min_std).unwrap();
    let u = &p.mean + rand_mat(d.group_act, B, 1.0, &mut rng);
    let logp_old = log_prob(&p, &u).unwrap();
    let adv = rand_mat(1, B, 1.0, &mut rng);
    let run = |r: std::ops::Range<usize>| {
        let mut s = store.clone();
        s.zero_grad();
        let c = |m: &DMatrix<f64>| m.columns(r.start, r.len()).into_owned();
        let v = surrogate(
            &mlp,
            ls,
            &mut s,
            &c(&x),
            &c(&u),
            &c(&logp_old),
            &c(&adv),
            0.1,
            cfg.min_std,
            B as f64,
            true,
        )
        .unwrap();
        (v, flat_grads(&s))
    };
    let (pooled, gp) = run(0..B);
    let (a, ga) = run(0..4);
    let (b, gb) = run(4..B);
    assert!((a + b - pooled).abs() < 1e-12, "{} vs {pooled}", a + b);
    assert!((ga + gb - &gp).amax() < 1e-12);
    // at θ_old every ratio is 1: L = mean(A) + 0.1·H
    let h: f64 = p
        .log_std_col
        .iter()
        .map(|l| l + 0.5 * (1.0 + (2.0 * std::f64::consts::PI).ln()))
        .sum();
    let mean_a = adv.iter().sum::<f64>() / B as f64;
    assert!((pooled - (mean_a + 0.1 * h)).abs() < 1e-12);
}

// flat ∇_θ KL(π_old ‖ π_θ) with π_old fixed
fn kl_grad(
    mlp: &Mlp,
    ls: ParamId,
    store: &ParamStore<f64>,
    x: &DMatrix<f64>,
    mean_old: &DMatrix<f64>,
    ls_old: &DMatrix<f64>,
) -> DVector<f64> {
    let mut s = store.clone();
    s.zero_grad();
    kl(
        mlp,
        ls,
        &mut s,
        x,
        mean_old,
        ls_old,
        1e-6,
        x.ncols() as f64,
        true,
    )
    .unwrap();
    flat_grads(&s)
}

#[test]
fn fisher_vector_product_matches_finite_differences_of_the_kl_gradient() {
    for act in [Act::Tanh, Act::Relu] {
        let Setup {
            mlp,
            ls,
            store,
            d,
            cfg,
            mut rng,
        } = setup(act);
        let x = rand_mat(d.input, B, 1.5, &mut rng);
        let po = policy_forward(&mlp, ls, &store, &x, cfg.min_std).unwrap();
        let theta = flat_params(&store);
        let v = DVector::from_fn(theta.len(), |_, _| rng.random_range(-1.0..1.0));
        let fv = gaussian_fisher_vector_product(&mlp, ls, &store, &x, &v, 0.0).unwrap();
        // (∇KL(θ + h v) − ∇KL(θ − h v)) / 2h = ∇²KL(θ_old) v = F v at θ = θ_old
        let h = STEP;
        let mut sp = store.clone();
        set_flat_params(&mut sp, &(&theta + &v * h)).unwrap();
        let gp = kl_grad(&mlp, ls, &sp, &x, &po.mean, &po.log_std_col);
        set_flat_params(&mut sp, &(&theta - &v * h)).unwrap();
        let gm = kl_grad(&mlp, ls, &sp, &x, &po.mean, &po.log_std_col);
        let numeric = (gp - gm) / (2.0 * h);
        let err = compare(
            &format!("fvp {act:?}"),
            fv.as_slice(),
            numeric.as_slice(),
            TOL,
        )
        .unwrap();
        eprintln!("fvp {act:?}: max rel err {err:.2e}");
        // the log σ block is exactly 2·v
        let n = theta.len();
        for k in n - d.group_act..n {
            assert_eq!(fv[k], 2.0 * v[k]);
        }
        // damping adds damping·v
        let fd = gaussian_fisher_vector_product(&mlp, ls, &store, &x, &v, 0.5).unwrap();
        assert!((fd - &fv - &v * 0.5).amax() < 1e-12);
    }
}

#[test]
fn conjugate_gradient_solves_spd_systems() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    // a small SPD matrix M = QᵀQ + I
    let q = rand_mat(6, 6, 1.0, &mut rng);
    let m = q.transpose() * &q + DMatrix::identity(6, 6);
    let b = DVector::from_fn(6, |_, _| rng.random_range(-1.0..1.0));
    let r = conjugate_gradient(|v| Ok(&m * v), &b, 20, 1e-12).unwrap();
    let resid = (&m * &r.x - &b).norm();
    assert!(resid < 1e-9 * b.norm(), "residual {resid}");
    assert!(r.iterations <= 7, "exact in n steps, took {}", r.iterations);
    // the damped Fisher system of a policy: (F + 1e-5·I) x ≈ g after as many iterations as
    // parameters
    let Setup {
        mlp,
        ls,
        store,
        d,
        mut rng,
        ..
    } = setup(Act::Tanh);
    let x = rand_mat(d.input, 40, 1.5, &mut rng);
    let n = store.num_scalars();
    let g = DVector::from_fn(n, |_, _| rng.random_range(-1.0..1.0));
    let fvp = |v: &DVector<f64>| gaussian_fisher_vector_product(&mlp, ls, &store, &x, v, 0.1);
    let r = conjugate_gradient(fvp, &g, 4 * n, 1e-10).unwrap();
    let resid = (fvp(&r.x).unwrap() - &g).norm();
    assert!(
        resid < 1e-6 * g.norm(),
        "residual {resid} after {}",
        r.iterations
    );
    // and 10 iterations already reduce the residual
    let r10 = conjugate_gradient(fvp, &g, 10, 1e-10).unwrap();
    assert!(r10.residual_norm < 0.9 * g.norm());
}

//! Every hand-written backward pass against central finite differences in f64.
//!
//! Each test builds a scalar loss `Σ r ⊙ output` with fixed random weights `r`, computes the
//! analytic gradient through the backward pass and the numeric one by central differences, and
//! requires a pointwise relative error below 1e-6 and that the two are not bitwise equal.

use nalgebra::DMatrix;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use smal::nn::dist::{self, HardConcrete, TanhGaussian};
use smal::nn::gradcheck::{
    compare, compare_matrix, numeric_gradient, numeric_matrix_gradient, numeric_param_gradient,
    STEP,
};
use smal::nn::{init, Activation, Linear, LinearCache, Mlp, MlpCache, ParamStore};

const TOL: f64 = 1e-6;

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

fn rand_m(r: usize, c: usize, rng: &mut ChaCha8Rng) -> DMatrix<f64> {
    init::uniform(r, c, -1.0, 1.0, rng)
}

fn dot(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    a.component_mul(b).sum()
}

// checks every tensor of `store` against finite differences of `loss`
fn check_all_params(
    what: &str,
    store: &mut ParamStore<f64>,
    mut loss: impl FnMut(&ParamStore<f64>) -> f64,
) {
    let ids: Vec<_> = store.ids().collect();
    for id in ids {
        let analytic = store.grad(id).clone();
        let numeric = numeric_param_gradient(store, id, STEP, &mut loss);
        let name = format!("{what}: {}", store.name(id));
        compare_matrix(&name, &analytic, &numeric, TOL).unwrap();
    }
}

#[test]
fn linear_gradients_wrt_input_weight_and_bias() {
    let mut g = rng(1);
    let mut store = ParamStore::new();
    let lin = Linear::new(&mut store, "lin", 7, 6, &mut g).unwrap();
    let x = rand_m(7, 9, &mut g);
    let r = rand_m(6, 9, &mut g);
    let mut cache = LinearCache::default();
    lin.forward(&store, &x, &mut cache).unwrap();
    let dx = lin.backward(&mut store, &mut cache, &r).unwrap().clone();
    let loss = |s: &ParamStore<f64>, x: &DMatrix<f64>| {
        let mut c = LinearCache::default();
        dot(lin.forward(s, x, &mut c).unwrap(), &r)
    };
    let num = numeric_matrix_gradient(&x, STEP, |x| loss(&store, x));
    compare_matrix("linear dx", &dx, &num, TOL).unwrap();
    let xc = x.clone();
    check_all_params("linear", &mut store, |s| loss(s, &xc));
}

#[test]
fn linear_small_shapes_take_the_fallback_products_correctly() {
    // widths ≤ 5 take the product backend's thin-shape kernels
    let mut g = rng(2);
    let mut store = ParamStore::new();
    let lin = Linear::new(&mut store, "small", 3, 2, &mut g).unwrap();
    let x = rand_m(3, 4, &mut g);
    let r = rand_m(2, 4, &mut g);
    let mut cache = LinearCache::default();
    lin.forward(&store, &x, &mut cache).unwrap();
    let dx = lin.backward(&mut store, &mut cache, &r).unwrap().clone();
    let loss = |s: &ParamStore<f64>, x: &DMatrix<f64>| {
        let mut c = LinearCache::default();
        dot(lin.forward(s, x, &mut c).unwrap(), &r)
    };
    let num = numeric_matrix_gradient(&x, STEP, |x| loss(&store, x));
    compare_matrix("small linear dx", &dx, &num, TOL).unwrap();
    let xc = x.clone();
    check_all_params("small linear", &mut store, |s| loss(s, &xc));
}

#[test]
fn each_activation_backward_matches_finite_differences() {
    let mut g = rng(3);
    // inputs kept away from ReLU's kink at 0
    let x = rand_m(5, 4, &mut g).map(|v| if v.abs() < 0.05 { v + 0.1 } else { v } * 2.0);
    let r = rand_m(5, 4, &mut g);
    for act in [
        Activation::Identity,
        Activation::Relu,
        Activation::Tanh,
        Activation::Sigmoid,
    ] {
        let mut y = x.clone();
        act.forward_inplace(&mut y);
        let mut grad = r.clone();
        act.backward_inplace(&y, &mut grad);
        let num = numeric_matrix_gradient(&x, STEP, |x| {
            let mut y = x.clone();
            act.forward_inplace(&mut y);
            dot(&y, &r)
        });
        compare_matrix(&format!("{act:?}"), &grad, &num, TOL).unwrap();
    }
}

#[test]
fn mlp_gradients_for_every_hidden_and_output_activation() {
    let mut g = rng(4);
    for (hidden, output) in [
        (Activation::Relu, Activation::Identity),
        (Activation::Tanh, Activation::Sigmoid),
        (Activation::Sigmoid, Activation::Tanh),
    ] {
        let mut store = ParamStore::new();
        let mlp = Mlp::new(&mut store, "mlp", &[6, 8, 7, 3], hidden, output, &mut g).unwrap();
        let x = rand_m(6, 10, &mut g);
        let r = rand_m(3, 10, &mut g);
        let mut cache = MlpCache::default();
        mlp.forward(&store, &x, &mut cache).unwrap();
        let dx = mlp.backward(&mut store, &mut cache, &r).unwrap().clone();
        let loss = |s: &ParamStore<f64>, x: &DMatrix<f64>| {
            let mut c = MlpCache::default();
            dot(mlp.forward(s, x, &mut c).unwrap(), &r)
        };
        let num = numeric_matrix_gradient(&x, STEP, |x| loss(&store, x));
        compare_matrix("mlp dx", &dx, &num, TOL).unwrap();
        let xc = x.clone();
        check_all_params(&format!("mlp {hidden:?}/{output:?}"), &mut store, |s| {
            loss(s, &xc)
        });
    }
}

#[test]
fn mlp_backward_accumulates_parameter_gradients() {
    let mut g = rng(5);
    let mut store = ParamStore::new();
    let mlp = Mlp::new(
        &mut store,
        "acc",
        &[4, 6, 2],
        Activation::Tanh,
        Activation::Identity,
        &mut g,
    )
    .unwrap();
    let x = rand_m(4, 3, &mut g);
    let r = rand_m(2, 3, &mut g);
    let mut cache = MlpCache::default();
    mlp.forward(&store, &x, &mut cache).unwrap();
    mlp.backward(&mut store, &mut cache, &r).unwrap();
    let once = store.grad(mlp.layers[0].weight).clone();
    mlp.forward(&store, &x, &mut cache).unwrap();
    mlp.backward(&mut store, &mut cache, &r).unwrap();
    let twice = store.grad(mlp.layers[0].weight).clone();
    assert!((twice - once.clone() * 2.0).abs().max() < 1e-14);
    assert!(once.abs().max() > 0.0);
}

#[test]
fn gaussian_log_prob_wrt_mean_log_std_and_x() {
    let mut g = rng(6);
    let (mean, log_std, x) = (
        rand_m(3, 5, &mut g),
        rand_m(3, 5, &mut g) * 0.5,
        rand_m(3, 5, &mut g),
    );
    let r = rand_m(1, 5, &mut g);
    let (mut dm, mut dl, mut dx) = (
        DMatrix::zeros(0, 0),
        DMatrix::zeros(0, 0),
        DMatrix::zeros(0, 0),
    );
    dist::gaussian_log_prob_backward(&mean, &log_std, &x, &r, &mut dm, &mut dl, &mut dx).unwrap();
    let f = |m: &DMatrix<f64>, l: &DMatrix<f64>, x: &DMatrix<f64>| {
        let mut out = DMatrix::zeros(0, 0);
        dist::gaussian_log_prob(m, l, x, &mut out).unwrap();
        dot(&out, &r)
    };
    compare_matrix(
        "logp dmean",
        &dm,
        &numeric_matrix_gradient(&mean, STEP, |m| f(m, &log_std, &x)),
        TOL,
    )
    .unwrap();
    compare_matrix(
        "logp dlogstd",
        &dl,
        &numeric_matrix_gradient(&log_std, STEP, |l| f(&mean, l, &x)),
        TOL,
    )
    .unwrap();
    compare_matrix(
        "logp dx",
        &dx,
        &numeric_matrix_gradient(&x, STEP, |x| f(&mean, &log_std, x)),
        TOL,
    )
    .unwrap();
    // and the value itself against the textbook density
    let mut out = DMatrix::zeros(0, 0);
    dist::gaussian_log_prob(&mean, &log_std, &x, &mut out).unwrap();
    let mut expect = 0.0;
    for i in 0..3 {
        let s = log_std[(i, 0)].exp();
        let z = (x[(i, 0)] - mean[(i, 0)]) / s;
        expect += (-(z * z) / 2.0).exp().ln() - (s * (2.0 * std::f64::consts::PI).sqrt()).ln();
    }
    assert!((out[(0, 0)] - expect).abs() < 1e-12);
}

#[test]
fn gaussian_kl_wrt_all_four_parameters_and_zero_at_equality() {
    let mut g = rng(7);
    let ps: Vec<DMatrix<f64>> = (0..4).map(|_| rand_m(2, 4, &mut g) * 0.7).collect();
    let r = rand_m(1, 4, &mut g);
    let mut grads: [DMatrix<f64>; 4] = Default::default();
    dist::gaussian_kl_backward(&ps[0], &ps[1], &ps[2], &ps[3], &r, &mut grads).unwrap();
    for k in 0..4 {
        let num = numeric_matrix_gradient(&ps[k], STEP, |m| {
            let mut q = ps.clone();
            q[k] = m.clone();
            let mut out = DMatrix::zeros(0, 0);
            dist::gaussian_kl(&q[0], &q[1], &q[2], &q[3], &mut out).unwrap();
            dot(&out, &r)
        });
        compare_matrix(&format!("kl arg {k}"), &grads[k], &num, TOL).unwrap();
    }
    let mut out = DMatrix::zeros(0, 0);
    dist::gaussian_kl(&ps[0], &ps[1], &ps[0], &ps[1], &mut out).unwrap();
    assert!(out.abs().max() < 1e-15);
}

#[test]
fn gaussian_rsample_and_entropy_wrt_parameters() {
    let mut g = rng(8);
    let (mean, log_std) = (rand_m(3, 4, &mut g), rand_m(3, 4, &mut g) * 0.5);
    let eps: DMatrix<f64> = dist::gaussian_noise(3, 4, &mut g);
    let r = rand_m(3, 4, &mut g);
    let (mut dm, mut dl) = (DMatrix::zeros(0, 0), DMatrix::zeros(0, 0));
    dist::gaussian_rsample_backward(&log_std, &eps, &r, &mut dm, &mut dl).unwrap();
    let f = |m: &DMatrix<f64>, l: &DMatrix<f64>| {
        let mut out = DMatrix::zeros(0, 0);
        dist::gaussian_rsample(m, l, &eps, &mut out).unwrap();
        dot(&out, &r)
    };
    compare_matrix(
        "rsample dmean",
        &dm,
        &numeric_matrix_gradient(&mean, STEP, |m| f(m, &log_std)),
        TOL,
    )
    .unwrap();
    compare_matrix(
        "rsample dlogstd",
        &dl,
        &numeric_matrix_gradient(&log_std, STEP, |l| f(&mean, l)),
        TOL,
    )
    .unwrap();
    // entropy: d/dlogσ = 1 everywhere
    let re = rand_m(1, 4, &mut g);
    let num = numeric_matrix_gradient(&log_std, STEP, |l| {
        let mut out = DMatrix::zeros(0, 0);
        dist::gaussian_entropy(l, &mut out);
        dot(&out, &re)
    });
    let analytic = DMatrix::from_fn(3, 4, |_, j| re[(0, j)]);
    compare_matrix("entropy dlogstd", &analytic, &num, TOL).unwrap();
}

#[test]
fn tanh_squash_log_det_matches_direct_formula_and_finite_differences() {
    let mut g = rng(9);
    let u = rand_m(3, 5, &mut g) * 3.0;
    let r = rand_m(1, 5, &mut g);
    let mut out = DMatrix::zeros(0, 0);
    dist::tanh_log_det(&u, &mut out);
    let direct: f64 = (0..3).map(|i| (1.0 - u[(i, 0)].tanh().powi(2)).ln()).sum();
    assert!((out[(0, 0)] - direct).abs() < 1e-12);
    let mut du = DMatrix::zeros(0, 0);
    dist::tanh_log_det_backward(&u, &r, &mut du).unwrap();
    let num = numeric_matrix_gradient(&u, STEP, |u| {
        let mut o = DMatrix::zeros(0, 0);
        dist::tanh_log_det(u, &mut o);
        dot(&o, &r)
    });
    compare_matrix("tanh log det", &du, &num, TOL).unwrap();
}

#[test]
fn tanh_gaussian_rsample_wrt_mean_and_log_std_and_matches_the_parts() {
    let mut g = rng(16);
    let (mean, log_std) = (rand_m(3, 5, &mut g), rand_m(3, 5, &mut g) * 0.5);
    let eps: DMatrix<f64> = dist::gaussian_noise(3, 5, &mut g);
    let (ra, rl) = (rand_m(3, 5, &mut g), rand_m(1, 5, &mut g));
    let tg = TanhGaussian::rsample(mean.clone(), log_std.clone(), eps.clone()).unwrap();
    // the value: log N(u) − log|det ∂tanh/∂u|, a = tanh(u), u = μ + σ ε
    let (mut lp, mut ld) = (DMatrix::zeros(0, 0), DMatrix::zeros(0, 0));
    dist::gaussian_log_prob(&mean, &log_std, &tg.u, &mut lp).unwrap();
    dist::tanh_log_det(&tg.u, &mut ld);
    assert!((&tg.logp - (lp - ld)).abs().max() < 1e-12);
    assert!((&tg.a - tg.u.map(f64::tanh)).abs().max() == 0.0);
    assert!(
        (&tg.u - (&mean + log_std.map(f64::exp).component_mul(&eps)))
            .abs()
            .max()
            < 1e-15
    );
    // Σ ra·a + Σ rl·logp, and each term alone (the optional gradients)
    for (use_a, use_l) in [(true, true), (true, false), (false, true)] {
        let (mut dm, mut dl) = (DMatrix::zeros(0, 0), DMatrix::zeros(0, 0));
        tg.rsample_backward(use_a.then_some(&ra), use_l.then_some(&rl), &mut dm, &mut dl)
            .unwrap();
        let f = |m: &DMatrix<f64>, l: &DMatrix<f64>| {
            let t = TanhGaussian::rsample(m.clone(), l.clone(), eps.clone()).unwrap();
            let mut v = 0.0;
            if use_a {
                v += dot(&t.a, &ra);
            }
            if use_l {
                v += dot(&t.logp, &rl);
            }
            v
        };
        let what = format!("tanh-gaussian rsample (a: {use_a}, logp: {use_l})");
        compare_matrix(
            &format!("{what} dmean"),
            &dm,
            &numeric_matrix_gradient(&mean, STEP, |m| f(m, &log_std)),
            TOL,
        )
        .unwrap();
        compare_matrix(
            &format!("{what} dlogstd"),
            &dl,
            &numeric_matrix_gradient(&log_std, STEP, |l| f(&mean, l)),
            TOL,
        )
        .unwrap();
    }
    // shapes are checked
    let (mut dm, mut dl) = (DMatrix::zeros(0, 0), DMatrix::zeros(0, 0));
    assert!(tg
        .rsample_backward(None, Some(&rand_m(1, 4, &mut g)), &mut dm, &mut dl)
        .is_err());
    assert!(TanhGaussian::rsample(mean.clone(), log_std.clone(), rand_m(3, 4, &mut g)).is_err());
}

#[test]
fn tanh_gaussian_score_and_entropy_wrt_mean_and_log_std() {
    let mut g = rng(17);
    let (mean, log_std) = (rand_m(2, 6, &mut g), rand_m(2, 6, &mut g) * 0.5);
    let u = rand_m(2, 6, &mut g) * 2.0;
    let (rl, re) = (rand_m(1, 6, &mut g), rand_m(1, 6, &mut g));
    let tg = TanhGaussian::score(mean.clone(), log_std.clone(), u.clone()).unwrap();
    // the score's value is the log-density of the stored u, tanh correction included
    let (mut lp, mut ld) = (DMatrix::zeros(0, 0), DMatrix::zeros(0, 0));
    dist::gaussian_log_prob(&mean, &log_std, &u, &mut lp).unwrap();
    dist::tanh_log_det(&u, &mut ld);
    assert!((&tg.logp - (lp - ld)).abs().max() < 1e-12);
    assert!(tg.u == u && (&tg.a - u.map(f64::tanh)).abs().max() == 0.0);
    let mut ent = DMatrix::zeros(0, 0);
    dist::gaussian_entropy(&log_std, &mut ent);
    assert!(tg.entropy() == ent);
    for with_ent in [true, false] {
        let (mut dm, mut dl) = (DMatrix::zeros(0, 0), DMatrix::zeros(0, 0));
        tg.score_backward(&rl, with_ent.then_some(&re), &mut dm, &mut dl)
            .unwrap();
        let f = |m: &DMatrix<f64>, l: &DMatrix<f64>| {
            let t = TanhGaussian::score(m.clone(), l.clone(), u.clone()).unwrap();
            let mut v = dot(&t.logp, &rl);
            if with_ent {
                v += dot(&t.entropy(), &re);
            }
            v
        };
        let what = format!("tanh-gaussian score (entropy: {with_ent})");
        compare_matrix(
            &format!("{what} dmean"),
            &dm,
            &numeric_matrix_gradient(&mean, STEP, |m| f(m, &log_std)),
            TOL,
        )
        .unwrap();
        compare_matrix(
            &format!("{what} dlogstd"),
            &dl,
            &numeric_matrix_gradient(&log_std, STEP, |l| f(&mean, l)),
            TOL,
        )
        .unwrap();
    }
}

#[test]
fn per_coordinate_gaussian_terms_and_constants() {
    // ½ ln 2πe is ½ (ln 2π + 1); ln 2π is the correctly rounded value
    assert_eq!(dist::HALF_LN_2PI_E, 0.5 * (dist::LN_2PI + 1.0));
    assert!((dist::LN_2PI - (2.0 * std::f64::consts::PI).ln()).abs() <= 4.0 * f64::EPSILON);
    let (m, l, e): (f64, f64, f64) = (0.3, -0.7, 1.3);
    assert_eq!(dist::normal_rsample(m, l, e), m + l.exp() * e);
    let z: f64 = 0.4;
    let direct = (-(z * z) / 2.0).exp().ln() - (l.exp() * (2.0 * std::f64::consts::PI).sqrt()).ln();
    assert!((dist::normal_log_density(z, l) - direct).abs() < 1e-14);
    for u in [-3.0, -0.5, 0.0, 0.8, 4.0] {
        let direct = (1.0 - f64::tanh(u).powi(2)).ln();
        assert!((dist::log1m_tanh2(u) - direct).abs() < 1e-12);
    }
    // d/dlogσ of μ + e^{logσ} ε
    let num = numeric_gradient(&[l], STEP, |v| dist::normal_rsample(m, v[0], e));
    compare(
        "rsample dlogstd",
        &[dist::normal_rsample_grad_log_std(1.0, l, e)],
        &num,
        TOL,
    )
    .unwrap();
}

#[test]
fn bernoulli_log_prob_and_entropy_wrt_logit() {
    let logits = [-2.3, -0.4, 0.1, 1.7, 3.2];
    for x in [0.0, 1.0] {
        let analytic: Vec<f64> = logits
            .iter()
            .map(|&l| dist::bernoulli_log_prob_grad(l, x))
            .collect();
        let numeric = numeric_gradient(&logits, STEP, |l| {
            l.iter().map(|&l| dist::bernoulli_log_prob(l, x)).sum()
        });
        compare(&format!("bernoulli logp x={x}"), &analytic, &numeric, TOL).unwrap();
    }
    let analytic: Vec<f64> = logits
        .iter()
        .map(|&l| dist::bernoulli_entropy_grad(l))
        .collect();
    let numeric = numeric_gradient(&logits, STEP, |l| {
        l.iter().map(|&l| dist::bernoulli_entropy(l)).sum()
    });
    compare("bernoulli entropy", &analytic, &numeric, TOL).unwrap();
    // p(1) + p(0) = 1
    for &l in &logits {
        let total = dist::bernoulli_log_prob(l, 1.0).exp() + dist::bernoulli_log_prob(l, 0.0).exp();
        assert!((total - 1.0).abs() < 1e-14);
    }
}

#[test]
fn hard_concrete_sample_deterministic_gate_and_expected_l0_wrt_logit() {
    let hc = HardConcrete::default();
    // logits and noise chosen so every stretched value lies strictly inside (0, 1)
    let logits = [-0.8, -0.2, 0.3, 0.9, 1.4];
    let noise = [0.45, 0.6, 0.35, 0.4, 0.3];
    for (&l, &u) in logits.iter().zip(&noise) {
        let z = hc.sample(l, u);
        assert!(z > 0.0 && z < 1.0, "logit {l}, u {u}: z = {z}");
    }
    let analytic: Vec<f64> = logits
        .iter()
        .zip(&noise)
        .map(|(&l, &u)| hc.sample_grad(l, u))
        .collect();
    let numeric = numeric_gradient(&logits, STEP, |ls| {
        ls.iter().zip(&noise).map(|(&l, &u)| hc.sample(l, u)).sum()
    });
    compare("hard concrete sample", &analytic, &numeric, TOL).unwrap();
    let analytic: Vec<f64> = logits.iter().map(|&l| hc.deterministic_grad(l)).collect();
    let numeric = numeric_gradient(&logits, STEP, |ls| {
        ls.iter().map(|&l| hc.deterministic(l)).sum()
    });
    compare("hard concrete deterministic", &analytic, &numeric, TOL).unwrap();
    let analytic: Vec<f64> = logits.iter().map(|&l| hc.prob_nonzero_grad(l)).collect();
    let numeric = numeric_gradient(&logits, STEP, |ls| hc.expected_l0(ls));
    compare("hard concrete expected L0", &analytic, &numeric, TOL).unwrap();
    // exact zeros and ones, with zero gradient there
    assert_eq!(hc.sample(-3.0, 0.2), 0.0);
    assert_eq!(hc.sample_grad(-3.0, 0.2), 0.0);
    assert_eq!(hc.sample(3.0, 0.8), 1.0);
    assert_eq!(hc.deterministic(5.0), 1.0);
    // the closed form: P(z ≠ 0) = P(s̄ > 0) = σ(ℓ − β ln(−γ/ζ)), checked by quadrature over u
    let l = 0.7;
    let n = 200_000;
    let frac = (0..n)
        .filter(|k| hc.sample(l, (*k as f64 + 0.5) / n as f64) > 0.0)
        .count() as f64
        / n as f64;
    assert!(
        (frac - hc.prob_nonzero(l)).abs() < 1e-4,
        "{frac} vs {}",
        hc.prob_nonzero(l)
    );
}

// the three graph layers behind one interface for the tests
enum Layer {
    Cheb(smal::nn::graph::ChebConv),
    Spec(smal::nn::graph::SpectralConv),
    Mean(smal::nn::graph::MeanAggregation),
}

impl Layer {
    fn forward(
        &self,
        s: &ParamStore<f64>,
        x: &DMatrix<f64>,
        a: &DMatrix<f64>,
        c: &mut smal::nn::graph::GraphCache<f64>,
    ) -> DMatrix<f64> {
        match self {
            Layer::Cheb(l) => l.forward(s, x, a, c).unwrap().clone(),
            Layer::Spec(l) => l.forward(s, x, a, c).unwrap().clone(),
            Layer::Mean(l) => l.forward(s, x, a, c).unwrap().clone(),
        }
    }
    fn backward(
        &self,
        s: &mut ParamStore<f64>,
        c: &mut smal::nn::graph::GraphCache<f64>,
        dy: &DMatrix<f64>,
    ) {
        match self {
            Layer::Cheb(l) => l.backward(s, c, dy).unwrap(),
            Layer::Spec(l) => l.backward(s, c, dy).unwrap(),
            Layer::Mean(l) => l.backward(s, c, dy).unwrap(),
        }
    }
}

#[test]
fn graph_layers_wrt_node_features_weights_and_edge_weights() {
    use smal::nn::graph::{ChebConv, GraphCache, MeanAggregation, SpectralConv};
    let mut g = rng(20);
    let n = 5;
    for kind in 0..4 {
        let mut store = ParamStore::new();
        let layer = match kind {
            0 => Layer::Cheb(ChebConv::new(&mut store, "cheb", 3, 4, 2, &mut g).unwrap()),
            1 => Layer::Cheb(ChebConv::new(&mut store, "cheb4", 3, 4, 4, &mut g).unwrap()),
            2 => Layer::Spec(SpectralConv::new(&mut store, "spec", 3, 4, 3, &mut g).unwrap()),
            _ => Layer::Mean(MeanAggregation::new(&mut store, "mean", 3, 4, &mut g).unwrap()),
        };
        let x = rand_m(3, n, &mut g);
        // positive, asymmetric edge weights; the diagonal is ignored by every layer
        let adj: DMatrix<f64> = init::uniform(n, n, 0.2, 1.0, &mut g);
        let r = rand_m(4, n, &mut g);
        let mut cache = GraphCache::default();
        layer.forward(&store, &x, &adj, &mut cache);
        layer.backward(&mut store, &mut cache, &r);
        let (dx, dadj) = (cache.grad_x.clone(), cache.grad_adj.clone());
        let loss = |s: &ParamStore<f64>, x: &DMatrix<f64>, a: &DMatrix<f64>| {
            let mut c = GraphCache::default();
            dot(&layer.forward(s, x, a, &mut c), &r)
        };
        let num = numeric_matrix_gradient(&x, STEP, |x| loss(&store, x, &adj));
        compare_matrix(&format!("graph {kind} dx"), &dx, &num, TOL).unwrap();
        let num = numeric_matrix_gradient(&adj, STEP, |a| loss(&store, &x, a));
        compare_matrix(&format!("graph {kind} dadj"), &dadj, &num, TOL).unwrap();
        assert!(dadj.abs().max() > 1e-3, "edge gradients must not vanish");
        let (xc, ac) = (x.clone(), adj.clone());
        check_all_params(&format!("graph {kind}"), &mut store, |s| loss(s, &xc, &ac));
    }
}

#[test]
fn spectral_filter_gradient_is_finite_on_repeated_eigenvalues() {
    use smal::nn::graph::{GraphCache, SpectralConv};
    // the complete graph with equal weights has one eigenvalue repeated N − 1 times
    let mut g = rng(21);
    let n = 4;
    let mut store = ParamStore::new();
    let layer = SpectralConv::new(&mut store, "spec", 2, 3, 3, &mut g).unwrap();
    let x = rand_m(2, n, &mut g);
    let adj = DMatrix::from_element(n, n, 0.5);
    let r = rand_m(3, n, &mut g);
    let mut cache = GraphCache::default();
    layer.forward(&store, &x, &adj, &mut cache).unwrap();
    layer.backward(&mut store, &mut cache, &r).unwrap();
    let num = numeric_matrix_gradient(&adj, STEP, |a| {
        let mut c = GraphCache::default();
        dot(layer.forward(&store, &x, a, &mut c).unwrap(), &r)
    });
    // eigenvector ambiguity adds FD noise here, so a looser bound; the point is finiteness and agreement
    compare_matrix(
        "spectral dadj at repeated eigenvalues",
        &cache.grad_adj,
        &num,
        1e-5,
    )
    .unwrap();
}

#[test]
fn lstm_backprop_through_time_over_six_steps() {
    use smal::nn::lstm::{Lstm, LstmCache};
    let mut g = rng(40);
    let (inp, hid, b, steps) = (3, 4, 2, 6);
    let mut store = ParamStore::new();
    let lstm = Lstm::new(&mut store, "lstm", inp, hid, &mut g).unwrap();
    let xs: Vec<_> = (0..steps).map(|_| rand_m(inp, b, &mut g)).collect();
    let (h0, c0) = (rand_m(hid, b, &mut g), rand_m(hid, b, &mut g));
    let rs: Vec<_> = (0..steps).map(|_| rand_m(hid, b, &mut g)).collect();
    let rc = rand_m(hid, b, &mut g);
    // loss = Σ_t r_t · h_t + rc · c_T
    let loss = |s: &ParamStore<f64>, xs: &[DMatrix<f64>], h0: &DMatrix<f64>, c0: &DMatrix<f64>| {
        let mut c = LstmCache::default();
        let hs = lstm.forward(s, xs, h0, c0, &mut c).unwrap();
        hs.iter().zip(&rs).map(|(h, r)| dot(h, r)).sum::<f64>() + dot(&c.cs[steps], &rc)
    };
    let mut cache = LstmCache::default();
    lstm.forward(&store, &xs, &h0, &c0, &mut cache).unwrap();
    lstm.backward(&mut store, &mut cache, &rs, Some(&rc))
        .unwrap();
    for t in [0, 2, steps - 1] {
        let num = numeric_matrix_gradient(&xs[t], STEP, |x| {
            let mut v = xs.clone();
            v[t] = x.clone();
            loss(&store, &v, &h0, &c0)
        });
        compare_matrix(&format!("lstm dx_{t}"), &cache.grad_xs[t], &num, TOL).unwrap();
    }
    let num = numeric_matrix_gradient(&h0, STEP, |h| loss(&store, &xs, h, &c0));
    compare_matrix("lstm dh0", &cache.grad_h0, &num, TOL).unwrap();
    let num = numeric_matrix_gradient(&c0, STEP, |c| loss(&store, &xs, &h0, c));
    compare_matrix("lstm dc0", &cache.grad_c0, &num, TOL).unwrap();
    check_all_params("lstm", &mut store, |s| loss(s, &xs, &h0, &c0));
}

//! Distributions: diagonal Gaussian, tanh squashing, Bernoulli, and the hard-concrete gate.
//!
//! Gaussian quantities work on batches laid out like every layer, shape (dim, batch), with one
//! value per sample in a (1, batch) output; each has a `_backward` that *writes* (does not
//! accumulate) the gradients w.r.t. its inputs given the output gradient. Bernoulli and the
//! hard-concrete gate are element-wise scalar functions with their derivatives. Noise is always
//! passed in (ε, u), so every sample is a deterministic, differentiable function of its
//! parameters. No RNG is drawn here except in the `*_noise` helpers.

use nalgebra::DMatrix;
use rand::{Rng, RngExt};

use super::activation::{sigmoid, softplus};
use super::error::{check_shape, check_shape_with, Result};
use super::init::standard_normal;
use super::scalar::{ensure_shape, Scalar};

const LN_2PI: f64 = 1.837_877_066_409_345_5;

fn same(op: &str, a: &DMatrix<impl Scalar>, b: &DMatrix<impl Scalar>) -> Result<()> {
    check_shape(op, a.shape(), b.shape())
}

/// Σ_rows log N(x; μ, e^{log σ}) per sample; mean, log_std, x (dim, batch); out (1, batch).
pub fn gaussian_log_prob<T: Scalar>(
    mean: &DMatrix<T>,
    log_std: &DMatrix<T>,
    x: &DMatrix<T>,
    out: &mut DMatrix<T>,
) -> Result<()> {
    same("gaussian_log_prob (log_std)", mean, log_std)?;
    same("gaussian_log_prob (x)", mean, x)?;
    ensure_shape(out, 1, mean.ncols());
    let half = T::of_f64(0.5);
    let c = T::of_f64(0.5 * LN_2PI);
    for j in 0..mean.ncols() {
        let mut acc = T::zero();
        for i in 0..mean.nrows() {
            let z = (x[(i, j)] - mean[(i, j)]) / log_std[(i, j)].exp();
            acc += -half * z * z - log_std[(i, j)] - c;
        }
        out[(0, j)] = acc;
    }
    Ok(())
}

/// Gradients of [`gaussian_log_prob`] given dout (1, batch): writes dmean, dlog_std, dx (dim, batch).
pub fn gaussian_log_prob_backward<T: Scalar>(
    mean: &DMatrix<T>,
    log_std: &DMatrix<T>,
    x: &DMatrix<T>,
    dout: &DMatrix<T>,
    dmean: &mut DMatrix<T>,
    dlog_std: &mut DMatrix<T>,
    dx: &mut DMatrix<T>,
) -> Result<()> {
    same("gaussian_log_prob_backward (log_std)", mean, log_std)?;
    same("gaussian_log_prob_backward (x)", mean, x)?;
    check_shape(
        "gaussian_log_prob_backward (dout)",
        (1, mean.ncols()),
        dout.shape(),
    )?;
    let (d, b) = mean.shape();
    ensure_shape(dmean, d, b);
    ensure_shape(dlog_std, d, b);
    ensure_shape(dx, d, b);
    for j in 0..b {
        for i in 0..d {
            let inv_var = (-log_std[(i, j)] * T::of_f64(2.0)).exp();
            let diff = x[(i, j)] - mean[(i, j)];
            let g = dout[(0, j)];
            dmean[(i, j)] = g * diff * inv_var;
            dx[(i, j)] = -g * diff * inv_var;
            dlog_std[(i, j)] = g * (diff * diff * inv_var - T::one());
        }
    }
    Ok(())
}

/// Entropy per sample, Σ_rows (log σ + ½ ln 2πe); log_std (dim, batch); out (1, batch).
///
/// Its gradient w.r.t. each log σ is 1.
pub fn gaussian_entropy<T: Scalar>(log_std: &DMatrix<T>, out: &mut DMatrix<T>) {
    ensure_shape(out, 1, log_std.ncols());
    let c = T::of_f64(0.5 * (LN_2PI + 1.0));
    for j in 0..log_std.ncols() {
        out[(0, j)] = log_std.column(j).iter().fold(T::zero(), |a, &l| a + l + c);
    }
}

/// KL(p ‖ q) per sample for diagonal Gaussians; all inputs (dim, batch); out (1, batch).
///
/// `Σ log σq − log σp + (σp² + (μp − μq)²) / (2σq²) − ½`.
pub fn gaussian_kl<T: Scalar>(
    mean_p: &DMatrix<T>,
    log_std_p: &DMatrix<T>,
    mean_q: &DMatrix<T>,
    log_std_q: &DMatrix<T>,
    out: &mut DMatrix<T>,
) -> Result<()> {
    same("gaussian_kl (log_std_p)", mean_p, log_std_p)?;
    same("gaussian_kl (mean_q)", mean_p, mean_q)?;
    same("gaussian_kl (log_std_q)", mean_p, log_std_q)?;
    ensure_shape(out, 1, mean_p.ncols());
    let half = T::of_f64(0.5);
    for j in 0..mean_p.ncols() {
        let mut acc = T::zero();
        for i in 0..mean_p.nrows() {
            let (lp, lq) = (log_std_p[(i, j)], log_std_q[(i, j)]);
            let dm = mean_p[(i, j)] - mean_q[(i, j)];
            let ratio = (T::of_f64(2.0) * (lp - lq)).exp();
            let inv_vq = (T::of_f64(-2.0) * lq).exp();
            acc += lq - lp + half * (ratio + dm * dm * inv_vq) - half;
        }
        out[(0, j)] = acc;
    }
    Ok(())
}

/// Gradients of [`gaussian_kl`] given dout (1, batch), written into `grads` = [dμp, dlog σp, dμq, dlog σq].
pub fn gaussian_kl_backward<T: Scalar>(
    mean_p: &DMatrix<T>,
    log_std_p: &DMatrix<T>,
    mean_q: &DMatrix<T>,
    log_std_q: &DMatrix<T>,
    dout: &DMatrix<T>,
    grads: &mut [DMatrix<T>; 4],
) -> Result<()> {
    same("gaussian_kl_backward (log_std_p)", mean_p, log_std_p)?;
    same("gaussian_kl_backward (mean_q)", mean_p, mean_q)?;
    same("gaussian_kl_backward (log_std_q)", mean_p, log_std_q)?;
    check_shape(
        "gaussian_kl_backward (dout)",
        (1, mean_p.ncols()),
        dout.shape(),
    )?;
    let (d, b) = mean_p.shape();
    for g in grads.iter_mut() {
        ensure_shape(g, d, b);
    }
    for j in 0..b {
        for i in 0..d {
            let (lp, lq) = (log_std_p[(i, j)], log_std_q[(i, j)]);
            let dm = mean_p[(i, j)] - mean_q[(i, j)];
            let ratio = (T::of_f64(2.0) * (lp - lq)).exp();
            let inv_vq = (T::of_f64(-2.0) * lq).exp();
            let g = dout[(0, j)];
            grads[0][(i, j)] = g * dm * inv_vq;
            grads[1][(i, j)] = g * (ratio - T::one());
            grads[2][(i, j)] = -g * dm * inv_vq;
            grads[3][(i, j)] = g * (T::one() - ratio - dm * dm * inv_vq);
        }
    }
    Ok(())
}

/// Standard normal noise ε, shape (dim, batch), for [`gaussian_rsample`].
pub fn gaussian_noise<T: Scalar, R: Rng>(dim: usize, batch: usize, rng: &mut R) -> DMatrix<T> {
    DMatrix::from_fn(dim, batch, |_, _| T::of_f64(standard_normal(rng)))
}

/// Reparameterised sample `x = μ + e^{log σ} ε`; all (dim, batch).
pub fn gaussian_rsample<T: Scalar>(
    mean: &DMatrix<T>,
    log_std: &DMatrix<T>,
    eps: &DMatrix<T>,
    out: &mut DMatrix<T>,
) -> Result<()> {
    same("gaussian_rsample (log_std)", mean, log_std)?;
    same("gaussian_rsample (eps)", mean, eps)?;
    ensure_shape(out, mean.nrows(), mean.ncols());
    for k in 0..mean.len() {
        out[k] = mean[k] + log_std[k].exp() * eps[k];
    }
    Ok(())
}

/// Gradients of [`gaussian_rsample`] given dout (dim, batch): `dμ = dout`, `dlog σ = dout · σ ε`.
pub fn gaussian_rsample_backward<T: Scalar>(
    log_std: &DMatrix<T>,
    eps: &DMatrix<T>,
    dout: &DMatrix<T>,
    dmean: &mut DMatrix<T>,
    dlog_std: &mut DMatrix<T>,
) -> Result<()> {
    same("gaussian_rsample_backward (eps)", log_std, eps)?;
    same("gaussian_rsample_backward (dout)", log_std, dout)?;
    let (d, b) = log_std.shape();
    ensure_shape(dmean, d, b);
    ensure_shape(dlog_std, d, b);
    dmean.copy_from(dout);
    for k in 0..log_std.len() {
        dlog_std[k] = dout[k] * log_std[k].exp() * eps[k];
    }
    Ok(())
}

/// `log |det ∂tanh(u)/∂u|` per sample, Σ_rows ln(1 − tanh² u) in the stable form
/// `2 (ln 2 − u − softplus(−2u))`; u (dim, batch); out (1, batch).
///
/// The squashed log-prob is `log N(u) − tanh_log_det(u)`.
pub fn tanh_log_det<T: Scalar>(u: &DMatrix<T>, out: &mut DMatrix<T>) {
    ensure_shape(out, 1, u.ncols());
    let two = T::of_f64(2.0);
    let ln2 = T::of_f64(std::f64::consts::LN_2);
    for j in 0..u.ncols() {
        out[(0, j)] = u
            .column(j)
            .iter()
            .fold(T::zero(), |a, &x| a + two * (ln2 - x - softplus(-two * x)));
    }
}

/// Gradient of [`tanh_log_det`] given dout (1, batch): `du = −2 tanh(u) · dout`, written to du (dim, batch).
pub fn tanh_log_det_backward<T: Scalar>(
    u: &DMatrix<T>,
    dout: &DMatrix<T>,
    du: &mut DMatrix<T>,
) -> Result<()> {
    check_shape_with(
        || "tanh_log_det_backward (dout)".to_string(),
        (1, u.ncols()),
        dout.shape(),
    )?;
    ensure_shape(du, u.nrows(), u.ncols());
    for j in 0..u.ncols() {
        for i in 0..u.nrows() {
            du[(i, j)] = T::of_f64(-2.0) * u[(i, j)].tanh() * dout[(0, j)];
        }
    }
    Ok(())
}

/// Bernoulli with logit ℓ: `log p(x) = x ℓ − softplus(ℓ)` for x ∈ {0, 1}.
pub fn bernoulli_log_prob<T: Scalar>(logit: T, x: T) -> T {
    x * logit - softplus(logit)
}

/// d/dℓ of [`bernoulli_log_prob`]: `x − σ(ℓ)`.
pub fn bernoulli_log_prob_grad<T: Scalar>(logit: T, x: T) -> T {
    x - sigmoid(logit)
}

/// Bernoulli entropy `softplus(ℓ) − ℓ σ(ℓ)`.
pub fn bernoulli_entropy<T: Scalar>(logit: T) -> T {
    softplus(logit) - logit * sigmoid(logit)
}

/// d/dℓ of [`bernoulli_entropy`]: `−ℓ σ(ℓ)(1 − σ(ℓ))`.
pub fn bernoulli_entropy_grad<T: Scalar>(logit: T) -> T {
    let p = sigmoid(logit);
    -logit * p * (T::one() - p)
}

/// A Bernoulli draw given uniform noise u ∈ [0, 1): 1 when u < σ(ℓ).
pub fn bernoulli_sample<T: Scalar>(logit: T, u: T) -> T {
    if u < sigmoid(logit) {
        T::one()
    } else {
        T::zero()
    }
}

/// The hard-concrete gate (Louizos, Welling & Kingma 2018): a stretched, clamped binary concrete.
///
/// Training: `s = σ((ln u − ln(1 − u) + ℓ) / β)`, `z = clamp(s (ζ − γ) + γ, 0, 1)`, exactly 0 or 1
/// with positive probability. Evaluation: `clamp(σ(ℓ)(ζ − γ) + γ, 0, 1)`. Probability of a
/// non-zero gate: `σ(ℓ − β ln(−γ/ζ))`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HardConcrete {
    /// temperature β
    pub beta: f64,
    /// lower stretch γ (< 0)
    pub gamma: f64,
    /// upper stretch ζ (> 1)
    pub zeta: f64,
}

impl Default for HardConcrete {
    /// β = 2/3, γ = −0.1, ζ = 1.1 (the spec's constants).
    fn default() -> Self {
        Self {
            beta: 2.0 / 3.0,
            gamma: -0.1,
            zeta: 1.1,
        }
    }
}

impl HardConcrete {
    // the stretched value before clamping, and s
    fn stretched<T: Scalar>(&self, logit: T, u: T) -> (T, T) {
        let s = sigmoid(((u.ln() - (T::one() - u).ln()) + logit) / T::of_f64(self.beta));
        (
            s * T::of_f64(self.zeta - self.gamma) + T::of_f64(self.gamma),
            s,
        )
    }

    /// Uniform noise in (0, 1) for [`HardConcrete::sample`], kept away from 0 and 1.
    pub fn noise<T: Scalar, R: Rng>(rng: &mut R) -> T {
        T::of_f64(rng.random_range(1e-6..1.0 - 1e-6))
    }

    /// The training sample for logit ℓ and noise u ∈ (0, 1).
    pub fn sample<T: Scalar>(&self, logit: T, u: T) -> T {
        let (z, _) = self.stretched(logit, u);
        z.clamp(T::zero(), T::one())
    }

    /// d/dℓ of [`HardConcrete::sample`] at fixed u: `(ζ − γ) s (1 − s) / β` inside (0, 1), else 0.
    pub fn sample_grad<T: Scalar>(&self, logit: T, u: T) -> T {
        let (z, s) = self.stretched(logit, u);
        if z <= T::zero() || z >= T::one() {
            T::zero()
        } else {
            T::of_f64((self.zeta - self.gamma) / self.beta) * s * (T::one() - s)
        }
    }

    /// The deterministic gate used at evaluation, `clamp(σ(ℓ)(ζ − γ) + γ, 0, 1)`.
    pub fn deterministic<T: Scalar>(&self, logit: T) -> T {
        (sigmoid(logit) * T::of_f64(self.zeta - self.gamma) + T::of_f64(self.gamma))
            .clamp(T::zero(), T::one())
    }

    /// d/dℓ of [`HardConcrete::deterministic`]: `(ζ − γ) σ (1 − σ)` inside (0, 1), else 0.
    pub fn deterministic_grad<T: Scalar>(&self, logit: T) -> T {
        let p = sigmoid(logit);
        let z = p * T::of_f64(self.zeta - self.gamma) + T::of_f64(self.gamma);
        if z <= T::zero() || z >= T::one() {
            T::zero()
        } else {
            T::of_f64(self.zeta - self.gamma) * p * (T::one() - p)
        }
    }

    /// Probability that the gate is non-zero, `σ(ℓ − β ln(−γ/ζ))`.
    pub fn prob_nonzero<T: Scalar>(&self, logit: T) -> T {
        sigmoid(logit - T::of_f64(self.beta * (-self.gamma / self.zeta).ln()))
    }

    /// d/dℓ of [`HardConcrete::prob_nonzero`].
    pub fn prob_nonzero_grad<T: Scalar>(&self, logit: T) -> T {
        let p = self.prob_nonzero(logit);
        p * (T::one() - p)
    }

    /// Expected number of non-zero gates over `logits` (the differentiable L0 penalty).
    pub fn expected_l0<T: Scalar>(&self, logits: &[T]) -> T {
        logits
            .iter()
            .fold(T::zero(), |a, &l| a + self.prob_nonzero(l))
    }
}

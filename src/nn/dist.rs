//! Distributions: diagonal Gaussian, tanh squashing, the tanh-squashed Gaussian policy,
//! Bernoulli, and the hard-concrete gate.
//!
//! Gaussian quantities work on batches laid out like every layer, shape (dim, batch), with one
//! value per sample in a (1, batch) output; each has a `_backward` that *writes* (does not
//! accumulate) the gradients w.r.t. its inputs given the output gradient. They are built from
//! a few per-coordinate terms ([`normal_log_density`], [`normal_rsample`], [`log1m_tanh2`],
//! [`LN_2PI`]), which the algorithms also use where they work on single coordinates, so the
//! Gaussian math of the crate lives here once. [`TanhGaussian`] is the squashed policy of SMAL:
//! sample or score, log-prob with the tanh correction, entropy, and both backward passes.
//! Bernoulli and the hard-concrete gate are element-wise scalar functions with their
//! derivatives. Noise is always passed in (ε, u), so every sample is a deterministic,
//! differentiable function of its parameters. No RNG is drawn here except in the `*_noise`
//! helpers.

use nalgebra::DMatrix;
use rand::{Rng, RngExt};

use super::activation::{sigmoid, softplus};
use super::error::{check_shape, check_shape_with, Result};
use super::init::standard_normal;
use super::scalar::{ensure_shape, Scalar};

/// ln 2π, the crate's one copy (correctly rounded; `(2.0 * PI).ln()` is one ulp below it).
pub const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// ½ ln 2πe = ½ (ln 2π + 1): the entropy of a one-dimensional Gaussian is `log σ + HALF_LN_2PI_E`.
pub const HALF_LN_2PI_E: f64 = 0.5 * (LN_2PI + 1.0);

fn same(op: &str, a: &DMatrix<impl Scalar>, b: &DMatrix<impl Scalar>) -> Result<()> {
    check_shape(op, a.shape(), b.shape())
}

// --- per-coordinate terms ---

/// log N(x; μ, σ) of one coordinate from its standardised value z = (x − μ)/σ:
/// `−½ z² − log σ − ½ ln 2π`.
#[inline]
pub fn normal_log_density<T: Scalar>(z: T, log_std: T) -> T {
    -T::of_f64(0.5) * z * z - log_std - T::of_f64(0.5 * LN_2PI)
}

/// One reparameterised coordinate, `x = μ + e^{log σ} ε`.
#[inline]
pub fn normal_rsample<T: Scalar>(mean: T, log_std: T, eps: T) -> T {
    mean + log_std.exp() * eps
}

/// `dout · ∂x/∂log σ` of [`normal_rsample`], `dout · e^{log σ} · ε` (∂x/∂μ is 1).
#[inline]
pub fn normal_rsample_grad_log_std<T: Scalar>(dout: T, log_std: T, eps: T) -> T {
    dout * log_std.exp() * eps
}

/// `ln(1 − tanh² u)` of one coordinate in the stable form `2 (ln 2 − u − softplus(−2u))`;
/// its derivative is `−2 tanh u`.
#[inline]
pub fn log1m_tanh2<T: Scalar>(u: T) -> T {
    let two = T::of_f64(2.0);
    two * (T::of_f64(std::f64::consts::LN_2) - u - softplus(-two * u))
}

// --- diagonal Gaussian on a batch ---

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
    for j in 0..mean.ncols() {
        let mut acc = T::zero();
        for i in 0..mean.nrows() {
            let z = (x[(i, j)] - mean[(i, j)]) / log_std[(i, j)].exp();
            acc += normal_log_density(z, log_std[(i, j)]);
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
    let c = T::of_f64(HALF_LN_2PI_E);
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
        out[k] = normal_rsample(mean[k], log_std[k], eps[k]);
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
        dlog_std[k] = normal_rsample_grad_log_std(dout[k], log_std[k], eps[k]);
    }
    Ok(())
}

/// `log |det ∂tanh(u)/∂u|` per sample, Σ_rows ln(1 − tanh² u) in the stable form
/// `2 (ln 2 − u − softplus(−2u))`; u (dim, batch); out (1, batch).
///
/// The squashed log-prob is `log N(u) − tanh_log_det(u)`.
pub fn tanh_log_det<T: Scalar>(u: &DMatrix<T>, out: &mut DMatrix<T>) {
    ensure_shape(out, 1, u.ncols());
    for j in 0..u.ncols() {
        out[(0, j)] = u
            .column(j)
            .iter()
            .fold(T::zero(), |a, &x| a + log1m_tanh2(x));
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

// --- the tanh-squashed Gaussian ---

/// A tanh-squashed diagonal Gaussian on a batch, `u ~ N(μ, σ²)`, `a = tanh(u)`, with the
/// forward values its backward passes need. Every matrix is (dim, batch) but `logp` (1, batch).
///
/// `log π(a) = Σ_rows [log N(u; μ, σ) − ln(1 − tanh² u)]`, taken per coordinate as
/// `normal_log_density(ε, log σ) − log1m_tanh2(u)` and summed in one pass (so it is the value of
/// `gaussian_log_prob − tanh_log_det` up to rounding, not bit for bit). Built by
/// [`TanhGaussian::rsample`] (u from the noise ε) or [`TanhGaussian::score`] (a stored u); the
/// entropy is the Gaussian's, tanh correction left out.
#[derive(Clone, Debug, Default)]
pub struct TanhGaussian<T: Scalar> {
    /// mean μ, (dim, batch)
    pub mean: DMatrix<T>,
    /// log σ, (dim, batch)
    pub log_std: DMatrix<T>,
    /// standardised noise ε = (u − μ)/σ, (dim, batch)
    pub eps: DMatrix<T>,
    /// pre-tanh action u, (dim, batch)
    pub u: DMatrix<T>,
    /// action a = tanh(u), in (−1, 1), (dim, batch)
    pub a: DMatrix<T>,
    /// log π(a) with the tanh correction, (1, batch)
    pub logp: DMatrix<T>,
}

impl<T: Scalar> TanhGaussian<T> {
    /// The reparameterised sample `u = μ + e^{log σ} ε`, `a = tanh(u)` and its log-prob; mean,
    /// log_std, eps (dim, batch). Zero noise gives the deterministic action tanh(μ).
    pub fn rsample(mean: DMatrix<T>, log_std: DMatrix<T>, eps: DMatrix<T>) -> Result<Self> {
        same("TanhGaussian::rsample (log_std)", &mean, &log_std)?;
        same("TanhGaussian::rsample (eps)", &mean, &eps)?;
        let (d, b) = mean.shape();
        let u = DMatrix::from_fn(d, b, |r, c| {
            normal_rsample(mean[(r, c)], log_std[(r, c)], eps[(r, c)])
        });
        let a = u.map(|x| x.tanh());
        let logp = DMatrix::from_fn(1, b, |_, c| {
            let mut s = T::zero();
            for r in 0..d {
                s += normal_log_density(eps[(r, c)], log_std[(r, c)]) - log1m_tanh2(u[(r, c)]);
            }
            s
        });
        Ok(Self {
            mean,
            log_std,
            eps,
            u,
            a,
            logp,
        })
    }

    /// The distribution at a stored pre-tanh action u (score-function mode); mean, log_std, u
    /// (dim, batch). ε = (u − μ)/σ; `logp` is [`TanhGaussian::rsample`]'s at that ε, so its
    /// tanh correction is taken at μ + σ ε (u up to rounding); `a = tanh(u)`.
    pub fn score(mean: DMatrix<T>, log_std: DMatrix<T>, u: DMatrix<T>) -> Result<Self> {
        same("TanhGaussian::score (log_std)", &mean, &log_std)?;
        same("TanhGaussian::score (u)", &mean, &u)?;
        let (d, b) = mean.shape();
        let eps = DMatrix::from_fn(d, b, |r, c| {
            (u[(r, c)] - mean[(r, c)]) / log_std[(r, c)].exp()
        });
        let mut g = Self::rsample(mean, log_std, eps)?;
        g.a = u.map(|x| x.tanh());
        g.u = u;
        Ok(g)
    }

    /// Gaussian entropy per sample, Σ_rows (log σ + ½ ln 2πe), (1, batch) (see
    /// [`gaussian_entropy`]); its gradient w.r.t. each log σ is 1.
    pub fn entropy(&self) -> DMatrix<T> {
        let mut out = DMatrix::zeros(1, self.log_std.ncols());
        gaussian_entropy(&self.log_std, &mut out);
        out
    }

    /// Gradients w.r.t. μ and log σ (written to dmean, dlog_std, (dim, batch)) of
    /// `Σ da·a + Σ dlogp·logp` for a reparameterised sample at fixed ε; da (dim, batch) and
    /// dlogp (1, batch) are optional (absent: zero).
    ///
    /// `du = 2a·dlogp + (1 − a²)·da`, `dμ = du`, `dlog σ = du·σ ε − dlogp`.
    pub fn rsample_backward(
        &self,
        da: Option<&DMatrix<T>>,
        dlogp: Option<&DMatrix<T>>,
        dmean: &mut DMatrix<T>,
        dlog_std: &mut DMatrix<T>,
    ) -> Result<()> {
        let (d, b) = self.mean.shape();
        if let Some(da) = da {
            check_shape("TanhGaussian::rsample_backward (da)", (d, b), da.shape())?;
        }
        if let Some(dl) = dlogp {
            check_shape("TanhGaussian::rsample_backward (dlogp)", (1, b), dl.shape())?;
        }
        ensure_shape(dmean, d, b);
        ensure_shape(dlog_std, d, b);
        let two = T::of_f64(2.0);
        for c in 0..b {
            let dl = dlogp.map_or(T::zero(), |g| g[(0, c)]);
            for r in 0..d {
                let a = self.a[(r, c)];
                let mut du = dl * two * a;
                if let Some(da) = da {
                    du += da[(r, c)] * (T::one() - a * a);
                }
                dmean[(r, c)] = du;
                dlog_std[(r, c)] =
                    normal_rsample_grad_log_std(du, self.log_std[(r, c)], self.eps[(r, c)]) - dl;
            }
        }
        Ok(())
    }

    /// Gradients w.r.t. μ and log σ (written to dmean, dlog_std, (dim, batch)) of
    /// `Σ dlogp·logp + Σ dent·entropy` at fixed u (score mode); dlogp (1, batch), dent (1,
    /// batch, optional). The tanh correction does not depend on μ or σ at fixed u.
    ///
    /// `dμ = dlogp·ε/σ`, `dlog σ = dlogp·(ε² − 1) + dent`.
    pub fn score_backward(
        &self,
        dlogp: &DMatrix<T>,
        dent: Option<&DMatrix<T>>,
        dmean: &mut DMatrix<T>,
        dlog_std: &mut DMatrix<T>,
    ) -> Result<()> {
        let (d, b) = self.mean.shape();
        check_shape(
            "TanhGaussian::score_backward (dlogp)",
            (1, b),
            dlogp.shape(),
        )?;
        if let Some(de) = dent {
            check_shape("TanhGaussian::score_backward (dent)", (1, b), de.shape())?;
        }
        ensure_shape(dmean, d, b);
        ensure_shape(dlog_std, d, b);
        for c in 0..b {
            let dl = dlogp[(0, c)];
            let de = dent.map_or(T::zero(), |g| g[(0, c)]);
            for r in 0..d {
                let z = self.eps[(r, c)];
                let sigma = self.log_std[(r, c)].exp();
                dmean[(r, c)] = dl * z / sigma;
                dlog_std[(r, c)] = dl * (z * z - T::one()) + de;
            }
        }
        Ok(())
    }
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

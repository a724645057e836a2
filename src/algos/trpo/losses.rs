//! The PS-TRPO losses as pure functions of a batch, with hand-written backward passes (checked
//! against finite differences in `tests/trpo_gradients.rs`). Batch as columns; every function
//! works on a *shard* of a batch of N samples and divides its sums by `denom` = N, so the sum
//! of the shards' results (taken in shard order) is the batch mean.
//!
//! - surrogate: `L(θ) = Σ_n exp(log π_θ(a_n|x_n) − log π_old(a_n|x_n))·A_n / N + c·mean H(π_θ)`;
//! - KL: `KL(θ) = Σ_n KL(π_old(·|x_n) ‖ π_θ(·|x_n)) / N`, π_old given by its mean and log σ;
//! - value: `L_V = Σ_n (V(x_n) − y_n)² / N` (the `mlp` baseline).
//!
//! log σ is clamped at ln(min_std); below the clamp its gradient is 0.

use nalgebra::DMatrix;

use super::Result;
use crate::nn::dist::{
    gaussian_kl, gaussian_kl_backward, gaussian_log_prob, gaussian_log_prob_backward, HALF_LN_2PI_E,
};
use crate::nn::mlp::{Mlp, MlpCache};
use crate::nn::params::{ParamId, ParamStore};
use crate::nn::Scalar;

/// The policy's distribution on a batch.
#[derive(Clone, Debug)]
pub struct PolicyOut<T: Scalar> {
    /// μ(x), (d, B)
    pub mean: DMatrix<T>,
    /// the clamped log σ broadcast over the batch, (d, B)
    pub log_std: DMatrix<T>,
    /// the clamped log σ, (d, 1)
    pub log_std_col: DMatrix<T>,
    /// 1 where log σ is above the clamp (gradient flows), 0 below, (d, 1)
    pub open: Vec<bool>,
    /// the MLP's buffers (for the backward pass)
    pub cache: MlpCache<T>,
}

/// μ(x) and the clamped log σ; x (input, B).
pub fn policy_forward<T: Scalar>(
    mlp: &Mlp,
    log_std: ParamId,
    store: &ParamStore<T>,
    x: &DMatrix<T>,
    min_std: f64,
) -> Result<PolicyOut<T>> {
    let mut cache = MlpCache::default();
    let mean = mlp.forward(store, x, &mut cache)?.clone();
    let floor = T::of_f64(min_std.ln());
    let raw = store.value(log_std);
    let open: Vec<bool> = raw.iter().map(|&l| l > floor).collect();
    let col = raw.map(|l| if l > floor { l } else { floor });
    let b = x.ncols();
    let ls = DMatrix::from_fn(col.nrows(), b, |r, _| col[(r, 0)]);
    Ok(PolicyOut {
        mean,
        log_std: ls,
        log_std_col: col,
        open,
        cache,
    })
}

/// Σ_rows log N(a; μ, σ) per sample, (1, B).
pub fn log_prob<T: Scalar>(p: &PolicyOut<T>, actions: &DMatrix<T>) -> Result<DMatrix<T>> {
    let mut out = DMatrix::zeros(1, actions.ncols());
    gaussian_log_prob(&p.mean, &p.log_std, actions, &mut out)?;
    Ok(out)
}

/// The entropy of one sample's Gaussian, Σ (log σ + ½ ln 2πe).
pub fn entropy<T: Scalar>(p: &PolicyOut<T>) -> f64 {
    p.log_std_col
        .iter()
        .map(|&l| l.as_f64() + HALF_LN_2PI_E)
        .sum()
}

/// Backward through μ and log σ: `dmean` (d, B) and `dlog_std` (d, B) are the gradients of the
/// loss w.r.t. the policy outputs; accumulates into the store's gradients.
fn policy_backward<T: Scalar>(
    mlp: &Mlp,
    log_std: ParamId,
    store: &mut ParamStore<T>,
    p: &mut PolicyOut<T>,
    dmean: &DMatrix<T>,
    dlog_std_col: &[T],
) -> Result<()> {
    mlp.backward_params(store, &mut p.cache, None, dmean)?;
    let g = store.grad_mut(log_std);
    for (k, (&d, &open)) in dlog_std_col.iter().zip(&p.open).enumerate() {
        if open {
            g[(k, 0)] += d;
        }
    }
    Ok(())
}

/// The surrogate on a shard: x (input, B), actions (d, B), logp_old (1, B), adv (1, B);
/// returns `Σ_shard ratio·A / denom + c·(B / denom)·H`, and with `grad` accumulates its
/// gradient into `store`.
#[allow(clippy::too_many_arguments)]
pub fn surrogate<T: Scalar>(
    mlp: &Mlp,
    log_std: ParamId,
    store: &mut ParamStore<T>,
    x: &DMatrix<T>,
    actions: &DMatrix<T>,
    logp_old: &DMatrix<T>,
    adv: &DMatrix<T>,
    entropy_coef: f64,
    min_std: f64,
    denom: f64,
    grad: bool,
) -> Result<f64> {
    let mut p = policy_forward(mlp, log_std, store, x, min_std)?;
    let lp = log_prob(&p, actions)?;
    let b = x.ncols();
    let mut total = 0.0;
    let mut dlp = DMatrix::<T>::zeros(1, b);
    for j in 0..b {
        let ratio = (lp[(0, j)] - logp_old[(0, j)]).exp();
        total += (ratio * adv[(0, j)]).as_f64();
        dlp[(0, j)] = ratio * adv[(0, j)] / T::of_f64(denom);
    }
    let share = b as f64 / denom;
    total = total / denom + entropy_coef * share * entropy(&p);
    if grad {
        let (d, _) = p.mean.shape();
        let (mut dm, mut dls, mut dx) = (
            DMatrix::zeros(d, b),
            DMatrix::zeros(d, b),
            DMatrix::zeros(d, b),
        );
        gaussian_log_prob_backward(
            &p.mean, &p.log_std, actions, &dlp, &mut dm, &mut dls, &mut dx,
        )?;
        let col: Vec<T> = (0..d)
            .map(|r| {
                dls.row(r).iter().fold(T::zero(), |a, &v| a + v) + T::of_f64(entropy_coef * share)
            })
            .collect();
        policy_backward(mlp, log_std, store, &mut p, &dm, &col)?;
    }
    Ok(total)
}

/// The mean KL(π_old ‖ π_θ) on a shard: x (input, B), mean_old (d, B), log_std_old (d, 1);
/// returns `Σ_shard KL / denom`, and with `grad` accumulates its gradient into `store`.
#[allow(clippy::too_many_arguments)]
pub fn kl<T: Scalar>(
    mlp: &Mlp,
    log_std: ParamId,
    store: &mut ParamStore<T>,
    x: &DMatrix<T>,
    mean_old: &DMatrix<T>,
    log_std_old: &DMatrix<T>,
    min_std: f64,
    denom: f64,
    grad: bool,
) -> Result<f64> {
    let mut p = policy_forward(mlp, log_std, store, x, min_std)?;
    let (d, b) = p.mean.shape();
    let lso = DMatrix::from_fn(d, b, |r, _| log_std_old[(r, 0)]);
    let mut per = DMatrix::zeros(1, b);
    gaussian_kl(mean_old, &lso, &p.mean, &p.log_std, &mut per)?;
    let total = per.iter().map(|v| v.as_f64()).sum::<f64>() / denom;
    if grad {
        let dout = DMatrix::from_element(1, b, T::of_f64(1.0 / denom));
        let mut g: [DMatrix<T>; 4] = Default::default();
        gaussian_kl_backward(mean_old, &lso, &p.mean, &p.log_std, &dout, &mut g)?;
        let col: Vec<T> = (0..d)
            .map(|r| g[3].row(r).iter().fold(T::zero(), |a, &v| a + v))
            .collect();
        policy_backward(mlp, log_std, store, &mut p, &g[2], &col)?;
    }
    Ok(total)
}

/// The value loss on a shard: x (input, B), targets y (1, B); returns `Σ_shard (V − y)² /
/// denom` and the shard's Σ V, and with `grad` accumulates its gradient into `store`.
pub fn value_loss<T: Scalar>(
    mlp: &Mlp,
    store: &mut ParamStore<T>,
    x: &DMatrix<T>,
    y: &DMatrix<T>,
    denom: f64,
    grad: bool,
) -> Result<(f64, f64)> {
    let mut cache = MlpCache::default();
    let v = mlp.forward(store, x, &mut cache)?.clone();
    let b = x.ncols();
    let mut loss = 0.0;
    let mut dv = DMatrix::<T>::zeros(1, b);
    for j in 0..b {
        let e = v[(0, j)] - y[(0, j)];
        loss += (e * e).as_f64();
        dv[(0, j)] = T::of_f64(2.0 / denom) * e;
    }
    if grad {
        mlp.backward_params(store, &mut cache, None, &dv)?;
    }
    Ok((loss / denom, v.iter().map(|x| x.as_f64()).sum()))
}

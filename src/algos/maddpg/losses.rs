//! The MADDPG losses as pure functions of a batch, with hand-written backward passes (checked
//! against finite differences in `tests/maddpg_gradients.rs`). Batch as columns, B samples;
//! `mask` (1, B) is 1 where the group's agent acted in the sampled step and 0 where its slot
//! was empty; every mean is over the masked samples.
//!
//! - critic: `L_Q = Σ_b mask_b (Q(x_b) − y_b)² / Σ_b mask_b`, with the target
//!   `y = r + γ(1 − terminated)·Q'(x')` computed by [`critic_target`] (no gradient);
//! - actor: `L_μ = Σ_b mask_b (−Q(x_b with a_g ← act(μ(o_b))) + reg·mean_rows(μ(o_b)²)) /
//!   Σ_b mask_b`, the other agents' actions taken from the replay (as the official code).

use std::ops::Range;

use nalgebra::DMatrix;

use super::config::ActorMode;
use super::networks::Arch;
use super::Result;
use crate::nn::dist::{normal_rsample, normal_rsample_grad_log_std, HALF_LN_2PI_E};
use crate::nn::matmul::gemm_tn;
use crate::nn::mlp::{Mlp, MlpCache};
use crate::nn::params::ParamStore;
use crate::nn::scalar::ensure_shape;
use crate::nn::Scalar;

/// The gradient of `mlp`'s output w.r.t. the input rows `rows`, (rows.len(), B), for the output
/// gradient `dout` (out, B), after its forward into `cache`; no parameter gradient.
fn input_grad_rows<T: Scalar>(
    mlp: &Mlp,
    store: &ParamStore<T>,
    cache: &MlpCache<T>,
    dout: &DMatrix<T>,
    rows: Range<usize>,
) -> DMatrix<T> {
    let mut g = dout.clone();
    for (i, layer) in mlp.layers.iter().enumerate().rev() {
        mlp.activation(i)
            .backward_inplace(&cache.acts[i + 1], &mut g);
        let w = store.value(layer.weight);
        if i == 0 {
            let wr = w.columns(rows.start, rows.len()).into_owned();
            let mut dx = DMatrix::zeros(rows.len(), g.ncols());
            gemm_tn(&mut dx, T::one(), &wr, &g, T::zero());
            return dx;
        }
        let mut dx = DMatrix::zeros(layer.in_dim, g.ncols());
        gemm_tn(&mut dx, T::one(), w, &g, T::zero());
        g = dx;
    }
    g
}

/// The range of the Gaussian head's log σ: its raw output is clamped into it (and gets no
/// gradient outside). The official code leaves log σ free; on Multi-Walker it grew past 3
/// (σ ≈ 20, actions far outside the box the env clips to) within 12 000 env steps, the critics
/// extrapolated on those actions and diverged to NaN by 17 000.
pub const LOG_STD_RANGE: (f64, f64) = (-5.0, 0.5);

/// log σ of a Gaussian head output, clamped into [`LOG_STD_RANGE`].
#[inline]
fn clamped_log_std<T: Scalar>(raw: T) -> T {
    raw.max(T::of_f64(LOG_STD_RANGE.0))
        .min(T::of_f64(LOG_STD_RANGE.1))
}

/// The action of an actor head. `p` (head, B) is the actor's output, `eps` (group_act, B) the
/// standard normal noise of the gaussian mode (ignored by tanh); returns (group_act, B).
///
/// gaussian: `a = p[..d] + e^{clamp(p[d..])}·ε` (or `p[..d]` when `deterministic`); tanh:
/// `a = tanh(p)`; squashed: the gaussian action through tanh.
pub fn head_action<T: Scalar>(
    mode: ActorMode,
    p: &DMatrix<T>,
    eps: &DMatrix<T>,
    deterministic: bool,
) -> DMatrix<T> {
    match mode {
        ActorMode::Gaussian => gaussian_action(p, eps, deterministic),
        ActorMode::Squashed => gaussian_action(p, eps, deterministic).map(|x| x.tanh()),
        ActorMode::Tanh => p.map(|x| x.tanh()),
    }
}

/// The gaussian head's action `p[..d] + e^{clamp(p[d..])}·ε` (or `p[..d]` when
/// `deterministic`), (group_act, B).
fn gaussian_action<T: Scalar>(p: &DMatrix<T>, eps: &DMatrix<T>, deterministic: bool) -> DMatrix<T> {
    let d = p.nrows() / 2;
    let mut a = p.rows(0, d).into_owned();
    if !deterministic {
        for c in 0..p.ncols() {
            for r in 0..d {
                let ls = clamped_log_std(p[(d + r, c)]);
                a[(r, c)] = normal_rsample(p[(r, c)], ls, eps[(r, c)]);
            }
        }
    }
    a
}

/// Gradient w.r.t. the head output `p` (head, B) of a (stochastic) [`head_action`] given
/// `da` (group_act, B).
pub fn head_backward<T: Scalar>(
    mode: ActorMode,
    p: &DMatrix<T>,
    eps: &DMatrix<T>,
    da: &DMatrix<T>,
) -> DMatrix<T> {
    match mode {
        ActorMode::Gaussian => gaussian_backward(p, eps, da),
        ActorMode::Squashed => {
            // through tanh first: d tanh(u)/du = 1 − tanh(u)²
            let u = gaussian_action(p, eps, false);
            let du = u.zip_map(da, |x, g| {
                let t = x.tanh();
                g * (T::one() - t * t)
            });
            gaussian_backward(p, eps, &du)
        }
        ActorMode::Tanh => p.zip_map(da, |x, g| {
            let t = x.tanh();
            g * (T::one() - t * t)
        }),
    }
}

/// Gradient w.r.t. the gaussian head's output `p` (head, B) of its sampled action given `da`
/// (group_act, B); log σ gets none where its clamp is active.
fn gaussian_backward<T: Scalar>(p: &DMatrix<T>, eps: &DMatrix<T>, da: &DMatrix<T>) -> DMatrix<T> {
    let d = p.nrows() / 2;
    let mut dp = DMatrix::zeros(p.nrows(), p.ncols());
    for c in 0..p.ncols() {
        for r in 0..d {
            dp[(r, c)] = da[(r, c)];
            let raw = p[(d + r, c)];
            let ls = clamped_log_std(raw);
            dp[(d + r, c)] = if ls == raw {
                normal_rsample_grad_log_std(da[(r, c)], ls, eps[(r, c)])
            } else {
                T::zero()
            };
        }
    }
    dp
}

/// Critic targets `y = r + γ(1 − done)·Q'(x')`; `x_next` (critic_in, B) holds the next
/// observations and the target actors' next actions, `r` and `done` (1, B); returns (1, B).
pub fn critic_target<T: Scalar>(
    critic: &Mlp,
    target: &ParamStore<T>,
    x_next: &DMatrix<T>,
    r: &DMatrix<T>,
    done: &DMatrix<T>,
    gamma: f64,
    cache: &mut MlpCache<T>,
) -> Result<DMatrix<T>> {
    let q = critic.predict(target, x_next, cache)?;
    let g = T::of_f64(gamma);
    Ok(DMatrix::from_fn(1, r.ncols(), |_, c| {
        r[(0, c)] + g * (T::one() - done[(0, c)]) * q[(0, c)]
    }))
}

/// Scalars of one critic step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CriticStats {
    /// L_Q
    pub loss: f64,
    /// mean Q over the masked samples
    pub q: f64,
}

fn count<T: Scalar>(mask: &DMatrix<T>) -> T {
    let n = mask.iter().fold(T::zero(), |a, &m| a + m);
    if n > T::zero() {
        n
    } else {
        T::one()
    }
}

/// The critic loss L_Q on `x` (critic_in, B) against `y` (1, B); accumulates dL_Q/dθ_Q into
/// `store`.
pub fn critic_loss<T: Scalar>(
    critic: &Mlp,
    store: &mut ParamStore<T>,
    x: &DMatrix<T>,
    y: &DMatrix<T>,
    mask: &DMatrix<T>,
    cache: &mut MlpCache<T>,
) -> Result<CriticStats> {
    let n = count(mask);
    // predict: the input stays in `x` (no copy of the joint batch into the cache)
    let q = critic.predict(store, x, cache)?.clone();
    let diff = DMatrix::from_fn(1, q.ncols(), |_, c| (q[(0, c)] - y[(0, c)]) * mask[(0, c)]);
    let loss = diff.iter().fold(T::zero(), |a, &d| a + d * d) / n;
    let qm = q.zip_fold(mask, T::zero(), |a, q, m| a + q * m) / n;
    let dq = diff.map(|d| T::of_f64(2.0) * d / n);
    critic.backward_params(store, cache, Some(x), &dq)?;
    Ok(CriticStats {
        loss: loss.as_f64(),
        q: qm.as_f64(),
    })
}

/// The layer caches of [`actor_loss`]: the actor's pass and the critic's pass at its action
/// (kept by the trainer between updates, so steady updates reuse their buffers).
#[derive(Clone, Debug, Default)]
pub struct ActorCaches<T: Scalar> {
    /// the actor's forward and backward
    pub actor: MlpCache<T>,
    /// the critic at the actor's action
    pub critic: MlpCache<T>,
    /// the joint input with the actor's action, (critic_in, B)
    pub input: DMatrix<T>,
}

/// Scalars of one actor step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ActorStats {
    /// L_μ
    pub loss: f64,
    /// mean Q at the actor's action
    pub q: f64,
    /// mean entropy of the Gaussian head (0 in tanh mode)
    pub entropy: f64,
}

/// The actor loss L_μ of one group. `actor_in` (actor_in, B); `x` (critic_in, B) holds the
/// replayed joint input, whose rows `rows` are replaced by the actor's action; `eps`
/// (group_act, B). Accumulates dL_μ/dθ_μ into `actor_store`; the critic is only read.
#[allow(clippy::too_many_arguments)]
pub fn actor_loss<T: Scalar>(
    arch: &Arch,
    actor_store: &mut ParamStore<T>,
    critic_store: &ParamStore<T>,
    actor_in: &DMatrix<T>,
    x: &DMatrix<T>,
    rows: Range<usize>,
    eps: &DMatrix<T>,
    mask: &DMatrix<T>,
    caches: &mut ActorCaches<T>,
) -> Result<ActorStats> {
    let mode = arch.cfg.actor;
    let reg = T::of_f64(arch.cfg.actor_reg);
    let n = count(mask);
    let b = x.ncols();
    let ActorCaches {
        actor: ac,
        critic: cc,
        input: xa,
    } = caches;
    let p = arch.actor.predict(actor_store, actor_in, ac)?.clone();
    let a = head_action(mode, &p, eps, false);
    ensure_shape(xa, x.nrows(), x.ncols());
    xa.as_mut_slice().copy_from_slice(x.as_slice());
    xa.rows_mut(rows.start, rows.len()).copy_from(&a);
    // only input gradients flow back through the critic, so its pass keeps no input copy
    let q = arch.critic.predict(critic_store, xa, cc)?.clone();
    let width = T::of_f64(p.nrows() as f64);
    let mut loss = T::zero();
    let mut qm = T::zero();
    for c in 0..b {
        let sq = p.column(c).iter().fold(T::zero(), |s, &v| s + v * v);
        loss += mask[(0, c)] * (reg * sq / width - q[(0, c)]);
        qm += mask[(0, c)] * q[(0, c)];
    }
    let dq = mask.map(|m| -m / n);
    let da = input_grad_rows(&arch.critic, critic_store, cc, &dq, rows);
    let mut dp = head_backward(mode, &p, eps, &da);
    let two = T::of_f64(2.0);
    for c in 0..b {
        let k = mask[(0, c)] * reg * two / (width * n);
        for r in 0..p.nrows() {
            dp[(r, c)] += k * p[(r, c)];
        }
    }
    arch.actor
        .backward_params(actor_store, ac, Some(actor_in), &dp)?;
    // squashed: the entropy of the gaussian before the tanh
    let entropy = match mode {
        ActorMode::Gaussian | ActorMode::Squashed => {
            let d = p.nrows() / 2;
            let c0 = T::of_f64(HALF_LN_2PI_E);
            let mut e = T::zero();
            for c in 0..b {
                let s = (0..d).fold(T::zero(), |s, r| s + clamped_log_std(p[(d + r, c)]) + c0);
                e += mask[(0, c)] * s;
            }
            (e / n).as_f64()
        }
        ActorMode::Tanh => 0.0,
    };
    Ok(ActorStats {
        loss: (loss / n).as_f64(),
        q: (qm / n).as_f64(),
        entropy,
    })
}

//! Optimisers (Adam, RMSprop) over a whole [`ParamStore`], and gradient clipping.
//!
//! Both optimisers follow PyTorch's update rules exactly (bias-corrected Adam; RMSprop without
//! momentum or centring), keep one state tensor per parameter in store order, and expose that
//! state by name so checkpoints can save and restore it. Steps allocate nothing after the first.
//! They do not zero gradients: call [`ParamStore::zero_grad`].

use nalgebra::DMatrix;

use super::error::{check_shape, NnError, Result};
use super::params::ParamStore;
use super::scalar::Scalar;
use super::simd::vectorized;

/// Adam moments smaller than this are set to zero (far above f32's subnormal range, 1.2e-38).
pub const TINY: f64 = 1e-30;
/// Gradients smaller than this in magnitude enter Adam as zero (their square would be subnormal).
pub const TINY_GRAD: f64 = 1e-18;

/// Optimiser state that a checkpoint saves: named tensors plus a step counter.
pub trait OptimizerState<T: Scalar> {
    /// Short name used as tensor prefix (`"adam"`).
    fn kind(&self) -> &'static str;
    /// State tensors with their names (`"adam.m.{param}"`), in a fixed order.
    fn state_tensors<'a>(&'a self, store: &ParamStore<T>) -> Vec<(String, &'a DMatrix<T>)>;
    /// The same tensors, mutable, for loading (allocated to the store's shapes first).
    fn state_tensors_mut<'a>(
        &'a mut self,
        store: &ParamStore<T>,
    ) -> Vec<(String, &'a mut DMatrix<T>)>;
    /// Number of steps taken.
    fn step_count(&self) -> u64;
    /// Sets the number of steps taken.
    fn set_step_count(&mut self, t: u64);
}

// allocate zero state shaped like the store, once
fn ensure_state<T: Scalar>(state: &mut Vec<DMatrix<T>>, store: &ParamStore<T>) -> Result<()> {
    if state.len() != store.len() {
        *state = store
            .ids()
            .map(|id| {
                let (r, c) = store.value(id).shape();
                DMatrix::zeros(r, c)
            })
            .collect();
        return Ok(());
    }
    for id in store.ids() {
        check_shape(store.name(id), store.value(id).shape(), state[id.0].shape())?;
    }
    Ok(())
}

/// Adam (Kingma & Ba), PyTorch's form:
/// `m ← β1 m + (1−β1) g`, `v ← β2 v + (1−β2) g²`, `p ← p − lr · (m / (1−β1ᵗ)) / (√(v / (1−β2ᵗ)) + ε)`.
#[derive(Debug, Clone)]
pub struct Adam<T: Scalar> {
    /// learning rate
    pub lr: T,
    /// first-moment decay
    pub beta1: T,
    /// second-moment decay
    pub beta2: T,
    /// denominator offset
    pub eps: T,
    /// first moments, one per parameter, same shapes
    pub m: Vec<DMatrix<T>>,
    /// second moments, one per parameter, same shapes
    pub v: Vec<DMatrix<T>>,
    /// steps taken
    pub t: u64,
}

impl<T: Scalar> Adam<T> {
    /// Adam with β1 = 0.9, β2 = 0.999, ε = 1e-8.
    pub fn new(lr: f64) -> Self {
        Self::with(lr, 0.9, 0.999, 1e-8)
    }

    /// Adam with explicit hyper-parameters.
    pub fn with(lr: f64, beta1: f64, beta2: f64, eps: f64) -> Self {
        Self {
            lr: T::of_f64(lr),
            beta1: T::of_f64(beta1),
            beta2: T::of_f64(beta2),
            eps: T::of_f64(eps),
            m: Vec::new(),
            v: Vec::new(),
            t: 0,
        }
    }

    /// One update of every tensor in `store` from its accumulated gradient.
    pub fn step(&mut self, store: &mut ParamStore<T>) -> Result<()> {
        let k = self.begin_step(store)?;
        let (values, grads) = store.values_mut_and_grads();
        for (((p, g), m), v) in values
            .iter_mut()
            .zip(grads)
            .zip(&mut self.m)
            .zip(&mut self.v)
        {
            let it = p
                .as_mut_slice()
                .iter_mut()
                .zip(g.as_slice())
                .zip(m.as_mut_slice())
                .zip(v.as_mut_slice());
            vectorized(move || {
                for (((p, &g), m), v) in it {
                    k.apply(p, g, m, v);
                }
            });
        }
        Ok(())
    }

    /// [`Adam::step`] with two neighbours folded into its pass over memory (MADDPG runs all
    /// three on every network): each tensor's gradient is first multiplied by its
    /// `grad_scales` entry (clipping factors from [`clip_scales`]; 1 leaves it as is), and
    /// `target ← (1 − τ)·target + τ·p` averages the new values into a polyak copy with the
    /// same layout. The gradients are left zero. Same bits as scaling, stepping, averaging and
    /// zeroing one after the other.
    pub fn step_fused(
        &mut self,
        store: &mut ParamStore<T>,
        grad_scales: &[T],
        target: &mut ParamStore<T>,
        tau: f64,
    ) -> Result<()> {
        if grad_scales.len() != store.len() || target.len() != store.len() {
            return Err(NnError::InvalidArgument {
                what: "Adam::step_fused".to_string(),
                message: format!(
                    "{} tensors, {} gradient scales and {} target tensors",
                    store.len(),
                    grad_scales.len(),
                    target.len()
                ),
            });
        }
        for id in store.ids() {
            check_shape(
                target.name(id),
                store.value(id).shape(),
                target.value(id).shape(),
            )?;
        }
        let k = self.begin_step(store)?;
        let (tau, keep) = (T::of_f64(tau), T::one() - T::of_f64(tau));
        let (values, grads) = store.values_and_grads_mut();
        let (targets, _) = target.values_mut_and_grads();
        for (((((p, g), m), v), t), &scale) in values
            .iter_mut()
            .zip(grads.iter_mut())
            .zip(&mut self.m)
            .zip(&mut self.v)
            .zip(targets.iter_mut())
            .zip(grad_scales)
        {
            let it = p
                .as_mut_slice()
                .iter_mut()
                .zip(g.as_mut_slice())
                .zip(m.as_mut_slice())
                .zip(v.as_mut_slice())
                .zip(t.as_mut_slice());
            vectorized(move || {
                for ((((p, g), m), v), t) in it {
                    k.apply(p, *g * scale, m, v);
                    *g = T::zero();
                    *t = keep * *t + tau * *p;
                }
            });
        }
        Ok(())
    }

    // counts the step and shapes the moments; the step's constants
    fn begin_step(&mut self, store: &ParamStore<T>) -> Result<AdamStep<T>> {
        ensure_state(&mut self.m, store)?;
        ensure_state(&mut self.v, store)?;
        self.t += 1;
        let t = i32::try_from(self.t).unwrap_or(i32::MAX);
        let one = T::one();
        let bc1 = one - self.beta1.powi(t);
        let bc2 = one - self.beta2.powi(t);
        Ok(AdamStep {
            b1: self.beta1,
            b2: self.beta2,
            c1: one - self.beta1,
            c2: one - self.beta2,
            eps: self.eps,
            step: self.lr / bc1,
            inv_bc2: one / bc2,
            tiny: T::of_f64(TINY),
            tiny_g: T::of_f64(TINY_GRAD),
        })
    }
}

/// The constants of one Adam step (bias corrections folded in).
#[derive(Clone, Copy)]
struct AdamStep<T> {
    b1: T,
    b2: T,
    c1: T,
    c2: T,
    eps: T,
    step: T,
    inv_bc2: T,
    tiny: T,
    tiny_g: T,
}

impl<T: Scalar> AdamStep<T> {
    /// p -= lr·m̂ / (√v̂ + ε) with m̂ = m / bc1, v̂ = v / bc2: one square root and one division
    /// per element. Moments below TINY (gradients below TINY_GRAD) are flushed to zero, as a
    /// CPU's flush-to-zero mode would: a parameter whose gradient stops (an input that is
    /// mostly 0) otherwise decays through the subnormal range, where x86 arithmetic is ~100×
    /// slower, for thousands of steps (v shrinks by β2 per step). The change to the step is
    /// below lr·1e-10.
    #[inline(always)]
    fn apply(self, p: &mut T, g: T, m: &mut T, v: &mut T) {
        let zero = T::zero();
        let g = if g.abs() < self.tiny_g { zero } else { g };
        let mn = self.b1 * *m + self.c1 * g;
        let vn = self.b2 * *v + self.c2 * (g * g);
        *m = if mn.abs() < self.tiny { zero } else { mn };
        *v = if vn < self.tiny { zero } else { vn };
        *p -= self.step * *m / ((*v * self.inv_bc2).sqrt() + self.eps);
    }
}

impl<T: Scalar> OptimizerState<T> for Adam<T> {
    fn kind(&self) -> &'static str {
        "adam"
    }
    fn state_tensors<'a>(&'a self, store: &ParamStore<T>) -> Vec<(String, &'a DMatrix<T>)> {
        let mut out = Vec::new();
        for (id, m) in store.ids().zip(&self.m) {
            out.push((format!("adam.m.{}", store.name(id)), m));
        }
        for (id, v) in store.ids().zip(&self.v) {
            out.push((format!("adam.v.{}", store.name(id)), v));
        }
        out
    }
    fn state_tensors_mut<'a>(
        &'a mut self,
        store: &ParamStore<T>,
    ) -> Vec<(String, &'a mut DMatrix<T>)> {
        // shapes come from the store, so a fresh optimiser can be loaded into
        let _ = ensure_state(&mut self.m, store);
        let _ = ensure_state(&mut self.v, store);
        let mut out = Vec::new();
        for (id, m) in store.ids().zip(&mut self.m) {
            out.push((format!("adam.m.{}", store.name(id)), m));
        }
        for (id, v) in store.ids().zip(&mut self.v) {
            out.push((format!("adam.v.{}", store.name(id)), v));
        }
        out
    }
    fn step_count(&self) -> u64 {
        self.t
    }
    fn set_step_count(&mut self, t: u64) {
        self.t = t;
    }
}

/// RMSprop, PyTorch's form (no momentum, not centred):
/// `v ← α v + (1−α) g²`, `p ← p − lr · g / (√v + ε)`.
#[derive(Debug, Clone)]
pub struct RmsProp<T: Scalar> {
    /// learning rate
    pub lr: T,
    /// smoothing constant α
    pub alpha: T,
    /// denominator offset
    pub eps: T,
    /// running mean of squared gradients, one per parameter
    pub v: Vec<DMatrix<T>>,
    /// steps taken
    pub t: u64,
}

impl<T: Scalar> RmsProp<T> {
    /// RMSprop with α = 0.99, ε = 1e-8 (PyTorch's defaults).
    pub fn new(lr: f64) -> Self {
        Self::with(lr, 0.99, 1e-8)
    }

    /// RMSprop with explicit hyper-parameters.
    pub fn with(lr: f64, alpha: f64, eps: f64) -> Self {
        Self {
            lr: T::of_f64(lr),
            alpha: T::of_f64(alpha),
            eps: T::of_f64(eps),
            v: Vec::new(),
            t: 0,
        }
    }

    /// One update of every tensor in `store` from its accumulated gradient.
    pub fn step(&mut self, store: &mut ParamStore<T>) -> Result<()> {
        ensure_state(&mut self.v, store)?;
        self.t += 1;
        let one = T::one();
        let (values, grads) = store.values_mut_and_grads();
        for ((p, g), v) in values.iter_mut().zip(grads).zip(&mut self.v) {
            let it = p
                .as_mut_slice()
                .iter_mut()
                .zip(g.as_slice())
                .zip(v.as_mut_slice());
            for ((p, &g), v) in it {
                *v = self.alpha * *v + (one - self.alpha) * g * g;
                *p -= self.lr * g / (v.sqrt() + self.eps);
            }
        }
        Ok(())
    }
}

impl<T: Scalar> OptimizerState<T> for RmsProp<T> {
    fn kind(&self) -> &'static str {
        "rmsprop"
    }
    fn state_tensors<'a>(&'a self, store: &ParamStore<T>) -> Vec<(String, &'a DMatrix<T>)> {
        store
            .ids()
            .zip(&self.v)
            .map(|(id, v)| (format!("rmsprop.v.{}", store.name(id)), v))
            .collect()
    }
    fn state_tensors_mut<'a>(
        &'a mut self,
        store: &ParamStore<T>,
    ) -> Vec<(String, &'a mut DMatrix<T>)> {
        let _ = ensure_state(&mut self.v, store);
        store
            .ids()
            .zip(&mut self.v)
            .map(|(id, v)| (format!("rmsprop.v.{}", store.name(id)), v))
            .collect()
    }
    fn step_count(&self) -> u64 {
        self.t
    }
    fn set_step_count(&mut self, t: u64) {
        self.t = t;
    }
}

/// The factor of each gradient tensor that clipping by `max_norm` applies, without applying
/// it: the global norm's factor for every tensor (`per_tensor = false`, as [`clip_grad_norm`])
/// or each tensor's own (as [`clip_grad_norm_per_tensor`]); 1 where no clipping is needed.
/// For [`Adam::step_fused`].
pub fn clip_scales<T: Scalar>(
    store: &ParamStore<T>,
    max_norm: f64,
    per_tensor: bool,
) -> Result<Vec<T>> {
    check_positive("clip_scales: max_norm", max_norm)?;
    let factor = |norm: T| {
        let f = T::of_f64(max_norm) / (norm + T::of_f64(1e-6));
        if f < T::one() {
            f
        } else {
            T::one()
        }
    };
    Ok(if per_tensor {
        store
            .ids()
            .map(|id| factor(store.grad(id).norm()))
            .collect()
    } else {
        vec![factor(store.grad_norm()); store.len()]
    })
}

/// Scales all gradients together so their global norm is at most `max_norm`; returns the norm before.
///
/// As `torch.nn.utils.clip_grad_norm_`: the factor is `max_norm / (norm + 1e-6)` when it is < 1.
pub fn clip_grad_norm<T: Scalar>(store: &mut ParamStore<T>, max_norm: f64) -> Result<T> {
    check_positive("clip_grad_norm: max_norm", max_norm)?;
    let norm = store.grad_norm();
    let factor = T::of_f64(max_norm) / (norm + T::of_f64(1e-6));
    if factor < T::one() {
        for g in store.grads_mut() {
            *g *= factor;
        }
    }
    Ok(norm)
}

/// [`clip_grad_norm`] over several stores at once: one factor from their joint norm, as
/// `clip_grad_norm_` over a module holding them all; returns the joint norm before.
pub fn clip_grad_norm_joint<T: Scalar>(
    stores: &mut [&mut ParamStore<T>],
    max_norm: f64,
) -> Result<T> {
    check_positive("clip_grad_norm_joint: max_norm", max_norm)?;
    let sq = stores
        .iter()
        .map(|s| s.grad_norm())
        .fold(T::zero(), |a, n| a + n * n);
    let norm = sq.sqrt();
    let factor = T::of_f64(max_norm) / (norm + T::of_f64(1e-6));
    if factor < T::one() {
        for s in stores.iter_mut() {
            for g in s.grads_mut() {
                *g *= factor;
            }
        }
    }
    Ok(norm)
}

/// Scales each gradient tensor on its own so its norm is at most `max_norm`; returns the largest norm before.
pub fn clip_grad_norm_per_tensor<T: Scalar>(store: &mut ParamStore<T>, max_norm: f64) -> Result<T> {
    check_positive("clip_grad_norm_per_tensor: max_norm", max_norm)?;
    let mut largest = T::zero();
    for g in store.grads_mut() {
        let norm = g.norm();
        largest = largest.max(norm);
        let factor = T::of_f64(max_norm) / (norm + T::of_f64(1e-6));
        if factor < T::one() {
            *g *= factor;
        }
    }
    Ok(largest)
}

/// Clamps every gradient entry to [−limit, limit] (PyTorch's `clip_grad_value_`).
pub fn clip_grad_value<T: Scalar>(store: &mut ParamStore<T>, limit: f64) -> Result<()> {
    check_positive("clip_grad_value: limit", limit)?;
    let l = T::of_f64(limit);
    for g in store.grads_mut() {
        for v in g.as_mut_slice() {
            *v = v.clamp(-l, l);
        }
    }
    Ok(())
}

fn check_positive(what: &str, v: f64) -> Result<()> {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(NnError::InvalidArgument {
            what: what.to_string(),
            message: format!("must be positive and finite, got {v}"),
        })
    }
}

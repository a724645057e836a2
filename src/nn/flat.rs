//! TRPO helpers: flat parameter vectors, conjugate gradient, and the Fisher-vector product of a
//! diagonal-Gaussian policy.
//!
//! A flat vector concatenates every tensor of a [`ParamStore`] in registration order, each in
//! nalgebra's column-major order. The policy for the Fisher-vector product is an [`Mlp`] giving
//! the mean (dim, B) and a state-independent log-std tensor (dim, 1) in the same store; the
//! product uses a forward-mode (tangent) pass through the MLP and one backward pass, never an
//! explicit Fisher matrix. Line search and the TRPO update itself live with the learner.

use nalgebra::{DMatrix, DVector};

use super::error::{check_shape, NnError, Result};
use super::matmul::gemm;
use super::mlp::{Mlp, MlpCache};
use super::params::{ParamId, ParamStore};
use super::scalar::Scalar;

/// All parameter values as one vector, length [`ParamStore::num_scalars`].
pub fn flat_params<T: Scalar>(store: &ParamStore<T>) -> DVector<T> {
    DVector::from_iterator(
        store.num_scalars(),
        store.ids().flat_map(|id| store.value(id).iter().copied()),
    )
}

/// All accumulated gradients as one vector, same layout as [`flat_params`].
pub fn flat_grads<T: Scalar>(store: &ParamStore<T>) -> DVector<T> {
    DVector::from_iterator(
        store.num_scalars(),
        store.ids().flat_map(|id| store.grad(id).iter().copied()),
    )
}

/// Splits a flat vector into one matrix per tensor, shaped like the store's values.
pub fn unflatten<T: Scalar>(store: &ParamStore<T>, v: &DVector<T>) -> Result<Vec<DMatrix<T>>> {
    check_shape("unflatten", (store.num_scalars(), 1), v.shape())?;
    let mut off = 0;
    Ok(store
        .ids()
        .map(|id| {
            let (r, c) = store.value(id).shape();
            let m = DMatrix::from_column_slice(r, c, &v.as_slice()[off..off + r * c]);
            off += r * c;
            m
        })
        .collect())
}

/// Writes a flat vector (layout of [`flat_params`]) back into the store's values.
pub fn set_flat_params<T: Scalar>(store: &mut ParamStore<T>, v: &DVector<T>) -> Result<()> {
    check_shape("set_flat_params", (store.num_scalars(), 1), v.shape())?;
    let mut off = 0;
    let ids: Vec<ParamId> = store.ids().collect();
    for id in ids {
        let dst = store.value_mut(id).as_mut_slice();
        let n = dst.len();
        dst.copy_from_slice(&v.as_slice()[off..off + n]);
        off += n;
    }
    Ok(())
}

/// The outcome of [`conjugate_gradient`].
#[derive(Debug, Clone)]
pub struct CgResult<T: Scalar> {
    /// the approximate solution x of A x = b
    pub x: DVector<T>,
    /// iterations run
    pub iterations: usize,
    /// ‖b − A x‖ at the end (from the recurrence)
    pub residual_norm: T,
}

/// Solves `A x = b` for symmetric positive-definite A given only `avp(v) = A v`.
///
/// Stops after `max_iters` or when the residual norm drops below `tol`.
pub fn conjugate_gradient<T: Scalar>(
    mut avp: impl FnMut(&DVector<T>) -> Result<DVector<T>>,
    b: &DVector<T>,
    max_iters: usize,
    tol: f64,
) -> Result<CgResult<T>> {
    let tol = T::of_f64(tol);
    let mut x = DVector::zeros(b.len());
    let mut r = b.clone();
    let mut p = b.clone();
    let mut rr = r.dot(&r);
    let mut iterations = 0;
    while iterations < max_iters && rr.sqrt() > tol {
        let ap = avp(&p)?;
        check_shape("conjugate_gradient (A v)", (b.len(), 1), ap.shape())?;
        let pap = p.dot(&ap);
        if pap <= T::zero() {
            return Err(NnError::InvalidArgument {
                what: "conjugate_gradient".to_string(),
                message: format!("pᵀAp = {pap:?}: the operator is not positive definite"),
            });
        }
        let alpha = rr / pap;
        x.axpy(alpha, &p, T::one());
        r.axpy(-alpha, &ap, T::one());
        let rr_new = r.dot(&r);
        p = &r + &p * (rr_new / rr);
        rr = rr_new;
        iterations += 1;
    }
    Ok(CgResult {
        x,
        iterations,
        residual_norm: rr.sqrt(),
    })
}

/// The tangent of the MLP's output along a parameter direction, after [`Mlp::forward`] on the same input.
///
/// `dirs` holds one matrix per store tensor (as [`unflatten`] gives); returns (out, B).
pub fn mlp_jvp<T: Scalar>(
    mlp: &Mlp,
    store: &ParamStore<T>,
    cache: &MlpCache<T>,
    dirs: &[DMatrix<T>],
) -> Result<DMatrix<T>> {
    if dirs.len() != store.len() || cache.acts.len() != mlp.layers.len() + 1 {
        return Err(NnError::InvalidArgument {
            what: format!("{}: jvp", mlp.name),
            message: "needs one direction per tensor and a forward pass first".to_string(),
        });
    }
    let b = cache.acts[0].ncols();
    let mut dot_a = DMatrix::<T>::zeros(mlp.in_dim(), b);
    for (i, layer) in mlp.layers.iter().enumerate() {
        // ṗre = Ẇ a + W ȧ + ḃ, then through the activation's derivative
        let db = &dirs[layer.bias.0];
        let mut pre = DMatrix::from_fn(layer.out_dim, b, |r, _| db[(r, 0)]);
        gemm(
            &mut pre,
            T::one(),
            &dirs[layer.weight.0],
            &cache.acts[i],
            T::one(),
        );
        gemm(
            &mut pre,
            T::one(),
            store.value(layer.weight),
            &dot_a,
            T::one(),
        );
        let act = mlp.activation(i);
        for (p, y) in pre.iter_mut().zip(cache.acts[i + 1].iter()) {
            *p *= act.derivative_from_output(*y);
        }
        dot_a = pre;
    }
    Ok(dot_a)
}

/// Fisher-vector product `(F + damping·I) v` of the policy `N(mlp(x), diag(e^{2 log_std}))`,
/// Fisher averaged over the batch x (in, B); `log_std` is a (dim, 1) tensor of `store`.
///
/// For a diagonal Gaussian, `F = E[Jμᵀ diag(σ⁻²) Jμ] + 2·I` on the log-std entries; entries of
/// the store that belong to neither get only the damping. `v` has the layout of [`flat_params`].
pub fn gaussian_fisher_vector_product<T: Scalar>(
    mlp: &Mlp,
    log_std: ParamId,
    store: &ParamStore<T>,
    x: &DMatrix<T>,
    v: &DVector<T>,
    damping: f64,
) -> Result<DVector<T>> {
    let dirs = unflatten(store, v)?;
    let ls = store.value(log_std);
    check_shape(store.name(log_std), (mlp.out_dim(), 1), ls.shape())?;
    let mut cache = MlpCache::default();
    mlp.forward(store, x, &mut cache)?;
    let b = x.ncols();
    let mut w = mlp_jvp(mlp, store, &cache, &dirs)?;
    // weight the mean tangent by σ⁻² / B and pull it back
    let inv_b = T::one() / T::of_f64(b as f64);
    for j in 0..b {
        for i in 0..w.nrows() {
            w[(i, j)] *= (T::of_f64(-2.0) * ls[(i, 0)]).exp() * inv_b;
        }
    }
    let mut scratch = store.clone();
    scratch.zero_grad();
    mlp.backward(&mut scratch, &mut cache, &w)?;
    *scratch.grad_mut(log_std) = &dirs[log_std.0] * T::of_f64(2.0);
    let mut out = flat_grads(&scratch);
    out.axpy(T::of_f64(damping), v, T::one());
    Ok(out)
}

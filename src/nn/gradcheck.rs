//! Finite-difference helpers for checking hand-written backward passes (f64 only).
//!
//! Central differences `(f(x + h) − f(x − h)) / 2h`, a pointwise relative error, and a check that
//! the analytic and numeric results are not bitwise equal (so two code paths really ran). The
//! tests in `tests/gradients.rs` use these; nothing here computes analytic gradients.

use nalgebra::DMatrix;

use super::error::{NnError, Result};
use super::params::{ParamId, ParamStore};

/// Default step for central differences.
pub const STEP: f64 = 1e-5;

/// Magnitudes below this are compared absolutely: the denominator of the relative error never drops under it.
pub const FLOOR: f64 = 1e-3;

/// `|a − n| / max(|a|, |n|, FLOOR)`.
pub fn relative_error(analytic: f64, numeric: f64) -> f64 {
    (analytic - numeric).abs() / analytic.abs().max(numeric.abs()).max(FLOOR)
}

/// The central-difference gradient of `f` at `x` (any length), step `h`.
pub fn numeric_gradient(x: &[f64], h: f64, mut f: impl FnMut(&[f64]) -> f64) -> Vec<f64> {
    let mut xp = x.to_vec();
    let mut out = Vec::with_capacity(x.len());
    for i in 0..x.len() {
        xp[i] = x[i] + h;
        let fp = f(&xp);
        xp[i] = x[i] - h;
        let fm = f(&xp);
        xp[i] = x[i];
        out.push((fp - fm) / (2.0 * h));
    }
    out
}

/// The central-difference gradient of `f` w.r.t. every entry of the matrix `x`, same shape.
pub fn numeric_matrix_gradient(
    x: &DMatrix<f64>,
    h: f64,
    mut f: impl FnMut(&DMatrix<f64>) -> f64,
) -> DMatrix<f64> {
    let mut xp = x.clone();
    let g = numeric_gradient(x.as_slice(), h, |v| {
        xp.as_mut_slice().copy_from_slice(v);
        f(&xp)
    });
    DMatrix::from_vec(x.nrows(), x.ncols(), g)
}

/// The central-difference gradient of `f(store)` w.r.t. the tensor `id`, same shape; `store` is restored.
pub fn numeric_param_gradient(
    store: &mut ParamStore<f64>,
    id: ParamId,
    h: f64,
    mut f: impl FnMut(&ParamStore<f64>) -> f64,
) -> DMatrix<f64> {
    let (r, c) = store.value(id).shape();
    let mut out = DMatrix::zeros(r, c);
    for k in 0..r * c {
        let x0 = store.value(id).as_slice()[k];
        store.value_mut(id).as_mut_slice()[k] = x0 + h;
        let fp = f(store);
        store.value_mut(id).as_mut_slice()[k] = x0 - h;
        let fm = f(store);
        store.value_mut(id).as_mut_slice()[k] = x0;
        out.as_mut_slice()[k] = (fp - fm) / (2.0 * h);
    }
    out
}

/// Compares analytic and numeric gradients pointwise; returns the largest relative error.
///
/// Fails if the lengths differ, any value is not finite, any relative error reaches `tol`, or the
/// two are bitwise equal everywhere (which would mean one code path computed both).
pub fn compare(name: &str, analytic: &[f64], numeric: &[f64], tol: f64) -> Result<f64> {
    let fail = |message: String| NnError::GradientCheck {
        name: name.to_string(),
        message,
    };
    if analytic.len() != numeric.len() {
        return Err(fail(format!(
            "{} analytic entries, {} numeric",
            analytic.len(),
            numeric.len()
        )));
    }
    if analytic.is_empty() {
        return Err(fail("nothing to compare".to_string()));
    }
    let mut worst = 0.0f64;
    for (i, (&a, &n)) in analytic.iter().zip(numeric).enumerate() {
        if !a.is_finite() || !n.is_finite() {
            return Err(fail(format!("entry {i}: analytic {a}, numeric {n}")));
        }
        let e = relative_error(a, n);
        if e >= tol {
            return Err(fail(format!(
                "entry {i}: analytic {a:e}, numeric {n:e}, relative error {e:e} ≥ {tol:e}"
            )));
        }
        worst = worst.max(e);
    }
    if analytic
        .iter()
        .zip(numeric)
        .all(|(a, n)| a.to_bits() == n.to_bits())
    {
        return Err(fail(
            "analytic and numeric results are bitwise equal".to_string(),
        ));
    }
    Ok(worst)
}

/// [`compare`] for matrices of the same shape.
pub fn compare_matrix(
    name: &str,
    analytic: &DMatrix<f64>,
    numeric: &DMatrix<f64>,
    tol: f64,
) -> Result<f64> {
    if analytic.shape() != numeric.shape() {
        return Err(NnError::GradientCheck {
            name: name.to_string(),
            message: format!(
                "analytic shape {:?}, numeric {:?}",
                analytic.shape(),
                numeric.shape()
            ),
        });
    }
    compare(name, analytic.as_slice(), numeric.as_slice(), tol)
}

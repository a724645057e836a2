//! Weight initialisation: PyTorch's default for linear layers, and orthogonal matrices.
//!
//! Draws come from any `rand` generator (we use `ChaCha8Rng` so runs are reproducible); normal
//! draws use Box-Muller. It does not register anything: the results go into a [`super::ParamStore`].

use nalgebra::DMatrix;
use rand::{Rng, RngExt};

use super::scalar::Scalar;

/// PyTorch's default for `nn.Linear`: every entry drawn from U(−1/√fan_in, 1/√fan_in), shape (rows, cols).
pub fn uniform_fan_in<T: Scalar, R: Rng>(
    rows: usize,
    cols: usize,
    fan_in: usize,
    rng: &mut R,
) -> DMatrix<T> {
    let bound = 1.0 / (fan_in.max(1) as f64).sqrt();
    DMatrix::from_fn(rows, cols, |_, _| {
        T::of_f64(rng.random_range(-bound..bound))
    })
}

/// Entries drawn from U(lo, hi), shape (rows, cols).
pub fn uniform<T: Scalar, R: Rng>(
    rows: usize,
    cols: usize,
    lo: f64,
    hi: f64,
    rng: &mut R,
) -> DMatrix<T> {
    DMatrix::from_fn(rows, cols, |_, _| T::of_f64(rng.random_range(lo..hi)))
}

/// One standard normal draw (Box-Muller).
pub fn standard_normal<R: Rng>(rng: &mut R) -> f64 {
    // u1 in (0, 1] so the log is finite
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// Entries drawn from N(0, std²), shape (rows, cols).
pub fn normal<T: Scalar, R: Rng>(rows: usize, cols: usize, std: f64, rng: &mut R) -> DMatrix<T> {
    DMatrix::from_fn(rows, cols, |_, _| T::of_f64(std * standard_normal(rng)))
}

/// A (rows, cols) matrix with orthonormal rows or columns (whichever are fewer), times `gain`.
///
/// As `torch.nn.init.orthogonal_`: QR of a Gaussian matrix, with the signs of R's diagonal folded
/// into Q so the result is uniformly distributed.
pub fn orthogonal<T: Scalar, R: Rng>(
    rows: usize,
    cols: usize,
    gain: f64,
    rng: &mut R,
) -> DMatrix<T> {
    // factor the tall orientation, transpose back if needed
    let (tr, tc) = if rows >= cols {
        (rows, cols)
    } else {
        (cols, rows)
    };
    let a: DMatrix<f64> = normal(tr, tc, 1.0, rng);
    let qr = a.qr();
    let mut q = qr.q();
    let r = qr.r();
    for j in 0..tc {
        if r[(j, j)] < 0.0 {
            q.column_mut(j).neg_mut();
        }
    }
    let q = if rows >= cols { q } else { q.transpose() };
    q.map(|v| T::of_f64(gain * v))
}

//! The scalar types the networks are generic over: `f32` for training, `f64` for gradient checks.
//!
//! [`Scalar`] adds to nalgebra's `RealField` the conversions the core needs (to and from `f64`,
//! little-endian bytes for checkpoints, the safetensors dtype). It does not add any arithmetic.

use faer::{Accum, MatMut, MatRef, Par};
use nalgebra::{DMatrix, RealField};

/// A real scalar usable in every layer: `f32` or `f64`.
pub trait Scalar: RealField + Copy + Default + Send + Sync + 'static {
    /// the safetensors dtype of this scalar
    const DTYPE: safetensors::Dtype;
    /// size in bytes
    const BYTES: usize;
    /// converts from `f64` (rounding for `f32`)
    fn of_f64(v: f64) -> Self;
    /// converts to `f64` (exact)
    fn as_f64(self) -> f64;
    /// appends the little-endian bytes of `self` to `out`
    fn write_le(self, out: &mut Vec<u8>);
    /// reads one value from exactly [`Scalar::BYTES`] little-endian bytes
    fn read_le(bytes: &[u8]) -> Self;
    /// `dst ← α a b` (`Accum::Replace`) or `dst += α a b` (`Accum::Add`), single-threaded; the
    /// kernel behind [`crate::nn::matmul`]
    fn matmul(
        dst: MatMut<'_, Self>,
        accum: Accum,
        a: MatRef<'_, Self>,
        b: MatRef<'_, Self>,
        alpha: Self,
    );
}

impl Scalar for f32 {
    const DTYPE: safetensors::Dtype = safetensors::Dtype::F32;
    const BYTES: usize = 4;
    fn of_f64(v: f64) -> Self {
        v as f32
    }
    fn as_f64(self) -> f64 {
        self as f64
    }
    fn write_le(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
    fn read_le(bytes: &[u8]) -> Self {
        f32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]])
    }
    fn matmul(
        dst: MatMut<'_, Self>,
        accum: Accum,
        a: MatRef<'_, Self>,
        b: MatRef<'_, Self>,
        alpha: Self,
    ) {
        faer::linalg::matmul::matmul(dst, accum, a, b, alpha, Par::Seq);
    }
}

impl Scalar for f64 {
    const DTYPE: safetensors::Dtype = safetensors::Dtype::F64;
    const BYTES: usize = 8;
    fn of_f64(v: f64) -> Self {
        v
    }
    fn as_f64(self) -> f64 {
        self
    }
    fn write_le(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
    fn read_le(bytes: &[u8]) -> Self {
        let mut b = [0u8; 8];
        b.copy_from_slice(&bytes[..8]);
        f64::from_le_bytes(b)
    }
    fn matmul(
        dst: MatMut<'_, Self>,
        accum: Accum,
        a: MatRef<'_, Self>,
        b: MatRef<'_, Self>,
        alpha: Self,
    ) {
        faer::linalg::matmul::matmul(dst, accum, a, b, alpha, Par::Seq);
    }
}

/// Shorthand for `T::of_f64(v)`.
#[inline]
pub fn s<T: Scalar>(v: f64) -> T {
    T::of_f64(v)
}

/// Makes `m` a zero matrix of shape (rows, cols), reallocating only if the shape changes.
pub fn ensure_shape<T: Scalar>(m: &mut DMatrix<T>, rows: usize, cols: usize) {
    if m.shape() != (rows, cols) {
        *m = DMatrix::zeros(rows, cols);
    }
}

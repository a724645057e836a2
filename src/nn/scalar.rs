//! The scalar types the networks are generic over: `f32` for training, `f64` for gradient checks.
//!
//! [`Scalar`] adds to nalgebra's `RealField` the conversions the core needs (to and from `f64`,
//! little-endian bytes for checkpoints, the safetensors dtype). It does not add any arithmetic.

use nalgebra::{DMatrix, DMatrixView, RealField};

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
}

/// Shorthand for `T::of_f64(v)`.
#[inline]
pub fn s<T: Scalar>(v: f64) -> T {
    T::of_f64(v)
}

// a zero-copy transposed view of `m`, shape (m.ncols, m.nrows). nalgebra passes view strides
// straight to matrixmultiply, so its fast path computes with it at full speed; its small-matrix
// fallback (any dimension ≤ 5) mis-reads strided vectors, so the view is only used on the fast path.
fn tview<T: Scalar>(m: &DMatrix<T>) -> DMatrixView<'_, T, nalgebra::Dyn, nalgebra::Dyn> {
    DMatrixView::from_slice_with_strides(m.as_slice(), m.ncols(), m.nrows(), m.nrows(), 1)
}

// nalgebra's threshold above which gemm hands the product to matrixmultiply
const SMALL_DIM: usize = 5;

/// `c ← α a bᵀ + β c` without materialising bᵀ; a (m, k), b (n, k), c (m, n).
pub fn gemm_nt<T: Scalar>(c: &mut DMatrix<T>, alpha: T, a: &DMatrix<T>, b: &DMatrix<T>, beta: T) {
    if c.nrows() > SMALL_DIM
        && c.ncols() > SMALL_DIM
        && a.nrows() > SMALL_DIM
        && a.ncols() > SMALL_DIM
    {
        c.gemm(alpha, a, &tview(b), beta);
    } else {
        // small: one rank-1 update per shared column
        if beta != T::one() {
            *c *= beta;
        }
        for k in 0..a.ncols() {
            c.ger(alpha, &a.column(k), &b.column(k), T::one());
        }
    }
}

/// `c ← α aᵀ b + β c` without materialising aᵀ; a (k, m), b (k, n), c (m, n).
pub fn gemm_tn<T: Scalar>(c: &mut DMatrix<T>, alpha: T, a: &DMatrix<T>, b: &DMatrix<T>, beta: T) {
    if c.nrows() > SMALL_DIM
        && c.ncols() > SMALL_DIM
        && a.nrows() > SMALL_DIM
        && a.ncols() > SMALL_DIM
    {
        c.gemm(alpha, &tview(a), b, beta);
    } else {
        c.gemm_tr(alpha, a, b, beta);
    }
}

/// Makes `m` a zero matrix of shape (rows, cols), reallocating only if the shape changes.
pub fn ensure_shape<T: Scalar>(m: &mut DMatrix<T>, rows: usize, cols: usize) {
    if m.shape() != (rows, cols) {
        *m = DMatrix::zeros(rows, cols);
    }
}

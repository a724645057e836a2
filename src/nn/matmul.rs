//! Every matrix product of the networks: `c ← α op(a) op(b) + β c`, with `op` the identity or
//! the transpose, computed in place into an existing buffer.
//!
//! The products run on faer's sequential `matmul` (kernels chosen at run time for the CPU:
//! AVX-512 or AVX2/FMA on x86-64). Two properties decide the backend:
//! - **no allocation per call**: its packing buffers live in thread-local storage, allocated once
//!   per thread, so a layer's forward and backward allocate nothing in steady state
//!   (`tests/nn_alloc.rs`); nalgebra's own backend (matrixmultiply) allocates its packing buffer
//!   on every product;
//! - **thin shapes**: the rollout multiplies weights by a handful of columns (one per agent) and
//!   the scalar heads have one row; nalgebra handles any dimension ≤ 5 with a scalar loop, faer
//!   with vector kernels (about 7× faster at (128, 242)·(242, 4) on this machine's cores).
//!
//! Transposes are zero-copy views. Results depend only on the shapes and the CPU's instruction
//! set, never on the thread count (the products are single-threaded; parallelism lives in the
//! learners, over independent shards).

use faer::{Accum, MatMut, MatRef};
use nalgebra::DMatrix;

use super::scalar::Scalar;

fn view<T: Scalar>(m: &DMatrix<T>) -> MatRef<'_, T> {
    MatRef::from_column_major_slice(m.as_slice(), m.nrows(), m.ncols())
}

fn product<T: Scalar>(c: &mut DMatrix<T>, alpha: T, a: MatRef<'_, T>, b: MatRef<'_, T>, beta: T) {
    assert!(
        a.nrows() == c.nrows() && b.ncols() == c.ncols() && a.ncols() == b.nrows(),
        "product of shapes ({}, {})·({}, {}) into ({}, {})",
        a.nrows(),
        a.ncols(),
        b.nrows(),
        b.ncols(),
        c.nrows(),
        c.ncols()
    );
    let accum = if beta == T::zero() {
        Accum::Replace
    } else {
        if beta != T::one() {
            *c *= beta;
        }
        Accum::Add
    };
    let (rows, cols) = c.shape();
    let dst = MatMut::from_column_major_slice_mut(c.as_mut_slice(), rows, cols);
    T::matmul(dst, accum, a, b, alpha);
    clear_upper_simd_state();
}

/// Executes `vzeroupper` after a product on x86-64 CPUs with AVX2.
///
/// faer's x86 kernels are generated assembly that returns with the upper halves of the vector
/// registers dirty (compiled code always clears them at a function boundary). Until something
/// clears them, every legacy-SSE instruction (scalar float code compiled for baseline x86-64,
/// C libraries such as MuJoCo) carries a false dependency on those halves. Measured here: a
/// 512-element Gaussian head took 77 µs after a product (3.5 µs in a build for AVX2, whose
/// VEX encoding does not pay the penalty), and MADDPG on one thread trained at ~570 env
/// steps/s without this call and ~800 with it. The instruction changes no value.
#[inline]
fn clear_upper_simd_state() {
    #[cfg(target_arch = "x86_64")]
    if let Some(simd) = pulp::x86::V3::try_new() {
        simd.avx._mm256_zeroupper();
    }
}

/// `c ← α a b + β c`; a (m, k), b (k, n), c (m, n). β = 0 ignores c's old values (NaN included).
pub fn gemm<T: Scalar>(c: &mut DMatrix<T>, alpha: T, a: &DMatrix<T>, b: &DMatrix<T>, beta: T) {
    product(c, alpha, view(a), view(b), beta);
}

/// `c ← α a bᵀ + β c` without materialising bᵀ; a (m, k), b (n, k), c (m, n).
pub fn gemm_nt<T: Scalar>(c: &mut DMatrix<T>, alpha: T, a: &DMatrix<T>, b: &DMatrix<T>, beta: T) {
    product(c, alpha, view(a), view(b).transpose(), beta);
}

/// `c ← α aᵀ b + β c` without materialising aᵀ; a (k, m), b (k, n), c (m, n).
pub fn gemm_tn<T: Scalar>(c: &mut DMatrix<T>, alpha: T, a: &DMatrix<T>, b: &DMatrix<T>, beta: T) {
    product(c, alpha, view(a).transpose(), view(b), beta);
}

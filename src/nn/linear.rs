//! The affine layer `y = W x + b`, batch as columns.
//!
//! Layout (used throughout `nn`): a batch is a matrix with one sample per *column*, so inputs
//! have shape (in, batch) and outputs (out, batch); `W` has shape (out, in) and `b` (out, 1).
//! Column-major storage makes each sample contiguous. Forward, input gradient and weight gradient
//! are the three products `W·X`, `Wᵀ·dY` and `dY·Xᵀ`, all done in place by [`crate::nn::matmul`]
//! (transposes as views) with no allocation once buffers have their shape. The layer keeps only
//! [`ParamId`]s; its tensors live in a [`ParamStore`]. No activation is applied here.

use nalgebra::DMatrix;
use rand::Rng;

use super::error::{check_shape, check_shape_with, Result};
use super::init;
use super::matmul::{gemm, gemm_nt, gemm_tn};
use super::params::{ParamId, ParamStore};
use super::scalar::{ensure_shape, Scalar};

/// An affine layer: weight (out, in), bias (out, 1).
#[derive(Debug, Clone)]
pub struct Linear {
    /// the layer's name, used in errors and as prefix of its tensors
    pub name: String,
    /// weight, shape (out, in)
    pub weight: ParamId,
    /// bias, shape (out, 1)
    pub bias: ParamId,
    /// input width
    pub in_dim: usize,
    /// output width
    pub out_dim: usize,
}

/// What a standalone [`Linear`] keeps between forward and backward.
#[derive(Debug, Clone)]
pub struct LinearCache<T: Scalar> {
    /// copy of the input, shape (in, batch)
    pub input: DMatrix<T>,
    /// output, shape (out, batch)
    pub output: DMatrix<T>,
    /// gradient w.r.t. the input, shape (in, batch)
    pub grad_input: DMatrix<T>,
}

impl<T: Scalar> Default for LinearCache<T> {
    fn default() -> Self {
        Self {
            input: DMatrix::zeros(0, 0),
            output: DMatrix::zeros(0, 0),
            grad_input: DMatrix::zeros(0, 0),
        }
    }
}

impl Linear {
    /// A layer with PyTorch's default init: weight and bias from U(−1/√in, 1/√in).
    ///
    /// Registers `{name}.weight` (out, in) and `{name}.bias` (out, 1) in `store`.
    pub fn new<T: Scalar, R: Rng>(
        store: &mut ParamStore<T>,
        name: &str,
        in_dim: usize,
        out_dim: usize,
        rng: &mut R,
    ) -> Result<Self> {
        let w = init::uniform_fan_in(out_dim, in_dim, in_dim, rng);
        let b = init::uniform_fan_in(out_dim, 1, in_dim, rng);
        Self::from_tensors(store, name, w, b)
    }

    /// A layer with an orthogonal weight times `gain` and a zero bias.
    pub fn new_orthogonal<T: Scalar, R: Rng>(
        store: &mut ParamStore<T>,
        name: &str,
        in_dim: usize,
        out_dim: usize,
        gain: f64,
        rng: &mut R,
    ) -> Result<Self> {
        let w = init::orthogonal(out_dim, in_dim, gain, rng);
        Self::from_tensors(store, name, w, DMatrix::zeros(out_dim, 1))
    }

    /// A layer with the given weight (out, in) and bias (out, 1).
    pub fn from_tensors<T: Scalar>(
        store: &mut ParamStore<T>,
        name: &str,
        weight: DMatrix<T>,
        bias: DMatrix<T>,
    ) -> Result<Self> {
        let (out_dim, in_dim) = weight.shape();
        check_shape_with(|| format!("{name}.bias"), (out_dim, 1), bias.shape())?;
        let weight = store.add(&format!("{name}.weight"), weight)?;
        let bias = store.add(&format!("{name}.bias"), bias)?;
        Ok(Self {
            name: name.to_string(),
            weight,
            bias,
            in_dim,
            out_dim,
        })
    }

    /// Computes `y = W x + b` into `y`; x (in, batch), y resized to (out, batch) if needed.
    pub fn forward_into<T: Scalar>(
        &self,
        store: &ParamStore<T>,
        x: &DMatrix<T>,
        y: &mut DMatrix<T>,
    ) -> Result<()> {
        check_shape(&self.name, (self.in_dim, x.ncols()), x.shape())?;
        let batch = x.ncols();
        ensure_shape(y, self.out_dim, batch);
        // broadcast the bias, then accumulate the product on top of it
        let b = store.value(self.bias).as_slice();
        for col in y.as_mut_slice().chunks_exact_mut(self.out_dim) {
            col.copy_from_slice(b);
        }
        gemm(y, T::one(), store.value(self.weight), x, T::one());
        Ok(())
    }

    /// Accumulates `dW += dy xᵀ`, `db += Σ_batch dy` and, if asked, writes `dx = Wᵀ dy`.
    ///
    /// x (in, batch) is the forward input, dy (out, batch) the output gradient; dx is resized to
    /// (in, batch) if needed.
    pub fn backward_into<T: Scalar>(
        &self,
        store: &mut ParamStore<T>,
        x: &DMatrix<T>,
        dy: &DMatrix<T>,
        dx: Option<&mut DMatrix<T>>,
    ) -> Result<()> {
        check_shape(&self.name, (self.in_dim, x.ncols()), x.shape())?;
        check_shape_with(
            || format!("{} (output gradient)", self.name),
            (self.out_dim, x.ncols()),
            dy.shape(),
        )?;
        // weight gradient through a transposed view (no copy)
        gemm_nt(store.grad_mut(self.weight), T::one(), dy, x, T::one());
        // bias gradient: sum over the batch columns
        let db = store.grad_mut(self.bias).as_mut_slice();
        for col in dy.as_slice().chunks_exact(self.out_dim) {
            for (g, v) in db.iter_mut().zip(col) {
                *g += *v;
            }
        }
        // input gradient
        if let Some(dx) = dx {
            ensure_shape(dx, self.in_dim, x.ncols());
            gemm_tn(dx, T::one(), store.value(self.weight), dy, T::zero());
        }
        Ok(())
    }

    /// Forward that keeps its input in `cache`; returns the output (out, batch).
    pub fn forward<'c, T: Scalar>(
        &self,
        store: &ParamStore<T>,
        x: &DMatrix<T>,
        cache: &'c mut LinearCache<T>,
    ) -> Result<&'c DMatrix<T>> {
        ensure_shape(&mut cache.input, x.nrows(), x.ncols());
        cache.input.copy_from(x);
        self.forward_into(store, x, &mut cache.output)?;
        Ok(&cache.output)
    }

    /// Backward after [`Linear::forward`]: accumulates parameter gradients, returns dx (in, batch).
    pub fn backward<'c, T: Scalar>(
        &self,
        store: &mut ParamStore<T>,
        cache: &'c mut LinearCache<T>,
        dy: &DMatrix<T>,
    ) -> Result<&'c DMatrix<T>> {
        let LinearCache {
            input, grad_input, ..
        } = cache;
        self.backward_into(store, input, dy, Some(grad_input))?;
        Ok(&cache.grad_input)
    }
}

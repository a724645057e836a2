//! A multi-layer perceptron of any widths, batch as columns.
//!
//! `Mlp` chains [`Linear`] layers with one hidden activation and one output activation.
//! [`MlpCache`] holds every post-activation and every gradient buffer, so after the first call
//! with a given batch size, forward and backward allocate nothing. It does not own its
//! parameters (they live in a [`ParamStore`]) and knows nothing about losses.

use nalgebra::DMatrix;
use rand::Rng;

use super::activation::Activation;
use super::error::{check_shape, check_shape_with, NnError, Result};
use super::linear::Linear;
use super::params::ParamStore;
use super::scalar::{ensure_shape, Scalar};

/// Linear layers `widths[0] → widths[1] → … → widths[n]`, with `hidden` between them and `output` at the end.
#[derive(Debug, Clone)]
pub struct Mlp {
    /// the network's name, prefix of its tensors (`{name}.l{i}.weight`)
    pub name: String,
    /// the layers, first to last
    pub layers: Vec<Linear>,
    /// activation after every layer but the last
    pub hidden: Activation,
    /// activation after the last layer
    pub output: Activation,
}

/// Buffers of one [`Mlp`] forward and backward pass.
#[derive(Debug, Clone, Default)]
pub struct MlpCache<T: Scalar> {
    /// `acts[0]` is a copy of the input (in, batch); `acts[i + 1]` the post-activation of layer i
    pub acts: Vec<DMatrix<T>>,
    /// `grads[i]` is the gradient w.r.t. `acts[i]`, same shape
    pub grads: Vec<DMatrix<T>>,
}

impl Mlp {
    /// An MLP with PyTorch's default init; `widths` = [input, hidden…, output], at least two.
    pub fn new<T: Scalar, R: Rng>(
        store: &mut ParamStore<T>,
        name: &str,
        widths: &[usize],
        hidden: Activation,
        output: Activation,
        rng: &mut R,
    ) -> Result<Self> {
        Self::build(store, name, widths, hidden, output, |s, n, i, o| {
            Linear::new(s, n, i, o, rng)
        })
    }

    /// An MLP with orthogonal weights and zero biases; `gains` = (hidden layers, last layer).
    pub fn new_orthogonal<T: Scalar, R: Rng>(
        store: &mut ParamStore<T>,
        name: &str,
        widths: &[usize],
        hidden: Activation,
        output: Activation,
        gains: (f64, f64),
        rng: &mut R,
    ) -> Result<Self> {
        let last = widths.len().saturating_sub(2);
        let mut k = 0;
        Self::build(store, name, widths, hidden, output, |s, n, i, o| {
            let gain = if k == last { gains.1 } else { gains.0 };
            k += 1;
            Linear::new_orthogonal(s, n, i, o, gain, rng)
        })
    }

    fn build<T: Scalar>(
        store: &mut ParamStore<T>,
        name: &str,
        widths: &[usize],
        hidden: Activation,
        output: Activation,
        mut make: impl FnMut(&mut ParamStore<T>, &str, usize, usize) -> Result<Linear>,
    ) -> Result<Self> {
        if widths.len() < 2 {
            return Err(NnError::InvalidArgument {
                what: format!("{name}: widths"),
                message: format!("need at least input and output widths, got {widths:?}"),
            });
        }
        let mut layers = Vec::with_capacity(widths.len() - 1);
        for (i, w) in widths.windows(2).enumerate() {
            layers.push(make(store, &format!("{name}.l{i}"), w[0], w[1])?);
        }
        Ok(Self {
            name: name.to_string(),
            layers,
            hidden,
            output,
        })
    }

    /// Input width.
    pub fn in_dim(&self) -> usize {
        self.layers[0].in_dim
    }

    /// Output width.
    pub fn out_dim(&self) -> usize {
        self.layers[self.layers.len() - 1].out_dim
    }

    /// Multiply-adds of one forward pass per sample: Σ in·out over the layers.
    pub fn macs_per_sample(&self) -> usize {
        self.layers.iter().map(|l| l.in_dim * l.out_dim).sum()
    }

    /// The activation after layer `i`.
    pub fn activation(&self, i: usize) -> Activation {
        if i + 1 == self.layers.len() {
            self.output
        } else {
            self.hidden
        }
    }

    /// Forward pass; x (in, batch); returns the output (out, batch), kept in `cache`.
    pub fn forward<'c, T: Scalar>(
        &self,
        store: &ParamStore<T>,
        x: &DMatrix<T>,
        cache: &'c mut MlpCache<T>,
    ) -> Result<&'c DMatrix<T>> {
        check_shape(&self.name, (self.in_dim(), x.ncols()), x.shape())?;
        let n = self.layers.len();
        if cache.acts.len() != n + 1 {
            cache.acts = vec![DMatrix::zeros(0, 0); n + 1];
            cache.grads = vec![DMatrix::zeros(0, 0); n + 1];
        }
        ensure_shape(&mut cache.acts[0], x.nrows(), x.ncols());
        cache.acts[0].as_mut_slice().copy_from_slice(x.as_slice());
        // each layer reads acts[i] and writes acts[i + 1]
        for (i, layer) in self.layers.iter().enumerate() {
            let (head, tail) = cache.acts.split_at_mut(i + 1);
            layer.forward_into(store, &head[i], &mut tail[0])?;
            self.activation(i).forward_inplace(&mut tail[0]);
        }
        Ok(&cache.acts[n])
    }

    /// Forward pass for inference only (target networks, acting): as [`Mlp::forward`] but the
    /// input is read in place, not copied into the cache, so [`Mlp::backward`] must not follow
    /// (it reports an error if it does). x (in, batch); returns the output (out, batch).
    pub fn predict<'c, T: Scalar>(
        &self,
        store: &ParamStore<T>,
        x: &DMatrix<T>,
        cache: &'c mut MlpCache<T>,
    ) -> Result<&'c DMatrix<T>> {
        check_shape(&self.name, (self.in_dim(), x.ncols()), x.shape())?;
        let n = self.layers.len();
        if cache.acts.len() != n + 1 {
            cache.acts = vec![DMatrix::zeros(0, 0); n + 1];
            cache.grads = vec![DMatrix::zeros(0, 0); n + 1];
        }
        // no copy of the input: mark the cache as not backward-able
        ensure_shape(&mut cache.acts[0], 0, 0);
        for (i, layer) in self.layers.iter().enumerate() {
            let (head, tail) = cache.acts.split_at_mut(i + 1);
            let input = if i == 0 { x } else { &head[i] };
            layer.forward_into(store, input, &mut tail[0])?;
            self.activation(i).forward_inplace(&mut tail[0]);
        }
        Ok(&cache.acts[n])
    }

    /// Backward pass after [`Mlp::forward`]; dout (out, batch) is the output gradient.
    ///
    /// Accumulates every parameter gradient in `store` and returns dx (in, batch).
    pub fn backward<'c, T: Scalar>(
        &self,
        store: &mut ParamStore<T>,
        cache: &'c mut MlpCache<T>,
        dout: &DMatrix<T>,
    ) -> Result<&'c DMatrix<T>> {
        let n = self.layers.len();
        if cache.acts.len() != n + 1 {
            return Err(NnError::InvalidArgument {
                what: format!("{}: backward", self.name),
                message: "called before forward".to_string(),
            });
        }
        if cache.acts[0].nrows() == 0 {
            return Err(NnError::InvalidArgument {
                what: format!("{}: backward", self.name),
                message: "the cache holds a predict pass, which keeps no input".to_string(),
            });
        }
        let batch = cache.acts[0].ncols();
        check_shape_with(
            || format!("{} (output gradient)", self.name),
            (self.out_dim(), batch),
            dout.shape(),
        )?;
        ensure_shape(&mut cache.grads[n], self.out_dim(), batch);
        cache.grads[n]
            .as_mut_slice()
            .copy_from_slice(dout.as_slice());
        // walk back: activation derivative in place, then the layer's products
        for (i, layer) in self.layers.iter().enumerate().rev() {
            let (gh, gt) = cache.grads.split_at_mut(i + 1);
            self.activation(i)
                .backward_inplace(&cache.acts[i + 1], &mut gt[0]);
            layer.backward_into(store, &cache.acts[i], &gt[0], Some(&mut gh[i]))?;
        }
        Ok(&cache.grads[0])
    }

    /// Backward pass for the parameters only: as [`Mlp::backward`], but the input gradient
    /// (the first layer's `Wᵀ·dy`, as costly as the layer's forward) is not computed. Works
    /// after [`Mlp::forward`] (`x = None`: the cached input copy) or after [`Mlp::predict`] of
    /// `x` (`Some(x)`, the same input, (in, batch)). dout (out, batch).
    pub fn backward_params<T: Scalar>(
        &self,
        store: &mut ParamStore<T>,
        cache: &mut MlpCache<T>,
        x: Option<&DMatrix<T>>,
        dout: &DMatrix<T>,
    ) -> Result<()> {
        let n = self.layers.len();
        if cache.acts.len() != n + 1 {
            return Err(NnError::InvalidArgument {
                what: format!("{}: backward", self.name),
                message: "called before forward".to_string(),
            });
        }
        let MlpCache { acts, grads } = cache;
        let input = match x {
            Some(x) => x,
            None if acts[0].nrows() == 0 => {
                return Err(NnError::InvalidArgument {
                    what: format!("{}: backward", self.name),
                    message: "the cache holds a predict pass and no input was given".to_string(),
                })
            }
            None => &acts[0],
        };
        check_shape(&self.name, (self.in_dim(), acts[n].ncols()), input.shape())?;
        let batch = input.ncols();
        check_shape_with(
            || format!("{} (output gradient)", self.name),
            (self.out_dim(), batch),
            dout.shape(),
        )?;
        ensure_shape(&mut grads[n], self.out_dim(), batch);
        grads[n].as_mut_slice().copy_from_slice(dout.as_slice());
        for (i, layer) in self.layers.iter().enumerate().rev() {
            let (gh, gt) = grads.split_at_mut(i + 1);
            self.activation(i)
                .backward_inplace(&acts[i + 1], &mut gt[0]);
            if i == 0 {
                layer.backward_into(store, input, &gt[0], None)?;
            } else {
                layer.backward_into(store, &acts[i], &gt[0], Some(&mut gh[i]))?;
            }
        }
        Ok(())
    }
}

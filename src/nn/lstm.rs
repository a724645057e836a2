//! An LSTM cell unrolled over a sequence, with backpropagation through time.
//!
//! PyTorch's cell with one bias: gates `z = W_ih x + W_hh h + b` split into input, forget, cell
//! and output parts (i, f, g, o, each H rows), `c' = σ(f) c + σ(i) tanh(g)`,
//! `h' = σ(o) tanh(c')`. Batch as columns: x_t (in, B), h and c (H, B). The cache keeps every
//! step's gates and states; it is reused across calls of the same length and batch. It does not
//! stack layers or handle variable-length sequences (mask outside).

use nalgebra::DMatrix;
use rand::Rng;

use super::activation::sigmoid;
use super::error::{check_shape, check_shape_with, NnError, Result};
use super::init;
use super::matmul::{gemm, gemm_nt, gemm_tn};
use super::params::{ParamId, ParamStore};
use super::scalar::{ensure_shape, Scalar};

/// An LSTM cell: `w_ih` (4H, in), `w_hh` (4H, H), `bias` (4H, 1), gate order i, f, g, o.
#[derive(Debug, Clone)]
pub struct Lstm {
    /// name, prefix of `{name}.w_ih`, `{name}.w_hh`, `{name}.bias`
    pub name: String,
    /// input weights, (4H, in)
    pub w_ih: ParamId,
    /// recurrent weights, (4H, H)
    pub w_hh: ParamId,
    /// bias, (4H, 1)
    pub bias: ParamId,
    /// input width
    pub in_dim: usize,
    /// hidden width H
    pub hidden: usize,
}

/// Per-step state of an unrolled [`Lstm`], and the gradients its backward pass returns.
#[derive(Debug, Clone, Default)]
pub struct LstmCache<T: Scalar> {
    /// inputs x_t, (in, B) each
    pub xs: Vec<DMatrix<T>>,
    /// h_0 … h_T, (H, B) each
    pub hs: Vec<DMatrix<T>>,
    /// c_0 … c_T, (H, B) each
    pub cs: Vec<DMatrix<T>>,
    /// activated gates per step [σ(i); σ(f); tanh(g); σ(o)], (4H, B) each
    pub gates: Vec<DMatrix<T>>,
    /// gradients w.r.t. each x_t, (in, B)
    pub grad_xs: Vec<DMatrix<T>>,
    /// gradient w.r.t. h_0, (H, B)
    pub grad_h0: DMatrix<T>,
    /// gradient w.r.t. c_0, (H, B)
    pub grad_c0: DMatrix<T>,
}

impl Lstm {
    /// A cell with PyTorch's init, U(−1/√H, 1/√H) for every tensor.
    pub fn new<T: Scalar, R: Rng>(
        store: &mut ParamStore<T>,
        name: &str,
        in_dim: usize,
        hidden: usize,
        rng: &mut R,
    ) -> Result<Self> {
        let w_ih = store.add(
            &format!("{name}.w_ih"),
            init::uniform_fan_in(4 * hidden, in_dim, hidden, rng),
        )?;
        let w_hh = store.add(
            &format!("{name}.w_hh"),
            init::uniform_fan_in(4 * hidden, hidden, hidden, rng),
        )?;
        let bias = store.add(
            &format!("{name}.bias"),
            init::uniform_fan_in(4 * hidden, 1, hidden, rng),
        )?;
        Ok(Self {
            name: name.to_string(),
            w_ih,
            w_hh,
            bias,
            in_dim,
            hidden,
        })
    }

    /// Runs the cell over `xs` (each (in, B)) from h0, c0 (H, B); returns h_1 … h_T.
    pub fn forward<'c, T: Scalar>(
        &self,
        store: &ParamStore<T>,
        xs: &[DMatrix<T>],
        h0: &DMatrix<T>,
        c0: &DMatrix<T>,
        cache: &'c mut LstmCache<T>,
    ) -> Result<&'c [DMatrix<T>]> {
        let h = self.hidden;
        let b = h0.ncols();
        check_shape_with(|| format!("{} (h0)", self.name), (h, b), h0.shape())?;
        check_shape_with(|| format!("{} (c0)", self.name), (h, b), c0.shape())?;
        for x in xs {
            check_shape(&self.name, (self.in_dim, b), x.shape())?;
        }
        let steps = xs.len();
        cache.xs.resize(steps, DMatrix::zeros(0, 0));
        cache.hs.resize(steps + 1, DMatrix::zeros(0, 0));
        cache.cs.resize(steps + 1, DMatrix::zeros(0, 0));
        cache.gates.resize(steps, DMatrix::zeros(0, 0));
        for (dst, x) in cache.xs.iter_mut().zip(xs) {
            ensure_shape(dst, x.nrows(), x.ncols());
            dst.copy_from(x);
        }
        ensure_shape(&mut cache.hs[0], h, b);
        cache.hs[0].copy_from(h0);
        ensure_shape(&mut cache.cs[0], h, b);
        cache.cs[0].copy_from(c0);
        let bias = store.value(self.bias);
        for t in 0..steps {
            let z = &mut cache.gates[t];
            ensure_shape(z, 4 * h, b);
            // pre-activations: bias, then the two products
            for j in 0..b {
                z.column_mut(j).copy_from(&bias.column(0));
            }
            gemm(z, T::one(), store.value(self.w_ih), &cache.xs[t], T::one());
            gemm(z, T::one(), store.value(self.w_hh), &cache.hs[t], T::one());
            for j in 0..b {
                for k in 0..4 * h {
                    let v = z[(k, j)];
                    z[(k, j)] = if (2 * h..3 * h).contains(&k) {
                        v.tanh()
                    } else {
                        sigmoid(v)
                    };
                }
            }
            // the new cell and hidden state
            let (cs_head, cs_tail) = cache.cs.split_at_mut(t + 1);
            let c_new = &mut cs_tail[0];
            ensure_shape(c_new, h, b);
            let h_new = &mut cache.hs[t + 1];
            ensure_shape(h_new, h, b);
            for j in 0..b {
                for k in 0..h {
                    let (i, f, g, o) = (
                        z[(k, j)],
                        z[(h + k, j)],
                        z[(2 * h + k, j)],
                        z[(3 * h + k, j)],
                    );
                    let c = f * cs_head[t][(k, j)] + i * g;
                    c_new[(k, j)] = c;
                    h_new[(k, j)] = o * c.tanh();
                }
            }
        }
        Ok(&cache.hs[1..])
    }

    /// Backpropagation through time after [`Lstm::forward`].
    ///
    /// `dhs[t]` is the loss gradient w.r.t. h_{t+1} (H, B), one per step; `dc_last`, if given, the
    /// gradient w.r.t. c_T. Accumulates parameter gradients and fills `grad_xs`, `grad_h0`, `grad_c0`.
    pub fn backward<T: Scalar>(
        &self,
        store: &mut ParamStore<T>,
        cache: &mut LstmCache<T>,
        dhs: &[DMatrix<T>],
        dc_last: Option<&DMatrix<T>>,
    ) -> Result<()> {
        let steps = cache.xs.len();
        let h = self.hidden;
        if dhs.len() != steps {
            return Err(NnError::InvalidArgument {
                what: format!("{}: backward", self.name),
                message: format!("{} output gradients for {steps} steps", dhs.len()),
            });
        }
        let b = cache.hs[0].ncols();
        for d in dhs {
            check_shape_with(
                || format!("{} (output gradient)", self.name),
                (h, b),
                d.shape(),
            )?;
        }
        let mut dh_next = DMatrix::<T>::zeros(h, b);
        let mut dc_next = match dc_last {
            Some(d) => {
                check_shape_with(
                    || format!("{} (cell gradient)", self.name),
                    (h, b),
                    d.shape(),
                )?;
                d.clone()
            }
            None => DMatrix::zeros(h, b),
        };
        let mut dz = DMatrix::<T>::zeros(4 * h, b);
        cache.grad_xs.resize(steps, DMatrix::zeros(0, 0));
        for t in (0..steps).rev() {
            let z = &cache.gates[t];
            let c_prev = &cache.cs[t];
            let c = &cache.cs[t + 1];
            // gate gradients, element by element
            for j in 0..b {
                for k in 0..h {
                    let (i, f, g, o) = (
                        z[(k, j)],
                        z[(h + k, j)],
                        z[(2 * h + k, j)],
                        z[(3 * h + k, j)],
                    );
                    let tc = c[(k, j)].tanh();
                    let dh = dhs[t][(k, j)] + dh_next[(k, j)];
                    let dc = dc_next[(k, j)] + dh * o * (T::one() - tc * tc);
                    dz[(k, j)] = dc * g * i * (T::one() - i);
                    dz[(h + k, j)] = dc * c_prev[(k, j)] * f * (T::one() - f);
                    dz[(2 * h + k, j)] = dc * i * (T::one() - g * g);
                    dz[(3 * h + k, j)] = dh * tc * o * (T::one() - o);
                    dc_next[(k, j)] = dc * f;
                }
            }
            // parameter gradients and the gradients flowing to x_t and h_{t−1}
            gemm_nt(
                store.grad_mut(self.w_ih),
                T::one(),
                &dz,
                &cache.xs[t],
                T::one(),
            );
            gemm_nt(
                store.grad_mut(self.w_hh),
                T::one(),
                &dz,
                &cache.hs[t],
                T::one(),
            );
            let db = store.grad_mut(self.bias);
            for j in 0..b {
                for k in 0..4 * h {
                    db[(k, 0)] += dz[(k, j)];
                }
            }
            let dx = &mut cache.grad_xs[t];
            ensure_shape(dx, self.in_dim, b);
            gemm_tn(dx, T::one(), store.value(self.w_ih), &dz, T::zero());
            gemm_tn(
                &mut dh_next,
                T::one(),
                store.value(self.w_hh),
                &dz,
                T::zero(),
            );
        }
        cache.grad_h0 = dh_next;
        cache.grad_c0 = dc_next;
        Ok(())
    }
}

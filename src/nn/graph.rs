//! Graph layers for ψ: Chebyshev spectral filter, exact spectral filter (eq 2), and
//! edge-weighted mean aggregation; each with gradients w.r.t. node features, weights and the
//! edge weights.
//!
//! Node features are columns: X has shape (in, N) for N nodes, outputs (out, N); the weighted
//! adjacency A is (N, N) with `A[i][j]` the weight of edge j → i. The spectral layers use the
//! symmetrised graph `S = (A + Aᵀ)/2` with its diagonal ignored, degrees `d = S·1`, the
//! normalised adjacency `Â = D^{-1/2} S D^{-1/2}` (an isolated node gets `d^{-1/2} = 0`) and the
//! normalised Laplacian `L = I − Â`. Every layer is permutation equivariant, so a mean over
//! nodes ([`mean_pool`]) is permutation invariant. These layers work on one graph at a time and
//! allocate their temporaries (N is the number of agents, small); they do not batch graphs.

use nalgebra::{DMatrix, SymmetricEigen};
use rand::Rng;

use super::error::{check_shape, check_shape_with, Result};
use super::init;
use super::matmul::gemm;
use super::params::{ParamId, ParamStore};
use super::scalar::Scalar;

/// The normalised adjacency and the pieces its backward pass needs.
#[derive(Debug, Clone)]
pub struct NormalizedAdjacency<T: Scalar> {
    /// symmetrised adjacency with zero diagonal, (N, N)
    pub s: DMatrix<T>,
    /// d^{-1/2} per node (0 for isolated nodes), length N
    pub r: Vec<T>,
    /// `Â = D^{-1/2} S D^{-1/2}`, (N, N)
    pub a_hat: DMatrix<T>,
}

impl<T: Scalar> NormalizedAdjacency<T> {
    /// Builds Â from a weighted adjacency `adj` (N, N).
    pub fn new(adj: &DMatrix<T>) -> Result<Self> {
        let n = adj.nrows();
        check_shape("normalized adjacency", (n, n), adj.shape())?;
        let half = T::of_f64(0.5);
        let s = DMatrix::from_fn(n, n, |i, j| {
            if i == j {
                T::zero()
            } else {
                half * (adj[(i, j)] + adj[(j, i)])
            }
        });
        let r: Vec<T> = (0..n)
            .map(|i| {
                let d = s.row(i).sum();
                if d > T::zero() {
                    T::one() / d.sqrt()
                } else {
                    T::zero()
                }
            })
            .collect();
        let a_hat = DMatrix::from_fn(n, n, |i, j| r[i] * s[(i, j)] * r[j]);
        Ok(Self { s, r, a_hat })
    }

    /// The gradient w.r.t. the original adjacency given the gradient `d_a_hat` w.r.t. Â.
    pub fn backward(&self, d_a_hat: &DMatrix<T>) -> DMatrix<T> {
        let n = self.s.nrows();
        let (s, r) = (&self.s, &self.r);
        // direct term, then through the degrees
        let mut ds = DMatrix::from_fn(n, n, |i, j| d_a_hat[(i, j)] * r[i] * r[j]);
        for i in 0..n {
            if r[i] == T::zero() {
                continue;
            }
            let mut dr = T::zero();
            for j in 0..n {
                dr += (d_a_hat[(i, j)] + d_a_hat[(j, i)]) * s[(i, j)] * r[j];
            }
            // d = r^{-2}, dr/dd = −r³/2
            let dd = dr * T::of_f64(-0.5) * r[i] * r[i] * r[i];
            for j in 0..n {
                if j != i {
                    ds[(i, j)] += dd;
                }
            }
        }
        let half = T::of_f64(0.5);
        DMatrix::from_fn(n, n, |i, j| {
            if i == j {
                T::zero()
            } else {
                half * (ds[(i, j)] + ds[(j, i)])
            }
        })
    }
}

// registers K weights (out, in) and a bias, PyTorch-style init with fan-in in·K
fn register<T: Scalar, R: Rng>(
    store: &mut ParamStore<T>,
    name: &str,
    k: usize,
    in_dim: usize,
    out_dim: usize,
    rng: &mut R,
) -> Result<(Vec<ParamId>, ParamId)> {
    let fan_in = in_dim * k;
    let mut ws = Vec::with_capacity(k);
    for i in 0..k {
        ws.push(store.add(
            &format!("{name}.w{i}"),
            init::uniform_fan_in(out_dim, in_dim, fan_in, rng),
        )?);
    }
    let b = store.add(
        &format!("{name}.bias"),
        init::uniform_fan_in(out_dim, 1, fan_in, rng),
    )?;
    Ok((ws, b))
}

// y = Σ_k W_k P_k + b, and its parameter gradients; returns dP_k = W_kᵀ dY
fn mix_forward<T: Scalar>(
    store: &ParamStore<T>,
    ws: &[ParamId],
    b: ParamId,
    ps: &[DMatrix<T>],
) -> DMatrix<T> {
    let bias = store.value(b);
    let mut y = DMatrix::from_fn(bias.nrows(), ps[0].ncols(), |i, _| bias[(i, 0)]);
    for (w, p) in ws.iter().zip(ps) {
        gemm(&mut y, T::one(), store.value(*w), p, T::one());
    }
    y
}

fn mix_backward<T: Scalar>(
    store: &mut ParamStore<T>,
    ws: &[ParamId],
    b: ParamId,
    ps: &[DMatrix<T>],
    dy: &DMatrix<T>,
) -> Vec<DMatrix<T>> {
    let mut dps = Vec::with_capacity(ws.len());
    for (w, p) in ws.iter().zip(ps) {
        *store.grad_mut(*w) += dy * p.transpose();
        dps.push(store.value(*w).transpose() * dy);
    }
    let db = dy.column_sum();
    for (g, v) in store.grad_mut(b).iter_mut().zip(db.iter()) {
        *g += *v;
    }
    dps
}

fn check_inputs(
    layer: &str,
    in_dim: usize,
    x: &DMatrix<impl Scalar>,
    adj: &DMatrix<impl Scalar>,
) -> Result<()> {
    let n = x.ncols();
    check_shape(layer, (in_dim, n), x.shape())?;
    check_shape_with(|| format!("{layer} (adjacency)"), (n, n), adj.shape())
}

/// What a graph layer keeps between forward and backward, and the gradients it returns.
#[derive(Debug, Clone, Default)]
pub struct GraphCache<T: Scalar> {
    /// the per-weight inputs P_k (in, N) that the weights multiply
    pub terms: Vec<DMatrix<T>>,
    /// output, (out, N)
    pub output: DMatrix<T>,
    /// gradient w.r.t. node features, (in, N)
    pub grad_x: DMatrix<T>,
    /// gradient w.r.t. the adjacency, (N, N)
    pub grad_adj: DMatrix<T>,
    adj: Option<NormalizedAdjacency<T>>,
    x: DMatrix<T>,
    raw_adj: DMatrix<T>,
    eig: Option<(DMatrix<T>, Vec<T>)>,
    filters: Vec<DMatrix<T>>,
}

/// Chebyshev spectral filter of order K (Defferrard et al. 2016) on the scaled Laplacian.
///
/// `Y = Σ_{k<K} W_k T_k + b` with `T_0 = X`, `T_1 = X L̃`, `T_k = 2 T_{k−1} L̃ − T_{k−2}` and
/// `L̃ = 2L/λ_max − I` with λ_max = 2 (the bound for a normalised Laplacian), i.e. `L̃ = −Â`.
/// K counts the terms, so K = 2 mixes each node with its one-hop neighbours.
#[derive(Debug, Clone)]
pub struct ChebConv {
    /// name, prefix of the tensors `{name}.w{k}` (out, in) and `{name}.bias` (out, 1)
    pub name: String,
    /// one weight per Chebyshev term, each (out, in)
    pub weights: Vec<ParamId>,
    /// bias, (out, 1)
    pub bias: ParamId,
    /// input width
    pub in_dim: usize,
    /// output width
    pub out_dim: usize,
}

impl ChebConv {
    /// A layer with `order` ≥ 1 terms.
    pub fn new<T: Scalar, R: Rng>(
        store: &mut ParamStore<T>,
        name: &str,
        in_dim: usize,
        out_dim: usize,
        order: usize,
        rng: &mut R,
    ) -> Result<Self> {
        let (weights, bias) = register(store, name, order.max(1), in_dim, out_dim, rng)?;
        Ok(Self {
            name: name.to_string(),
            weights,
            bias,
            in_dim,
            out_dim,
        })
    }

    /// Forward: x (in, N), adj (N, N); returns (out, N).
    pub fn forward<'c, T: Scalar>(
        &self,
        store: &ParamStore<T>,
        x: &DMatrix<T>,
        adj: &DMatrix<T>,
        cache: &'c mut GraphCache<T>,
    ) -> Result<&'c DMatrix<T>> {
        check_inputs(&self.name, self.in_dim, x, adj)?;
        let na = NormalizedAdjacency::new(adj)?;
        let lt = -&na.a_hat;
        let mut terms = vec![x.clone()];
        for k in 1..self.weights.len() {
            let next = if k == 1 {
                x * &lt
            } else {
                &terms[k - 1] * &lt * T::of_f64(2.0) - &terms[k - 2]
            };
            terms.push(next);
        }
        cache.output = mix_forward(store, &self.weights, self.bias, &terms);
        cache.terms = terms;
        cache.adj = Some(na);
        Ok(&cache.output)
    }

    /// Backward after forward; accumulates weight gradients, fills `grad_x` and `grad_adj`.
    pub fn backward<T: Scalar>(
        &self,
        store: &mut ParamStore<T>,
        cache: &mut GraphCache<T>,
        dy: &DMatrix<T>,
    ) -> Result<()> {
        check_shape_with(
            || format!("{} (output gradient)", self.name),
            cache.output.shape(),
            dy.shape(),
        )?;
        let na = cache.adj.as_ref().expect("forward before backward");
        let lt = -&na.a_hat;
        let mut dts = mix_backward(store, &self.weights, self.bias, &cache.terms, dy);
        let two = T::of_f64(2.0);
        let n = lt.nrows();
        let mut dlt = DMatrix::zeros(n, n);
        // back through the recurrence, highest term first
        for k in (1..dts.len()).rev() {
            let dk = dts[k].clone();
            if k >= 2 {
                dts[k - 1] += &dk * &lt * two;
                dts[k - 2] -= &dk;
                dlt += cache.terms[k - 1].transpose() * &dk * two;
            } else {
                dts[0] += &dk * &lt;
                dlt += cache.terms[0].transpose() * &dk;
            }
        }
        cache.grad_x = dts.swap_remove(0);
        cache.grad_adj = na.backward(&(-dlt));
        Ok(())
    }
}

/// Exact spectral filter (eq 2): `Y = Σ_k W_k X U f_k(Λ) Uᵀ + b` from the eigendecomposition
/// `L = U Λ Uᵀ` of the normalised Laplacian.
///
/// The filter basis is heat kernels `f_k(λ) = e^{−kλ}` (k = 0 is the identity), so the learned
/// response `Σ_k W_k f_k(λ)` is independent of N. The gradient w.r.t. L uses the
/// Daleckii–Krein formula, `dL = U (Γ ∘ Uᵀ dF U) Uᵀ` with
/// `Γ_ij = (f(λ_i) − f(λ_j))/(λ_i − λ_j)` (and `f′` on repeated eigenvalues), so it stays
/// finite when eigenvalues coincide. Cost is O(N³) per call: small N only.
#[derive(Debug, Clone)]
pub struct SpectralConv {
    /// name, prefix of the tensors `{name}.w{k}` (out, in) and `{name}.bias` (out, 1)
    pub name: String,
    /// one weight per heat kernel, each (out, in)
    pub weights: Vec<ParamId>,
    /// bias, (out, 1)
    pub bias: ParamId,
    /// input width
    pub in_dim: usize,
    /// output width
    pub out_dim: usize,
}

impl SpectralConv {
    /// A layer with `kernels` ≥ 1 heat kernels (scales 0, 1, …, kernels − 1).
    pub fn new<T: Scalar, R: Rng>(
        store: &mut ParamStore<T>,
        name: &str,
        in_dim: usize,
        out_dim: usize,
        kernels: usize,
        rng: &mut R,
    ) -> Result<Self> {
        let (weights, bias) = register(store, name, kernels.max(1), in_dim, out_dim, rng)?;
        Ok(Self {
            name: name.to_string(),
            weights,
            bias,
            in_dim,
            out_dim,
        })
    }

    /// Forward: x (in, N), adj (N, N); returns (out, N).
    pub fn forward<'c, T: Scalar>(
        &self,
        store: &ParamStore<T>,
        x: &DMatrix<T>,
        adj: &DMatrix<T>,
        cache: &'c mut GraphCache<T>,
    ) -> Result<&'c DMatrix<T>> {
        check_inputs(&self.name, self.in_dim, x, adj)?;
        let na = NormalizedAdjacency::new(adj)?;
        let n = x.ncols();
        let lap = DMatrix::<T>::identity(n, n) - &na.a_hat;
        let eig = SymmetricEigen::new(lap);
        let u = eig.eigenvectors;
        let lam: Vec<T> = eig.eigenvalues.iter().copied().collect();
        let mut filters = Vec::new();
        let mut terms = Vec::new();
        for k in 0..self.weights.len() {
            let t = T::of_f64(k as f64);
            let mut uf = u.clone();
            for (j, &l) in lam.iter().enumerate() {
                uf.column_mut(j).scale_mut((-t * l).exp());
            }
            let f = &uf * u.transpose();
            terms.push(x * &f);
            filters.push(f);
        }
        cache.output = mix_forward(store, &self.weights, self.bias, &terms);
        cache.terms = terms;
        cache.filters = filters;
        cache.eig = Some((u, lam));
        cache.x = x.clone();
        cache.adj = Some(na);
        Ok(&cache.output)
    }

    /// Backward after forward; accumulates weight gradients, fills `grad_x` and `grad_adj`.
    pub fn backward<T: Scalar>(
        &self,
        store: &mut ParamStore<T>,
        cache: &mut GraphCache<T>,
        dy: &DMatrix<T>,
    ) -> Result<()> {
        check_shape_with(
            || format!("{} (output gradient)", self.name),
            cache.output.shape(),
            dy.shape(),
        )?;
        let dps = mix_backward(store, &self.weights, self.bias, &cache.terms, dy);
        let (u, lam) = cache.eig.as_ref().expect("forward before backward");
        let n = u.nrows();
        let mut dx = DMatrix::zeros(self.in_dim, n);
        let mut dl = DMatrix::zeros(n, n);
        for (k, dp) in dps.iter().enumerate() {
            let t = T::of_f64(k as f64);
            dx += dp * &cache.filters[k];
            // dF = Xᵀ dP, then Daleckii–Krein back to L
            let df = cache.x.transpose() * dp;
            let mut inner = u.transpose() * df * u;
            let f = |l: T| (-t * l).exp();
            for i in 0..n {
                for j in 0..n {
                    let (li, lj) = (lam[i], lam[j]);
                    let gamma = if (li - lj).abs() > T::of_f64(1e-6) {
                        (f(li) - f(lj)) / (li - lj)
                    } else {
                        -t * f(T::of_f64(0.5) * (li + lj))
                    };
                    inner[(i, j)] *= gamma;
                }
            }
            dl += u * inner * u.transpose();
        }
        let na = cache.adj.as_ref().expect("forward before backward");
        cache.grad_x = dx;
        // L = I − Â
        cache.grad_adj = na.backward(&(-dl));
        Ok(())
    }
}

/// One round of edge-weighted mean aggregation:
/// `y_i = W_self x_i + W_nbr (1/(N−1)) Σ_{j≠i} A_ij x_j + b`.
///
/// Uses A as given (directed, not symmetrised), matching the message average of the spec.
#[derive(Debug, Clone)]
pub struct MeanAggregation {
    /// name, prefix of `{name}.w0` (self weight), `{name}.w1` (neighbour weight), `{name}.bias`
    pub name: String,
    /// self weight, (out, in)
    pub w_self: ParamId,
    /// neighbour weight, (out, in)
    pub w_nbr: ParamId,
    /// bias, (out, 1)
    pub bias: ParamId,
    /// input width
    pub in_dim: usize,
    /// output width
    pub out_dim: usize,
}

impl MeanAggregation {
    /// A new layer, PyTorch-style init.
    pub fn new<T: Scalar, R: Rng>(
        store: &mut ParamStore<T>,
        name: &str,
        in_dim: usize,
        out_dim: usize,
        rng: &mut R,
    ) -> Result<Self> {
        let (ws, bias) = register(store, name, 2, in_dim, out_dim, rng)?;
        Ok(Self {
            name: name.to_string(),
            w_self: ws[0],
            w_nbr: ws[1],
            bias,
            in_dim,
            out_dim,
        })
    }

    // B = A / (N − 1) with zero diagonal
    fn scaled<T: Scalar>(adj: &DMatrix<T>) -> DMatrix<T> {
        let n = adj.nrows();
        let c = T::of_f64(1.0 / (n.max(2) - 1) as f64);
        DMatrix::from_fn(
            n,
            n,
            |i, j| if i == j { T::zero() } else { adj[(i, j)] * c },
        )
    }

    /// Forward: x (in, N), adj (N, N); returns (out, N).
    pub fn forward<'c, T: Scalar>(
        &self,
        store: &ParamStore<T>,
        x: &DMatrix<T>,
        adj: &DMatrix<T>,
        cache: &'c mut GraphCache<T>,
    ) -> Result<&'c DMatrix<T>> {
        check_inputs(&self.name, self.in_dim, x, adj)?;
        let m = x * Self::scaled(adj).transpose();
        let terms = vec![x.clone(), m];
        cache.output = mix_forward(store, &[self.w_self, self.w_nbr], self.bias, &terms);
        cache.terms = terms;
        cache.raw_adj = adj.clone();
        Ok(&cache.output)
    }

    /// Backward after forward; accumulates weight gradients, fills `grad_x` and `grad_adj`.
    pub fn backward<T: Scalar>(
        &self,
        store: &mut ParamStore<T>,
        cache: &mut GraphCache<T>,
        dy: &DMatrix<T>,
    ) -> Result<()> {
        check_shape_with(
            || format!("{} (output gradient)", self.name),
            cache.output.shape(),
            dy.shape(),
        )?;
        let dps = mix_backward(
            store,
            &[self.w_self, self.w_nbr],
            self.bias,
            &cache.terms,
            dy,
        );
        let b = Self::scaled(&cache.raw_adj);
        let x = &cache.terms[0];
        cache.grad_x = &dps[0] + &dps[1] * &b;
        let n = b.nrows();
        let db = dps[1].transpose() * x;
        let c = T::of_f64(1.0 / (n.max(2) - 1) as f64);
        cache.grad_adj =
            DMatrix::from_fn(n, n, |i, j| if i == j { T::zero() } else { db[(i, j)] * c });
        Ok(())
    }
}

/// Mean over nodes: y (out, N) → (out, 1). Its gradient spreads `d / N` to every node.
pub fn mean_pool<T: Scalar>(y: &DMatrix<T>) -> DMatrix<T> {
    let m = y.column_mean();
    DMatrix::from_column_slice(m.len(), 1, m.as_slice())
}

//! The SMAL networks π, f, φ, ψ and the critic, and the batched building blocks every learner
//! and the acting step are made of, each with its hand-written backward pass.
//!
//! Layout: batch as columns (the `nn` convention). A batch holds K env steps; step k's agents
//! are the columns `off[k] .. off[k] + n[k]` of every per-agent matrix ([`Layout`]). Edge
//! matrices are one (n_k, n_k) matrix per step with `v[(i, j)]` the weight of the edge j → i and
//! a zero diagonal. Edge logits are one column per ordered pair (i ≠ j), i-major, step after
//! step ([`Layout::pairs`]). Parameters are shared across agents, so nothing here depends on N.

use nalgebra::DMatrix;
use rand::Rng;

use super::config::{Gate, GraphEncoder, Learner, MessageNorm, Mode, SmalConfig};
use super::Result;
use crate::nn::activation::Activation;
use crate::nn::dist::{HardConcrete, TanhGaussian};
use crate::nn::graph::{ChebConv, GraphCache, MeanAggregation, SpectralConv};
use crate::nn::mlp::{Mlp, MlpCache};
use crate::nn::params::ParamStore;
use crate::nn::scalar::Scalar;
use std::f64::consts::SQRT_2;

/// log σ of the policy lies in [`LOG_STD_MIN`, `LOG_STD_MAX`] (a smooth tanh squash or a
/// clamp, [`LogStd`]); the config key `log_std_min` raises the floor.
pub const LOG_STD_MIN: f64 = -5.0;
/// Upper bound of log σ.
pub const LOG_STD_MAX: f64 = 0.5;
/// Initial bias of φ's edge logit: the graph starts dense.
pub const EDGE_BIAS_INIT: f64 = 2.0;

/// Where each step's agents sit in a batch.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Layout {
    /// first column of step k
    pub off: Vec<usize>,
    /// agents of step k
    pub n: Vec<usize>,
}

impl Layout {
    /// A layout of steps with `ns` agents each.
    pub fn from_counts(ns: &[usize]) -> Self {
        let mut off = Vec::with_capacity(ns.len());
        let mut c = 0;
        for &n in ns {
            off.push(c);
            c += n;
        }
        Self {
            off,
            n: ns.to_vec(),
        }
    }
    /// Total agent columns.
    pub fn cols(&self) -> usize {
        self.off.last().map_or(0, |o| o + self.n[self.n.len() - 1])
    }
    /// Number of steps.
    pub fn steps(&self) -> usize {
        self.n.len()
    }
    /// Ordered pairs (k, i, j), i ≠ j, i-major within each step: the edge-logit columns.
    pub fn pairs(&self) -> Vec<(usize, usize, usize)> {
        let mut out = Vec::new();
        for (k, &n) in self.n.iter().enumerate() {
            for i in 0..n {
                for j in 0..n {
                    if i != j {
                        out.push((k, i, j));
                    }
                }
            }
        }
        out
    }
}

/// Sizes of everything.
#[derive(Clone, Debug, PartialEq)]
pub struct Dims {
    /// observation per agent
    pub obs: usize,
    /// action per agent
    pub act: usize,
    /// latent role h
    pub h: usize,
    /// message m
    pub m: usize,
    /// graph embedding g
    pub g: usize,
    /// one-hot agent-id width appended to π's input (0 when off)
    pub id: usize,
}

impl Dims {
    /// π's input `[o; h; m̄; id]`.
    pub fn pi_in(&self) -> usize {
        self.obs + self.h + self.m + self.id
    }
    /// f's input `[h; m; o; a]`.
    pub fn f_in(&self) -> usize {
        self.h + self.m + self.obs + self.act
    }
    /// critic input: `[o; h; m̄; a]` (Q, ac) or `[o; h; m̄]` (V, pg).
    pub fn critic_in(&self, learner: Learner) -> usize {
        self.obs
            + self.h
            + self.m
            + match learner {
                Learner::Ac => self.act,
                Learner::Pg => 0,
            }
    }
}

/// ψ: two graph layers with ReLU, then a mean over nodes.
#[derive(Clone, Debug)]
pub enum Psi {
    /// Chebyshev K = 2
    Chebyshev(ChebConv, ChebConv),
    /// exact spectral (eq 2)
    Spectral(SpectralConv, SpectralConv),
    /// edge-weighted mean aggregation
    Mean(MeanAggregation, MeanAggregation),
}

/// ψ's buffers for one graph.
#[derive(Clone, Debug, Default)]
pub struct PsiCache<T: Scalar> {
    c1: GraphCache<T>,
    c2: GraphCache<T>,
    y1: DMatrix<T>,
    y2: DMatrix<T>,
}

impl Psi {
    fn layers_forward<T: Scalar>(
        &self,
        store: &ParamStore<T>,
        x: &DMatrix<T>,
        adj: &DMatrix<T>,
        cache: &mut PsiCache<T>,
    ) -> Result<DMatrix<T>> {
        let relu = Activation::Relu;
        macro_rules! run {
            ($a:expr, $b:expr) => {{
                let mut y1 = $a.forward(store, x, adj, &mut cache.c1)?.clone();
                relu.forward_inplace(&mut y1);
                let mut y2 = $b.forward(store, &y1, adj, &mut cache.c2)?.clone();
                relu.forward_inplace(&mut y2);
                cache.y1 = y1;
                cache.y2 = y2;
            }};
        }
        match self {
            Psi::Chebyshev(a, b) => run!(a, b),
            Psi::Spectral(a, b) => run!(a, b),
            Psi::Mean(a, b) => run!(a, b),
        }
        Ok(crate::nn::graph::mean_pool(&cache.y2))
    }

    /// g = ψ(G, h): h (h_dim, n), adj (n, n); returns (g_dim, 1).
    pub fn forward<T: Scalar>(
        &self,
        store: &ParamStore<T>,
        h: &DMatrix<T>,
        adj: &DMatrix<T>,
        cache: &mut PsiCache<T>,
    ) -> Result<DMatrix<T>> {
        self.layers_forward(store, h, adj, cache)
    }

    /// Accumulates ψ's weight gradients from dg (g_dim, 1) (h and adj are data here).
    pub fn backward<T: Scalar>(
        &self,
        store: &mut ParamStore<T>,
        cache: &mut PsiCache<T>,
        dg: &DMatrix<T>,
    ) -> Result<()> {
        let n = cache.y2.ncols();
        let inv = T::one() / T::of_f64(n as f64);
        let mut dy2 = DMatrix::from_fn(cache.y2.nrows(), n, |r, _| dg[(r, 0)] * inv);
        Activation::Relu.backward_inplace(&cache.y2, &mut dy2);
        macro_rules! run {
            ($a:expr, $b:expr) => {{
                $b.backward(store, &mut cache.c2, &dy2)?;
                let mut dy1 = cache.c2.grad_x.clone();
                Activation::Relu.backward_inplace(&cache.y1, &mut dy1);
                $a.backward(store, &mut cache.c1, &dy1)?;
            }};
        }
        match self {
            Psi::Chebyshev(a, b) => run!(a, b),
            Psi::Spectral(a, b) => run!(a, b),
            Psi::Mean(a, b) => run!(a, b),
        }
        Ok(())
    }
}

/// The network shapes (no parameters: those live in [`Stores`]).
#[derive(Clone, Debug)]
pub struct Arch {
    /// sizes
    pub dims: Dims,
    /// π: `[o; h; m̄; id]` → 128 → 128 → `[μ; raw log σ]` (2·act)
    pub pi: Mlp,
    /// f: `[h; m; o; a]` → 128 → 128 → tanh `[h'; m']`
    pub f: Mlp,
    /// φ: `[h_i; h_j; g]` → 128 → 128 → ℓ (1 row, or `[ℓ; ℓ']` competitive)
    pub phi: Mlp,
    /// ψ
    pub psi: Psi,
    /// critic: `[o; h; m̄; a]` → 128 → 128 → `[Q on R̂; Q on raw R]` (ac), or the same without a
    /// giving V (pg)
    pub critic: Mlp,
    /// the second critic of clipped double Q (`ac` with `twin_q`): the same shape as `critic`,
    /// its own init, its parameters `critic2.*` in the same store (and target) as `critic`'s
    pub critic2: Option<Mlp>,
    /// the config the shapes and options come from
    pub cfg: SmalConfig,
    /// the hard-concrete constants
    pub hc: HardConcrete,
}

/// The parameters, by optimiser group.
#[derive(Clone, Debug)]
pub struct Stores<T: Scalar> {
    /// π and f (Adam lr_policy)
    pub agent: ParamStore<T>,
    /// φ and ψ (Adam lr_graph)
    pub graph: ParamStore<T>,
    /// the critic (Adam lr_critic)
    pub critic: ParamStore<T>,
    /// the target critic (polyak copy of `critic`, both critics with `twin_q`)
    pub target: ParamStore<T>,
    /// `ac` with `autotune`: log α, shape (1, 1), named `log_alpha` (Adam lr_alpha); empty
    /// otherwise (α is then the config's fixed `alpha`)
    pub alpha: ParamStore<T>,
}

/// Builds the networks for an env with `obs_dim`, `act_dim` and at most `max_agents` agents.
pub fn build<T: Scalar, R: Rng>(
    cfg: &SmalConfig,
    obs_dim: usize,
    act_dim: usize,
    max_agents: usize,
    rng: &mut R,
) -> Result<(Arch, Stores<T>)> {
    let dims = Dims {
        obs: obs_dim,
        act: act_dim,
        h: cfg.h_dim,
        m: cfg.m_dim,
        g: cfg.g_dim,
        id: if cfg.agent_id_input { max_agents } else { 0 },
    };
    let hid = cfg.hidden;
    let (relu, id, tanh) = (Activation::Relu, Activation::Identity, Activation::Tanh);
    let hidden = match cfg.activation {
        super::config::Hidden::Relu => relu,
        super::config::Hidden::Tanh => tanh,
    };
    let mut agent = ParamStore::new();
    let pi_widths = [dims.pi_in(), hid, hid, 2 * act_dim];
    let pi = if cfg.orthogonal_init {
        Mlp::new_orthogonal(
            &mut agent,
            "pi",
            &pi_widths,
            hidden,
            id,
            (SQRT_2, 0.01),
            rng,
        )?
    } else {
        Mlp::new(&mut agent, "pi", &pi_widths, hidden, id, rng)?
    };
    if !cfg.state_dependent_std {
        let w = pi.layers[pi.layers.len() - 1].weight;
        agent
            .value_mut(w)
            .rows_mut(act_dim, act_dim)
            .fill(T::zero());
    }
    if cfg.init_sigma > 0.0 {
        // log σ = ln init_sigma at raw = the bias
        let raw = cfg.log_std().raw_for(cfg.init_sigma);
        let bias = pi.layers[pi.layers.len() - 1].bias;
        for r in act_dim..2 * act_dim {
            agent.value_mut(bias)[(r, 0)] = T::of_f64(raw);
        }
    }
    let f = Mlp::new(
        &mut agent,
        "f",
        &[dims.f_in(), hid, hid, dims.h + dims.m],
        relu,
        tanh,
        rng,
    )?;
    let mut graph = ParamStore::new();
    let outs = match cfg.mode {
        Mode::Cooperative => 1,
        Mode::Competitive => 2,
    };
    let phi = Mlp::new(
        &mut graph,
        "phi",
        &[2 * dims.h + dims.g, hid, hid, outs],
        relu,
        id,
        rng,
    )?;
    // the edge logit starts at +2: a dense graph
    let last = phi.layers[phi.layers.len() - 1].bias;
    graph.value_mut(last)[(0, 0)] = T::of_f64(EDGE_BIAS_INIT);
    let psi = match cfg.graph_encoder {
        GraphEncoder::Chebyshev => Psi::Chebyshev(
            ChebConv::new(&mut graph, "psi.c1", dims.h, dims.g, 2, rng)?,
            ChebConv::new(&mut graph, "psi.c2", dims.g, dims.g, 2, rng)?,
        ),
        GraphEncoder::Spectral => Psi::Spectral(
            SpectralConv::new(&mut graph, "psi.s1", dims.h, dims.g, 3, rng)?,
            SpectralConv::new(&mut graph, "psi.s2", dims.g, dims.g, 3, rng)?,
        ),
        GraphEncoder::Mean => Psi::Mean(
            MeanAggregation::new(&mut graph, "psi.m1", dims.h, dims.g, rng)?,
            MeanAggregation::new(&mut graph, "psi.m2", dims.g, dims.g, rng)?,
        ),
    };
    let mut critic = ParamStore::new();
    let q_widths = [dims.critic_in(cfg.learner), hid, hid, 2];
    let new_critic = |name: &str, critic: &mut ParamStore<T>, rng: &mut R| {
        if cfg.orthogonal_init {
            Mlp::new_orthogonal(critic, name, &q_widths, hidden, id, (SQRT_2, 1.0), rng)
        } else {
            Mlp::new(critic, name, &q_widths, hidden, id, rng)
        }
    };
    let q = new_critic("critic", &mut critic, rng)?;
    // drawn last, so a single-critic run draws exactly what it did before twin_q existed
    let q2 = match (cfg.learner, cfg.twin_q) {
        (Learner::Ac, true) => Some(new_critic("critic2", &mut critic, rng)?),
        _ => None,
    };
    let target = critic.clone();
    let mut alpha = ParamStore::new();
    if cfg.learner == Learner::Ac && cfg.autotune {
        alpha.add(
            "log_alpha",
            DMatrix::from_element(1, 1, T::of_f64(cfg.alpha.ln())),
        )?;
    }
    Ok((
        Arch {
            dims,
            pi,
            f,
            phi,
            psi,
            critic: q,
            critic2: q2,
            cfg: cfg.clone(),
            hc: HardConcrete::default(),
        },
        Stores {
            agent,
            graph,
            critic,
            target,
            alpha,
        },
    ))
}

impl Arch {
    /// Whether α is learned (`ac` with `autotune`): then `Stores::alpha` holds log α.
    pub fn learns_alpha(&self) -> bool {
        self.cfg.learner == Learner::Ac && self.cfg.autotune
    }

    /// The entropy weight α: exp(log α) from `alpha` (a [`Stores::alpha`]) when it is learned,
    /// else the config's fixed `alpha`.
    pub fn alpha<T: Scalar>(&self, alpha: &ParamStore<T>) -> T {
        match alpha.ids().next() {
            Some(id) if self.learns_alpha() => alpha.value(id)[(0, 0)].exp(),
            _ => T::of_f64(self.cfg.alpha),
        }
    }

    /// The entropy α's loss aims at, nats per agent: the config's `target_entropy`, or
    /// −(action dimensions per agent).
    pub fn target_entropy(&self) -> f64 {
        self.cfg.target_entropy.unwrap_or(-(self.dims.act as f64))
    }

    /// With a state-independent σ (`state_dependent_std = false`), zeroes the gradient of the
    /// weights of π's log-σ outputs, so only their bias (one log σ per action dimension)
    /// learns; otherwise nothing.
    pub fn hold_log_std_weights<T: Scalar>(&self, agent: &mut ParamStore<T>) {
        if self.cfg.state_dependent_std {
            return;
        }
        let act = self.dims.act;
        let w = self.pi.layers[self.pi.layers.len() - 1].weight;
        agent.grad_mut(w).rows_mut(act, act).fill(T::zero());
    }
}

/// Copies rows of `src` into `dst` starting at row `at` (same column count).
pub fn put_rows<T: Scalar>(dst: &mut DMatrix<T>, at: usize, src: &DMatrix<T>) {
    dst.rows_mut(at, src.nrows()).copy_from(src);
}

/// Stacks row blocks into one matrix (all with the same columns).
pub fn vstack<T: Scalar>(parts: &[&DMatrix<T>]) -> DMatrix<T> {
    let rows = parts.iter().map(|p| p.nrows()).sum();
    let cols = parts[0].ncols();
    let mut out = DMatrix::zeros(rows, cols);
    let mut at = 0;
    for p in parts {
        put_rows(&mut out, at, p);
        at += p.nrows();
    }
    out
}

/// Rows `at .. at + len` of `m` as a new matrix.
pub fn rows_of<T: Scalar>(m: &DMatrix<T>, at: usize, len: usize) -> DMatrix<T> {
    m.rows(at, len).into_owned()
}

// --- messages ---

/// The weight a message gets from an edge value: v (cooperative) or max(v, 0) (competitive).
fn w_of<T: Scalar>(mode: Mode, v: T) -> (T, T) {
    match mode {
        Mode::Cooperative => (v, T::one()),
        Mode::Competitive => {
            if v > T::zero() {
                (v, T::one())
            } else {
                (T::zero(), T::zero())
            }
        }
    }
}

/// Received messages `m̄_i = c_i Σ_{j≠i} w(v_ij) m_j` per step; m (m_dim, cols); returns
/// (m_dim, cols). c_i = 1/(n−1) (mean), 1 (sum) or 1/max(ε, Σ_j w) (weighted).
pub fn messages<T: Scalar>(
    norm: MessageNorm,
    mode: Mode,
    layout: &Layout,
    m: &DMatrix<T>,
    v: &[DMatrix<T>],
) -> DMatrix<T> {
    let mut out = DMatrix::zeros(m.nrows(), m.ncols());
    for (k, (&off, &n)) in layout.off.iter().zip(&layout.n).enumerate() {
        if n < 2 {
            continue;
        }
        for i in 0..n {
            let mut s = T::zero();
            for j in 0..n {
                if j == i {
                    continue;
                }
                let (w, _) = w_of(mode, v[k][(i, j)]);
                s += w;
                if w != T::zero() {
                    let col = m.column(off + j) * w;
                    let mut o = out.column_mut(off + i);
                    o += col;
                }
            }
            let c = norm_factor(norm, n, s).0;
            let mut o = out.column_mut(off + i);
            o *= c;
        }
    }
    out
}

// c and dc/dS
fn norm_factor<T: Scalar>(norm: MessageNorm, n: usize, s: T) -> (T, T) {
    match norm {
        MessageNorm::Mean => (T::one() / T::of_f64((n - 1) as f64), T::zero()),
        MessageNorm::Sum => (T::one(), T::zero()),
        MessageNorm::Weighted => {
            let eps = T::of_f64(1e-6);
            if s > eps {
                (T::one() / s, -T::one() / (s * s))
            } else {
                (T::one() / eps, T::zero())
            }
        }
    }
}

/// Backward of [`messages`]: given dm̄ (m_dim, cols), adds dL/dm into `dm` (if given) and
/// returns dL/dv per step.
pub fn messages_backward<T: Scalar>(
    norm: MessageNorm,
    mode: Mode,
    layout: &Layout,
    m: &DMatrix<T>,
    v: &[DMatrix<T>],
    dmbar: &DMatrix<T>,
    mut dm: Option<&mut DMatrix<T>>,
) -> Vec<DMatrix<T>> {
    let mut dv: Vec<DMatrix<T>> = layout.n.iter().map(|&n| DMatrix::zeros(n, n)).collect();
    for (k, (&off, &n)) in layout.off.iter().zip(&layout.n).enumerate() {
        if n < 2 {
            continue;
        }
        for i in 0..n {
            let mut s = T::zero();
            let mut u = DMatrix::<T>::zeros(m.nrows(), 1);
            for j in 0..n {
                if j != i {
                    let (w, _) = w_of(mode, v[k][(i, j)]);
                    s += w;
                    u += m.column(off + j) * w;
                }
            }
            let (c, dc_ds) = norm_factor(norm, n, s);
            let g = dmbar.column(off + i);
            let dc = g.dot(&u.column(0));
            for j in 0..n {
                if j == i {
                    continue;
                }
                let (w, dw_dv) = w_of(mode, v[k][(i, j)]);
                let dw = c * g.dot(&m.column(off + j)) + dc * dc_ds;
                dv[k][(i, j)] = dw * dw_dv;
                if let Some(dm) = dm.as_deref_mut() {
                    let add = g * (c * w);
                    let mut col = dm.column_mut(off + j);
                    col += add;
                }
            }
        }
    }
    dv
}

// --- shared rewards ---

/// Shared rewards (eq 10/14): `R̂_i = R_i + Σ_{j≠i} v_ij R_j / (1 + Σ_{j≠i} |v_ij|)`; r (1, cols).
pub fn shared_rewards<T: Scalar>(
    layout: &Layout,
    r: &DMatrix<T>,
    v: &[DMatrix<T>],
    share: bool,
) -> DMatrix<T> {
    let mut out = r.clone();
    if !share {
        return out;
    }
    for (k, (&off, &n)) in layout.off.iter().zip(&layout.n).enumerate() {
        for i in 0..n {
            let (mut num, mut den) = (T::zero(), T::one());
            for j in 0..n {
                if j != i {
                    num += v[k][(i, j)] * r[(0, off + j)];
                    den += v[k][(i, j)].abs();
                }
            }
            out[(0, off + i)] += num / den;
        }
    }
    out
}

// --- the policy head ---

/// How π's raw log-σ outputs become log σ, between `min` and [`LOG_STD_MAX`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LogStd {
    /// floor of log σ (the config's `log_std_min`, [`LOG_STD_MIN`] by default)
    pub min: f64,
    /// true: the smooth squash `min + (max − min)·(tanh(raw) + 1)/2`; false: `raw` clamped to
    /// [min, max] (slope 1 inside, 0 outside)
    pub squash: bool,
}

impl Default for LogStd {
    fn default() -> Self {
        Self {
            min: LOG_STD_MIN,
            squash: true,
        }
    }
}

impl LogStd {
    /// log σ and ∂ log σ / ∂ raw of one raw output.
    pub fn of<T: Scalar>(&self, raw: T) -> (T, T) {
        let (lo, hi) = (T::of_f64(self.min), T::of_f64(LOG_STD_MAX));
        if !self.squash {
            return if raw < lo {
                (lo, T::zero())
            } else if raw > hi {
                (hi, T::zero())
            } else {
                (raw, T::one())
            };
        }
        let t = raw.tanh();
        let half = T::of_f64(0.5);
        (
            lo + (hi - lo) * half * (t + T::one()),
            (hi - lo) * half * (T::one() - t * t),
        )
    }

    /// The raw output that gives log σ = `ln sigma` (clamped into the range).
    pub fn raw_for(&self, sigma: f64) -> f64 {
        let ls = sigma.ln().clamp(self.min, LOG_STD_MAX);
        if !self.squash {
            return ls;
        }
        let t = 2.0 * (ls - self.min) / (LOG_STD_MAX - self.min) - 1.0;
        t.clamp(-1.0 + 1e-6, 1.0 - 1e-6).atanh()
    }
}

/// π's output read as a tanh-squashed diagonal Gaussian ([`TanhGaussian`]): the rows `[μ; raw]`
/// of π's output (2·act, cols), with log σ from raw by [`LogStd`].
/// The distribution's matrices are (act, cols) but `logp` (1, cols).
#[derive(Clone, Debug, Default)]
pub struct PolicyHead<T: Scalar> {
    /// raw log-std output, (act, cols)
    pub raw: DMatrix<T>,
    /// how this head read log σ from raw
    pub log_std: LogStd,
    /// the squashed Gaussian at μ and log σ: ε, u, a = tanh(u), log π(a)
    pub dist: TanhGaussian<T>,
}

// μ, raw and log σ from π's output (2·act, cols)
fn split<T: Scalar>(out: &DMatrix<T>, ls: LogStd) -> (DMatrix<T>, DMatrix<T>, DMatrix<T>) {
    let act = out.nrows() / 2;
    let mu = out.rows(0, act).into_owned();
    let raw = out.rows(act, act).into_owned();
    let log_std = raw.map(|x| ls.of(x).0);
    (mu, raw, log_std)
}

impl<T: Scalar> PolicyHead<T> {
    /// Reparameterised sample from π's output (2·act, cols) and noise ε (act, cols), log σ
    /// read by `ls`; `deterministic` uses u = μ.
    pub fn sample(
        out: &DMatrix<T>,
        eps: &DMatrix<T>,
        deterministic: bool,
        ls: LogStd,
    ) -> Result<Self> {
        let (mu, raw, log_std) = split(out, ls);
        let eps = if deterministic {
            DMatrix::zeros(mu.nrows(), mu.ncols())
        } else {
            eps.clone()
        };
        Ok(Self {
            raw,
            log_std: ls,
            dist: TanhGaussian::rsample(mu, log_std, eps)?,
        })
    }

    /// Log-probability of given pre-tanh actions u (act, cols) (score-function mode), log σ
    /// read by `ls`.
    pub fn score(out: &DMatrix<T>, u: &DMatrix<T>, ls: LogStd) -> Result<Self> {
        let (mu, raw, log_std) = split(out, ls);
        Ok(Self {
            raw,
            log_std: ls,
            dist: TanhGaussian::score(mu, log_std, u.clone())?,
        })
    }

    /// Gaussian entropy Σ (log σ + ½ ln 2πe) per column (1, cols), tanh correction left out.
    pub fn entropy(&self) -> DMatrix<T> {
        self.dist.entropy()
    }

    // π's output gradient (2·act, cols) from the gradients w.r.t. μ and log σ
    fn to_out(&self, dmu: &DMatrix<T>, dls: &DMatrix<T>) -> DMatrix<T> {
        let (act, cols) = dmu.shape();
        let mut dout = DMatrix::zeros(2 * act, cols);
        for c in 0..cols {
            for r in 0..act {
                dout[(r, c)] = dmu[(r, c)];
                dout[(act + r, c)] = dls[(r, c)] * self.log_std.of(self.raw[(r, c)]).1;
            }
        }
        dout
    }

    /// Gradient w.r.t. π's output (2·act, cols) of a reparameterised sample, from da (act,
    /// cols, optional) and dlogp (1, cols, optional).
    pub fn backward_rsample(
        &self,
        da: Option<&DMatrix<T>>,
        dlogp: Option<&DMatrix<T>>,
    ) -> Result<DMatrix<T>> {
        let (mut dmu, mut dls) = (DMatrix::zeros(0, 0), DMatrix::zeros(0, 0));
        self.dist.rsample_backward(da, dlogp, &mut dmu, &mut dls)?;
        Ok(self.to_out(&dmu, &dls))
    }

    /// Gradient w.r.t. π's output of `Σ dlogp · log π(u)` at fixed u (score mode), plus
    /// `Σ dent · entropy`.
    pub fn backward_score(
        &self,
        dlogp: &DMatrix<T>,
        dent: Option<&DMatrix<T>>,
    ) -> Result<DMatrix<T>> {
        let (mut dmu, mut dls) = (DMatrix::zeros(0, 0), DMatrix::zeros(0, 0));
        self.dist.score_backward(dlogp, dent, &mut dmu, &mut dls)?;
        Ok(self.to_out(&dmu, &dls))
    }
}

// --- the graph ---

/// Inferred edges of a batch of steps with what backward needs.
#[derive(Clone, Debug, Default)]
pub struct EdgeForward<T: Scalar> {
    /// φ's output per pair (1 or 2, pairs)
    pub logits: DMatrix<T>,
    /// gate noise per pair (1, pairs); unused by the deterministic gate
    pub noise: Vec<T>,
    /// edge values per step
    pub v: Vec<DMatrix<T>>,
    /// g per step, (g_dim, steps)
    pub g: DMatrix<T>,
    phi_cache: MlpCache<T>,
    psi_caches: Vec<PsiCache<T>>,
    pairs: Vec<(usize, usize, usize)>,
    stochastic: bool,
}

impl Arch {
    /// Infers the edges of every step: `g_k = ψ(G_src_k, h_src)`, `ℓ_ij = φ([h_i; h_j; g_k])`,
    /// `v = gate(ℓ)` (stochastic with `noise`, one per pair, or deterministic when `None`).
    /// h_src (h_dim, cols); g_src one (n_k, n_k) per step.
    pub fn infer_edges<T: Scalar>(
        &self,
        graph: &ParamStore<T>,
        layout: &Layout,
        h_src: &DMatrix<T>,
        g_src: &[DMatrix<T>],
        noise: Option<&[T]>,
    ) -> Result<EdgeForward<T>> {
        let d = &self.dims;
        let pairs = layout.pairs();
        let mut ef = EdgeForward {
            noise: noise.map(<[T]>::to_vec).unwrap_or_default(),
            stochastic: noise.is_some(),
            ..Default::default()
        };
        ef.g = DMatrix::zeros(d.g, layout.steps());
        ef.psi_caches = vec![PsiCache::default(); layout.steps()];
        for (k, (src, cache)) in g_src.iter().zip(ef.psi_caches.iter_mut()).enumerate() {
            let hk = h_src.columns(layout.off[k], layout.n[k]).into_owned();
            let g = self.psi.forward(graph, &hk, src, cache)?;
            ef.g.set_column(k, &g.column(0));
        }
        let mut x = DMatrix::zeros(2 * d.h + d.g, pairs.len());
        for (p, &(k, i, j)) in pairs.iter().enumerate() {
            let off = layout.off[k];
            let mut col = x.column_mut(p);
            col.rows_mut(0, d.h).copy_from(&h_src.column(off + i));
            col.rows_mut(d.h, d.h).copy_from(&h_src.column(off + j));
            col.rows_mut(2 * d.h, d.g).copy_from(&ef.g.column(k));
        }
        ef.logits = self.phi.forward(graph, &x, &mut ef.phi_cache)?.clone();
        ef.v = layout.n.iter().map(|&n| DMatrix::zeros(n, n)).collect();
        for (p, &(k, i, j)) in pairs.iter().enumerate() {
            ef.v[k][(i, j)] = self
                .edge_value(ef.logits.column(p).as_slice(), ef.noise.get(p).copied())
                .0;
        }
        ef.pairs = pairs;
        Ok(ef)
    }

    /// v and dv/dℓ (and dv/dℓ' competitive) for one pair's logits.
    fn edge_value<T: Scalar>(&self, l: &[T], noise: Option<T>) -> (T, T, T) {
        let (z, dz) = match (self.cfg.gate, noise) {
            (Gate::HardConcrete, Some(u)) => {
                (self.hc.sample(l[0], u), self.hc.sample_grad(l[0], u))
            }
            (Gate::HardConcrete, None) => (
                self.hc.deterministic(l[0]),
                self.hc.deterministic_grad(l[0]),
            ),
            (Gate::Sigmoid, _) => {
                let s = crate::nn::activation::sigmoid(l[0]);
                (s, s * (T::one() - s))
            }
        };
        match self.cfg.mode {
            Mode::Cooperative => (z, dz, T::zero()),
            Mode::Competitive => {
                let t = l[1].tanh();
                (z * t, dz * t, z * (T::one() - t * t))
            }
        }
    }

    /// J2 (eq 11) of inferred edges: per step, expected non-zero edges / (n(n−1)), summed over
    /// steps. Hard-concrete: Σ P(v ≠ 0); sigmoid: Σ σ(ℓ).
    pub fn j2<T: Scalar>(&self, layout: &Layout, ef: &EdgeForward<T>) -> T {
        let mut total = T::zero();
        for (p, &(k, _, _)) in ef.pairs.iter().enumerate() {
            let n = layout.n[k] as f64;
            total += self.edge_prob(ef.logits[(0, p)]).0 / T::of_f64(n * (n - 1.0));
        }
        total
    }

    fn edge_prob<T: Scalar>(&self, l: T) -> (T, T) {
        match self.cfg.gate {
            Gate::HardConcrete => (self.hc.prob_nonzero(l), self.hc.prob_nonzero_grad(l)),
            Gate::Sigmoid => {
                let s = crate::nn::activation::sigmoid(l);
                (s, s * (T::one() - s))
            }
        }
    }

    /// Backward of [`Arch::infer_edges`] for `Σ dv·v + dj2 · J2`: accumulates φ's and ψ's
    /// parameter gradients in `graph` (h_src and G_src are data).
    pub fn infer_edges_backward<T: Scalar>(
        &self,
        graph: &mut ParamStore<T>,
        layout: &Layout,
        ef: &mut EdgeForward<T>,
        dv: &[DMatrix<T>],
        dj2: T,
    ) -> Result<()> {
        let d = &self.dims;
        let mut dl = DMatrix::zeros(ef.logits.nrows(), ef.pairs.len());
        for (p, &(k, i, j)) in ef.pairs.iter().enumerate() {
            let noise = if ef.stochastic {
                Some(ef.noise[p])
            } else {
                None
            };
            let (_, d0, d1) = self.edge_value(ef.logits.column(p).as_slice(), noise);
            dl[(0, p)] = dv[k][(i, j)] * d0;
            if dl.nrows() > 1 {
                dl[(1, p)] = dv[k][(i, j)] * d1;
            }
            let n = layout.n[k] as f64;
            dl[(0, p)] += dj2 * self.edge_prob(ef.logits[(0, p)]).1 / T::of_f64(n * (n - 1.0));
        }
        let dx = self.phi.backward(graph, &mut ef.phi_cache, &dl)?.clone();
        let mut dg = DMatrix::zeros(d.g, layout.steps());
        for (p, &(k, _, _)) in ef.pairs.iter().enumerate() {
            let mut col = dg.column_mut(k);
            col += dx.column(p).rows(2 * d.h, d.g);
        }
        for k in 0..layout.steps() {
            let dgk = dg.column(k).into_owned();
            self.psi.backward(
                graph,
                &mut ef.psi_caches[k],
                &DMatrix::from_column_slice(d.g, 1, dgk.as_slice()),
            )?;
        }
        Ok(())
    }

    /// The fixed all-ones graph (v_ij = 1, i ≠ j) of n agents.
    pub fn dense<T: Scalar>(n: usize) -> DMatrix<T> {
        DMatrix::from_fn(n, n, |i, j| if i == j { T::zero() } else { T::one() })
    }

    /// π's input `[o; h; m̄; id]` (pi_in, cols); the id one-hot is the agent's index in its step.
    /// With `pi_reads_h = false` the h rows stay 0.
    pub fn pi_input<T: Scalar>(
        &self,
        layout: &Layout,
        o: &DMatrix<T>,
        h: &DMatrix<T>,
        mbar: &DMatrix<T>,
    ) -> DMatrix<T> {
        let d = &self.dims;
        let mut x = DMatrix::zeros(d.pi_in(), o.ncols());
        put_rows(&mut x, 0, o);
        if self.cfg.pi_reads_h {
            put_rows(&mut x, d.obs, h);
        }
        put_rows(&mut x, d.obs + d.h, mbar);
        if d.id > 0 {
            for (&off, &n) in layout.off.iter().zip(&layout.n) {
                for i in 0..n.min(d.id) {
                    x[(d.obs + d.h + d.m + i, off + i)] = T::one();
                }
            }
        }
        x
    }

    /// The h and m̄ rows of a gradient with respect to π's input (pi_in, cols), as (dh (h_dim,
    /// cols), dm̄ (m_dim, cols)); dh is 0 with `pi_reads_h = false`, where π's h rows hold 0.
    pub fn pi_input_grads<T: Scalar>(&self, dx: &DMatrix<T>) -> (DMatrix<T>, DMatrix<T>) {
        let d = &self.dims;
        let dh = if self.cfg.pi_reads_h {
            rows_of(dx, d.obs, d.h)
        } else {
            DMatrix::zeros(d.h, dx.ncols())
        };
        (dh, rows_of(dx, d.obs + d.h, d.m))
    }

    /// Number of non-zero edges of a step's graph (|v| > edge_eps for the sigmoid gate, v ≠ 0
    /// for the hard-concrete gate).
    pub fn edge_count<T: Scalar>(&self, v: &DMatrix<T>) -> usize {
        let eps = match self.cfg.gate {
            Gate::HardConcrete => 0.0,
            Gate::Sigmoid => self.cfg.edge_eps,
        };
        v.iter().filter(|x| x.as_f64().abs() > eps).count()
    }
}

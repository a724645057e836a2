//! The IC3Net network, one set of parameters shared by every agent, run one env step at a time
//! over M slots (agent id k is column k; absent slots are masked).
//!
//! ```text
//! x_i = W_e o_i + b_e                                               encoder, (H)
//! u_i = g_i^{t−1} · [i alive at t − 1 and t]                        the gate acting now
//! m_i = Σ_{j≠i} u_i u_j h_j^{t−1} / (n_alive − 1)                   = (H^{t−1} K)_i
//! (h_i^t, s_i^t) = LSTMCell(x_i + C m_i, (h_i^{t−1}, s_i^{t−1}))    state 0 for a new agent
//! μ_i = W_μ h_i^t + b_μ,  log σ (d) learned, state-independent
//! ℓ_i = w_g · h_i^t + b_g  (talk gate logit),  V_i = w_v · h_i^t + b_v
//! ```
//!
//! `K` (M, M) is symmetric: `K_ij = u_i u_j / (n_alive − 1)` for i ≠ j, 0 on the diagonal (and
//! all 0 with fewer than two agents alive). `C` (H, H) has no bias and starts at zero
//! (`--comm_init zeros`), so a silent agent receives exactly nothing. Parameter names: `encoder.*`,
//! `comm.weight`, `lstm.*`, `mean.*`, `log_std`, `gate.*`, `value.*`. Batch layout as in `nn`:
//! one slot per column. This module holds the forward step and its backward pieces; the loss
//! over a sequence is in [`super::losses`].

use nalgebra::DMatrix;
use rand::Rng;

use super::Result;
use crate::nn::linear::Linear;
use crate::nn::lstm::{Lstm, LstmCache};
use crate::nn::matmul::{gemm, gemm_nt, gemm_tn};
use crate::nn::params::{ParamId, ParamStore};
use crate::nn::scalar::{ensure_shape, Scalar};

/// The shared network's layers (ids into one [`ParamStore`]).
#[derive(Clone, Debug)]
pub struct Net {
    /// observation size per agent
    pub obs: usize,
    /// action size per agent d
    pub act: usize,
    /// hidden width H
    pub hidden: usize,
    /// encoder `Linear(obs, H)`
    pub encoder: Linear,
    /// communication matrix C, (H, H), no bias, zero at init
    pub comm: ParamId,
    /// `LSTMCell(H, H)`
    pub lstm: Lstm,
    /// Gaussian mean head `Linear(H, d)`
    pub mean: Linear,
    /// log σ, (d, 1), state-independent, built at 0 (the trainer sets `log_std_init`)
    pub log_std: ParamId,
    /// talk/silent gate head `Linear(H, 1)` (a Bernoulli logit)
    pub gate: Linear,
    /// value head `Linear(H, 1)`
    pub value: Linear,
}

/// Builds the network with PyTorch's default inits (C = 0, log σ = 0).
pub fn build<T: Scalar, R: Rng>(
    obs: usize,
    act: usize,
    hidden: usize,
    rng: &mut R,
) -> Result<(Net, ParamStore<T>)> {
    let mut s = ParamStore::new();
    let encoder = Linear::new(&mut s, "encoder", obs, hidden, rng)?;
    let comm = s.add("comm.weight", DMatrix::zeros(hidden, hidden))?;
    let lstm = Lstm::new(&mut s, "lstm", hidden, hidden, rng)?;
    let mean = Linear::new(&mut s, "mean", hidden, act, rng)?;
    let log_std = s.add("log_std", DMatrix::zeros(act, 1))?;
    let gate = Linear::new(&mut s, "gate", hidden, 1, rng)?;
    let value = Linear::new(&mut s, "value", hidden, 1, rng)?;
    Ok((
        Net {
            obs,
            act,
            hidden,
            encoder,
            comm,
            lstm,
            mean,
            log_std,
            gate,
            value,
        },
        s,
    ))
}

/// What the M slots see at one env step.
#[derive(Clone, Copy, Debug)]
pub struct StepInput<'a, T: Scalar> {
    /// observations, (obs, M); zero columns for absent slots
    pub obs: &'a DMatrix<T>,
    /// slot alive now, (M)
    pub alive: &'a [bool],
    /// slot alive at t − 1 and now: it carries its state (a new agent starts from 0), (M)
    pub cont: &'a [bool],
    /// gate sampled at t − 1 (0 or 1), (M); ignored where `cont` is false (gate 0)
    pub gate_in: &'a [T],
}

/// One step's forward values, kept for the backward pass.
#[derive(Clone, Debug, Default)]
pub struct StepCache<T: Scalar> {
    /// observations, (obs, M)
    pub obs: DMatrix<T>,
    /// slot carries its state, (M)
    pub cont: Vec<bool>,
    /// the comm kernel K, (M, M), symmetric
    pub k: DMatrix<T>,
    /// incoming messages before C, `H^{t−1} K`, (H, M)
    pub msg: DMatrix<T>,
    /// LSTM input `x + C m`, (H, M)
    pub input: DMatrix<T>,
    /// the LSTM's one-step cache (h^{t−1}, s^{t−1} masked; h^t, s^t)
    pub lstm: LstmCache<T>,
    /// Gaussian means, (d, M)
    pub mean: DMatrix<T>,
    /// gate logits, (1, M)
    pub logit: DMatrix<T>,
    /// values, (1, M)
    pub value: DMatrix<T>,
    /// ordered talking pairs (i ≠ j, both gates open, both alive): k(k − 1)
    pub links: usize,
}

impl<T: Scalar> StepCache<T> {
    /// The new hidden state h^t, (H, M).
    pub fn h(&self) -> &DMatrix<T> {
        &self.lstm.hs[1]
    }
    /// The new cell state s^t, (H, M).
    pub fn c(&self) -> &DMatrix<T> {
        &self.lstm.cs[1]
    }
}

fn mask_cols<T: Scalar>(m: &mut DMatrix<T>, keep: &[bool]) {
    for (j, &k) in keep.iter().enumerate() {
        if !k {
            m.column_mut(j).fill(T::zero());
        }
    }
}

impl Net {
    /// One env step of every slot from the previous states `h`, `c` (H, M); fills `cache`.
    pub fn step<T: Scalar>(
        &self,
        store: &ParamStore<T>,
        h: &DMatrix<T>,
        c: &DMatrix<T>,
        inp: &StepInput<'_, T>,
        cache: &mut StepCache<T>,
    ) -> Result<()> {
        let m = inp.alive.len();
        let hd = self.hidden;
        // states carried only by agents alive at t − 1 and t
        let (mut h0, mut c0) = (h.clone(), c.clone());
        mask_cols(&mut h0, inp.cont);
        mask_cols(&mut c0, inp.cont);
        // gated comm kernel over the alive set
        let u: Vec<T> = (0..m)
            .map(|j| {
                if inp.cont[j] && inp.alive[j] {
                    inp.gate_in[j]
                } else {
                    T::zero()
                }
            })
            .collect();
        let n_alive = inp.alive.iter().filter(|&&a| a).count();
        ensure_shape(&mut cache.k, m, m);
        cache.k.fill(T::zero());
        cache.links = 0;
        if n_alive > 1 {
            let inv = T::one() / T::of_f64((n_alive - 1) as f64);
            for i in 0..m {
                for j in 0..m {
                    if i != j {
                        cache.k[(i, j)] = u[i] * u[j] * inv;
                        if u[i] * u[j] > T::zero() {
                            cache.links += 1;
                        }
                    }
                }
            }
        }
        ensure_shape(&mut cache.msg, hd, m);
        gemm(&mut cache.msg, T::one(), &h0, &cache.k, T::zero());
        // LSTM input: encoder plus the received message
        self.encoder
            .forward_into(store, inp.obs, &mut cache.input)?;
        gemm(
            &mut cache.input,
            T::one(),
            store.value(self.comm),
            &cache.msg,
            T::one(),
        );
        let xs = [cache.input.clone()];
        self.lstm.forward(store, &xs, &h0, &c0, &mut cache.lstm)?;
        // heads
        let hn = &cache.lstm.hs[1];
        self.mean.forward_into(store, hn, &mut cache.mean)?;
        self.gate.forward_into(store, hn, &mut cache.logit)?;
        self.value.forward_into(store, hn, &mut cache.value)?;
        ensure_shape(&mut cache.obs, inp.obs.nrows(), m);
        cache.obs.copy_from(inp.obs);
        cache.cont = inp.cont.to_vec();
        Ok(())
    }

    /// Backward of the three heads: accumulates their parameter gradients and returns the
    /// gradient w.r.t. h^t, (H, M). `dmean` (d, M), `dlogit` and `dvalue` (1, M).
    pub fn heads_backward<T: Scalar>(
        &self,
        store: &mut ParamStore<T>,
        cache: &StepCache<T>,
        dmean: &DMatrix<T>,
        dlogit: &DMatrix<T>,
        dvalue: &DMatrix<T>,
    ) -> Result<DMatrix<T>> {
        let h = cache.h();
        let mut dh = DMatrix::zeros(self.hidden, h.ncols());
        let mut part = DMatrix::zeros(0, 0);
        for (layer, dy) in [
            (&self.mean, dmean),
            (&self.gate, dlogit),
            (&self.value, dvalue),
        ] {
            layer.backward_into(store, h, dy, Some(&mut part))?;
            dh += &part;
        }
        Ok(dh)
    }

    /// Backward of one step from the gradients w.r.t. h^t and s^t (H, M): accumulates the
    /// LSTM, encoder and C gradients and returns those w.r.t. the previous states
    /// (h^{t−1}, s^{t−1}), zero for slots that did not carry their state.
    pub fn step_backward<T: Scalar>(
        &self,
        store: &mut ParamStore<T>,
        cache: &mut StepCache<T>,
        dh: &DMatrix<T>,
        dc: &DMatrix<T>,
    ) -> Result<(DMatrix<T>, DMatrix<T>)> {
        self.lstm
            .backward(store, &mut cache.lstm, std::slice::from_ref(dh), Some(dc))?;
        let dinput = &cache.lstm.grad_xs[0];
        // encoder
        self.encoder
            .backward_into(store, &cache.obs, dinput, None)?;
        // C and the messages: dC += d_in mᵀ, dm = Cᵀ d_in, dH^{t−1} += dm K (K symmetric)
        gemm_nt(
            store.grad_mut(self.comm),
            T::one(),
            dinput,
            &cache.msg,
            T::one(),
        );
        let mut dmsg = DMatrix::zeros(self.hidden, dinput.ncols());
        gemm_tn(
            &mut dmsg,
            T::one(),
            store.value(self.comm),
            dinput,
            T::zero(),
        );
        let mut dh_prev = cache.lstm.grad_h0.clone();
        gemm(&mut dh_prev, T::one(), &dmsg, &cache.k, T::one());
        let mut dc_prev = cache.lstm.grad_c0.clone();
        mask_cols(&mut dh_prev, &cache.cont);
        mask_cols(&mut dc_prev, &cache.cont);
        Ok((dh_prev, dc_prev))
    }
}

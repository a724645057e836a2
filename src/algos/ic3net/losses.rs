//! The IC3Net loss of one episode as a pure function of its recorded steps, with the
//! hand-written backward pass through the heads, the LSTM and the communication over time
//! (truncated every `detach_gap` steps).
//!
//! For every step t and every slot i alive at t (A = G − V, held constant):
//!
//! ```text
//! log π_ti = log N(a_ti; μ_ti, σ²) + log Bern(g_ti; sigmoid(ℓ_ti))
//! L = scale · Σ_t Σ_{i alive} [ −A_ti log π_ti + value_coef (V_ti − G_ti)² − entropy_coef H(N(σ)) ]
//! ```
//!
//! `scale` is 1 / (env steps in the update's batch): the reference sums gradients over the batch
//! and divides them by the step count. Returns G are computed by the caller (they include the
//! truncation bootstrap) and are constants here, as are the sampled actions and gates.

use nalgebra::DMatrix;

use super::networks::{Net, StepCache, StepInput};
use super::Result;
use crate::nn::activation::sigmoid;
use crate::nn::dist::{
    bernoulli_log_prob, bernoulli_log_prob_grad, gaussian_entropy, gaussian_log_prob,
    gaussian_log_prob_backward,
};
use crate::nn::params::ParamStore;
use crate::nn::scalar::Scalar;

/// One recorded env step of an episode, M slots.
#[derive(Clone, Debug)]
pub struct SeqStep<T: Scalar> {
    /// observations, (obs, M); zero columns for absent slots
    pub obs: DMatrix<T>,
    /// slot alive (acted) at t, (M)
    pub alive: Vec<bool>,
    /// slot alive at t − 1 and t (carries its state), (M)
    pub cont: Vec<bool>,
    /// gate acting at t (sampled at t − 1; 0 where `cont` is false), (M)
    pub gate_in: Vec<T>,
    /// the action taken, (d, M); zero for absent slots
    pub action: DMatrix<T>,
    /// the gate sampled at t (acts at t + 1), 0 or 1, (M)
    pub gate: Vec<T>,
    /// Monte-Carlo return G_t of each slot (0 for absent ones), (M)
    pub ret: Vec<T>,
}

impl<T: Scalar> SeqStep<T> {
    /// The network input of this step.
    pub fn input(&self) -> StepInput<'_, T> {
        StepInput {
            obs: &self.obs,
            alive: &self.alive,
            cont: &self.cont,
            gate_in: &self.gate_in,
        }
    }
}

/// Coefficients of [`sequence_loss`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LossCoefs {
    /// weight of Σ (V − G)²
    pub value_coef: f64,
    /// weight of the Gaussian entropy bonus
    pub entropy_coef: f64,
    /// no gradient flows from step t into step t − 1 when t is a multiple of this
    pub detach_gap: usize,
    /// factor on the whole loss (1 / env steps of the batch)
    pub scale: f64,
}

/// Sums over the alive agent-steps of one episode (unscaled), and the scaled total loss.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SeqStats {
    /// the loss L (scaled)
    pub total: f64,
    /// Σ −A log π
    pub policy_sum: f64,
    /// Σ (V − G)²
    pub value_sq_sum: f64,
    /// Σ Gaussian entropy H(N(σ)), nats
    pub entropy_sum: f64,
    /// Σ V
    pub value_sum: f64,
    /// Σ sigmoid(ℓ), the talk probability
    pub talk_sum: f64,
    /// alive agent-steps
    pub agent_steps: usize,
    /// Σ over steps of ordered talking pairs
    pub links_sum: f64,
    /// env steps
    pub steps: usize,
}

// the forward pass over the episode from zero states: one cache per step
fn forward<T: Scalar>(
    net: &Net,
    store: &ParamStore<T>,
    seq: &[SeqStep<T>],
) -> Result<Vec<StepCache<T>>> {
    let m = seq.first().map_or(0, |s| s.alive.len());
    let mut caches: Vec<StepCache<T>> = Vec::with_capacity(seq.len());
    let (mut h, mut c) = (DMatrix::zeros(net.hidden, m), DMatrix::zeros(net.hidden, m));
    for s in seq {
        let mut cache = StepCache::default();
        net.step(store, &h, &c, &s.input(), &mut cache)?;
        h.copy_from(cache.h());
        c.copy_from(cache.c());
        caches.push(cache);
    }
    Ok(caches)
}

/// The advantages `A = G − V` of every step and slot under the current parameters, (T)(M);
/// 0 for absent slots.
pub fn advantages<T: Scalar>(
    net: &Net,
    store: &ParamStore<T>,
    seq: &[SeqStep<T>],
) -> Result<Vec<Vec<f64>>> {
    let caches = forward(net, store, seq)?;
    Ok(seq
        .iter()
        .zip(&caches)
        .map(|(s, c)| {
            (0..s.alive.len())
                .map(|i| {
                    if s.alive[i] {
                        s.ret[i].as_f64() - c.value[(0, i)].as_f64()
                    } else {
                        0.0
                    }
                })
                .collect()
        })
        .collect())
}

/// Forward (and, if `backward`, the backward pass accumulating into `store`'s gradients) of
/// the loss of one episode `seq` from zero initial states. Returns the sums.
///
/// The advantages are constants: `fixed_adv` ((T)(M), from [`advantages`]) if given, else
/// `G − V` of this forward pass. The gradient is the same either way at the parameters that
/// produced `fixed_adv`; fixing them makes the loss value the one whose finite differences
/// equal that gradient.
pub fn sequence_loss<T: Scalar>(
    net: &Net,
    store: &mut ParamStore<T>,
    seq: &[SeqStep<T>],
    coefs: &LossCoefs,
    fixed_adv: Option<&[Vec<f64>]>,
    backward: bool,
) -> Result<SeqStats> {
    let (hd, d) = (net.hidden, net.act);
    let m = seq.first().map_or(0, |s| s.alive.len());
    let mut st = SeqStats {
        steps: seq.len(),
        ..Default::default()
    };
    // --- forward ---
    let mut caches = forward(net, store, seq)?;
    let log_std = store.value(net.log_std).clone();
    let ls = DMatrix::from_fn(d, m, |r, _| log_std[(r, 0)]);
    let mut ent = DMatrix::zeros(1, m);
    gaussian_entropy(&ls, &mut ent);
    let ent0 = ent[(0, 0)].as_f64();
    let (vc, ec, scale) = (coefs.value_coef, coefs.entropy_coef, coefs.scale);
    // per step: advantages (constant), log-probs
    let mut advs: Vec<Vec<f64>> = Vec::with_capacity(seq.len());
    let mut lp = DMatrix::zeros(1, m);
    for (t, (s, cache)) in seq.iter().zip(&caches).enumerate() {
        gaussian_log_prob(&cache.mean, &ls, &s.action, &mut lp)?;
        let mut a_t = vec![0.0; m];
        for i in (0..m).filter(|&i| s.alive[i]) {
            let v = cache.value[(0, i)].as_f64();
            let g = s.ret[i].as_f64();
            let logit = cache.logit[(0, i)];
            let lpi = lp[(0, i)].as_f64() + bernoulli_log_prob(logit, s.gate[i]).as_f64();
            a_t[i] = fixed_adv.map_or(g - v, |a| a[t][i]);
            st.policy_sum += -a_t[i] * lpi;
            st.value_sq_sum += (v - g) * (v - g);
            st.entropy_sum += ent0;
            st.value_sum += v;
            st.talk_sum += sigmoid(logit).as_f64();
            st.agent_steps += 1;
        }
        st.links_sum += cache.links as f64;
        advs.push(a_t);
    }
    st.total = scale * (st.policy_sum + vc * st.value_sq_sum - ec * st.entropy_sum);
    if !backward {
        return Ok(st);
    }
    // --- backward --- through time, newest step first
    let (mut dh_next, mut dc_next) = (DMatrix::zeros(hd, m), DMatrix::zeros(hd, m));
    let mut dout = DMatrix::zeros(1, m);
    let (mut dmean, mut dls, mut dx) = (
        DMatrix::zeros(d, m),
        DMatrix::zeros(d, m),
        DMatrix::zeros(d, m),
    );
    let mut dlog_std = DMatrix::<T>::zeros(d, 1);
    for t in (0..seq.len()).rev() {
        let (s, cache) = (&seq[t], &mut caches[t]);
        let mut dlogit = DMatrix::zeros(1, m);
        let mut dvalue = DMatrix::zeros(1, m);
        for i in 0..m {
            if s.alive[i] {
                let a = advs[t][i];
                dout[(0, i)] = T::of_f64(-scale * a);
                let gl = bernoulli_log_prob_grad(cache.logit[(0, i)], s.gate[i]).as_f64();
                dlogit[(0, i)] = T::of_f64(-scale * a * gl);
                let v = cache.value[(0, i)].as_f64();
                dvalue[(0, i)] = T::of_f64(scale * vc * 2.0 * (v - s.ret[i].as_f64()));
                for r in 0..d {
                    dlog_std[(r, 0)] -= T::of_f64(scale * ec);
                }
            } else {
                dout[(0, i)] = T::zero();
            }
        }
        gaussian_log_prob_backward(
            &cache.mean,
            &ls,
            &s.action,
            &dout,
            &mut dmean,
            &mut dls,
            &mut dx,
        )?;
        for i in 0..m {
            for r in 0..d {
                dlog_std[(r, 0)] += dls[(r, i)];
            }
        }
        let mut dh = net.heads_backward(store, cache, &dmean, &dlogit, &dvalue)?;
        dh += &dh_next;
        let (dhp, dcp) = net.step_backward(store, cache, &dh, &dc_next)?;
        if t % coefs.detach_gap == 0 {
            // truncated BPTT: the state entering step t is detached
            dh_next.fill(T::zero());
            dc_next.fill(T::zero());
        } else {
            dh_next = dhp;
            dc_next = dcp;
        }
    }
    *store.grad_mut(net.log_std) += &dlog_std;
    Ok(st)
}

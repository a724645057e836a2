//! The SMAL losses as pure functions of a [`Batch`]: critic, actor (π and f through the
//! messages) and graph (φ and ψ through v → m̄ → π, plus λ J2), for both learners.
//!
//! Stop-gradients are made explicit: every term reads the parameters it trains from `live` and
//! everything it must not train from `frozen` (a copy of the same values; the backward passes
//! through frozen networks write their parameter gradients into `frozen`, which the caller
//! throws away). So the returned total is exactly the function whose gradient w.r.t. `live` is
//! accumulated, which is what the finite-difference test checks.

use nalgebra::DMatrix;

use super::config::{GraphKind, Learner};
use super::networks::{messages, messages_backward, rows_of, shared_rewards, vstack};
use super::networks::{Arch, Layout, PolicyHead, Stores};
use super::Result;
use crate::nn::mlp::MlpCache;
use crate::nn::params::ParamStore;
use crate::nn::scalar::Scalar;

/// One minibatch: K env steps, B agent columns (see [`Layout`]).
#[derive(Clone, Debug, Default)]
pub struct Batch<T: Scalar> {
    /// where each step's agents are
    pub layout: Layout,
    /// observations (obs, B)
    pub obs: DMatrix<T>,
    /// latent roles h as acted (h, B)
    pub h: DMatrix<T>,
    /// messages m as acted (m, B)
    pub m: DMatrix<T>,
    /// received messages m̄ as acted (m, B)
    pub mbar: DMatrix<T>,
    /// pre-tanh actions u (act, B); the env got tanh(u)
    pub u: DMatrix<T>,
    /// raw rewards (1, B)
    pub r: DMatrix<T>,
    /// 1 where the agent terminated (1, B)
    pub done: DMatrix<T>,
    /// next observations (obs, B)
    pub next_obs: DMatrix<T>,
    /// next h (h, B)
    pub next_h: DMatrix<T>,
    /// next received messages (m, B)
    pub next_mbar: DMatrix<T>,
    /// the graph the agents acted with, per step (n, n)
    pub v: Vec<DMatrix<T>>,
    /// the current graph's deterministic edges for R̂ (stop-gradient), per step
    pub v_share: Vec<DMatrix<T>>,
    /// the h the acted graph was inferred from (h, B)
    pub h_src: DMatrix<T>,
    /// the previous graph ψ read at that inference, per step
    pub g_src: Vec<DMatrix<T>>,
    /// whether column c has a stored previous step (for truncated BPTT through f)
    pub has_prev: Vec<bool>,
    /// f's input at the previous step `[h; m; o; a]` (f_in, B), zero where none
    pub prev_in: DMatrix<T>,
    /// policy noise for the target action (act, B) (ac)
    pub eps_next: DMatrix<T>,
    /// policy noise for the actor's action (act, B) (ac)
    pub eps_act: DMatrix<T>,
    /// policy noise for the graph term's action (act, B) (ac)
    pub eps_graph: DMatrix<T>,
    /// gate noise u ∈ (0,1), one per ordered pair (see [`Layout::pairs`])
    pub gate_noise: Vec<T>,
    /// log π of u when acting (1, B) (pg)
    pub logp_old: DMatrix<T>,
    /// advantage on R̂ (1, B) (pg)
    pub adv: DMatrix<T>,
    /// return target on R̂ (1, B) (pg)
    pub ret_s: DMatrix<T>,
    /// return target on raw R (1, B) (pg)
    pub ret_r: DMatrix<T>,
    /// the raw team advantage of the column's step (1, B) (pg)
    pub adv_team: DMatrix<T>,
    /// the critic's values when the rollout ended, rows (R̂, raw R) (2, B), for value clipping
    /// (pg; empty without it)
    pub v_old: DMatrix<T>,
    /// the entropy bonus's weight in this update where it differs from `pg.entropy_coef`
    /// (`pg.anneal_entropy`); `None`: the config's (pg)
    pub entropy_coef: Option<f64>,
    /// whether the graph term is part of this loss
    pub train_graph: bool,
    /// the (columns, steps) the loss's means divide by; `None`: this batch's own. A shard of a
    /// larger batch (see [`Batch::shards`]) divides by the whole batch's, so the shards'
    /// gradients and loss values add up to the whole batch's.
    pub denom: Option<(usize, usize)>,
}

impl<T: Scalar> Batch<T> {
    /// The (columns, steps) the means divide by.
    pub fn denoms(&self) -> (usize, usize) {
        self.denom
            .unwrap_or((self.layout.cols(), self.layout.steps()))
    }

    /// Splits the batch into `n` shards of consecutive steps (as equal as the step count
    /// allows; fewer when there are fewer steps), each dividing by this batch's sizes: the
    /// sum of the shards' losses and gradients is this batch's.
    pub fn shards(&self, n: usize) -> Vec<Batch<T>> {
        let steps = self.layout.steps();
        let n = n.clamp(1, steps.max(1));
        if n == 1 {
            return vec![self.clone()];
        }
        let denom = Some(self.denoms());
        (0..n)
            .map(|i| {
                let mut s = self.steps(i * steps / n, (i + 1) * steps / n);
                s.denom = denom;
                s
            })
            .collect()
    }

    /// Steps `k0..k1` of the batch as a batch of their own (own layout, columns rebased).
    pub fn steps(&self, k0: usize, k1: usize) -> Batch<T> {
        let l = &self.layout;
        let cols = l.cols();
        let c0 = l.off.get(k0).copied().unwrap_or(cols);
        let c1 = l.off.get(k1).copied().unwrap_or(cols);
        let cut = |m: &DMatrix<T>| {
            if m.ncols() == cols && cols > 0 {
                m.columns(c0, c1 - c0).into_owned()
            } else {
                m.clone()
            }
        };
        let per_step = |v: &Vec<DMatrix<T>>| {
            if v.len() == l.steps() {
                v[k0..k1].to_vec()
            } else {
                v.clone()
            }
        };
        let pairs = |k: usize| {
            l.n[..k]
                .iter()
                .map(|&n| n * n.saturating_sub(1))
                .sum::<usize>()
        };
        let gate_noise = if self.gate_noise.len() == pairs(l.steps()) {
            self.gate_noise[pairs(k0)..pairs(k1)].to_vec()
        } else {
            self.gate_noise.clone()
        };
        Batch {
            layout: Layout::from_counts(&l.n[k0..k1]),
            obs: cut(&self.obs),
            h: cut(&self.h),
            m: cut(&self.m),
            mbar: cut(&self.mbar),
            u: cut(&self.u),
            r: cut(&self.r),
            done: cut(&self.done),
            next_obs: cut(&self.next_obs),
            next_h: cut(&self.next_h),
            next_mbar: cut(&self.next_mbar),
            v: per_step(&self.v),
            v_share: per_step(&self.v_share),
            h_src: cut(&self.h_src),
            g_src: per_step(&self.g_src),
            has_prev: if self.has_prev.len() == cols {
                self.has_prev[c0..c1].to_vec()
            } else {
                self.has_prev.clone()
            },
            prev_in: cut(&self.prev_in),
            eps_next: cut(&self.eps_next),
            eps_act: cut(&self.eps_act),
            eps_graph: cut(&self.eps_graph),
            gate_noise,
            logp_old: cut(&self.logp_old),
            adv: cut(&self.adv),
            ret_s: cut(&self.ret_s),
            ret_r: cut(&self.ret_r),
            adv_team: cut(&self.adv_team),
            v_old: cut(&self.v_old),
            entropy_coef: self.entropy_coef,
            train_graph: self.train_graph,
            denom: self.denom,
        }
    }

    /// The steps `ks` (any order) as a batch of their own: own layout, columns gathered,
    /// divided by its own sizes (a minibatch).
    pub fn select(&self, ks: &[usize]) -> Batch<T> {
        let l = &self.layout;
        let cols = l.cols();
        let idx: Vec<usize> = ks
            .iter()
            .flat_map(|&k| l.off[k]..l.off[k] + l.n[k])
            .collect();
        // whole columns at a time (a column is contiguous in nalgebra's column-major storage)
        let gather = |m: &DMatrix<T>| {
            if m.ncols() == cols && cols > 0 {
                let rows = m.nrows();
                let src = m.as_slice();
                let mut data = Vec::with_capacity(rows * idx.len());
                for &c in &idx {
                    data.extend_from_slice(&src[c * rows..(c + 1) * rows]);
                }
                DMatrix::from_vec(rows, idx.len(), data)
            } else {
                m.clone()
            }
        };
        let per_step = |v: &Vec<DMatrix<T>>| {
            if v.len() == l.steps() {
                ks.iter().map(|&k| v[k].clone()).collect()
            } else {
                v.clone()
            }
        };
        let mut pair_off = Vec::with_capacity(l.steps() + 1);
        pair_off.push(0);
        for &n in &l.n {
            pair_off.push(pair_off.last().copied().unwrap_or(0) + n * n.saturating_sub(1));
        }
        let gate_noise = if self.gate_noise.len() == pair_off[l.steps()] {
            ks.iter()
                .flat_map(|&k| {
                    self.gate_noise[pair_off[k]..pair_off[k + 1]]
                        .iter()
                        .copied()
                })
                .collect()
        } else {
            self.gate_noise.clone()
        };
        Batch {
            layout: Layout::from_counts(&ks.iter().map(|&k| l.n[k]).collect::<Vec<_>>()),
            obs: gather(&self.obs),
            h: gather(&self.h),
            m: gather(&self.m),
            mbar: gather(&self.mbar),
            u: gather(&self.u),
            r: gather(&self.r),
            done: gather(&self.done),
            next_obs: gather(&self.next_obs),
            next_h: gather(&self.next_h),
            next_mbar: gather(&self.next_mbar),
            v: per_step(&self.v),
            v_share: per_step(&self.v_share),
            h_src: gather(&self.h_src),
            g_src: per_step(&self.g_src),
            has_prev: if self.has_prev.len() == cols {
                idx.iter().map(|&c| self.has_prev[c]).collect()
            } else {
                self.has_prev.clone()
            },
            prev_in: gather(&self.prev_in),
            eps_next: gather(&self.eps_next),
            eps_act: gather(&self.eps_act),
            eps_graph: gather(&self.eps_graph),
            gate_noise,
            logp_old: gather(&self.logp_old),
            adv: gather(&self.adv),
            ret_s: gather(&self.ret_s),
            ret_r: gather(&self.ret_r),
            adv_team: gather(&self.adv_team),
            v_old: gather(&self.v_old),
            entropy_coef: self.entropy_coef,
            train_graph: self.train_graph,
            denom: None,
        }
    }
}

/// The layer caches of one loss evaluation, one per network pass; a trainer keeps them between
/// updates so a steady run reuses their buffers instead of allocating and zeroing new ones.
#[derive(Clone, Debug, Default)]
pub struct LossCaches<T: Scalar> {
    f: MlpCache<T>,
    pi: MlpCache<T>,
    // the (first, second) critic wherever a critic runs (the second only with twin critics)
    critic: [MlpCache<T>; 2],
    critic_actor: [MlpCache<T>; 2],
    next_pi: MlpCache<T>,
    target: [MlpCache<T>; 2],
    graph_pi: MlpCache<T>,
    graph_critic: [MlpCache<T>; 2],
    alpha_pi: MlpCache<T>,
}

/// Scalars of one loss evaluation.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LossStats {
    /// total J = critic + actor + graph terms
    pub total: f64,
    /// critic (Q or V) regression loss
    pub critic: f64,
    /// actor loss (J1 on R̂)
    pub actor: f64,
    /// graph loss (−team value (ac) or score surrogate (pg), plus λ J2); 0 if not trained
    pub graph: f64,
    /// J2 per step (expected non-zero edges / N(N−1)), when the graph term ran
    pub j2: f64,
    /// mean Gaussian entropy of π
    pub entropy: f64,
    /// mean Q (or V) on R̂ (with twin critics the smaller of the two, per transition)
    pub value: f64,
    /// the temperature loss `−α · mean(log π + target_entropy)` (ac with `autotune`; else 0)
    pub alpha_loss: f64,
    /// the entropy weight α the update's losses used (ac; 0 for pg, which has none); set by
    /// the trainer, never by a shard (so [`LossStats::add`] leaves it alone)
    pub alpha: f64,
    /// L2 norm of the gradient of φ and ψ before clipping, when the graph term ran (else 0);
    /// set by the trainer on the summed gradient, never by a shard (so [`LossStats::add`]
    /// leaves it alone)
    pub graph_grad_norm: f64,
}

impl LossStats {
    /// Adds a shard's scalars (each shard divides by the whole batch's sizes, so sums are the
    /// whole batch's values).
    pub fn add(&mut self, o: &LossStats) {
        self.total += o.total;
        self.critic += o.critic;
        self.actor += o.actor;
        self.graph += o.graph;
        self.j2 += o.j2;
        self.entropy += o.entropy;
        self.value += o.value;
        self.alpha_loss += o.alpha_loss;
    }
}

fn row<T: Scalar>(m: &DMatrix<T>, r: usize) -> Vec<T> {
    m.row(r).iter().copied().collect()
}

/// h and m after truncated BPTT: f re-run on the stored previous step where there is one.
fn bptt_inputs<T: Scalar>(
    arch: &Arch,
    agent: &crate::nn::params::ParamStore<T>,
    b: &Batch<T>,
    cache: &mut MlpCache<T>,
) -> Result<(DMatrix<T>, DMatrix<T>, bool)> {
    let d = &arch.dims;
    let mut h = b.h.clone();
    let mut m = b.m.clone();
    if arch.cfg.bptt == 0 || !b.has_prev.iter().any(|&p| p) {
        return Ok((h, m, false));
    }
    let fo = arch.f.forward(agent, &b.prev_in, cache)?;
    for (c, &p) in b.has_prev.iter().enumerate() {
        if p {
            h.column_mut(c).copy_from(&fo.column(c).rows(0, d.h));
            m.column_mut(c).copy_from(&fo.column(c).rows(d.h, d.m));
        }
    }
    Ok((h, m, true))
}

/// Back into f from dL/dh and dL/dm of the BPTT outputs.
fn bptt_backward<T: Scalar>(
    arch: &Arch,
    agent: &mut crate::nn::params::ParamStore<T>,
    b: &Batch<T>,
    cache: &mut MlpCache<T>,
    dh: &DMatrix<T>,
    dm: &DMatrix<T>,
) -> Result<()> {
    let d = &arch.dims;
    let mut dfo = DMatrix::zeros(d.h + d.m, b.h.ncols());
    for (c, &p) in b.has_prev.iter().enumerate() {
        if p {
            dfo.column_mut(c).rows_mut(0, d.h).copy_from(&dh.column(c));
            dfo.column_mut(c)
                .rows_mut(d.h, d.m)
                .copy_from(&dm.column(c));
        }
    }
    arch.f.backward(agent, cache, &dfo)?;
    Ok(())
}

fn received<T: Scalar>(arch: &Arch, b: &Batch<T>, m: &DMatrix<T>, v: &[DMatrix<T>]) -> DMatrix<T> {
    if arch.cfg.share_messages {
        messages(arch.cfg.message_norm, arch.cfg.mode, &b.layout, m, v)
    } else {
        DMatrix::zeros(m.nrows(), m.ncols())
    }
}

/// The critic input `[o; h; m̄; a]` (ac) or `[o; h; m̄]` (pg).
pub fn critic_input<T: Scalar>(
    o: &DMatrix<T>,
    h: &DMatrix<T>,
    mbar: &DMatrix<T>,
    a: Option<&DMatrix<T>>,
) -> DMatrix<T> {
    match a {
        Some(a) => vstack(&[o, h, mbar, a]),
        None => vstack(&[o, h, mbar]),
    }
}

/// Q (2, cols) of the critic input `x` under the critic in `store`, or with twin critics
/// (`arch.critic2`) the element-wise minimum of the two (per head and column), with per entry
/// (column-major) whether the second critic gave it (ties: the first). The caches are the
/// (first, second) critic's.
fn q_min<T: Scalar>(
    arch: &Arch,
    store: &ParamStore<T>,
    x: &DMatrix<T>,
    caches: &mut [MlpCache<T>; 2],
) -> Result<(DMatrix<T>, Vec<bool>)> {
    let [c1, c2] = caches;
    let q1 = arch.critic.forward(store, x, c1)?.clone();
    let Some(critic2) = &arch.critic2 else {
        return Ok((q1, Vec::new()));
    };
    let q2 = critic2.forward(store, x, c2)?;
    let second: Vec<bool> = q1.iter().zip(q2.iter()).map(|(a, b)| b < a).collect();
    let q = q1.zip_map(q2, |a, b| if b < a { b } else { a });
    Ok((q, second))
}

/// Backward of [`q_min`]: dL/dx (critic_in, cols) of `L = Σ dq ⊙ q_min(x)`, dq (2, cols); each
/// entry's gradient goes to the critic that gave the minimum (parameter gradients into
/// `store`).
fn q_min_backward<T: Scalar>(
    arch: &Arch,
    store: &mut ParamStore<T>,
    caches: &mut [MlpCache<T>; 2],
    second: &[bool],
    dq: &DMatrix<T>,
) -> Result<DMatrix<T>> {
    let [c1, c2] = caches;
    let Some(critic2) = &arch.critic2 else {
        return Ok(arch.critic.backward(store, c1, dq)?.clone());
    };
    let rows = dq.nrows();
    let pick = |from_second: bool| {
        DMatrix::from_fn(rows, dq.ncols(), |r, c| {
            if second[c * rows + r] == from_second {
                dq[(r, c)]
            } else {
                T::zero()
            }
        })
    };
    let mut dx = arch.critic.backward(store, c1, &pick(false))?.clone();
    dx += critic2.backward(store, c2, &pick(true))?;
    Ok(dx)
}

/// The graph term of either learner: re-infers the edges v with the stored gate noise (live
/// φ, ψ), evaluates the frozen policy at the messages received over v, and backpropagates
/// through the messages into φ and ψ, with the sparsity penalty (λ/K) Σ_k J2_k.
///
/// `objective(out, j2_term, frozen critic store, its critics' caches)` turns the frozen policy's output
/// (head, cols) into the learner's graph loss, `j2_term` = (λ/K) Σ J2 included, and its
/// gradient w.r.t. that output. Does nothing unless the batch trains a learned graph.
fn graph_term<T: Scalar>(
    arch: &Arch,
    live: &mut Stores<T>,
    frozen: &mut Stores<T>,
    b: &Batch<T>,
    caches: &mut LossCaches<T>,
    st: &mut LossStats,
    objective: impl FnOnce(
        &DMatrix<T>,
        T,
        &mut ParamStore<T>,
        &mut [MlpCache<T>; 2],
    ) -> Result<(T, DMatrix<T>)>,
) -> Result<()> {
    let (d, cfg) = (&arch.dims, &arch.cfg);
    if !(b.train_graph && cfg.graph == GraphKind::Learned) {
        return Ok(());
    }
    let k = b.denoms().1;
    let inv_k = T::one() / T::of_f64(k as f64);
    let lam = T::of_f64(cfg.lambda);
    let mut ef = arch.infer_edges(
        &live.graph,
        &b.layout,
        &b.h_src,
        &b.g_src,
        Some(&b.gate_noise),
    )?;
    let j2 = arch.j2(&b.layout, &ef);
    let mbar_g = received(arch, b, &b.m, &ef.v);
    let xg = arch.pi_input(&b.layout, &b.obs, &b.h, &mbar_g);
    let c_pg = &mut caches.graph_pi;
    let outg = arch.pi.forward(&frozen.agent, &xg, c_pg)?.clone();
    let (lg, dout) = objective(
        &outg,
        lam * j2 * inv_k,
        &mut frozen.critic,
        &mut caches.graph_critic,
    )?;
    let dxg = arch.pi.backward(&mut frozen.agent, c_pg, &dout)?;
    let dmbar = rows_of(dxg, d.obs + d.h, d.m);
    let dv = if cfg.share_messages {
        messages_backward(
            cfg.message_norm,
            cfg.mode,
            &b.layout,
            &b.m,
            &ef.v,
            &dmbar,
            None,
        )
    } else {
        b.layout.n.iter().map(|&n| DMatrix::zeros(n, n)).collect()
    };
    arch.infer_edges_backward(&mut live.graph, &b.layout, &mut ef, &dv, lam * inv_k)?;
    st.graph = lg.as_f64();
    st.j2 = j2.as_f64() / k as f64;
    Ok(())
}

/// The off-policy actor-critic loss; accumulates gradients into `live` (not zeroed here).
///
/// Q below is one critic, or with twin critics (`twin_q`) each critic Q1, Q2 where it is
/// trained and their element-wise minimum (per head and transition) wherever it is read; α is
/// exp(log α) of `frozen` (learned, `autotune`) or the config's fixed `alpha`:
/// - critic (each critic, losses summed): `½ mean[(Q̂ − y_s)² + (Q_raw − y_r)²]`,
///   `y_s = R̂ + γ(1−d)(min Q̂'(s', a') − α log π(a'))`, `y_r = R + γ(1−d) min Q_raw'(s', a')`,
///   a' ~ π_frozen, Q' the target critics, R̂ with `v_share`;
/// - actor: `mean[α log π(ã) − min Q̂_frozen(o, h, m̄, ã)]`, ã reparameterised from
///   π(o, h̃, m̄(m̃, v)) where (h̃, m̃) come from f on the stored previous step (BPTT);
/// - graph: `−(1/K) Σ min Q_raw_frozen(o, h, m̄, ã(v)) + (λ/K) Σ_k J2_k` with v re-inferred by
///   the live φ, ψ with gate noise, messages as stored, π frozen;
/// - temperature (`autotune`): `−exp(log α) · mean[log π_frozen(ǎ) + target_entropy]`, log α
///   from `live`, ǎ sampled (noise `eps_act`) from π at the stored (o, h, m̄).
pub fn ac_loss<T: Scalar>(
    arch: &Arch,
    live: &mut Stores<T>,
    frozen: &mut Stores<T>,
    b: &Batch<T>,
    caches: &mut LossCaches<T>,
) -> Result<LossStats> {
    let d = &arch.dims;
    let cfg = &arch.cfg;
    let cols = b.obs.ncols();
    let (n_cols, n_steps) = b.denoms();
    let inv_b = T::one() / T::of_f64(n_cols as f64);
    let (gamma, alpha) = (T::of_f64(cfg.gamma), arch.alpha(&frozen.alpha));
    let mut st = LossStats::default();

    // --- critic target (stop-gradient) ---
    let c_next = &mut caches.next_pi;
    let xn = arch.pi_input(&b.layout, &b.next_obs, &b.next_h, &b.next_mbar);
    let outn = arch.pi.forward(&frozen.agent, &xn, c_next)?.clone();
    let headn = PolicyHead::sample(&outn, &b.eps_next, false, cfg.log_std())?;
    let qn_in = critic_input(&b.next_obs, &b.next_h, &b.next_mbar, Some(&headn.dist.a));
    let (qn, _) = q_min(arch, &frozen.target, &qn_in, &mut caches.target)?;
    let rhat = shared_rewards(&b.layout, &b.r, &b.v_share, cfg.share_rewards);

    // --- critic (each critic on the same targets, losses summed) ---
    let a_stored = b.u.map(|x| x.tanh());
    let q_in = critic_input(&b.obs, &b.h, &b.mbar, Some(&a_stored));
    let half = T::of_f64(0.5);
    let mut lc = T::zero();
    let mut q_hat = DMatrix::zeros(1, cols);
    let nets = std::iter::once(&arch.critic).chain(arch.critic2.as_ref());
    for (i, (net, c_q)) in nets.zip(caches.critic.iter_mut()).enumerate() {
        let q = net.forward(&live.critic, &q_in, c_q)?.clone();
        let mut dq = DMatrix::zeros(2, cols);
        for c in 0..cols {
            let cont = gamma * (T::one() - b.done[(0, c)]);
            let ys = rhat[(0, c)] + cont * (qn[(0, c)] - alpha * headn.dist.logp[(0, c)]);
            let yr = b.r[(0, c)] + cont * qn[(1, c)];
            let (es, er) = (q[(0, c)] - ys, q[(1, c)] - yr);
            lc += half * (es * es + er * er) * inv_b;
            dq[(0, c)] = es * inv_b;
            dq[(1, c)] = er * inv_b;
            if i == 0 || q[(0, c)] < q_hat[(0, c)] {
                q_hat[(0, c)] = q[(0, c)];
            }
        }
        net.backward_params(&mut live.critic, c_q, None, &dq)?;
    }
    st.critic = lc.as_f64();
    st.value = row(&q_hat, 0).iter().map(|x| x.as_f64()).sum::<f64>() / n_cols as f64;

    // --- actor (π and f) ---
    let c_f = &mut caches.f;
    let (h_use, m_use, ran_f) = bptt_inputs(arch, &live.agent, b, c_f)?;
    let mbar_a = received(arch, b, &m_use, &b.v);
    let xa = arch.pi_input(&b.layout, &b.obs, &h_use, &mbar_a);
    let c_pi = &mut caches.pi;
    let outa = arch.pi.forward(&live.agent, &xa, c_pi)?.clone();
    let heada = PolicyHead::sample(&outa, &b.eps_act, false, cfg.log_std())?;
    let qa_in = critic_input(&b.obs, &b.h, &b.mbar, Some(&heada.dist.a));
    let c_qa = &mut caches.critic_actor;
    let (qa, qa_second) = q_min(arch, &frozen.critic, &qa_in, c_qa)?;
    let mut la = T::zero();
    for c in 0..cols {
        la += (alpha * heada.dist.logp[(0, c)] - qa[(0, c)]) * inv_b;
    }
    let mut dqa = DMatrix::zeros(2, cols);
    dqa.row_mut(0).fill(-inv_b);
    let dxq = q_min_backward(arch, &mut frozen.critic, c_qa, &qa_second, &dqa)?;
    let da = rows_of(&dxq, d.obs + d.h + d.m, d.act);
    let dlogp = DMatrix::from_element(1, cols, alpha * inv_b);
    let dout = heada.backward_rsample(Some(&da), Some(&dlogp))?;
    let dxa = arch.pi.backward(&mut live.agent, c_pi, &dout)?.clone();
    if ran_f {
        let (dh, dmbar) = arch.pi_input_grads(&dxa);
        let mut dm = DMatrix::zeros(d.m, cols);
        if cfg.share_messages {
            messages_backward(
                cfg.message_norm,
                cfg.mode,
                &b.layout,
                &m_use,
                &b.v,
                &dmbar,
                Some(&mut dm),
            );
        }
        bptt_backward(arch, &mut live.agent, b, c_f, &dh, &dm)?;
    }
    st.actor = la.as_f64();
    st.entropy = row(&heada.entropy(), 0)
        .iter()
        .map(|x| x.as_f64())
        .sum::<f64>()
        / n_cols as f64;

    // --- temperature (log α) ---
    // −exp(log α) · mean(log π(ǎ) + H̄), log π of the frozen π at the stored (o, h, m̄), so it
    // is a constant here (CleanRL samples it under no_grad); d/d log α is the loss itself
    if arch.learns_alpha() {
        let xs = arch.pi_input(&b.layout, &b.obs, &b.h, &b.mbar);
        let outs = arch.pi.forward(&frozen.agent, &xs, &mut caches.alpha_pi)?;
        let heads = PolicyHead::sample(outs, &b.eps_act, false, cfg.log_std())?;
        let target = T::of_f64(arch.target_entropy());
        let mut gap = T::zero();
        for c in 0..cols {
            gap += (heads.dist.logp[(0, c)] + target) * inv_b;
        }
        let id = live.alpha.ids().next().expect("log α is in the store");
        let l = -live.alpha.value(id)[(0, 0)].exp() * gap;
        live.alpha.grad_mut(id)[(0, 0)] += l;
        st.alpha_loss = l.as_f64();
    }

    // --- graph (φ and ψ) ---
    // −(1/K) Σ min Q_frozen(·, π_frozen(m̄(v))) through the frozen critics' action input
    graph_term(
        arch,
        live,
        frozen,
        b,
        caches,
        &mut st,
        |outg, j2_term, critic, c_qg| {
            let inv_k = T::one() / T::of_f64(n_steps as f64);
            let headg = PolicyHead::sample(outg, &b.eps_graph, false, cfg.log_std())?;
            let qg_in = critic_input(&b.obs, &b.h, &b.mbar, Some(&headg.dist.a));
            let (qg, second) = q_min(arch, critic, &qg_in, c_qg)?;
            let lg = -(row(&qg, 1).iter().fold(T::zero(), |s, &x| s + x)) * inv_k + j2_term;
            let mut dqg = DMatrix::zeros(2, cols);
            dqg.row_mut(1).fill(-inv_k);
            let dxq = q_min_backward(arch, critic, c_qg, &second, &dqg)?;
            let da = rows_of(&dxq, d.obs + d.h + d.m, d.act);
            Ok((lg, headg.backward_rsample(Some(&da), None)?))
        },
    )?;
    st.total = st.critic + st.actor + st.graph + st.alpha_loss;
    Ok(st)
}

/// The on-policy loss; accumulates gradients into `live`.
///
/// - critic: `½ vf_coef · mean[(V̂ − ret_s)² + (V_raw − ret_r)²]`;
/// - actor (eq 9 with a baseline): `−mean[log π(u | o, h̃, m̄) · A]` or, with `pg.clip` > 0, the
///   PPO surrogate `−mean[min(ρA, clip(ρ, 1±ε)A)]`, ρ = exp(log π − log π_old); minus
///   `entropy_coef · mean(entropy)`; (h̃, m̃) from f on the previous step (BPTT);
/// - graph: `−(1/K) Σ log π_frozen(u | m̄(v)) · A_team + (λ/K) Σ_k J2_k`, v re-inferred with the
///   stored gate noise.
pub fn pg_loss<T: Scalar>(
    arch: &Arch,
    live: &mut Stores<T>,
    frozen: &mut Stores<T>,
    b: &Batch<T>,
    caches: &mut LossCaches<T>,
) -> Result<LossStats> {
    let d = &arch.dims;
    let cfg = &arch.cfg;
    let cols = b.obs.ncols();
    let (n_cols, n_steps) = b.denoms();
    let inv_b = T::one() / T::of_f64(n_cols as f64);
    let mut st = LossStats::default();

    // --- critic ---
    let v_in = critic_input(&b.obs, &b.h, &b.mbar, None);
    let c_v = &mut caches.critic[0];
    let v = arch.critic.forward(&live.critic, &v_in, c_v)?.clone();
    let mut dv = DMatrix::zeros(2, cols);
    let half = T::of_f64(0.5);
    let mut lc = T::zero();
    let clip_v = cfg.pg.clip_value && cfg.pg.clip > 0.0 && b.v_old.ncols() == cols;
    let eps_v = T::of_f64(cfg.pg.clip);
    for c in 0..cols {
        let (es, er) = (v[(0, c)] - b.ret_s[(0, c)], v[(1, c)] - b.ret_r[(0, c)]);
        if clip_v {
            // CleanRL's clipped value loss: max of the plain and the clipped error, per head
            for (row, e, ret) in [(0, es, b.ret_s[(0, c)]), (1, er, b.ret_r[(0, c)])] {
                let old = b.v_old[(row, c)];
                let dvc = (v[(row, c)] - old).clamp(-eps_v, eps_v);
                let ec = old + dvc - ret;
                if e * e >= ec * ec {
                    lc += half * e * e * inv_b;
                    dv[(row, c)] = e * inv_b;
                } else {
                    lc += half * ec * ec * inv_b;
                    let inside = (v[(row, c)] - old).abs() < eps_v;
                    dv[(row, c)] = if inside { ec * inv_b } else { T::zero() };
                }
            }
            continue;
        }
        lc += half * (es * es + er * er) * inv_b;
        dv[(0, c)] = es * inv_b;
        dv[(1, c)] = er * inv_b;
    }
    // × 1 by default, which leaves every bit as it was
    let w = T::of_f64(cfg.pg.vf_coef);
    lc *= w;
    dv *= w;
    arch.critic
        .backward_params(&mut live.critic, c_v, None, &dv)?;
    st.critic = lc.as_f64();
    st.value = row(&v, 0).iter().map(|x| x.as_f64()).sum::<f64>() / n_cols as f64;

    // --- actor (π and f) ---
    let c_f = &mut caches.f;
    let (h_use, m_use, ran_f) = bptt_inputs(arch, &live.agent, b, c_f)?;
    let mbar_a = received(arch, b, &m_use, &b.v);
    let xa = arch.pi_input(&b.layout, &b.obs, &h_use, &mbar_a);
    let c_pi = &mut caches.pi;
    let outa = arch.pi.forward(&live.agent, &xa, c_pi)?.clone();
    let head = PolicyHead::score(&outa, &b.u, cfg.log_std())?;
    let ent = head.entropy();
    let clip = T::of_f64(cfg.pg.clip);
    let beta = T::of_f64(b.entropy_coef.unwrap_or(cfg.pg.entropy_coef));
    let mut la = T::zero();
    let mut dlogp = DMatrix::zeros(1, cols);
    for c in 0..cols {
        let a = b.adv[(0, c)];
        let lp = head.dist.logp[(0, c)];
        if cfg.pg.clip > 0.0 {
            let ratio = (lp - b.logp_old[(0, c)]).exp();
            let clipped = ratio.clamp(T::one() - clip, T::one() + clip);
            let (s1, s2) = (ratio * a, clipped * a);
            if s1 <= s2 {
                la -= s1 * inv_b;
                dlogp[(0, c)] = -a * ratio * inv_b;
            } else {
                la -= s2 * inv_b;
            }
        } else {
            la -= lp * a * inv_b;
            dlogp[(0, c)] = -a * inv_b;
        }
        la -= beta * ent[(0, c)] * inv_b;
    }
    let dent = DMatrix::from_element(1, cols, -beta * inv_b);
    let dout = head.backward_score(&dlogp, Some(&dent))?;
    let dxa = arch.pi.backward(&mut live.agent, c_pi, &dout)?.clone();
    if ran_f {
        let (dh, dmbar) = arch.pi_input_grads(&dxa);
        let mut dm = DMatrix::zeros(d.m, cols);
        if cfg.share_messages {
            messages_backward(
                cfg.message_norm,
                cfg.mode,
                &b.layout,
                &m_use,
                &b.v,
                &dmbar,
                Some(&mut dm),
            );
        }
        bptt_backward(arch, &mut live.agent, b, c_f, &dh, &dm)?;
    }
    st.actor = la.as_f64();
    st.entropy = row(&ent, 0).iter().map(|x| x.as_f64()).sum::<f64>() / n_cols as f64;

    // --- graph (φ and ψ) ---
    // −(1/K) Σ log π_frozen(u | m̄(v)) · A_team
    graph_term(
        arch,
        live,
        frozen,
        b,
        caches,
        &mut st,
        |outg, j2_term, _, _| {
            let inv_k = T::one() / T::of_f64(n_steps as f64);
            let headg = PolicyHead::score(outg, &b.u, cfg.log_std())?;
            let mut lg = j2_term;
            let mut dl = DMatrix::zeros(1, cols);
            for c in 0..cols {
                lg -= headg.dist.logp[(0, c)] * b.adv_team[(0, c)] * inv_k;
                dl[(0, c)] = -b.adv_team[(0, c)] * inv_k;
            }
            Ok((lg, headg.backward_score(&dl, None)?))
        },
    )?;
    st.total = st.critic + st.actor + st.graph;
    Ok(st)
}

/// The learner's loss: [`ac_loss`] or [`pg_loss`] by `arch.cfg.learner`, with fresh caches.
pub fn loss<T: Scalar>(
    arch: &Arch,
    live: &mut Stores<T>,
    frozen: &mut Stores<T>,
    b: &Batch<T>,
) -> Result<LossStats> {
    loss_with(arch, live, frozen, b, &mut LossCaches::default())
}

/// [`loss`] reusing `caches` (the trainer's, kept between updates).
pub fn loss_with<T: Scalar>(
    arch: &Arch,
    live: &mut Stores<T>,
    frozen: &mut Stores<T>,
    b: &Batch<T>,
    caches: &mut LossCaches<T>,
) -> Result<LossStats> {
    match arch.cfg.learner {
        Learner::Ac => ac_loss(arch, live, frozen, b, caches),
        Learner::Pg => pg_loss(arch, live, frozen, b, caches),
    }
}

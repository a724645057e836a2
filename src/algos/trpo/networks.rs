//! Shapes and parameters of PS-TRPO: the Gaussian MLP policy and the baselines (the
//! observation normaliser is the shared `core::normalize` one, owned by the trainer).
//!
//! A *group* owns one policy and one baseline: `shared` has one group for every agent,
//! `concurrent` one per agent id, `centralised` one on the joint observation. All groups have
//! the same shapes, so one [`Mlp`] per role describes them.
//!
//! | input x of a group (batch as columns) | shape |
//! |---|---|
//! | shared | o_i, or `[o_i ‖ onehot(id)]` with `agent_id`: (o, B) or (o + M, B) |
//! | concurrent | o_i, (o, B) |
//! | centralised | `[o_1‖…‖o_M ‖ alive_1..M]`, (M·o + M, B) |
//!
//! With `obs_norm` every o_i in these inputs is the normalised observation.
//!
//! The policy is `N(μ(x), diag(σ²))` with μ an MLP x → hidden → hidden → d_g (d_g = d, or M·d
//! centralised) and a state-independent `log_std` tensor (d_g, 1) registered after the MLP in
//! the same store, so a flat vector of the store is `[MLP tensors…, log σ]`.

use nalgebra::{DMatrix, DVector};
use rand::Rng;

use super::config::{Act, Baseline, Sharing, TrpoConfig};
use super::Result;
use crate::nn::activation::Activation;
use crate::nn::mlp::Mlp;
use crate::nn::params::{ParamId, ParamStore};
use crate::nn::{Adam, Scalar};

/// Sizes of one run's networks.
#[derive(Clone, Debug, PartialEq)]
pub struct Dims {
    /// observation size per agent
    pub obs: usize,
    /// action size per agent
    pub act: usize,
    /// agent slots M (the env's `max_agents`)
    pub slots: usize,
    /// groups: 1 (shared, centralised) or M (concurrent)
    pub groups: usize,
    /// network input size x of a group
    pub input: usize,
    /// action size of one policy sample: d, or M·d (centralised)
    pub group_act: usize,
}

/// The networks' shapes and the config they were built from.
#[derive(Clone, Debug)]
pub struct Arch {
    /// the config
    pub cfg: TrpoConfig,
    /// sizes
    pub dims: Dims,
    /// μ of every group: input → hidden → hidden → group_act (identity output)
    pub policy: Mlp,
    /// the policy's log σ tensor, (group_act, 1), in the policy store
    pub log_std: ParamId,
    /// V of every group with the `mlp` baseline: input → hidden → hidden → 1
    pub value: Option<Mlp>,
}

/// The input sizes of the networks for a config on an env with these sizes.
pub fn dims(cfg: &TrpoConfig, obs: usize, act: usize, max_agents: usize) -> Dims {
    let m = max_agents;
    let (groups, input, group_act) = match cfg.sharing {
        Sharing::Shared => (1, obs + if cfg.agent_id { m } else { 0 }, act),
        Sharing::Concurrent => (m, obs, act),
        Sharing::Centralised => (1, m * obs + m, m * act),
    };
    Dims {
        obs,
        act,
        slots: m,
        groups,
        input,
        group_act,
    }
}

fn activation(a: Act) -> Activation {
    match a {
        Act::Relu => Activation::Relu,
        Act::Tanh => Activation::Tanh,
    }
}

/// A fresh policy store: the μ MLP (PyTorch default init) and log σ = `log_std_init`.
pub fn build_policy<T: Scalar, R: Rng>(
    cfg: &TrpoConfig,
    d: &Dims,
    rng: &mut R,
) -> Result<(Mlp, ParamId, ParamStore<T>)> {
    let mut store = ParamStore::new();
    let h = cfg.hidden;
    let mlp = Mlp::new(
        &mut store,
        "policy",
        &[d.input, h, h, d.group_act],
        activation(cfg.activation),
        Activation::Identity,
        rng,
    )?;
    let ls = store.add(
        "policy.log_std",
        DMatrix::from_element(d.group_act, 1, T::of_f64(cfg.log_std_init)),
    )?;
    Ok((mlp, ls, store))
}

/// A fresh value store: V MLP input → hidden → hidden → 1.
pub fn build_value<T: Scalar, R: Rng>(
    cfg: &TrpoConfig,
    d: &Dims,
    rng: &mut R,
) -> Result<(Mlp, ParamStore<T>)> {
    let mut store = ParamStore::new();
    let h = cfg.hidden;
    let mlp = Mlp::new(
        &mut store,
        "value",
        &[d.input, h, h, 1],
        activation(cfg.activation),
        Activation::Identity,
        rng,
    )?;
    Ok((mlp, store))
}

/// rllab's `LinearFeatureBaseline`: `V(x, t) = wᵀ φ(x, t)` with
/// `φ = [clip(x, ±10), clip(x, ±10)², t/100, (t/100)², (t/100)³, 1]`, shape (2·input + 4,).
#[derive(Clone, Debug, PartialEq)]
pub struct LinearBaseline {
    /// the weights, shape (2·input + 4,); all zero before the first fit
    pub w: DVector<f64>,
}

impl LinearBaseline {
    /// Zero weights for inputs of size `input`.
    pub fn new(input: usize) -> Self {
        Self {
            w: DVector::zeros(2 * input + 4),
        }
    }

    /// The feature matrix of inputs x (input, B) at path times t (B), shape (B, 2·input + 4).
    pub fn features(x: &DMatrix<f32>, t: &[usize]) -> DMatrix<f64> {
        let n = x.nrows();
        DMatrix::from_fn(x.ncols(), 2 * n + 4, |c, k| {
            let tt = t[c] as f64 / 100.0;
            if k < n {
                (x[(k, c)] as f64).clamp(-10.0, 10.0)
            } else if k < 2 * n {
                (x[(k - n, c)] as f64).clamp(-10.0, 10.0).powi(2)
            } else {
                match k - 2 * n {
                    0 => tt,
                    1 => tt * tt,
                    2 => tt * tt * tt,
                    _ => 1.0,
                }
            }
        })
    }

    /// V at inputs x (input, B) and path times t (B); returns (B,).
    pub fn predict(&self, x: &DMatrix<f32>, t: &[usize]) -> Vec<f64> {
        let f = Self::features(x, t);
        (f * &self.w).iter().copied().collect()
    }

    /// Ridge fit `(ΦᵀΦ + reg·I) w = Φᵀy`; a non-finite solution retries with reg × 10, at
    /// most 5 tries; when every try fails the weights are kept. Returns whether it fitted.
    pub fn fit(&mut self, x: &DMatrix<f32>, t: &[usize], y: &[f64], ridge: f64) -> bool {
        let f = Self::features(x, t);
        let ftf = f.transpose() * &f;
        let fty = f.transpose() * DVector::from_column_slice(y);
        let mut reg = ridge;
        for _ in 0..5 {
            let a = &ftf + DMatrix::identity(ftf.nrows(), ftf.ncols()) * reg;
            if let Some(w) = a.lu().solve(&fty) {
                if w.iter().all(|v| v.is_finite()) {
                    self.w = w;
                    return true;
                }
            }
            reg *= 10.0;
        }
        false
    }
}

/// One group's learned state.
#[derive(Clone, Debug)]
pub struct Group {
    /// μ and log σ
    pub policy: ParamStore<f32>,
    /// the linear baseline (`baseline = "linear"`)
    pub linear: LinearBaseline,
    /// V's parameters (`baseline = "mlp"`; empty otherwise)
    pub value: ParamStore<f32>,
    /// Adam of V
    pub opt_value: Adam<f32>,
}

/// Builds the shapes and every group's parameters from `rng`.
pub fn build<R: Rng>(
    cfg: &TrpoConfig,
    obs: usize,
    act: usize,
    max_agents: usize,
    rng: &mut R,
) -> Result<(Arch, Vec<Group>)> {
    let d = dims(cfg, obs, act, max_agents);
    let mut groups = Vec::with_capacity(d.groups);
    let mut shapes = None;
    for _ in 0..d.groups {
        let (pm, ls, policy) = build_policy::<f32, _>(cfg, &d, rng)?;
        let (vm, value) = match cfg.baseline {
            Baseline::Mlp => {
                let (m, s) = build_value::<f32, _>(cfg, &d, rng)?;
                (Some(m), s)
            }
            Baseline::Linear => (None, ParamStore::new()),
        };
        groups.push(Group {
            policy,
            linear: LinearBaseline::new(d.input),
            value,
            opt_value: Adam::new(cfg.vf_lr),
        });
        shapes = Some((pm, ls, vm));
    }
    let (policy, log_std, value) = shapes.expect("at least one group");
    Ok((
        Arch {
            cfg: cfg.clone(),
            dims: d,
            policy,
            log_std,
            value,
        },
        groups,
    ))
}

//! Shapes and parameters of MADDPG and C-MADDPG.
//!
//! Agents live in **slots**: agent id k is slot k, for k < `max_agents` (the env's largest id
//! count). A *group* owns one actor and one critic (and their targets): MADDPG has one group per
//! slot, C-MADDPG one group for all slots. All groups of a run have the same shapes, so one
//! [`Mlp`] per role describes them, and each group keeps its own [`ParamStore`]s.
//!
//! Inputs, batch as columns (M = `max_agents`, o = obs size, d = action size):
//!
//! | input | MADDPG | C-MADDPG | `local_q` |
//! |---|---|---|---|
//! | actor | o_k, (o, B) | `[o_1‖…‖o_M ‖ alive_1..M]`, (M·o + M, B) | o_k |
//! | actor output (`head`) | (2d, B) gaussian · (d, B) tanh | (2Md, B) · (Md, B) | as MADDPG |
//! | critic | `[o_1‖…‖o_M ‖ a_1‖…‖a_M ‖ alive_1..M]`, (M·o + M·d + M, B) | same | `[o_k ‖ a_k]` |
//!
//! An absent slot (agent not alive) has zero observation and action and a 0 alive flag; its
//! rows in a batch are masked out of its own losses and its action output is ignored.

use std::ops::Range;

use nalgebra::DMatrix;
use rand::Rng;

use super::config::{ActorMode, MaddpgConfig};
use super::Result;
use crate::nn::activation::Activation;
use crate::nn::init::uniform;
use crate::nn::mlp::Mlp;
use crate::nn::params::ParamStore;
use crate::nn::Scalar;

/// Sizes of one run's networks.
#[derive(Clone, Debug, PartialEq)]
pub struct Dims {
    /// observation size per agent
    pub obs: usize,
    /// action size per agent
    pub act: usize,
    /// slots M (the env's `max_agents`)
    pub slots: usize,
    /// groups: M (MADDPG) or 1 (C-MADDPG)
    pub groups: usize,
    /// actor input size
    pub actor_in: usize,
    /// action size one group emits: d (MADDPG) or M·d (C-MADDPG)
    pub group_act: usize,
    /// actor output size: 2·group_act (gaussian) or group_act (tanh)
    pub head: usize,
    /// critic input size
    pub critic_in: usize,
}

/// The networks' shapes and the config they were built from.
#[derive(Clone, Debug)]
pub struct Arch {
    /// the config
    pub cfg: MaddpgConfig,
    /// sizes
    pub dims: Dims,
    /// actor of every group: actor input → hidden → hidden → head (ReLU, identity output)
    pub actor: Mlp,
    /// critic of every group: critic input → hidden → hidden → 1 (ReLU, identity output)
    pub critic: Mlp,
}

/// One group's parameters: actor, critic and their polyak targets.
#[derive(Clone, Debug)]
pub struct Group<T: Scalar> {
    /// μ_g
    pub actor: ParamStore<T>,
    /// Q_g
    pub critic: ParamStore<T>,
    /// μ'_g
    pub actor_target: ParamStore<T>,
    /// Q'_g
    pub critic_target: ParamStore<T>,
}

impl Arch {
    /// Rows of group `g`'s action in its critic's input.
    pub fn action_rows(&self, g: usize) -> Range<usize> {
        let d = &self.dims;
        if self.cfg.local_q {
            d.obs..d.obs + d.act
        } else if self.cfg.centralised {
            d.slots * d.obs..d.slots * d.obs + d.slots * d.act
        } else {
            let at = d.slots * d.obs + g * d.act;
            at..at + d.act
        }
    }

    /// Slots whose agents group `g` acts for.
    pub fn group_slots(&self, g: usize) -> Range<usize> {
        if self.cfg.centralised {
            0..self.dims.slots
        } else {
            g..g + 1
        }
    }
}

/// Builds the shapes and every group's parameters (targets start as copies) from `rng`.
pub fn build<T: Scalar, R: Rng>(
    cfg: &MaddpgConfig,
    obs: usize,
    act: usize,
    max_agents: usize,
    rng: &mut R,
) -> Result<(Arch, Vec<Group<T>>)> {
    let m = max_agents;
    let (groups, actor_in, group_act) = if cfg.centralised {
        (1, m * obs + m, m * act)
    } else {
        (m, obs, act)
    };
    let head = match cfg.actor {
        ActorMode::Gaussian | ActorMode::Squashed => 2 * group_act,
        ActorMode::Tanh => group_act,
    };
    let critic_in = if cfg.local_q {
        obs + act
    } else {
        m * obs + m * act + m
    };
    let dims = Dims {
        obs,
        act,
        slots: m,
        groups,
        actor_in,
        group_act,
        head,
        critic_in,
    };
    let h = cfg.hidden;
    let mut out = Vec::with_capacity(groups);
    let mut shapes = None;
    for _ in 0..groups {
        let mut actor = ParamStore::new();
        let mut critic = ParamStore::new();
        let a = Mlp::new(
            &mut actor,
            "actor",
            &[actor_in, h, h, head],
            Activation::Relu,
            Activation::Identity,
            rng,
        )?;
        let c = Mlp::new(
            &mut critic,
            "critic",
            &[critic_in, h, h, 1],
            Activation::Relu,
            Activation::Identity,
            rng,
        )?;
        if cfg.actor == ActorMode::Tanh {
            // the port's small last layer: U(−3e-3, 3e-3)
            let last = &a.layers[a.layers.len() - 1];
            let (wr, wc) = actor.value(last.weight).shape();
            *actor.value_mut(last.weight) = uniform(wr, wc, -3e-3, 3e-3, rng);
            *actor.value_mut(last.bias) = uniform(head, 1, -3e-3, 3e-3, rng);
        }
        out.push(Group {
            actor_target: actor.clone(),
            critic_target: critic.clone(),
            actor,
            critic,
        });
        shapes = Some((a, c));
    }
    let (actor, critic) = shapes.expect("at least one group");
    Ok((
        Arch {
            cfg: cfg.clone(),
            dims,
            actor,
            critic,
        },
        out,
    ))
}

/// A zero matrix of `rows` × `cols` (helper for the batch builders).
pub fn zeros<T: Scalar>(rows: usize, cols: usize) -> DMatrix<T> {
    DMatrix::zeros(rows, cols)
}

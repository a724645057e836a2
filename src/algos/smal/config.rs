//! [`SmalConfig`]: every option of `../shared/spec/smal.md`, with the paper's A.2 values as
//! defaults. Deserialised from the `[smal]` (or `[algo]`) table of a run config; unknown keys are
//! errors that name the key.

use serde::{Deserialize, Serialize};

/// Which learner optimises π, f and the critic.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Learner {
    /// off-policy actor-critic on a replay buffer (reparameterised actor)
    Ac,
    /// on-policy score function with a value baseline and GAE (optional PPO clipping)
    Pg,
}

/// How received messages are normalised (spec "Receive").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MessageNorm {
    /// `(1/(N−1)) Σ_j w(v_ij) m_j` (A.2's weighted average)
    Mean,
    /// `Σ_j w(v_ij) m_j` (eq 5 literally)
    Sum,
    /// `Σ_j w m_j / max(ε, Σ_j w)`
    Weighted,
}

/// The graph encoder ψ.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GraphEncoder {
    /// two Chebyshev layers of order K = 2 (no eigendecomposition)
    Chebyshev,
    /// exact eq 2 through the Laplacian's eigenvectors (small N only)
    Spectral,
    /// one round of edge-weighted mean aggregation per layer (non-spectral)
    Mean,
}

/// The edge gate turning a logit into an edge weight.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Gate {
    /// hard-concrete (β 2/3, γ −0.1, ζ 1.1): exact zeros, J2 = expected L0
    HardConcrete,
    /// plain sigmoid (eq 6); J2 is the L1 surrogate Σ v
    Sigmoid,
}

/// Cooperative (v ∈ `[0, 1]`) or competitive (v ∈ `[−1, 1]`) edges.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// `v = gate(ℓ)`, messages weighted by v
    Cooperative,
    /// `v = gate(ℓ)·tanh(ℓ')`, messages weighted by max(v, 0)
    Competitive,
}

/// Where the edges come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GraphKind {
    /// inferred by φ from h and ψ(G)
    Learned,
    /// v_ij = 1 for every pair, no φ/ψ (Table 2 "Mean")
    Mean,
}

/// Graph inference and training schedule (`[smal.graph]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GraphSchedule {
    /// re-infer every edge every this many env steps (and at once when the alive set changes)
    pub infer_every: usize,
    /// one Adam step of φ and ψ every this many env steps (A.2: 10 000)
    pub train_every: usize,
}

impl Default for GraphSchedule {
    fn default() -> Self {
        Self {
            infer_every: 1,
            train_every: 10_000,
        }
    }
}

/// On-policy learner options (`[smal.pg]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PgConfig {
    /// env steps per rollout (one update per rollout)
    pub rollout: usize,
    /// GAE λ
    pub gae_lambda: f64,
    /// PPO ratio clip ε; 0 disables clipping (plain eq 9 with a baseline, one epoch)
    pub clip: f64,
    /// passes over each rollout (with clipping)
    pub epochs: usize,
    /// entropy bonus coefficient
    pub entropy_coef: f64,
}

impl Default for PgConfig {
    fn default() -> Self {
        Self {
            rollout: 1000,
            gae_lambda: 0.95,
            clip: 0.2,
            epochs: 4,
            entropy_coef: 0.0,
        }
    }
}

/// Every SMAL hyper-parameter; `Default` is the paper's A.2 set (see the spec for the choices).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SmalConfig {
    /// `pg` (on-policy score function, default: it learned best per CPU second on the three
    /// paper envs, see `docs/algorithms/smal.md`) or `ac` (replay actor-critic)
    pub learner: Learner,
    /// message normalisation: `mean` (default) · `sum` · `weighted`
    pub message_norm: MessageNorm,
    /// graph encoder ψ: `chebyshev` (default) · `spectral` · `mean`
    pub graph_encoder: GraphEncoder,
    /// edge gate: `hard_concrete` (default) · `sigmoid`
    pub gate: Gate,
    /// with the sigmoid gate, edges with |v| below this count as zero
    pub edge_eps: f64,
    /// `cooperative` (default) or `competitive` edges
    pub mode: Mode,
    /// false: m̄_i = 0 for every agent (Table 1 ablation)
    pub share_messages: bool,
    /// false: R_-i = 0 (Table 1 ablation)
    pub share_rewards: bool,
    /// `learned` (default) or `mean` (all-ones graph, no φ/ψ)
    pub graph: GraphKind,
    /// sparsity weight λ of J2 (eq 8)
    pub lambda: f64,
    /// convergence stop: end when the smoothed team return changes by less than this between
    /// episodes (0 disables)
    pub epsilon: f64,
    /// append a one-hot of the agent's index (in the alive order) to π's input
    pub agent_id_input: bool,
    /// length of the latent role h (A.2: 10)
    pub h_dim: usize,
    /// length of a message m (A.2: 10)
    pub m_dim: usize,
    /// length of the graph embedding g = ψ(G)
    pub g_dim: usize,
    /// units in each of the two hidden layers of every MLP (A.2: 128)
    pub hidden: usize,
    /// Adam learning rate of π and f (A.2: 1e-3)
    pub lr_policy: f64,
    /// Adam learning rate of the critic
    pub lr_critic: f64,
    /// Adam learning rate of φ and ψ (A.2: 1e-2)
    pub lr_graph: f64,
    /// discount γ
    pub gamma: f64,
    /// polyak rate τ of the target critic
    pub tau: f64,
    /// entropy weight α in the actor and the critic target (ac); keeps the Gaussian from
    /// collapsing before the critic is useful
    pub alpha: f64,
    /// replay capacity in agent transitions (A.2: 500 000)
    pub buffer: usize,
    /// agent transitions per update (whole env steps are sampled until this many) (A.2: 250)
    pub batch: usize,
    /// env steps before the first update
    pub warmup: usize,
    /// one update every this many env steps
    pub update_every: usize,
    /// steps of truncated back-propagation through f (0: none; 1: m_j, h_i recomputed by f from
    /// the stored previous step)
    pub bptt: usize,
    /// gradient-norm clip per network group (0 disables)
    pub max_grad_norm: f64,
    /// update shards: each update's batch is cut into this many runs of consecutive steps whose
    /// gradients are computed in parallel and summed in shard order, so a run depends on this
    /// number but never on the thread count (2 fills this project's 2-core target)
    pub shards: usize,
    /// standard deviation of h_0 and m_0 at reset (A.2: "initialized randomly")
    pub init_std: f64,
    /// graph schedule
    pub graph_schedule: GraphSchedule,
    /// on-policy learner options
    pub pg: PgConfig,
    /// a checkpoint at the first episode boundary after every this many env steps (and one at
    /// the end)
    pub checkpoint_every: usize,
    /// store the replay buffer in checkpoints (needed for an exact resume)
    pub checkpoint_replay: bool,
    /// a plain log line every this many env steps when stderr is not a terminal
    pub log_every: usize,
}

impl Default for SmalConfig {
    fn default() -> Self {
        Self {
            learner: Learner::Pg,
            message_norm: MessageNorm::Mean,
            graph_encoder: GraphEncoder::Chebyshev,
            gate: Gate::HardConcrete,
            edge_eps: 1e-3,
            mode: Mode::Cooperative,
            share_messages: true,
            share_rewards: true,
            graph: GraphKind::Learned,
            lambda: 0.0,
            epsilon: 0.0,
            agent_id_input: false,
            h_dim: 10,
            m_dim: 10,
            g_dim: 32,
            hidden: 128,
            lr_policy: 1e-3,
            lr_critic: 1e-3,
            lr_graph: 1e-2,
            gamma: 0.95,
            tau: 0.01,
            alpha: 0.01,
            buffer: 500_000,
            batch: 250,
            warmup: 10_000,
            update_every: 25,
            bptt: 1,
            max_grad_norm: 10.0,
            shards: 2,
            init_std: 0.1,
            graph_schedule: GraphSchedule::default(),
            pg: PgConfig::default(),
            checkpoint_every: 50_000,
            checkpoint_replay: true,
            log_every: 5_000,
        }
    }
}

impl SmalConfig {
    /// Checks values that serde cannot: sizes ≥ 1, rates in range.
    pub fn validate(&self) -> Result<(), super::AlgoError> {
        let bad = |key: &str, message: &str| {
            Err(super::AlgoError::Config {
                key: key.to_string(),
                message: message.to_string(),
            })
        };
        crate::algos::core::config::at_least_one(&[
            ("h_dim", self.h_dim),
            ("m_dim", self.m_dim),
            ("g_dim", self.g_dim),
            ("hidden", self.hidden),
            ("buffer", self.buffer),
            ("batch", self.batch),
            ("update_every", self.update_every),
            ("shards", self.shards),
            (
                "graph_schedule.infer_every",
                self.graph_schedule.infer_every,
            ),
            (
                "graph_schedule.train_every",
                self.graph_schedule.train_every,
            ),
            ("pg.rollout", self.pg.rollout),
            ("pg.epochs", self.pg.epochs),
            ("checkpoint_every", self.checkpoint_every),
            ("log_every", self.log_every),
        ])?;
        if self.bptt > 1 {
            return bad("bptt", "only 0 and 1 are implemented");
        }
        crate::algos::core::config::in_unit_interval(&[("gamma", self.gamma)])?;
        crate::algos::core::config::in_unit_interval(&[("tau", self.tau)])?;
        if self.lambda < 0.0 || self.alpha < 0.0 || self.epsilon < 0.0 {
            return bad("lambda/alpha/epsilon", "must be ≥ 0");
        }
        Ok(())
    }
}

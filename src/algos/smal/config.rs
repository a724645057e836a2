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

/// Which defaults a `[smal]` table starts from (`preset = "…"`); keys beside it override.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    /// the learning defaults: the `pg` learner with CleanRL's PPO mechanics (γ 0.99, lr 3e-4,
    /// observation and reward normalisation, 2048-step rollouts in 32 minibatches × 10 epochs,
    /// value clipping, learning-rate annealing, gradient-norm clip 0.5) on A.2's networks; for
    /// the `ac` learner twin critics, a learned α and a batch of 256 every 4 env steps
    Default,
    /// the paper's appendix A.2 as written (γ 0.95, lr 1e-3, one full-batch step per epoch,
    /// no normalisation; `ac`: one critic, fixed α 0.01, 250 every 25 env steps): the settings
    /// the paper's tables were made with
    Paper,
    /// the learning defaults tuned for Waterworld (chosen by default for `--env waterworld`)
    Waterworld,
    /// the learning defaults tuned for Multi-Walker (chosen by default for `--env multiwalker`)
    Multiwalker,
    /// the learning defaults tuned for Multi-Ant (chosen by default for `--env multiant`)
    Multiant,
}

impl Preset {
    /// The preset a `[smal]` table without a `preset` key starts from on `env` (the `--env`
    /// argument): the env's own preset for the three bundled tasks, else the learning defaults.
    pub fn for_env(env: &str) -> Preset {
        match env {
            "waterworld" => Preset::Waterworld,
            "multiwalker" => Preset::Multiwalker,
            "multiant" => Preset::Multiant,
            _ => Preset::Default,
        }
    }
}

/// The hidden-layer activation of π and the critic.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Hidden {
    /// max(x, 0) (A.2)
    Relu,
    /// tanh (CleanRL's PPO)
    Tanh,
}

/// How π's Gaussian sample u becomes the env's action in [−1, 1].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionBound {
    /// a = tanh(u), the squashed Gaussian (A.2, SAC)
    Tanh,
    /// a = clip(u, −1, 1): the unsquashed Gaussian clipped by the env, as CleanRL's PPO
    /// (`ClipAction`); `pg` only, since `ac`'s log π(a) needs the squash's Jacobian
    Clip,
}

impl ActionBound {
    /// The env action of one pre-bound sample u.
    pub fn apply<T: crate::nn::Scalar>(self, u: T) -> T {
        match self {
            ActionBound::Tanh => u.tanh(),
            ActionBound::Clip => u.clamp(-T::one(), T::one()),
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
    /// minibatches per epoch: each epoch shuffles the rollout's env steps (whole steps, so the
    /// agents' coupling through messages is kept) and takes one Adam step per minibatch
    pub minibatches: usize,
    /// standardise advantages per minibatch (over the whole rollout with one minibatch)
    pub norm_adv: bool,
    /// clip the value update to ±`clip` around the rollout's values (CleanRL's `clip_vloss`)
    pub clip_value: bool,
    /// anneal the learning rates of π, f and the critic linearly to 0 over the run's budget
    /// (the schedule follows the budget: a resume that extends it changes the rates from there)
    pub anneal_lr: bool,
    /// anneal `entropy_coef` linearly to 0 over the run's budget, on the learning rates'
    /// schedule (whether or not `anneal_lr` is on): explore early, settle late
    pub anneal_entropy: bool,
    /// with `anneal_entropy`: the fraction of the run's budget, in (0, 1], at which the bonus
    /// reaches 0 and stays there (1: at the end, with the learning rates)
    pub anneal_entropy_until: f64,
    /// weight of the critic's loss; with separate Adam optimisers it only matters under
    /// `clip_joint` (CleanRL's `vf_coef` 0.5 on one head is 0.25 here, on two heads)
    pub vf_coef: f64,
}

impl Default for PgConfig {
    fn default() -> Self {
        Self {
            rollout: 1000,
            gae_lambda: 0.95,
            clip: 0.2,
            epochs: 4,
            entropy_coef: 0.0,
            minibatches: 1,
            norm_adv: true,
            clip_value: false,
            anneal_lr: false,
            anneal_entropy: false,
            anneal_entropy_until: 1.0,
            vf_coef: 1.0,
        }
    }
}

impl PgConfig {
    /// The entropy bonus's weight for an update that starts when `done` of the run's budget
    /// has been spent (env steps before the update's rollout / budget, ≥ 0); `None` where
    /// `anneal_entropy` is off (the weight is then `entropy_coef` throughout).
    pub fn annealed_entropy_coef(&self, done: f64) -> Option<f64> {
        self.anneal_entropy
            .then(|| self.entropy_coef * (1.0 - done / self.anneal_entropy_until).clamp(0.0, 1.0))
    }
}

/// Every SMAL hyper-parameter; `Default` is the paper's A.2 set (see the spec for the choices).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SmalConfig {
    /// the defaults the table starts from: `default` (learning defaults) or `paper` (A.2)
    pub preset: Preset,
    /// `pg` (on-policy score function, the default: it learned best per CPU second on
    /// Multi-Walker and Multi-Ant, see `docs/algorithms/smal.md`) or `ac` (replay
    /// actor-critic, the `waterworld` preset's: `pg` did not pass the zero policy there)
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
    /// entropy weight α in the actor and the critic target (ac), in reward units per nat; keeps
    /// the Gaussian from collapsing before the critic is useful. With `autotune` the initial α
    /// (log α starts at ln α), else the fixed one (A.2: 0.01)
    pub alpha: f64,
    /// `ac`: two critics (each with both heads) and their polyak targets, clipped double Q as
    /// in SAC/TD3: the target and every action gradient read the smaller of the two (per head
    /// and agent transition); false: one critic (A.2). No effect on `pg`. A config saved before
    /// the key existed (an old checkpoint's metadata) reads false, the single critic it ran with
    #[serde(default = "off")]
    pub twin_q: bool,
    /// `ac`: learn α (SAC's automatic temperature): log α, starting at ln `alpha`, takes one
    /// Adam step (`lr_alpha`) per update on `−α · mean(log π(ã) + target_entropy)`, log π of
    /// the current π at the batch's stored (o, h, m̄), stop-gradient; false: α stays `alpha`
    /// (A.2). No effect on `pg`. Read as false from a config saved before the key existed
    #[serde(default = "off")]
    pub autotune: bool,
    /// Adam learning rate of log α with `autotune` (CleanRL: its q_lr, 1e-3)
    pub lr_alpha: f64,
    /// the entropy α's loss aims at, nats per agent (log π sums an agent's action dimensions);
    /// absent: −(action dimensions per agent), CleanRL's −|A|
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target_entropy: Option<f64>,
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
    /// standardise observations by running mean and variance (clipped to ±10); the stats are
    /// in checkpoints and evaluation uses them frozen
    pub obs_norm: bool,
    /// hidden activation of π and the critic: `relu` (A.2) or `tanh` (CleanRL)
    pub activation: Hidden,
    /// how π's Gaussian sample reaches the env: `tanh` (A.2, SAC) or `clip` (CleanRL's PPO;
    /// `pg` only)
    #[serde(default = "tanh_bound")]
    pub action_bound: ActionBound,
    /// orthogonal init of π and the critic with CleanRL's gains (√2 hidden, 0.01 on π's output,
    /// 1 on the critic's); false: uniform fan-in init (A.2)
    pub orthogonal_init: bool,
    /// log σ depends on the state (π's log-σ outputs, A.2); false: one learned log σ per action
    /// dimension, whatever the input (CleanRL's `actor_logstd`), kept as the bias of those
    /// outputs with their weights held at 0
    pub state_dependent_std: bool,
    /// the policy's initial σ (every action dimension), set through the bias of π's log-σ
    /// outputs; 0: whatever the init gives (about 0.1)
    pub init_sigma: f64,
    /// floor of the policy's log σ (its smooth squash runs from here to
    /// [`super::networks::LOG_STD_MAX`]); default −5 (A.2's range)
    pub log_std_min: f64,
    /// log σ from π's raw output: true, the smooth squash `min + (max − min)·(tanh(raw) + 1)/2`
    /// (SAC's); false, `raw` itself clamped to [min, max] (CleanRL's free `actor_logstd`), so
    /// one Adam step moves log σ by at most the learning rate, where the squash's slope (up to
    /// (max − min)/2 = 2.75 at the default floor) moves it faster
    #[serde(default = "on")]
    pub log_std_squash: bool,
    /// π reads the agent's latent h (A.2's π(u | o, h, m̄)); false: π's h inputs are held at 0
    /// (an ablation: h still feeds the relation network and the critic, and f still learns
    /// through the messages)
    #[serde(default = "on")]
    pub pi_reads_h: bool,
    /// Adam's ε in every optimiser (1e-8, PyTorch's default; CleanRL's PPO uses 1e-5)
    #[serde(default = "adam_eps")]
    pub adam_eps: f64,
    /// `max_grad_norm` clips π + f and the critic by their joint norm (CleanRL's one clip over
    /// actor and critic) instead of each group by its own; the graph is clipped on its own
    #[serde(default = "off")]
    pub clip_joint: bool,
    /// `pg` learner: divide rewards by the running standard deviation of each agent's
    /// discounted return (clipped to ±`reward_clip`); episode metrics stay in raw rewards.
    /// The `ac` learner always learns from raw rewards (as SAC does: α is in reward units)
    pub reward_scale: bool,
    /// with `reward_scale`: the bound on |scaled reward| (CleanRL's ±10); 0 leaves the scaled
    /// rewards unclipped. On Multi-Walker the return's spread is 1.4–3.8, so the clip turns
    /// the −100 of a dropped package (−26 to −69 scaled) into −10
    #[serde(default = "reward_clip")]
    pub reward_clip: f64,
    /// with `reward_scale`: the clip at the run's first step, rising linearly to
    /// `reward_clip` (> 0) at the end of the budget; absent: `reward_clip` throughout. A
    /// schedule from a tight clip to a loose one prices rare large penalties (a dropped
    /// package) low while the gait is explored and at about their cost once it settles
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reward_clip_start: Option<f64>,
}

// the value of `action_bound` in a config saved before it existed
fn tanh_bound() -> ActionBound {
    ActionBound::Tanh
}

// the value of `twin_q` and `autotune` in a config saved before they existed
fn off() -> bool {
    false
}

// the value of `adam_eps` in a config saved before it existed
fn adam_eps() -> f64 {
    1e-8
}

// the value of `reward_clip` in a config saved before it existed
fn reward_clip() -> f64 {
    crate::algos::core::normalize::CLIP
}

// the value of `log_std_squash` and `pi_reads_h` in a config saved before they existed
fn on() -> bool {
    true
}

impl Default for SmalConfig {
    fn default() -> Self {
        Self::of_preset(Preset::Default)
    }
}

impl SmalConfig {
    /// The paper's appendix A.2 set (the defaults before the learning work).
    pub fn paper() -> Self {
        Self {
            preset: Preset::Paper,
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
            twin_q: false,
            autotune: false,
            lr_alpha: 1e-3,
            target_entropy: None,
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
            obs_norm: false,
            reward_scale: false,
            reward_clip: reward_clip(),
            reward_clip_start: None,
            activation: Hidden::Relu,
            action_bound: ActionBound::Tanh,
            orthogonal_init: false,
            state_dependent_std: true,
            init_sigma: 0.0,
            log_std_min: super::networks::LOG_STD_MIN,
            log_std_squash: true,
            pi_reads_h: true,
            adam_eps: 1e-8,
            clip_joint: false,
        }
    }

    /// The learning defaults: CleanRL-level PPO settings for the `pg` learner and SAC's twin
    /// critics and learned temperature for the `ac` learner, on top of A.2's model sizes (see
    /// `docs/algorithms/smal.md`).
    pub fn learning() -> Self {
        Self {
            preset: Preset::Default,
            lr_policy: 3e-4,
            lr_critic: 3e-4,
            // A.2's 1e-2 drives the edge logits to a dead end (all closed or all open) within a
            // few graph steps at λ = 0: see docs/algorithms/smal.md, "The graph at λ = 0"
            lr_graph: 1e-3,
            gamma: 0.99,
            max_grad_norm: 0.5,
            obs_norm: true,
            reward_scale: true,
            // the ac learner at the level of CleanRL's sac_continuous_action: clipped double Q
            // and a learned temperature (docs/algorithms/smal.md, learner `ac`)
            twin_q: true,
            autotune: true,
            lr_alpha: 1e-3,
            // CleanRL's batch of 256 with one update every 4 env steps: what 2 cores carry (on
            // Multi-Ant, 4 agents, about half pg's env steps per second; A.2: 250 every 25)
            batch: 256,
            update_every: 4,
            // CleanRL's tanh / orthogonal / σ = 1 / state-independent σ measured worse on the
            // single-agent ant (docs/results.md): A.2's network parametrisation stays
            pg: PgConfig {
                rollout: 2048,
                gae_lambda: 0.95,
                clip: 0.2,
                epochs: 10,
                entropy_coef: 0.0,
                minibatches: 32,
                norm_adv: true,
                clip_value: true,
                anneal_lr: true,
                anneal_entropy: false,
                anneal_entropy_until: 1.0,
                vf_coef: 1.0,
            },
            ..Self::paper()
        }
    }

    /// Waterworld's preset: the learning defaults with the `ac` learner. With `pg` the
    /// pursuers caught 2.5-4 food per episode at 400k steps and stayed below the zero policy;
    /// with `ac` (twin critics, learned α, 256 every 4 env steps) one seed passed it at 300k
    /// and caught 24 per episode at 450k (see `docs/results.md`, tuning record). `ac` costs
    /// about 8 times `pg`'s CPU per env step here.
    pub fn waterworld() -> Self {
        Self {
            preset: Preset::Waterworld,
            learner: Learner::Ac,
            ..Self::learning()
        }
    }

    /// Multi-Walker's preset: the learning defaults with tanh hidden layers (CleanRL's), PPO's
    /// value clipping off (`pg.clip_value = false`; Andrychowicz et al. 2021 found that it
    /// hurts too), rollouts of 1024 env steps in 16 minibatches (the same minibatch and
    /// Adam steps per env step as 2048 in 32, with π refreshed twice as often), the scaled
    /// reward clipped at ±30 rather than ±10 (a dropped package's −100 scales to −26 to −69,
    /// so ±10 told π at most about a third of its cost) and an entropy bonus of 0.004 annealed to 0
    /// over the budget. Each change measured at 3M steps in `docs/results.md`, tuning record.
    pub fn multiwalker() -> Self {
        let learning = Self::learning();
        Self {
            preset: Preset::Multiwalker,
            activation: Hidden::Tanh,
            reward_clip: 30.0,
            pg: PgConfig {
                clip_value: false,
                rollout: 1024,
                minibatches: 16,
                entropy_coef: 0.004,
                anneal_entropy: true,
                ..learning.pg
            },
            ..learning
        }
    }

    /// Multi-Ant's preset: the learning defaults with the `ac` learner, γ = 0.95, log σ
    /// floored at −2 (σ ≥ 0.135) and σ starting at 0.15. With the floor at −5 each leg's σ
    /// fell to it within 330k steps (its own control cost outweighs its quarter of the
    /// forward reward) and both seeds ended standing; with the floor the `pg` legs kept
    /// exploring but fell as they sped up (3 seeds at 2M: 497.8, standing's return), where
    /// `ac`'s legs walk (γ = 0.99: 1 164.6 over 3 seeds at 2M; γ = 0.95, MADDPG's: 1 853.9,
    /// see `docs/results.md`, tuning record).
    pub fn multiant() -> Self {
        Self {
            preset: Preset::Multiant,
            learner: Learner::Ac,
            gamma: 0.95,
            log_std_min: -2.0,
            init_sigma: 0.15,
            ..Self::learning()
        }
    }

    /// The defaults of a preset.
    pub fn of_preset(p: Preset) -> Self {
        match p {
            Preset::Default => Self::learning(),
            Preset::Paper => Self::paper(),
            Preset::Waterworld => Self::waterworld(),
            Preset::Multiwalker => Self::multiwalker(),
            Preset::Multiant => Self::multiant(),
        }
    }

    /// Parses a `[smal]` table: the `preset` key picks the defaults (the learning defaults
    /// without one), the other keys override them (nested tables such as `[smal.pg]` merge key
    /// by key). Unknown keys and wrong types are errors that name the key.
    pub fn from_table(table: &toml::Table) -> Result<Self, super::AlgoError> {
        Self::from_table_for(table, "")
    }

    /// [`SmalConfig::from_table`] for a run on `env` (the `--env` argument): without a
    /// `preset` key the table starts from [`Preset::for_env`].
    pub fn from_table_for(table: &toml::Table, env: &str) -> Result<Self, super::AlgoError> {
        let cfg = crate::algos::core::config::from_table(
            table,
            "smal",
            Preset::for_env(env),
            Self::of_preset,
        )?;
        cfg.validate()?;
        Ok(cfg)
    }
}

impl SmalConfig {
    /// How π's raw output becomes log σ (`log_std_min`, `log_std_squash`).
    pub fn log_std(&self) -> super::networks::LogStd {
        super::networks::LogStd {
            min: self.log_std_min,
            squash: self.log_std_squash,
        }
    }

    /// The bound on |scaled reward| for a transition stored when `done` of the run's budget
    /// has been spent (env steps / budget, ≥ 0): `reward_clip`, or with `reward_clip_start`
    /// the straight line from it at 0 to `reward_clip` at 1 (0 throughout: unclipped).
    pub fn reward_clip_at(&self, done: f64) -> f64 {
        match self.reward_clip_start {
            Some(start) => start + (self.reward_clip - start) * done.clamp(0.0, 1.0),
            None => self.reward_clip,
        }
    }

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
            ("pg.minibatches", self.pg.minibatches),
            ("checkpoint_every", self.checkpoint_every),
            ("log_every", self.log_every),
        ])?;
        if self.bptt > 1 {
            return bad("bptt", "only 0 and 1 are implemented");
        }
        crate::algos::core::config::in_unit_interval(&[("gamma", self.gamma)])?;
        crate::algos::core::config::in_unit_interval(&[("tau", self.tau)])?;
        let max = super::networks::LOG_STD_MAX;
        if !(self.log_std_min >= -20.0 && self.log_std_min < max - 0.1) {
            return bad(
                "log_std_min",
                &format!(
                    "must lie in [-20, {:.1}) (log σ's ceiling is {max})",
                    max - 0.1
                ),
            );
        }
        let (lo, hi) = (self.log_std_min.exp(), max.exp());
        if self.init_sigma != 0.0 && !(self.init_sigma > lo && self.init_sigma < hi) {
            return bad(
                "init_sigma",
                &format!("must be 0 or inside the policy's σ range ({lo:.4}, {hi:.4})"),
            );
        }
        use crate::algos::core::config::{at_most, non_negative, positive};
        non_negative(&[
            ("lambda", self.lambda),
            ("alpha", self.alpha),
            ("epsilon", self.epsilon),
            ("edge_eps", self.edge_eps),
            ("init_std", self.init_std),
            ("init_sigma", self.init_sigma),
            ("pg.entropy_coef", self.pg.entropy_coef),
            ("max_grad_norm", self.max_grad_norm),
            ("reward_clip", self.reward_clip),
        ])?;
        positive(&[
            ("lr_policy", self.lr_policy),
            ("lr_critic", self.lr_critic),
            ("lr_graph", self.lr_graph),
            ("adam_eps", self.adam_eps),
            ("pg.vf_coef", self.pg.vf_coef),
        ])?;
        crate::algos::core::config::in_unit_interval(&[
            ("pg.gae_lambda", self.pg.gae_lambda),
            ("pg.clip", self.pg.clip),
        ])?;
        let until = self.pg.anneal_entropy_until;
        if !(until > 0.0 && until <= 1.0) {
            return bad(
                "pg.anneal_entropy_until",
                &format!("must be in (0, 1] (a fraction of the run's budget), got {until}"),
            );
        }
        if self.pg.anneal_entropy && self.pg.entropy_coef == 0.0 {
            return bad(
                "pg.anneal_entropy",
                "anneals `pg.entropy_coef`, which is 0: set the bonus's starting weight \
                 (e.g. `entropy_coef = 0.001`) or leave `anneal_entropy` off",
            );
        }
        if let Some(start) = self.reward_clip_start {
            if !(start.is_finite() && start > 0.0) {
                return bad(
                    "reward_clip_start",
                    &format!("must be a positive clip (scaled reward units), got {start}"),
                );
            }
            if self.reward_clip == 0.0 {
                return bad(
                    "reward_clip_start",
                    "ramps to `reward_clip`, which is 0 (unclipped): give the final clip \
                     as `reward_clip` (e.g. 50) or leave `reward_clip_start` out",
                );
            }
            if !self.reward_scale {
                return bad(
                    "reward_clip_start",
                    "only applies with `reward_scale = true` (it bounds the scaled reward)",
                );
            }
        }
        if !self.pg.anneal_entropy && until != 1.0 {
            return bad(
                "pg.anneal_entropy_until",
                "only applies with `pg.anneal_entropy = true`",
            );
        }
        // widths beyond these do not fit a CPU trainer: a 16 384-unit layer is a 2 GiB matrix
        at_most(
            16_384,
            &[
                ("h_dim", self.h_dim),
                ("m_dim", self.m_dim),
                ("g_dim", self.g_dim),
                ("hidden", self.hidden),
            ],
        )?;
        at_most(1 << 20, &[("shards", self.shards)])?;
        if self.learner == Learner::Ac && self.action_bound == ActionBound::Clip {
            return bad(
                "action_bound",
                "`clip` is for the `pg` learner only: `ac` needs log π of the tanh-squashed \
                 action (set `action_bound = \"tanh\"` or `learner = \"pg\"`)",
            );
        }
        if self.learner == Learner::Ac && self.batch > self.buffer {
            return bad(
                "batch",
                &format!(
                    "must be at most buffer ({}): an update samples batch agent transitions \
                     from the replay, got {}",
                    self.buffer, self.batch
                ),
            );
        }
        if !(self.lr_alpha > 0.0 && self.lr_alpha.is_finite()) {
            return bad("lr_alpha", "must be a finite number > 0");
        }
        if self.target_entropy.is_some_and(|h| !h.is_finite()) {
            return bad("target_entropy", "must be a finite number (nats per agent)");
        }
        if self.learner == Learner::Ac
            && self.autotune
            && !(self.alpha.is_finite() && self.alpha > 0.0)
        {
            return bad(
                "alpha",
                "with autotune α is learned as log α from ln alpha: alpha must be > 0",
            );
        }
        Ok(())
    }
}

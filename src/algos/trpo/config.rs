//! [`TrpoConfig`]: every option of PS-TRPO (`../shared/spec/baselines.md` section 4).
//! `Default` is Gupta et al. 2017's set (rllab `ConjugateGradientOptimizer`, linear-feature
//! baseline) on the A.2 networks, with SMAL's default observation and reward normalisation on
//! (a departure from Gupta et al., who have neither); `preset = "trpo_baselines"` starts from
//! openai/baselines `trpo_mpi` instead, and keys given beside it override the preset.
//! Deserialised from the `[trpo]` (or `[algo]`) table; unknown keys are errors that name the key.

use serde::{Deserialize, Serialize};

use crate::algos::core::normalize::RewardScaling;
use crate::algos::core::AlgoError;

/// Which set of defaults the other keys start from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    /// Gupta et al. 2017 (sisl/MADRL + rllab): 2×128 ReLU (A.2), batch 12 000, γ 0.95, λ 0.99,
    /// CG damping 1e-5, backtracking 0.8 × 15, linear-feature baseline; plus observation and
    /// reward normalisation (as SMAL's default; Gupta et al. have none)
    #[default]
    Gupta,
    /// openai/baselines `trpo_mpi` mujoco defaults: 2×32 tanh, observation normalisation,
    /// batch 1024, γ 0.99, λ 0.98, damping 0.1, FVP on every 5th sample, halving × 10 with
    /// KL ≤ 1.5δ, MLP value function, raw rewards
    TrpoBaselines,
    /// `gupta` with σ starting at e⁻¹ ≈ 0.37 (`log_std_init = -1`), chosen by default for
    /// `--env waterworld`: at σ = 1 nearly every sampled action saturates the thrust disc, and
    /// the thrust penalty stays near its maximum through training (docs/results.md)
    Waterworld,
}

impl Preset {
    /// The preset a `[trpo]` table without a `preset` key starts from on `env` (the `--env`
    /// argument).
    pub fn for_env(env: &str) -> Preset {
        match env {
            "waterworld" => Preset::Waterworld,
            _ => Preset::Gupta,
        }
    }
}

/// Who shares which policy.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Sharing {
    /// one policy for every agent, each agent's trajectory its own path (PS-TRPO)
    #[default]
    Shared,
    /// one policy (and baseline) per agent id, each trained on that agent's paths only
    Concurrent,
    /// one policy on the joint observation `[o_1‖…‖o_M ‖ alive_1..M]` emitting every agent's
    /// action, team reward Σ_i r_i; needs a fixed set of agents
    Centralised,
}

/// The hidden activation of the policy and value MLPs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Act {
    /// max(0, x) (A.2)
    Relu,
    /// tanh (rllab's and baselines' policies)
    Tanh,
}

/// The state-value baseline of the advantages.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Baseline {
    /// rllab `LinearFeatureBaseline`: ridge regression of the discounted return on
    /// `[clip(x, ±10), x², t/100, (t/100)², (t/100)³, 1]`
    Linear,
    /// an MLP V(x) (same widths and activation as the policy) fitted by Adam to A + V
    Mlp,
}

/// Every PS-TRPO hyper-parameter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrpoConfig {
    /// defaults the other keys start from: `gupta` (default), `trpo_baselines` or `waterworld`
    /// (the default for `--env waterworld`)
    pub preset: Preset,
    /// `shared` (default, PS-TRPO), `concurrent` (one policy per agent) or `centralised`
    pub sharing: Sharing,
    /// units in each of the two hidden layers of the policy (and value MLP) (128; preset 32)
    pub hidden: usize,
    /// hidden activation: `relu` (default) or `tanh` (preset)
    pub activation: Act,
    /// initial log σ of the state-independent policy std (0: σ = 1)
    pub log_std_init: f64,
    /// the smallest σ: log σ is clamped at ln(min_std) (1e-6)
    pub min_std: f64,
    /// append a one-hot agent id (`max_agents` entries) to each observation (off, as SMAL; on
    /// for Gupta parity); shared sharing only
    pub agent_id: bool,
    /// standardise every agent's observation by one running mean and variance, clipped to ±10
    /// (`core::normalize`, as SMAL's `obs_norm`; the one-hot id and the centralised alive flags
    /// stay raw): frozen within an iteration, then updated with the observations it acted on
    /// (so a batch's behaviour policy is exactly π_old), frozen in evaluation, kept in
    /// checkpoints (on; both presets)
    pub obs_norm: bool,
    /// agent-steps per iteration: whole episodes are sampled until the batch holds at least
    /// this many (12 000; preset 1024)
    pub batch: usize,
    /// the longest path in env steps: an episode is cut there (truncation, bootstrapped) (500)
    pub max_path: usize,
    /// discount γ (0.95; preset 0.99)
    pub gamma: f64,
    /// GAE λ (0.99; preset 0.98)
    pub lambda: f64,
    /// trust region δ: the largest mean KL(π_old ‖ π) of a step (0.01)
    pub max_kl: f64,
    /// conjugate-gradient iterations (10)
    pub cg_iters: usize,
    /// damping added to the Fisher matrix, `(F + damping·I) s = g` (1e-5; preset 0.1)
    pub cg_damping: f64,
    /// conjugate gradient stops when the residual norm falls below this (1e-10)
    pub cg_tol: f64,
    /// Fisher-vector products on every this-many-th sample of the batch (1: all; preset 5)
    pub fvp_subsample: usize,
    /// step shrink factor of the backtracking line search (0.8; preset 0.5)
    pub backtrack_ratio: f64,
    /// line-search tries: θ + ratio^k·Δ for k = 0 … max_backtracks − 1 (15; preset 10)
    pub max_backtracks: usize,
    /// a step is accepted when its mean KL ≤ this × max_kl (1; preset 1.5)
    pub accept_kl_factor: f64,
    /// weight of the policy entropy in the surrogate (0)
    pub entropy_coef: f64,
    /// `linear` (default) or `mlp` (preset)
    pub baseline: Baseline,
    /// ridge coefficient of the linear baseline; ×10 after a non-finite fit, at most 5 tries
    /// (1e-5)
    pub ridge: f64,
    /// Adam learning rate of the value MLP (1e-3)
    pub vf_lr: f64,
    /// epochs of the value MLP over each batch (5)
    pub vf_epochs: usize,
    /// minibatch of the value MLP (64)
    pub vf_minibatch: usize,
    /// `true` (default): rewards divided by the running standard deviation of each path's
    /// discounted return (γ; one return per agent id, or the team's when centralised),
    /// clipped to ±`reward_clip`, as SMAL's `reward_scale`; `false` (preset): raw; a number:
    /// every reward times it. Recorded metrics stay raw
    pub reward_scale: RewardScaling,
    /// with `reward_scale = true`: the bound on |scaled reward| (CleanRL's ±10, SMAL's
    /// `reward_clip`); 0 leaves the scaled rewards unclipped. A config or checkpoint written
    /// before the key existed reads as 10, which is how that run was trained
    pub reward_clip: f64,
    /// a checkpoint at the first iteration boundary after every this many env steps (and one
    /// at the end)
    pub checkpoint_every: usize,
    /// a plain log line every this many env steps when stderr is not a terminal
    pub log_every: usize,
}

impl Default for TrpoConfig {
    fn default() -> Self {
        Self {
            preset: Preset::Gupta,
            sharing: Sharing::Shared,
            hidden: 128,
            activation: Act::Relu,
            log_std_init: 0.0,
            min_std: 1e-6,
            agent_id: false,
            obs_norm: true,
            batch: 12_000,
            max_path: 500,
            gamma: 0.95,
            lambda: 0.99,
            max_kl: 0.01,
            cg_iters: 10,
            cg_damping: 1e-5,
            cg_tol: 1e-10,
            fvp_subsample: 1,
            backtrack_ratio: 0.8,
            max_backtracks: 15,
            accept_kl_factor: 1.0,
            entropy_coef: 0.0,
            baseline: Baseline::Linear,
            ridge: 1e-5,
            vf_lr: 1e-3,
            vf_epochs: 5,
            vf_minibatch: 64,
            reward_scale: RewardScaling::Running,
            reward_clip: crate::algos::core::normalize::CLIP,
            checkpoint_every: 50_000,
            log_every: 5_000,
        }
    }
}

impl TrpoConfig {
    /// openai/baselines @ea25b9e `baselines/trpo_mpi/` mujoco defaults (one worker).
    pub fn trpo_baselines() -> Self {
        Self {
            preset: Preset::TrpoBaselines,
            hidden: 32,
            activation: Act::Tanh,
            obs_norm: true,
            batch: 1024,
            gamma: 0.99,
            lambda: 0.98,
            cg_damping: 0.1,
            fvp_subsample: 5,
            backtrack_ratio: 0.5,
            max_backtracks: 10,
            accept_kl_factor: 1.5,
            baseline: Baseline::Mlp,
            reward_scale: RewardScaling::Off,
            ..Self::default()
        }
    }

    /// The Waterworld defaults: Gupta et al.'s set with σ starting at e⁻¹.
    pub fn waterworld() -> Self {
        Self {
            preset: Preset::Waterworld,
            log_std_init: -1.0,
            ..Self::default()
        }
    }

    /// The defaults of a preset.
    pub fn of_preset(p: Preset) -> Self {
        match p {
            Preset::Gupta => Self::default(),
            Preset::TrpoBaselines => Self::trpo_baselines(),
            Preset::Waterworld => Self::waterworld(),
        }
    }

    /// Parses a `[trpo]` table: the `preset` key picks the defaults, the other keys override
    /// them. Unknown keys and wrong types are errors that name the key.
    pub fn from_table(table: &toml::Table) -> Result<Self, AlgoError> {
        Self::from_table_for(table, "")
    }

    /// [`TrpoConfig::from_table`] for a run on `env`: a table without a `preset` key starts
    /// from [`Preset::for_env`].
    pub fn from_table_for(table: &toml::Table, env: &str) -> Result<Self, AlgoError> {
        let cfg = crate::algos::core::config::from_table(
            table,
            "trpo",
            Preset::for_env(env),
            Self::of_preset,
        )?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Checks values that serde cannot: sizes ≥ 1, rates in range.
    pub fn validate(&self) -> Result<(), AlgoError> {
        let bad = |key: &str, message: &str| {
            Err(AlgoError::Config {
                key: key.to_string(),
                message: message.to_string(),
            })
        };
        crate::algos::core::config::at_least_one(&[
            ("hidden", self.hidden),
            ("batch", self.batch),
            ("max_path", self.max_path),
            ("cg_iters", self.cg_iters),
            ("fvp_subsample", self.fvp_subsample),
            ("max_backtracks", self.max_backtracks),
            ("vf_epochs", self.vf_epochs),
            ("vf_minibatch", self.vf_minibatch),
            ("checkpoint_every", self.checkpoint_every),
            ("log_every", self.log_every),
        ])?;
        crate::algos::core::config::at_most(16_384, &[("hidden", self.hidden)])?;
        crate::algos::core::config::in_unit_interval(&[
            ("gamma", self.gamma),
            ("lambda", self.lambda),
        ])?;
        if !(self.backtrack_ratio > 0.0 && self.backtrack_ratio < 1.0) {
            return bad("backtrack_ratio", "must be in (0, 1)");
        }
        let positive = |v: f64| v > 0.0 && v.is_finite();
        for (key, v) in [
            ("max_kl", self.max_kl),
            ("min_std", self.min_std),
            ("accept_kl_factor", self.accept_kl_factor),
            ("vf_lr", self.vf_lr),
            ("cg_tol", self.cg_tol),
        ] {
            if !positive(v) {
                return bad(key, "must be > 0 and finite");
            }
        }
        for (key, v) in [
            ("cg_damping", self.cg_damping),
            ("ridge", self.ridge),
            ("entropy_coef", self.entropy_coef),
            ("reward_clip", self.reward_clip),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return bad(key, "must be ≥ 0 and finite");
            }
        }
        if !self.log_std_init.is_finite() {
            return bad("log_std_init", "must be finite");
        }
        self.reward_scale.validate("reward_scale")?;
        if self.agent_id && self.sharing != Sharing::Shared {
            return bad(
                "agent_id",
                "only shared sharing appends agent ids (concurrent policies and the centralised \
                 one already know their agents)",
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn preset_then_overrides() {
        let t: toml::Table = "preset = \"trpo_baselines\"\nbatch = 7\n".parse().unwrap();
        let c = TrpoConfig::from_table(&t).unwrap();
        assert_eq!(c.batch, 7);
        assert_eq!(c.hidden, 32);
        assert_eq!(c.baseline, Baseline::Mlp);
        let t: toml::Table = "max_kll = 0.1\n".parse().unwrap();
        let e = TrpoConfig::from_table(&t).unwrap_err().to_string();
        assert!(e.contains("max_kll"), "{e}");
        let t: toml::Table = "backtrack_ratio = 1.5\n".parse().unwrap();
        let e = TrpoConfig::from_table(&t).unwrap_err().to_string();
        assert!(e.contains("backtrack_ratio"), "{e}");
    }

    #[test]
    fn normalisation_defaults_per_preset() {
        let (g, b) = (TrpoConfig::default(), TrpoConfig::trpo_baselines());
        assert!(g.obs_norm && g.reward_scale.is_running());
        assert!(b.obs_norm && b.reward_scale == RewardScaling::Off);
        // the factor of configs (and checkpoints) from before the running scale
        let t: toml::Table = "reward_scale = 0.5\n".parse().unwrap();
        let c = TrpoConfig::from_table(&t).unwrap();
        assert_eq!(c.reward_scale, RewardScaling::Factor(0.5));
        let t: toml::Table = "reward_scale = inf\n".parse().unwrap();
        let e = TrpoConfig::from_table(&t).unwrap_err().to_string();
        assert!(e.contains("reward_scale"), "{e}");
        // the scaled reward's clip: ±10 (CleanRL's) unless the key says otherwise, and a
        // config stored before the key existed reads as 10, how it ran
        assert_eq!((g.reward_clip, b.reward_clip), (10.0, 10.0));
        let mut v = serde_json::to_value(TrpoConfig::default()).unwrap();
        v.as_object_mut().unwrap().remove("reward_clip");
        let old: TrpoConfig = serde_json::from_value(v).unwrap();
        assert_eq!(old.reward_clip, 10.0);
        let t: toml::Table = "reward_clip = 0.0\n".parse().unwrap();
        assert_eq!(TrpoConfig::from_table(&t).unwrap().reward_clip, 0.0);
    }

    #[test]
    fn waterworld_starts_from_its_own_preset() {
        let empty = toml::Table::new();
        let w = TrpoConfig::from_table_for(&empty, "waterworld").unwrap();
        assert_eq!(w.preset, Preset::Waterworld);
        assert_eq!(w.log_std_init, -1.0);
        assert_eq!(w, TrpoConfig::waterworld());
        // every other key is Gupta et al.'s
        let g = TrpoConfig {
            preset: Preset::Waterworld,
            log_std_init: -1.0,
            ..TrpoConfig::default()
        };
        assert_eq!(w, g);
        for env in ["multiant", "multiwalker", ""] {
            assert_eq!(
                TrpoConfig::from_table_for(&empty, env).unwrap(),
                TrpoConfig::default()
            );
        }
        // a preset named in the table wins over the env's
        let t: toml::Table = "preset = \"gupta\"\n".parse().unwrap();
        assert_eq!(
            TrpoConfig::from_table_for(&t, "waterworld")
                .unwrap()
                .log_std_init,
            0.0
        );
        let t: toml::Table = "log_std_init = -0.5\n".parse().unwrap();
        let c = TrpoConfig::from_table_for(&t, "waterworld").unwrap();
        assert_eq!((c.preset, c.log_std_init), (Preset::Waterworld, -0.5));
    }
}

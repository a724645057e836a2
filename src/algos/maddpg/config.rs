//! [`MaddpgConfig`]: every option of MADDPG and C-MADDPG (`../shared/spec/baselines.md`
//! sections 1–2). `Default` is the paper's A.2 set shared by all methods, with observation
//! normalisation on (as SMAL's default); `preset =
//! "official"` starts from the official MADDPG settings (openai/maddpg) instead, and keys
//! given beside it override the preset. Deserialised from the `[maddpg]` (or `[algo]`) table;
//! unknown keys are errors that name the key.

use serde::{Deserialize, Serialize};

use crate::algos::core::normalize::RewardScaling;
use crate::algos::core::AlgoError;

/// Which set of defaults the other keys start from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    /// the paper's A.2 settings shared by every method (2×128, lr 1e-3, batch 250, …), with
    /// observation normalisation on (as SMAL's default; A.2 has none)
    #[default]
    A2,
    /// openai/maddpg `experiments/train.py`: 2×64, lr 1e-2, batch 1024, warm-up 25 600,
    /// one update every 100 env steps, per-tensor clipping at 0.5, no observation normalisation
    #[serde(alias = "maddpg_official")]
    Official,
}

/// The actor's output head.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActorMode {
    /// official: `[mean, log std]` head, reparameterised sample `mean + e^{log σ}·ε`, no tanh
    /// (the env clips); target actions sampled; regulariser on the head's outputs
    Gaussian,
    /// PyTorch port: deterministic `tanh` head, last layer U(−3e-3, 3e-3), OU exploration noise
    /// with an annealed scale; target actions deterministic; regulariser on the pre-activation
    Tanh,
    /// the gaussian head's `[mean, log std]` and sampling, squashed into the action box:
    /// `a = tanh(mean + e^{log σ}·ε)` (acting deterministically: `tanh(mean)`), so the critics
    /// only ever see actions the env applies unchanged; target actions sampled; regulariser on
    /// the head's outputs, as gaussian
    Squashed,
}

/// How gradients are clipped before each Adam step (per network).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Clip {
    /// one global norm over the network's tensors (PyTorch port, BenchMARL)
    Global,
    /// each tensor on its own (official `minimize_and_clip`)
    PerTensor,
    /// no clipping
    None,
}

/// Every MADDPG / C-MADDPG hyper-parameter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MaddpgConfig {
    /// defaults the other keys start from: `a2` (default) or `official`
    pub preset: Preset,
    /// true: C-MADDPG (one actor on the joint observation, one critic, team reward); set by
    /// `--algo cmaddpg`
    pub centralised: bool,
    /// actor head: `gaussian` (default, official), `tanh` (PyTorch port) or `squashed` (the
    /// gaussian head through tanh)
    pub actor: ActorMode,
    /// DDPG critics `Q_i(o_i, a_i)` instead of centralised ones (official `local_q_func`)
    pub local_q: bool,
    /// units in each of the two hidden layers of every MLP (A.2: 128; official 64)
    pub hidden: usize,
    /// Adam learning rate of the actors (A.2: 1e-3; official 1e-2)
    pub lr_actor: f64,
    /// Adam learning rate of the critics (A.2: 1e-3; official 1e-2)
    pub lr_critic: f64,
    /// discount γ
    pub gamma: f64,
    /// polyak rate τ of the target actors and critics, after every update
    pub tau: f64,
    /// replay capacity in agent transitions (A.2: 500 000, as SMAL's); the buffer holds whole
    /// env steps, so about `buffer / n_agents` of them
    pub buffer: usize,
    /// joint transitions (env steps) sampled per update; every agent's losses use the same
    /// indices (A.2: 250; official 1024)
    pub batch: usize,
    /// env steps before the first update (A.2: 10 000; official 25 600)
    pub warmup: usize,
    /// one update (a critic and an actor step per agent) every this many env steps (A.2: 25;
    /// official 100)
    pub update_every: usize,
    /// gradient clipping: `global` (default), `per_tensor` (official) or `none`
    pub clip: Clip,
    /// the norm of [`MaddpgConfig::clip`]
    pub max_grad_norm: f64,
    /// weight of the actor's output regulariser, 1e-3·mean(head output²) (gaussian) or
    /// 1e-3·mean(pre-activation²) (tanh)
    pub actor_reg: f64,
    /// standardise every agent's observation by one running mean and variance (clipped to ±10;
    /// `core::normalize`, as SMAL's `obs_norm`): updated with the observations the agents act
    /// on while training, frozen in evaluation, kept in checkpoints. The replay holds raw
    /// observations, normalised with the current stats when a batch is sampled (SB3's
    /// `VecNormalize` with off-policy learners). On in `a2` (a departure from A.2, for a fair
    /// comparison with SMAL's default), off in `official`. A checkpoint written before the key
    /// existed has no value for it and reads as off, which is how that run was trained
    #[serde(default)]
    pub obs_norm: bool,
    /// `false` (default): the critics learn from raw rewards; a number: every reward is
    /// multiplied by it when a batch is sampled. `true` (the on-policy learners' running return
    /// scale) is refused: MADDPG learns off-policy, and keeps raw rewards as SMAL's `ac`
    /// learner does. Recorded metrics stay raw
    pub reward_scale: RewardScaling,
    /// tanh mode: OU mean-reversion θ
    pub ou_theta: f64,
    /// tanh mode: OU noise σ
    pub ou_sigma: f64,
    /// tanh mode: initial scale of the OU noise
    pub noise_scale: f64,
    /// tanh mode: final scale of the OU noise
    pub noise_final: f64,
    /// tanh mode: env steps over which the noise scale falls linearly to `noise_final`
    pub noise_anneal_steps: usize,
    /// a checkpoint at the first episode boundary after every this many env steps (and one at
    /// the end)
    pub checkpoint_every: usize,
    /// store the replay buffer in checkpoints (needed for an exact resume)
    pub checkpoint_replay: bool,
    /// a plain log line every this many env steps when stderr is not a terminal
    pub log_every: usize,
}

impl Default for MaddpgConfig {
    fn default() -> Self {
        Self {
            preset: Preset::A2,
            centralised: false,
            actor: ActorMode::Gaussian,
            local_q: false,
            hidden: 128,
            lr_actor: 1e-3,
            lr_critic: 1e-3,
            gamma: 0.95,
            tau: 0.01,
            buffer: 500_000,
            batch: 250,
            warmup: 10_000,
            update_every: 25,
            clip: Clip::Global,
            max_grad_norm: 0.5,
            actor_reg: 1e-3,
            obs_norm: true,
            reward_scale: RewardScaling::Off,
            ou_theta: 0.15,
            ou_sigma: 0.2,
            noise_scale: 0.3,
            noise_final: 0.0,
            noise_anneal_steps: 1_000_000,
            checkpoint_every: 50_000,
            checkpoint_replay: true,
            log_every: 5_000,
        }
    }
}

impl MaddpgConfig {
    /// The official MADDPG settings (openai/maddpg @3ceefa0 `experiments/train.py`); the
    /// buffer is 1 000 000 agent transitions (the official one holds 10⁶ env steps per agent).
    pub fn official() -> Self {
        Self {
            preset: Preset::Official,
            hidden: 64,
            lr_actor: 1e-2,
            lr_critic: 1e-2,
            buffer: 1_000_000,
            batch: 1024,
            warmup: 25_600,
            update_every: 100,
            clip: Clip::PerTensor,
            obs_norm: false,
            ..Self::default()
        }
    }

    /// The defaults of a preset.
    pub fn of_preset(p: Preset) -> Self {
        match p {
            Preset::A2 => Self::default(),
            Preset::Official => Self::official(),
        }
    }

    /// Parses a `[maddpg]` table: the `preset` key picks the defaults, the other keys override
    /// them. Unknown keys and wrong types are errors that name the key.
    pub fn from_table(table: &toml::Table) -> Result<Self, AlgoError> {
        let cfg =
            crate::algos::core::config::from_table(table, "maddpg", Preset::A2, Self::of_preset)?;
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
            ("buffer", self.buffer),
            ("batch", self.batch),
            ("update_every", self.update_every),
            ("checkpoint_every", self.checkpoint_every),
            ("log_every", self.log_every),
            ("noise_anneal_steps", self.noise_anneal_steps),
        ])?;
        crate::algos::core::config::in_unit_interval(&[("gamma", self.gamma)])?;
        crate::algos::core::config::in_unit_interval(&[("tau", self.tau)])?;
        crate::algos::core::config::at_most(16_384, &[("hidden", self.hidden)])?;
        if self.batch > self.buffer {
            return Err(AlgoError::config(
                "batch",
                format!(
                    "must be at most buffer ({}): an update samples batch agent transitions \
                     from the replay, got {}",
                    self.buffer, self.batch
                ),
            ));
        }
        let positive = |v: f64| v > 0.0 && v.is_finite();
        if self.clip != Clip::None && !positive(self.max_grad_norm) {
            return bad("max_grad_norm", "must be > 0 when clipping");
        }
        if !(positive(self.lr_actor) && positive(self.lr_critic)) {
            return bad("lr_actor/lr_critic", "must be > 0");
        }
        if self.actor_reg < 0.0 || self.noise_scale < 0.0 || self.noise_final < 0.0 {
            return bad("actor_reg/noise_scale/noise_final", "must be ≥ 0");
        }
        if self.reward_scale.is_running() {
            return bad(
                "reward_scale",
                "MADDPG learns off-policy from raw rewards (as SMAL's ac learner): use false or \
                 a fixed factor",
            );
        }
        self.reward_scale.validate("reward_scale")?;
        if self.centralised && self.local_q {
            return bad("local_q", "C-MADDPG has one critic on everything");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn preset_then_overrides() {
        let t: toml::Table = "preset = \"official\"\nbatch = 7\n".parse().unwrap();
        let c = MaddpgConfig::from_table(&t).unwrap();
        assert_eq!(c.batch, 7);
        assert_eq!(c.hidden, 64);
        assert_eq!(c.clip, Clip::PerTensor);
        let t: toml::Table = "hiden = 7\n".parse().unwrap();
        let e = MaddpgConfig::from_table(&t).unwrap_err().to_string();
        assert!(e.contains("hiden"), "{e}");
    }

    #[test]
    fn normalisation_defaults_per_preset() {
        assert!(MaddpgConfig::default().obs_norm);
        assert!(!MaddpgConfig::official().obs_norm);
        assert_eq!(MaddpgConfig::default().reward_scale, RewardScaling::Off);
        // a fixed factor is fine, the running scale is refused
        let t: toml::Table = "reward_scale = 0.1\n".parse().unwrap();
        let c = MaddpgConfig::from_table(&t).unwrap();
        assert_eq!(c.reward_scale.factor(), 0.1);
        let t: toml::Table = "reward_scale = true\n".parse().unwrap();
        let e = MaddpgConfig::from_table(&t).unwrap_err().to_string();
        assert!(e.contains("reward_scale"), "{e}");
        // a config stored before obs_norm existed reads as off
        let mut v = serde_json::to_value(MaddpgConfig::default()).unwrap();
        v.as_object_mut().unwrap().remove("obs_norm");
        let old: MaddpgConfig = serde_json::from_value(v).unwrap();
        assert!(!old.obs_norm);
    }
}

//! [`Ic3netConfig`]: every option of the IC3Net port (`../shared/spec/baselines.md` section
//! 3). `Default` is "Ours" of the spec (γ = 0.95, the discount of every other default here),
//! with SMAL's default observation and reward normalisation on; `preset = "ic3net_reference"`
//! restores the reference's γ = 1.0 and raw observations and rewards, and keys given beside it
//! override the preset. Deserialised from the `[ic3net]` (or `[algo]`) table; unknown keys are
//! errors that name the key.

use serde::{Deserialize, Serialize};

use crate::algos::core::normalize::RewardScaling;
use crate::algos::core::AlgoError;

/// Which set of defaults the other keys start from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    /// the spec's "Ours": the reference settings with γ = 0.95, plus observation and reward
    /// normalisation (as SMAL's default)
    #[default]
    Default,
    /// IC3Net/IC3Net @69b7e0c `main.py` defaults: γ = 1.0 (undiscounted Monte-Carlo returns),
    /// no normalisation
    Ic3netReference,
    /// `default` with σ starting at e⁻¹ ≈ 0.37 (`log_std_init = -1`), chosen by default for
    /// `--env waterworld`: at σ = 1 nearly every sampled action saturates the thrust disc, and
    /// the thrust penalty stays near its maximum through training (docs/results.md)
    Waterworld,
    /// `default` with σ starting at e⁻¹ (`log_std_init = -1`), chosen by default for
    /// `--env multiant`: at σ = 1 each leg's noise tips the ant within about 80 steps for all
    /// of a 2M-step run, and its deterministic policy stands below the zero policy
    /// (docs/results.md)
    Multiant,
}

impl Preset {
    /// The preset an `[ic3net]` table without a `preset` key starts from on `env` (the `--env`
    /// argument).
    pub fn for_env(env: &str) -> Preset {
        match env {
            "waterworld" => Preset::Waterworld,
            "multiant" => Preset::Multiant,
            _ => Preset::Default,
        }
    }
}

/// Every IC3Net hyper-parameter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ic3netConfig {
    /// defaults the other keys start from: `default`, `ic3net_reference` (γ = 1.0),
    /// `waterworld` or `multiant` (the defaults for `--env waterworld` and `--env multiant`)
    pub preset: Preset,
    /// width of the encoder, the LSTM state and the messages (`--hid_size`, 128)
    pub hidden: usize,
    /// discount γ of the Monte-Carlo returns (0.95; reference 1.0)
    pub gamma: f64,
    /// RMSprop learning rate (1e-3)
    pub lr: f64,
    /// RMSprop smoothing constant α (0.97)
    pub rms_alpha: f64,
    /// RMSprop denominator offset ε (1e-6)
    pub rms_eps: f64,
    /// env steps per update: whole episodes are collected until at least this many steps
    /// (8000 = 500 steps × 16 processes in the reference)
    pub batch_steps: usize,
    /// truncated BPTT: the LSTM state (and the messages built from it) is detached every this
    /// many env steps (`--detach_gap`, 10)
    pub detach_gap: usize,
    /// weight of the value loss Σ (V − G)² (0.01)
    pub value_coef: f64,
    /// weight of the Gaussian entropy bonus (0, as the reference's `--entr`)
    pub entropy_coef: f64,
    /// initial value of the state-independent log σ (0: σ = 1, the reference's
    /// `action_log_std`; preset `waterworld` −1). A checkpoint written before the key existed
    /// reads as 0, which is how that run was initialised
    #[serde(default)]
    pub log_std_init: f64,
    /// standardise every agent's observation by one running mean and variance, clipped to ±10
    /// (`core::normalize`, as SMAL's `obs_norm`): updated with the observations acted on while
    /// training, frozen in evaluation, kept in checkpoints (on; reference off). A checkpoint
    /// written before the key existed has no value for it and reads as off, which is how that
    /// run was trained
    #[serde(default)]
    pub obs_norm: bool,
    /// `true` (default): rewards divided by the running standard deviation of each agent's
    /// discounted return (γ), clipped to ±`reward_clip`, as SMAL's `reward_scale`; `false`
    /// (reference): raw; a number: every reward times it. Recorded metrics stay raw
    pub reward_scale: RewardScaling,
    /// with `reward_scale = true`: the bound on |scaled reward| (CleanRL's ±10, SMAL's
    /// `reward_clip`); 0 leaves the scaled rewards unclipped. A config or checkpoint written
    /// before the key existed reads as 10, which is how that run was trained
    pub reward_clip: f64,
    /// a checkpoint at the first update boundary after every this many env steps (and one at
    /// the end)
    pub checkpoint_every: usize,
    /// a plain log line every this many env steps when stderr is not a terminal
    pub log_every: usize,
}

impl Default for Ic3netConfig {
    fn default() -> Self {
        Self {
            preset: Preset::Default,
            hidden: 128,
            gamma: 0.95,
            lr: 1e-3,
            rms_alpha: 0.97,
            rms_eps: 1e-6,
            batch_steps: 8000,
            detach_gap: 10,
            value_coef: 0.01,
            entropy_coef: 0.0,
            log_std_init: 0.0,
            obs_norm: true,
            reward_scale: RewardScaling::Running,
            reward_clip: crate::algos::core::normalize::CLIP,
            checkpoint_every: 50_000,
            log_every: 5_000,
        }
    }
}

impl Ic3netConfig {
    /// The reference settings (IC3Net/IC3Net @69b7e0c): γ = 1.0, no normalisation, the rest as
    /// the default.
    pub fn reference() -> Self {
        Self {
            preset: Preset::Ic3netReference,
            gamma: 1.0,
            obs_norm: false,
            reward_scale: RewardScaling::Off,
            ..Self::default()
        }
    }

    /// The Waterworld defaults: the default set with σ starting at e⁻¹.
    pub fn waterworld() -> Self {
        Self {
            preset: Preset::Waterworld,
            log_std_init: -1.0,
            ..Self::default()
        }
    }

    /// The Multi-Ant defaults: the default set with σ starting at e⁻¹.
    pub fn multiant() -> Self {
        Self {
            preset: Preset::Multiant,
            log_std_init: -1.0,
            ..Self::default()
        }
    }

    /// The defaults of a preset.
    pub fn of_preset(p: Preset) -> Self {
        match p {
            Preset::Default => Self::default(),
            Preset::Ic3netReference => Self::reference(),
            Preset::Waterworld => Self::waterworld(),
            Preset::Multiant => Self::multiant(),
        }
    }

    /// Parses an `[ic3net]` table: the `preset` key picks the defaults, the other keys
    /// override them. Unknown keys and wrong types are errors that name the key.
    pub fn from_table(table: &toml::Table) -> Result<Self, AlgoError> {
        Self::from_table_for(table, "")
    }

    /// [`Ic3netConfig::from_table`] for a run on `env`: a table without a `preset` key starts
    /// from [`Preset::for_env`].
    pub fn from_table_for(table: &toml::Table, env: &str) -> Result<Self, AlgoError> {
        let cfg = crate::algos::core::config::from_table(
            table,
            "ic3net",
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
            ("batch_steps", self.batch_steps),
            ("detach_gap", self.detach_gap),
            ("checkpoint_every", self.checkpoint_every),
            ("log_every", self.log_every),
        ])?;
        crate::algos::core::config::at_most(16_384, &[("hidden", self.hidden)])?;
        crate::algos::core::config::in_unit_interval(&[("gamma", self.gamma)])?;
        if !(0.0..1.0).contains(&self.rms_alpha) {
            return bad("rms_alpha", "must be in [0, 1)");
        }
        let positive = |v: f64| v > 0.0 && v.is_finite();
        if !positive(self.lr) {
            return bad("lr", "must be > 0");
        }
        if !positive(self.rms_eps) {
            return bad("rms_eps", "must be > 0");
        }
        if !(self.value_coef >= 0.0 && self.value_coef.is_finite()) {
            return bad("value_coef", "must be ≥ 0");
        }
        if !(self.entropy_coef >= 0.0 && self.entropy_coef.is_finite()) {
            return bad("entropy_coef", "must be ≥ 0");
        }
        if !self.log_std_init.is_finite() {
            return bad("log_std_init", "must be finite");
        }
        crate::algos::core::config::non_negative(&[("reward_clip", self.reward_clip)])?;
        self.reward_scale.validate("reward_scale")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn preset_then_overrides() {
        let t: toml::Table = "preset = \"ic3net_reference\"\nbatch_steps = 7\n"
            .parse()
            .unwrap();
        let c = Ic3netConfig::from_table(&t).unwrap();
        assert_eq!(c.batch_steps, 7);
        assert_eq!(c.gamma, 1.0);
        assert_eq!(Ic3netConfig::default().gamma, 0.95);
        let t: toml::Table = "hiden = 7\n".parse().unwrap();
        let e = Ic3netConfig::from_table(&t).unwrap_err().to_string();
        assert!(e.contains("hiden"), "{e}");
        let t: toml::Table = "detach_gap = 0\n".parse().unwrap();
        let e = Ic3netConfig::from_table(&t).unwrap_err().to_string();
        assert!(e.contains("detach_gap"), "{e}");
    }

    #[test]
    fn normalisation_defaults_per_preset() {
        let (d, r) = (Ic3netConfig::default(), Ic3netConfig::reference());
        assert!(d.obs_norm && d.reward_scale.is_running());
        assert!(!r.obs_norm && r.reward_scale == RewardScaling::Off);
        // a config stored before obs_norm existed (reward_scale a factor) reads as it ran
        let mut v = serde_json::to_value(Ic3netConfig::default()).unwrap();
        let o = v.as_object_mut().unwrap();
        o.remove("obs_norm");
        o.remove("reward_clip");
        o.insert("reward_scale".into(), serde_json::json!(1.0));
        let old: Ic3netConfig = serde_json::from_value(v).unwrap();
        assert!(!old.obs_norm);
        assert_eq!(old.reward_scale, RewardScaling::Factor(1.0));
        // and one stored before reward_clip existed clipped the scaled reward at ±10
        assert_eq!(old.reward_clip, 10.0);
        let t: toml::Table = "reward_clip = 30.0\n".parse().unwrap();
        assert_eq!(Ic3netConfig::from_table(&t).unwrap().reward_clip, 30.0);
    }

    #[test]
    fn waterworld_starts_from_its_own_preset() {
        let empty = toml::Table::new();
        let w = Ic3netConfig::from_table_for(&empty, "waterworld").unwrap();
        assert_eq!(w.preset, Preset::Waterworld);
        assert_eq!(w.log_std_init, -1.0);
        let d = Ic3netConfig {
            preset: Preset::Waterworld,
            log_std_init: -1.0,
            ..Ic3netConfig::default()
        };
        assert_eq!(w, d);
        let a = Ic3netConfig::from_table_for(&empty, "multiant").unwrap();
        assert_eq!(
            a,
            Ic3netConfig {
                preset: Preset::Multiant,
                log_std_init: -1.0,
                ..Ic3netConfig::default()
            }
        );
        for env in ["multiwalker", ""] {
            let c = Ic3netConfig::from_table_for(&empty, env).unwrap();
            assert_eq!(c, Ic3netConfig::default());
        }
        let t: toml::Table = "preset = \"default\"\n".parse().unwrap();
        let c = Ic3netConfig::from_table_for(&t, "waterworld").unwrap();
        assert_eq!(c.log_std_init, 0.0);
        let t: toml::Table = "log_std_init = nan\n".parse().unwrap();
        let e = Ic3netConfig::from_table(&t).unwrap_err().to_string();
        assert!(e.contains("log_std_init"), "{e}");
        // a config stored before log_std_init existed reads as σ = 1, how it was initialised
        let mut v = serde_json::to_value(Ic3netConfig::default()).unwrap();
        v.as_object_mut().unwrap().remove("log_std_init");
        let old: Ic3netConfig = serde_json::from_value(v).unwrap();
        assert_eq!(old.log_std_init, 0.0);
    }

    #[test]
    fn the_trainer_starts_log_std_at_the_key() {
        let spec = |log_std_init: f64| crate::algos::core::RunSpec {
            env: "signal".into(),
            env_toml: "n_agents = 3\nepisode_len = 4".into(),
            seed: 3,
            steps: 100,
            algo: Ic3netConfig {
                hidden: 8,
                batch_steps: 8,
                log_std_init,
                ..Ic3netConfig::default()
            },
        };
        for ls in [0.0, -1.0, 0.5] {
            let tr = super::super::train::Trainer::new(spec(ls)).unwrap();
            let v = tr.params.value(tr.net.log_std);
            assert!(v.iter().all(|&x| x == ls as f32), "{v:?}");
        }
    }
}

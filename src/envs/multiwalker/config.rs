//! The Multi-Walker configuration: our defaults (`environments.md` 2.2), TOML loading and
//! validation.

use super::constants::{CLEARANCE_WINDOW, TERRAIN_STEP, WALKER_SPACING};
use crate::envs::{EnvError, Result};
use serde::{Deserialize, Serialize};

/// Where the terrain comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "TerrainRaw", into = "TerrainRaw")]
pub enum TerrainMode {
    /// A new terrain every episode from the episode seed, written into a per-env model copy
    /// (`terrain = "per_episode"`, the default, as PettingZoo).
    #[default]
    PerEpisode,
    /// One terrain for the whole run, drawn from `seed`, in a model shared read-only
    /// (`terrain = { seed = S }`).
    Fixed {
        /// seed of the terrain's RNG
        seed: u64,
    },
}

/// The TOML form of [`TerrainMode`]: a name or a table.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(untagged)]
enum TerrainRaw {
    /// `"per_episode"`
    Name(String),
    /// `{ seed = S }`
    Seed(SeedTable),
}

/// The table form `{ seed = S }`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SeedTable {
    /// terrain seed
    seed: u64,
}

impl TryFrom<TerrainRaw> for TerrainMode {
    type Error = String;
    fn try_from(raw: TerrainRaw) -> std::result::Result<Self, String> {
        match raw {
            TerrainRaw::Name(n) if n == "per_episode" => Ok(TerrainMode::PerEpisode),
            TerrainRaw::Name(n) => Err(format!(
                "unknown terrain {n:?}: use \"per_episode\" or {{ seed = S }}"
            )),
            TerrainRaw::Seed(t) => Ok(TerrainMode::Fixed { seed: t.seed }),
        }
    }
}

impl From<TerrainMode> for TerrainRaw {
    fn from(t: TerrainMode) -> Self {
        match t {
            TerrainMode::PerEpisode => TerrainRaw::Name("per_episode".into()),
            TerrainMode::Fixed { seed } => TerrainRaw::Seed(SeedTable { seed }),
        }
    }
}

/// Multi-Walker parameters; every field has our default (`environments.md` 2.2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MultiWalkerConfig {
    /// number of walkers (agents), ≥ 1 (default 4; PettingZoo 3)
    pub n_walkers: usize,
    /// standard deviation of the noise on observed positions (entries 24–29), in package
    /// lengths (default 1e-3)
    pub position_noise: f64,
    /// standard deviation of the noise on the observed package angle (entry 30), rad
    /// (default 1e-3)
    pub angle_noise: f64,
    /// weight of the package-progress shaping, 130/30 reward per metre times this (default 1)
    pub forward_reward: f64,
    /// reward of a walker on the step it falls (default −10)
    pub fall_reward: f64,
    /// reward of every walker when the episode fails (package down, package x < 0, or a fall
    /// when terminate_on_fall), and of a falling walker when !terminate_on_fall (default −100)
    pub terminate_reward: f64,
    /// any fall ends the episode for everybody (default false; PettingZoo true)
    pub terminate_on_fall: bool,
    /// a fallen walker is parked out of the scene (default true)
    pub remove_on_fall: bool,
    /// every walker gets the mean reward of the walkers alive at the step's start (default
    /// false; PettingZoo true)
    pub shared_reward: bool,
    /// terrain vertices, 14/30 m apart (default 200)
    pub terrain_length: usize,
    /// episode length in env steps, then truncation (default 500)
    pub max_cycles: usize,
    /// physics substeps per 0.02 s env step (timestep 0.02/substeps s; default 4)
    pub substeps: usize,
    /// motor feedback gain as a fraction of the one-substep velocity solve, in (0, 1]
    /// (default 0.5)
    pub motor_gain: f64,
    /// terrain source: `"per_episode"` (default) or `{ seed = S }`
    pub terrain: TerrainMode,
}

impl Default for MultiWalkerConfig {
    fn default() -> Self {
        Self {
            n_walkers: 4,
            position_noise: 1e-3,
            angle_noise: 1e-3,
            forward_reward: 1.0,
            fall_reward: -10.0,
            terminate_reward: -100.0,
            terminate_on_fall: false,
            remove_on_fall: true,
            shared_reward: false,
            terrain_length: 200,
            max_cycles: 500,
            substeps: 4,
            motor_gain: 0.5,
            terrain: TerrainMode::PerEpisode,
        }
    }
}

/// Most walkers a model may hold (the hull–hull pairs grow as n²).
pub const MAX_WALKERS: usize = 64;

fn bad(key: &str, message: impl Into<String>) -> EnvError {
    EnvError::Config {
        key: key.to_string(),
        message: message.into(),
    }
}

impl MultiWalkerConfig {
    /// The fewest terrain vertices for `n` walkers: the last walker stands at vertex 10n, and
    /// its start window (±1 m) and the package's start must lie before the success line.
    pub fn min_terrain_length(n: usize) -> usize {
        let window = (CLEARANCE_WINDOW / TERRAIN_STEP).ceil() as usize;
        WALKER_SPACING * n + window + 1 + super::constants::SUCCESS_MARGIN
    }

    /// Physics timestep, s (0.02 / substeps).
    pub fn timestep(&self) -> f64 {
        super::constants::ENV_DT / self.substeps as f64
    }

    /// Refuses impossible values, naming the key.
    pub fn validate(&self) -> Result<()> {
        if self.n_walkers < 1 {
            return Err(bad("n_walkers", "must be at least 1"));
        }
        if self.n_walkers > MAX_WALKERS {
            return Err(bad("n_walkers", format!("must be at most {MAX_WALKERS}")));
        }
        let min = Self::min_terrain_length(self.n_walkers);
        if self.terrain_length < min {
            return Err(bad(
                "terrain_length",
                format!(
                    "{} vertices is too short for {} walkers: need at least {min}",
                    self.terrain_length, self.n_walkers
                ),
            ));
        }
        if self.substeps < 1 {
            return Err(bad("substeps", "must be at least 1"));
        }
        if self.max_cycles < 1 {
            return Err(bad("max_cycles", "must be at least 1"));
        }
        if !(self.motor_gain > 0.0 && self.motor_gain <= 1.0) {
            return Err(bad(
                "motor_gain",
                format!("{} is outside (0, 1]", self.motor_gain),
            ));
        }
        for (key, v) in [
            ("position_noise", self.position_noise),
            ("angle_noise", self.angle_noise),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(key, format!("{v} must be finite and ≥ 0")));
            }
        }
        for (key, v) in [
            ("forward_reward", self.forward_reward),
            ("fall_reward", self.fall_reward),
            ("terminate_reward", self.terminate_reward),
        ] {
            if !v.is_finite() {
                return Err(bad(key, format!("{v} is not finite")));
            }
        }
        Ok(())
    }

    /// Parses TOML text (keys as the field names), then validates. An unknown key, a wrong
    /// type or an impossible value is [`EnvError::Config`] naming the key.
    pub fn from_toml(text: &str) -> Result<Self> {
        let table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| bad("<toml>", e.message().to_string()))?;
        let config = match toml::Value::Table(table.clone()).try_into::<Self>() {
            Ok(c) => c,
            Err(e) => {
                // find the key: each key on its own against the same schema
                for (key, value) in &table {
                    let mut one = toml::Table::new();
                    one.insert(key.clone(), value.clone());
                    if let Err(e1) = toml::Value::Table(one).try_into::<Self>() {
                        return Err(bad(key, e1.message().to_string()));
                    }
                }
                return Err(bad("<toml>", e.message().to_string()));
            }
        };
        config.validate()?;
        Ok(config)
    }
}

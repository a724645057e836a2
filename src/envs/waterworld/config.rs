//! The Waterworld config: every parameter of spec 1.2 (`../shared/spec/environments.md`), with
//! our defaults, its validation and its TOML form.
//!
//! Units: lengths in the unit square (the arena is `[0, 1]²`), speeds in units per second of
//! simulated time where they are velocities, rewards in raw reward units.

use crate::envs::{EnvError, Result};
use serde::{Deserialize, Serialize};

/// One change of the number of pursuers during an episode.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduleEntry {
    /// the env step (counted from 1, at most max_cycles) after whose rewards the change happens
    pub after_step: usize,
    /// the number of pursuers alive from then on (≥ 1)
    pub n_pursuers: usize,
}

/// Waterworld parameters (spec 1.2); `Default` is our default config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WaterworldConfig {
    /// pursuers (agents) alive at reset (default 4; PZ 2)
    pub n_pursuers: usize,
    /// pursuers that must overlap a food item at once to capture it (default 2; PZ 1)
    pub n_coop: usize,
    /// food items ("evaders") (default 5)
    pub n_evaders: usize,
    /// poison items (default 10)
    pub n_poisons: usize,
    /// circular obstacles (default 1)
    pub n_obstacles: usize,
    /// sensor rays per pursuer, K (default 30); ray k points at angle 2πk/K in the world frame
    pub n_sensors: usize,
    /// sensor ray length R, units (default 0.2)
    pub sensor_range: f64,
    /// pursuer radius r, units (default 0.015); food has radius 2r, poison 0.75r
    pub radius: f64,
    /// obstacle radius R_o, units (default 0.1); used both physically and for sensing
    pub obstacle_radius: f64,
    /// obstacle centres, units, length n_obstacles; `None` draws them uniformly in
    /// `[R_o, 1 − R_o]²` at every reset (default `[[0.5, 0.5]]`)
    pub obstacle_coord: Option<Vec<[f64; 2]>>,
    /// the radius of the disc that the scaled action is clipped to, units/s added per step
    /// (default 0.5)
    pub pursuer_max_accel: f64,
    /// per-axis pursuer velocity limit V, units/s (default 0.2)
    pub pursuer_speed: f64,
    /// food velocity components are drawn in ±evader_speed, units/s (default 0.1)
    pub evader_speed: f64,
    /// poison velocity components are drawn in ±poison_speed, units/s (default 0.1)
    pub poison_speed: f64,
    /// reward to each pursuer taking part in a capture (default 10)
    pub food_reward: f64,
    /// reward per poison hit (default −1)
    pub poison_reward: f64,
    /// reward per food item overlapping the pursuer at the end of a step (default 0.01)
    pub encounter_reward: f64,
    /// reward per unit of action norm (after scaling and clipping), paid once per step
    /// (default −0.5)
    pub thrust_penalty: f64,
    /// weight of the agent's own reward against the mean over pursuers, in [0, 1] (default 1.0)
    pub local_ratio: f64,
    /// include the food, poison and pursuer speed channels (default true): obs 8K + 2, else 5K + 2
    pub speed_features: bool,
    /// episode length in env steps; the episode is truncated after it (default 500)
    pub max_cycles: usize,
    /// env steps per second of simulated time: dt = 1/fps s (default 15)
    pub fps: f64,
    /// motion substeps per env step; capture is checked after each (default 1)
    pub substeps: usize,
    /// changes of the number of pursuers, in increasing `after_step` (default none)
    pub schedule: Vec<ScheduleEntry>,
}

impl Default for WaterworldConfig {
    fn default() -> Self {
        Self {
            n_pursuers: 4,
            n_coop: 2,
            n_evaders: 5,
            n_poisons: 10,
            n_obstacles: 1,
            n_sensors: 30,
            sensor_range: 0.2,
            radius: 0.015,
            obstacle_radius: 0.1,
            obstacle_coord: Some(vec![[0.5, 0.5]]),
            pursuer_max_accel: 0.5,
            pursuer_speed: 0.2,
            evader_speed: 0.1,
            poison_speed: 0.1,
            food_reward: 10.0,
            poison_reward: -1.0,
            encounter_reward: 0.01,
            thrust_penalty: -0.5,
            local_ratio: 1.0,
            speed_features: true,
            max_cycles: 500,
            fps: 15.0,
            substeps: 1,
            schedule: Vec::new(),
        }
    }
}

fn bad(key: &str, message: impl Into<String>) -> EnvError {
    EnvError::Config {
        key: key.to_string(),
        message: message.into(),
    }
}

fn finite(key: &str, v: f64) -> Result<()> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(bad(key, format!("must be finite, got {v}")))
    }
}

fn non_negative(key: &str, v: f64) -> Result<()> {
    finite(key, v)?;
    if v < 0.0 {
        return Err(bad(key, format!("must be ≥ 0, got {v}")));
    }
    Ok(())
}

fn positive(key: &str, v: f64) -> Result<()> {
    finite(key, v)?;
    if v <= 0.0 {
        return Err(bad(key, format!("must be > 0, got {v}")));
    }
    Ok(())
}

impl WaterworldConfig {
    /// Radius of a food item, units (2r).
    pub fn food_radius(&self) -> f64 {
        2.0 * self.radius
    }

    /// Radius of a poison item, units (0.75r).
    pub fn poison_radius(&self) -> f64 {
        0.75 * self.radius
    }

    /// Observation size per pursuer: 8K + 2 with speed features, 5K + 2 without.
    pub fn obs_dim(&self) -> usize {
        let blocks = if self.speed_features { 8 } else { 5 };
        blocks * self.n_sensors + 2
    }

    /// The largest number of pursuer ids an episode can use: the largest id the schedule
    /// reaches + 1 (ids are never reused; additions take the next unused id).
    pub fn max_agents(&self) -> usize {
        let mut n = self.n_pursuers;
        let mut next_id = n;
        for e in &self.schedule {
            if e.n_pursuers > n {
                next_id += e.n_pursuers - n;
            }
            n = e.n_pursuers;
        }
        next_id
    }

    /// Refuses impossible values, naming the key in [`EnvError::Config`].
    pub fn validate(&self) -> Result<()> {
        if self.n_pursuers < 1 {
            return Err(bad("n_pursuers", "must be ≥ 1"));
        }
        if self.n_coop < 1 {
            return Err(bad("n_coop", "must be ≥ 1"));
        }
        if self.n_coop > self.n_pursuers {
            return Err(bad(
                "n_coop",
                format!(
                    "{} pursuers needed for a capture but only n_pursuers = {} exist",
                    self.n_coop, self.n_pursuers
                ),
            ));
        }
        if self.n_sensors < 1 {
            return Err(bad("n_sensors", "must be ≥ 1"));
        }
        positive("sensor_range", self.sensor_range)?;
        non_negative("radius", self.radius)?;
        if 2.0 * self.food_radius() >= 1.0 {
            return Err(bad(
                "radius",
                "food (radius 2r) must fit in the unit square: r < 0.25",
            ));
        }
        non_negative("obstacle_radius", self.obstacle_radius)?;
        if 2.0 * self.obstacle_radius >= 1.0 {
            return Err(bad("obstacle_radius", "must be < 0.5"));
        }
        if let Some(coords) = &self.obstacle_coord {
            if coords.len() != self.n_obstacles {
                return Err(bad(
                    "obstacle_coord",
                    format!(
                        "{} coordinates given for n_obstacles = {}",
                        coords.len(),
                        self.n_obstacles
                    ),
                ));
            }
            for c in coords {
                if !c.iter().all(|x| x.is_finite() && (0.0..=1.0).contains(x)) {
                    return Err(bad(
                        "obstacle_coord",
                        format!("{c:?} is not in the unit square"),
                    ));
                }
            }
        }
        non_negative("pursuer_max_accel", self.pursuer_max_accel)?;
        positive("pursuer_speed", self.pursuer_speed)?;
        non_negative("evader_speed", self.evader_speed)?;
        non_negative("poison_speed", self.poison_speed)?;
        finite("food_reward", self.food_reward)?;
        finite("poison_reward", self.poison_reward)?;
        finite("encounter_reward", self.encounter_reward)?;
        finite("thrust_penalty", self.thrust_penalty)?;
        finite("local_ratio", self.local_ratio)?;
        if !(0.0..=1.0).contains(&self.local_ratio) {
            return Err(bad(
                "local_ratio",
                format!("must be in [0, 1], got {}", self.local_ratio),
            ));
        }
        if self.max_cycles < 1 {
            return Err(bad("max_cycles", "must be ≥ 1"));
        }
        positive("fps", self.fps)?;
        if self.substeps < 1 {
            return Err(bad("substeps", "must be ≥ 1"));
        }
        let mut last = 0;
        for (i, e) in self.schedule.iter().enumerate() {
            if e.after_step <= last {
                return Err(bad(
                    &format!("schedule[{i}].after_step"),
                    format!(
                        "steps must be ≥ 1 and strictly increasing (got {} after {last})",
                        e.after_step
                    ),
                ));
            }
            if e.after_step > self.max_cycles {
                return Err(bad(
                    &format!("schedule[{i}].after_step"),
                    format!("{} is after max_cycles = {}", e.after_step, self.max_cycles),
                ));
            }
            if e.n_pursuers < 1 {
                return Err(bad(&format!("schedule[{i}].n_pursuers"), "must be ≥ 1"));
            }
            last = e.after_step;
        }
        Ok(())
    }

    /// Parses a TOML table of these keys (missing keys take the defaults) and validates it.
    /// An unknown key, a wrong type or a syntax error becomes [`EnvError::Config`] naming the key
    /// (dotted, with `[i]` for array entries, e.g. `schedule[0].after_step`).
    pub fn from_toml(text: &str) -> Result<Self> {
        let config: Self = toml::from_str(text).map_err(|e| toml_error(text, &e))?;
        config.validate()?;
        Ok(config)
    }
}

/// Turns a TOML error into [`EnvError::Config`], finding the key from the error's span.
fn toml_error(text: &str, e: &toml::de::Error) -> EnvError {
    let message = e.message().trim().to_string();
    // serde names an unknown field between backticks
    if let Some(rest) = message.strip_prefix("unknown field `") {
        if let Some(end) = rest.find('`') {
            let field = &rest[..end];
            let key = e
                .span()
                .map(|s| key_at(text, s.start))
                .filter(|k| k.ends_with(field))
                .unwrap_or_else(|| field.to_string());
            return bad(&key, message);
        }
    }
    let key = e
        .span()
        .map(|s| key_at(text, s.start))
        .unwrap_or_else(|| "(toml)".to_string());
    bad(&key, message)
}

/// The dotted key whose line holds byte `pos` of `text`: the table header in force
/// (`[[schedule]]` entries numbered) joined with the key before `=` on that line.
fn key_at(text: &str, pos: usize) -> String {
    let mut prefix = String::new();
    let mut counts: Vec<(String, usize)> = Vec::new();
    let mut start = 0;
    for line in text.split_inclusive('\n') {
        let end = start + line.len();
        let trimmed = line.trim();
        if let Some(name) = trimmed
            .strip_prefix("[[")
            .and_then(|s| s.split("]]").next())
        {
            let name = name.trim().to_string();
            let idx = match counts.iter_mut().find(|(n, _)| *n == name) {
                Some((_, c)) => {
                    *c += 1;
                    *c - 1
                }
                None => {
                    counts.push((name.clone(), 1));
                    0
                }
            };
            prefix = format!("{name}[{idx}]");
        } else if let Some(name) = trimmed.strip_prefix('[').and_then(|s| s.split(']').next()) {
            prefix = name.trim().to_string();
        }
        if pos < end || end == text.len() {
            let key = line
                .split('=')
                .next()
                .filter(|_| line.contains('='))
                .map(|k| k.trim().trim_matches('"').to_string());
            return match (key, prefix.is_empty()) {
                (Some(k), true) => k,
                (Some(k), false) => format!("{prefix}.{k}"),
                (None, false) => prefix,
                (None, true) => trimmed.to_string(),
            };
        }
        start = end;
    }
    "(toml)".to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key_of(text: &str) -> String {
        match WaterworldConfig::from_toml(text) {
            Err(EnvError::Config { key, .. }) => key,
            other => panic!("expected a config error, got {other:?}"),
        }
    }

    #[test]
    fn defaults_validate_and_round_trip() {
        let c = WaterworldConfig::default();
        c.validate().unwrap();
        assert_eq!(c.obs_dim(), 242);
        assert_eq!(c.max_agents(), 4);
        let text = toml::to_string(&c).unwrap();
        assert_eq!(WaterworldConfig::from_toml(&text).unwrap(), c);
        assert_eq!(WaterworldConfig::from_toml("").unwrap(), c);
    }

    #[test]
    fn toml_errors_name_the_key() {
        assert_eq!(key_of("n_pursuers = 4\nbogus = 1\n"), "bogus");
        assert_eq!(key_of("n_pursuers = \"four\"\n"), "n_pursuers");
        assert_eq!(key_of("n_coop = -1\n"), "n_coop");
        assert_eq!(key_of("n_coop = 5\n"), "n_coop");
        assert_eq!(
            key_of("[[schedule]]\nafter_step = 10\nn_pursuers = 2\n[[schedule]]\nafter_step = \"x\"\nn_pursuers = 3\n"),
            "schedule[1].after_step"
        );
        assert_eq!(
            key_of("[[schedule]]\nafter_step = 10\nn_pursuers = 2\nextra = 1\n"),
            "schedule[0].extra"
        );
    }

    #[test]
    fn schedule_sets_max_agents() {
        let c = WaterworldConfig {
            schedule: vec![
                ScheduleEntry {
                    after_step: 10,
                    n_pursuers: 6,
                },
                ScheduleEntry {
                    after_step: 20,
                    n_pursuers: 2,
                },
                ScheduleEntry {
                    after_step: 30,
                    n_pursuers: 5,
                },
            ],
            ..Default::default()
        };
        c.validate().unwrap();
        // 0..4, +4,5 → 6; remove down to 2; +6,7,8 → max id 8
        assert_eq!(c.max_agents(), 9);
    }
}

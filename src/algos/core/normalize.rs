//! Running normalisation of observations and rewards, as CleanRL's PPO gets it from
//! Gymnasium's `NormalizeObservation` and `NormalizeReward` wrappers: a running mean and
//! variance (Chan et al.'s parallel update, starting from a count of 1e-4), observations
//! standardised and clipped to ±10, rewards divided by the running standard deviation of each
//! agent's discounted return and clipped to ±10. The state is kept in checkpoints as f64 bits,
//! so a resumed run normalises exactly as one run straight through.
//!
//! Every algorithm uses them the same way: the stats move with the observations the agents act
//! on while training (one sample per acting agent and env step, every agent's observation into
//! the same stats), evaluation reads them frozen, and a checkpoint holds them as a
//! [`NormState`]. [`RewardScaling`] is the baselines' `reward_scale` key.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::AlgoError;

/// Clip of normalised observations and scaled rewards.
pub const CLIP: f64 = 10.0;
/// Added to variances before the square root.
pub const EPS: f64 = 1e-8;

/// A running mean and variance per coordinate.
#[derive(Clone, Debug, PartialEq)]
pub struct RunningStats {
    /// samples seen (starts at 1e-4 as Gymnasium's RunningMeanStd)
    pub count: f64,
    /// running mean, shape (dim,)
    pub mean: Vec<f64>,
    /// running population variance, shape (dim,)
    pub var: Vec<f64>,
}

impl RunningStats {
    /// Stats of `dim` coordinates: mean 0, variance 1, count 1e-4.
    pub fn new(dim: usize) -> Self {
        Self {
            count: 1e-4,
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
        }
    }

    /// Adds a batch of `rows.len() / dim` samples, row-major (sample k is
    /// `rows[k·dim .. (k+1)·dim]`).
    pub fn update(&mut self, rows: &[f64]) {
        let dim = self.mean.len();
        if dim == 0 || rows.is_empty() {
            return;
        }
        let n = (rows.len() / dim) as f64;
        let total = self.count + n;
        for i in 0..dim {
            let col = rows.iter().skip(i).step_by(dim);
            let bm = col.clone().sum::<f64>() / n;
            let bv = col.map(|x| (x - bm) * (x - bm)).sum::<f64>() / n;
            let delta = bm - self.mean[i];
            let m2 = self.var[i] * self.count + bv * n + delta * delta * self.count * n / total;
            self.mean[i] += delta * n / total;
            self.var[i] = m2 / total;
        }
        self.count = total;
    }

    /// `x` standardised coordinate-wise (row-major samples) and clipped to ±[`CLIP`].
    pub fn normalise(&self, x: &[f64]) -> Vec<f64> {
        let dim = self.mean.len().max(1);
        x.iter()
            .enumerate()
            .map(|(k, &v)| {
                let i = k % dim;
                ((v - self.mean[i]) / (self.var[i] + EPS).sqrt()).clamp(-CLIP, CLIP)
            })
            .collect()
    }

    /// [`RunningStats::normalise`] of f32 rows into `out` (same length), computed in f64: the
    /// replayed observations of an off-policy learner, normalised when they are sampled.
    pub fn normalise_f32_into(&self, x: &[f32], out: &mut [f32]) {
        let dim = self.mean.len().max(1);
        for (k, (o, &v)) in out.iter_mut().zip(x).enumerate() {
            let i = k % dim;
            *o = ((v as f64 - self.mean[i]) / (self.var[i] + EPS).sqrt()).clamp(-CLIP, CLIP) as f32;
        }
    }
}

/// Rewards divided by the running standard deviation of each agent's discounted return
/// (Gymnasium's `NormalizeReward`, one return per agent slot).
#[derive(Clone, Debug, PartialEq)]
pub struct RewardScale {
    /// discount of the return whose spread is tracked
    pub gamma: f64,
    /// each agent slot's running discounted return, shape (slots,)
    pub ret: Vec<f64>,
    /// stats of the returns
    pub stats: RunningStats,
}

impl RewardScale {
    /// A scaler for `slots` agent slots.
    pub fn new(slots: usize, gamma: f64) -> Self {
        Self {
            gamma,
            ret: vec![0.0; slots],
            stats: RunningStats::new(1),
        }
    }

    /// The scaled rewards of agents `slots` (their raw rewards `r`), clipped to ±`clip`
    /// ([`CLIP`] as CleanRL; 0: unclipped); `done[k]` resets agent k's return after this step.
    pub fn scale(&mut self, slots: &[usize], r: &[f64], done: &[bool], clip: f64) -> Vec<f64> {
        let mut rets = Vec::with_capacity(slots.len());
        for (&s, &x) in slots.iter().zip(r) {
            self.ret[s] = self.ret[s] * self.gamma + x;
            rets.push(self.ret[s]);
        }
        self.stats.update(&rets);
        let sd = (self.stats.var[0] + EPS).sqrt();
        for (&s, &d) in slots.iter().zip(done) {
            if d {
                self.ret[s] = 0.0;
            }
        }
        if clip > 0.0 {
            r.iter().map(|x| (x / sd).clamp(-clip, clip)).collect()
        } else {
            r.iter().map(|x| x / sd).collect()
        }
    }
}

/// The baselines' `reward_scale` key: `true` divides every reward by the running standard
/// deviation of its agent's discounted return ([`RewardScale`], SMAL's `reward_scale = true`),
/// `false` keeps the rewards raw, a number multiplies every reward by it (the key's meaning
/// before the running scale existed, so older configs and checkpoints read as they did).
/// Episode metrics are raw whatever it says.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RewardScaling {
    /// `true`: by the running spread of each agent's discounted return
    Running,
    /// `false`: raw rewards
    Off,
    /// a number: every reward times this fixed factor
    Factor(f64),
}

impl RewardScaling {
    /// Whether rewards are divided by the running return spread.
    pub fn is_running(self) -> bool {
        self == Self::Running
    }

    /// The fixed factor on every reward (1 unless [`RewardScaling::Factor`]).
    pub fn factor(self) -> f64 {
        match self {
            Self::Factor(f) => f,
            _ => 1.0,
        }
    }

    /// Checks that a factor is finite (`key` names the key in the error).
    pub fn validate(self, key: &str) -> Result<(), AlgoError> {
        match self {
            Self::Factor(f) if !f.is_finite() => Err(AlgoError::config(key, "must be finite")),
            _ => Ok(()),
        }
    }
}

impl Serialize for RewardScaling {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match *self {
            Self::Running => s.serialize_bool(true),
            Self::Off => s.serialize_bool(false),
            Self::Factor(f) => s.serialize_f64(f),
        }
    }
}

impl<'de> Deserialize<'de> for RewardScaling {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = RewardScaling;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str(
                    "true (the running return scale), false (raw) or a number (a fixed factor)",
                )
            }
            fn visit_bool<E>(self, v: bool) -> Result<RewardScaling, E> {
                Ok(if v {
                    RewardScaling::Running
                } else {
                    RewardScaling::Off
                })
            }
            fn visit_f64<E>(self, v: f64) -> Result<RewardScaling, E> {
                Ok(RewardScaling::Factor(v))
            }
            fn visit_i64<E>(self, v: i64) -> Result<RewardScaling, E> {
                Ok(RewardScaling::Factor(v as f64))
            }
            fn visit_u64<E>(self, v: u64) -> Result<RewardScaling, E> {
                Ok(RewardScaling::Factor(v as f64))
            }
        }
        d.deserialize_any(V)
    }
}

/// The normalisers' state as exact f64 bits (checkpoint metadata).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct NormState {
    /// observation stats: count, then means, then variances (f64 bits)
    pub obs: Option<Vec<u64>>,
    /// reward scale: gamma, count, mean, var, then the returns (f64 bits)
    pub reward: Option<Vec<u64>>,
}

fn bits(v: impl IntoIterator<Item = f64>) -> Vec<u64> {
    v.into_iter().map(f64::to_bits).collect()
}

impl NormState {
    /// Captures the normalisers.
    pub fn capture(obs: Option<&RunningStats>, reward: Option<&RewardScale>) -> Self {
        Self {
            obs: obs.map(|s| {
                bits(
                    std::iter::once(s.count)
                        .chain(s.mean.iter().copied())
                        .chain(s.var.iter().copied()),
                )
            }),
            reward: reward.map(|r| {
                bits(
                    [r.gamma, r.stats.count, r.stats.mean[0], r.stats.var[0]]
                        .into_iter()
                        .chain(r.ret.iter().copied()),
                )
            }),
        }
    }

    /// Restores observation stats of `dim` coordinates; `None` when none were stored or the
    /// size does not fit.
    pub fn obs_stats(&self, dim: usize) -> Option<RunningStats> {
        let v: Vec<f64> = self
            .obs
            .as_ref()?
            .iter()
            .map(|&b| f64::from_bits(b))
            .collect();
        (v.len() == 1 + 2 * dim).then(|| RunningStats {
            count: v[0],
            mean: v[1..1 + dim].to_vec(),
            var: v[1 + dim..].to_vec(),
        })
    }

    /// Restores the reward scale of `slots` agent slots; `None` when none was stored or the
    /// slot count does not fit.
    pub fn reward_scale(&self, slots: usize) -> Option<RewardScale> {
        let v: Vec<f64> = self
            .reward
            .as_ref()?
            .iter()
            .map(|&b| f64::from_bits(b))
            .collect();
        (v.len() == 4 + slots).then(|| RewardScale {
            gamma: v[0],
            ret: v[4..].to_vec(),
            stats: RunningStats {
                count: v[1],
                mean: vec![v[2]],
                var: vec![v[3]],
            },
        })
    }

    /// The observation stats a restored trainer needs: `None` when `on` is false, else the
    /// stored stats of `dim` coordinates, or an error naming the checkpoint `path` when it
    /// holds none (a file written before the normaliser state existed) or stats of another
    /// size.
    pub fn restore_obs(
        &self,
        on: bool,
        dim: usize,
        path: &Path,
    ) -> Result<Option<RunningStats>, AlgoError> {
        if !on {
            return Ok(None);
        }
        self.obs_stats(dim)
            .map(Some)
            .ok_or_else(|| AlgoError::Checkpoint {
                path: path.to_path_buf(),
                message: format!(
                "obs_norm is on but the checkpoint holds no stats of {dim} observations (written \
                 before observation normalisation was kept in checkpoints?)"
            ),
            })
    }

    /// The reward scale a restored trainer needs: `None` when `on` is false, else the stored
    /// scale of `slots` agent slots, or an error naming the checkpoint `path`.
    pub fn restore_reward(
        &self,
        on: bool,
        slots: usize,
        path: &Path,
    ) -> Result<Option<RewardScale>, AlgoError> {
        if !on {
            return Ok(None);
        }
        self.reward_scale(slots)
            .map(Some)
            .ok_or_else(|| AlgoError::Checkpoint {
                path: path.to_path_buf(),
                message: format!(
                    "reward_scale is on but the checkpoint holds no reward scale of {slots} agents"
                ),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batched_updates_match_the_plain_mean_and_variance() {
        let xs: Vec<f64> = (0..40)
            .map(|k| ((k * 7919) % 97) as f64 * 0.3 - 5.0)
            .collect();
        let mut s = RunningStats::new(2);
        for chunk in xs.chunks(6) {
            s.update(chunk);
        }
        for i in 0..2 {
            let col: Vec<f64> = xs.iter().skip(i).step_by(2).copied().collect();
            let m = col.iter().sum::<f64>() / col.len() as f64;
            let v = col.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / col.len() as f64;
            // the 1e-4 prior sample moves them only slightly
            assert!(
                (s.mean[i] - m).abs() < 1e-4 * (1.0 + m.abs()),
                "{} {m}",
                s.mean[i]
            );
            assert!((s.var[i] - v).abs() < 1e-3 * (1.0 + v), "{} {v}", s.var[i]);
        }
        let z = s.normalise(&[1e9, -1e9]);
        assert_eq!(z, vec![CLIP, -CLIP]);
    }

    #[test]
    fn reward_scale_resets_returns_and_round_trips() {
        let mut r = RewardScale::new(3, 0.99);
        let a = r.scale(&[0, 2], &[1.0, 2.0], &[false, true], CLIP);
        assert_eq!(r.ret, vec![1.0, 0.0, 0.0]);
        assert!(a[0] > 0.0 && a[1] > a[0]);
        // the clip bounds |scaled reward|; 0 leaves it unclipped, with the same stats
        let mut spread = RewardScale::new(1, 0.99);
        for k in 0..10_000 {
            spread.scale(&[0], &[if k % 2 == 0 { 1.0 } else { -1.0 }], &[true], CLIP);
        }
        let mut unclipped = spread.clone();
        let big = spread.scale(&[0], &[-100.0], &[true], CLIP);
        assert_eq!(big, vec![-CLIP]);
        let raw = unclipped.scale(&[0], &[-100.0], &[true], 0.0);
        assert!(raw[0] < -3.0 * CLIP, "{raw:?}");
        assert_eq!(unclipped, spread);
        let obs = RunningStats::new(4);
        let st = NormState::capture(Some(&obs), Some(&r));
        assert_eq!(st.obs_stats(4), Some(obs.clone()));
        assert_eq!(st.obs_stats(5), None);
        assert_eq!(st.reward_scale(3), Some(r));
        assert_eq!(st.reward_scale(4), None);
        // restoring: nothing when off, an error naming the file when missing
        let p = Path::new("old.safetensors");
        assert_eq!(st.restore_obs(false, 9, p).unwrap(), None);
        assert_eq!(st.restore_obs(true, 4, p).unwrap(), Some(obs));
        let e = NormState::default().restore_obs(true, 4, p).unwrap_err();
        assert!(e.to_string().contains("old.safetensors"), "{e}");
        let e = NormState::default().restore_reward(true, 3, p).unwrap_err();
        assert!(e.to_string().contains("reward_scale"), "{e}");
    }

    #[test]
    fn f32_rows_normalise_as_f64_ones() {
        let mut s = RunningStats::new(2);
        s.update(&[1.0, 2.0, 3.0, -4.0, 0.5, 7.0]);
        let x = [0.25f32, -3.0, 1e6, 2.0];
        let mut out = [0.0f32; 4];
        s.normalise_f32_into(&x, &mut out);
        let want: Vec<f32> = s
            .normalise(&x.map(|v| v as f64))
            .iter()
            .map(|&v| v as f32)
            .collect();
        assert_eq!(out.to_vec(), want);
    }

    #[test]
    fn reward_scaling_reads_booleans_and_numbers() {
        #[derive(Deserialize, Serialize)]
        struct T {
            r: RewardScaling,
        }
        for (text, want) in [
            ("r = true", RewardScaling::Running),
            ("r = false", RewardScaling::Off),
            ("r = 0.5", RewardScaling::Factor(0.5)),
            ("r = 2", RewardScaling::Factor(2.0)),
        ] {
            let t: T = toml::from_str(text).unwrap();
            assert_eq!(t.r, want, "{text}");
            // and back, through TOML and through JSON (checkpoint metadata)
            let again: T = toml::from_str(&toml::to_string(&t).unwrap()).unwrap();
            assert_eq!(again.r, want);
            let json: T = serde_json::from_str(&serde_json::to_string(&t).unwrap()).unwrap();
            assert_eq!(json.r, want);
        }
        let e = toml::from_str::<T>("r = \"yes\"")
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("fixed factor"), "{e}");
        assert_eq!(RewardScaling::Factor(0.5).factor(), 0.5);
        assert_eq!(RewardScaling::Running.factor(), 1.0);
        assert!(RewardScaling::Factor(f64::NAN)
            .validate("reward_scale")
            .is_err());
    }
}

//! [`RunSpec`]: what a run is (env, seed, budget, the algorithm's config), and the
//! [`Counters`] every training loop keeps and every checkpoint restores.

use serde::{Deserialize, Serialize};

/// What a run is: env, its config, seed, budget and the algorithm's config `C`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSpec<C> {
    /// env name (or model path)
    pub env: String,
    /// the env's TOML table as text ("" for defaults)
    pub env_toml: String,
    /// the run's seed
    pub seed: u64,
    /// total env steps
    pub steps: u64,
    /// the algorithm's hyper-parameters
    pub algo: C,
}

/// No algorithm-specific counters.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct NoExtra {}

/// Counters that a checkpoint restores: the four every loop keeps, and an algorithm's own
/// (`X`, flattened into the same JSON object).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Counters<X = NoExtra> {
    /// env steps taken
    pub step: u64,
    /// episodes started
    pub episode: u64,
    /// updates done
    pub updates: u64,
    /// next step at which a checkpoint is due
    pub next_ckpt: u64,
    /// the algorithm's own counters
    #[serde(flatten)]
    pub extra: X,
}

impl<X> Counters<X> {
    /// Whether a checkpoint is due at an episode boundary reached at `step` (`every` env steps
    /// apart): if so, moves the next due step past `step`.
    pub fn checkpoint_due(&mut self, every: u64) -> bool {
        if self.step < self.next_ckpt {
            return false;
        }
        while self.next_ckpt <= self.step {
            self.next_ckpt += every;
        }
        true
    }
}

//! Vectorised rollouts: K env copies stepped in parallel with rayon.
//!
//! Copy k is reset with [`copy_seed`]`(seed, k)`, its own seed stream, and owns its RNG, so the
//! results are bitwise the same for any number of threads.

use super::{MultiAgentEnv, Result, Step};
use rayon::prelude::*;

/// The seed of copy `k` of a vectorised env seeded with `seed` (SplitMix64 of both), so copies
/// draw independent streams.
pub fn copy_seed(seed: u64, k: u64) -> u64 {
    let mut z = seed ^ k.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// K copies of one env.
pub struct VecEnv {
    envs: Vec<Box<dyn MultiAgentEnv>>,
}

impl VecEnv {
    /// Wraps env copies (built with the same name and config).
    pub fn new(envs: Vec<Box<dyn MultiAgentEnv>>) -> Self {
        VecEnv { envs }
    }

    /// Builds `k` copies through the registry.
    pub fn make(name: &str, config: Option<&str>, k: usize) -> Result<Self> {
        let envs = (0..k)
            .map(|_| super::registry::make(name, config))
            .collect::<Result<Vec<_>>>()?;
        Ok(VecEnv { envs })
    }

    /// Number of copies.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Whether there are no copies.
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// The copies.
    pub fn envs(&self) -> &[Box<dyn MultiAgentEnv>] {
        &self.envs
    }

    /// The copies, mutably.
    pub fn envs_mut(&mut self) -> &mut [Box<dyn MultiAgentEnv>] {
        &mut self.envs
    }

    /// Resets every copy, copy k with `copy_seed(seed, k)`, in parallel.
    pub fn reset(&mut self, seed: u64) -> Result<()> {
        self.envs
            .par_iter_mut()
            .enumerate()
            .try_for_each(|(k, e)| e.reset(copy_seed(seed, k as u64)).map(|_| ()))
    }

    /// Steps every copy that is still running with its action rows, in parallel; copies whose
    /// episode ended are left as they are.
    pub fn step(&mut self, actions: &[Vec<f64>]) -> Result<()> {
        self.envs
            .par_iter_mut()
            .zip(actions.par_iter())
            .try_for_each(|(e, a)| {
                if e.last().done() {
                    Ok(())
                } else {
                    e.step(a).map(|_| ())
                }
            })
    }

    /// The last step of each copy.
    pub fn last(&self) -> Vec<&Step> {
        self.envs.iter().map(|e| e.last()).collect()
    }
}

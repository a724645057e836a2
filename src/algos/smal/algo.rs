//! SMAL's [`Trainer`] as an [`Algorithm`] of the shared run-directory machinery.

use super::train::{Observer, Trainer};
use super::Result;
use crate::algos::run::Algorithm;

impl Algorithm for Trainer {
    fn reward_terms(&self) -> Vec<String> {
        self.env.spec().reward_terms.clone()
    }
    fn log_every(&self) -> u64 {
        self.spec.smal.log_every as u64
    }
    fn step(&self) -> u64 {
        self.counters.step
    }
    fn train(&mut self, obs: &mut dyn Observer) -> Result<()> {
        self.run(obs)
    }
}

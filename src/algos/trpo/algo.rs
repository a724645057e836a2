//! The `trpo` entry in [`crate::algos::registry`]: the trainer as an [`Algorithm`] and a
//! [`Trainable`] (config, fresh start, resume, benchmark).

use std::path::Path;

use super::config::TrpoConfig;
use super::train::{RunSpec, Trainer, UPDATE_COLUMNS};
use super::Result;
use crate::algos::core::algorithm::common_algorithm_methods;
use crate::algos::core::{Acting, Algorithm, EpisodeRow, EvalPolicy, NullObserver};
use crate::algos::registry::{BenchFigure, Entry, Trainable};

/// The registry entry.
pub static ENTRY: Entry<Trainer> = Entry::new(
    "trpo",
    "PS-TRPO: one shared Gaussian policy, each agent's trajectory its own path",
    "trpo",
    true,
);

impl Algorithm for Trainer {
    fn name(&self) -> &'static str {
        "trpo"
    }
    common_algorithm_methods!(UPDATE_COLUMNS);
    /// The Gaussian mean (or a sample), cut at `max_path`; nothing is recorded for training;
    /// `edges` 0.
    fn eval_episode(&mut self, seed: u64, k: u64, policy: EvalPolicy) -> Result<EpisodeRow> {
        let saved = self.counters.clone();
        self.counters.episode = k;
        self.start_episode(seed)?;
        while !self.env_step(Acting::Eval(policy))?.1 {}
        let row = self.finish_episode();
        self.counters = saved;
        self.clear_episode();
        Ok(row)
    }
}

impl Trainable for Trainer {
    type Config = TrpoConfig;

    fn config(_name: &str, env: &str, table: &toml::Table) -> Result<TrpoConfig> {
        TrpoConfig::from_table_for(table, env)
    }
    fn fresh(spec: RunSpec) -> Result<Self> {
        Trainer::new(spec)
    }
    fn restore(path: &Path) -> Result<Self> {
        super::checkpoint::restore(path)
    }
    /// The default iteration (12 000 agent-steps, then one TRPO update), in whole iterations.
    fn bench(env: &str, seconds: f64) -> Result<Vec<BenchFigure>> {
        let trpo = TrpoConfig {
            checkpoint_every: usize::MAX / 2,
            ..Default::default()
        };
        let batch = trpo.batch;
        let mut tr = Trainer::new(RunSpec {
            env: env.to_string(),
            env_toml: String::new(),
            seed: 0,
            steps: u64::MAX / 2,
            algo: trpo,
        })?;
        let rate = crate::algos::core::run::timed_steps_per_second(seconds, 0, |target| {
            while tr.counters.step < target {
                tr.iteration(&mut NullObserver)?;
            }
            Ok(tr.counters.step)
        })?;
        Ok(vec![BenchFigure {
            algo: "trpo".into(),
            note: format!("{batch} agent-steps per iteration"),
            detail: serde_json::json!({ "batch": batch }),
            env_steps_per_s: rate,
        }])
    }
}

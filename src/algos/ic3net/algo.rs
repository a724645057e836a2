//! The `ic3net` entry in [`crate::algos::registry`]: the trainer as an [`Algorithm`] and a
//! [`Trainable`] (config, fresh start, resume, benchmark).

use std::path::Path;

use super::config::Ic3netConfig;
use super::train::{RunSpec, Trainer, UPDATE_COLUMNS};
use super::Result;
use crate::algos::core::algorithm::common_algorithm_methods;
use crate::algos::core::{Algorithm, EpisodeRow, EvalPolicy, NullObserver, Traced};
use crate::algos::registry::{BenchFigure, Entry, Trainable};

/// The registry entry.
pub static ENTRY: Entry<Trainer> = Entry::new(
    "ic3net",
    "IC3Net: shared LSTM policy with gated communication, REINFORCE (continuous port)",
    "ic3net",
    true,
);

impl Algorithm for Trainer {
    fn name(&self) -> &'static str {
        "ic3net"
    }
    common_algorithm_methods!(UPDATE_COLUMNS);
    /// `edges` are the mean ordered talking pairs per step.
    fn eval_episode(&mut self, seed: u64, k: u64, policy: EvalPolicy) -> Result<EpisodeRow> {
        let saved = self.counters.clone();
        self.counters.episode = k;
        let row = self.eval_row(seed, policy);
        self.counters = saved;
        row
    }
    fn records_graph(&self) -> bool {
        true
    }
    /// As `eval_episode`, recording before each step the agents, their positions, the gated
    /// comm kernel as edge weights and the hidden states sent and received.
    fn eval_trace(&mut self, seed: u64, k: u64, policy: EvalPolicy) -> Result<Traced> {
        self.trace = Some(Vec::new());
        let row = self.eval_episode(seed, k, policy);
        let trace = self.trace.take().unwrap_or_default();
        Ok((row?, trace))
    }
}

impl Trainable for Trainer {
    type Config = Ic3netConfig;

    fn config(_name: &str, env: &str, table: &toml::Table) -> Result<Ic3netConfig> {
        Ic3netConfig::from_table_for(table, env)
    }
    fn fresh(spec: RunSpec) -> Result<Self> {
        Trainer::new(spec)
    }
    fn restore(path: &Path) -> Result<Self> {
        super::checkpoint::restore(path)
    }
    /// The default schedule: one update per `batch_steps` = 8000 env steps of whole episodes,
    /// timed in whole batches after one warm-up batch.
    fn bench(env: &str, seconds: f64) -> Result<Vec<BenchFigure>> {
        let ic3net = Ic3netConfig {
            checkpoint_every: usize::MAX / 2,
            ..Default::default()
        };
        let batch = ic3net.batch_steps as u64;
        let mut tr = Trainer::new(RunSpec {
            env: env.to_string(),
            env_toml: String::new(),
            seed: 0,
            steps: batch,
            algo: ic3net,
        })?;
        tr.run(&mut NullObserver)?;
        let first = tr.counters.step;
        let rate = crate::algos::core::run::timed_steps_per_second(seconds, first, |_| {
            // whole batches: the timed unit is one rollout plus its update
            tr.spec.steps = tr.counters.step + batch;
            tr.train_batch(&mut NullObserver)?;
            Ok(tr.counters.step)
        })?;
        Ok(vec![BenchFigure {
            algo: "ic3net".into(),
            note: format!("one update per {batch} steps"),
            detail: serde_json::json!({ "batch_steps": batch }),
            env_steps_per_s: rate,
        }])
    }
}

//! SMAL's entry in [`crate::algos::registry`]: its trainer as an [`Algorithm`] and a
//! [`Trainable`] (config, fresh start, resume, benchmark).

use std::path::Path;

use super::config::{Learner, SmalConfig};
use super::train::{RunSpec, Trainer, UPDATE_COLUMNS};
use super::Result;
use crate::algos::core::algorithm::common_algorithm_methods;
use crate::algos::core::{Acting, Algorithm, EpisodeRow, EvalPolicy, Traced};
use crate::algos::registry::{BenchFigure, Entry, Trainable};

/// The registry entry.
pub static ENTRY: Entry<Trainer> =
    Entry::new("smal", "Structural Multi-Agent Learning", "smal", true);

impl Algorithm for Trainer {
    fn name(&self) -> &'static str {
        "smal"
    }
    common_algorithm_methods!(UPDATE_COLUMNS);
    /// Mean action and deterministic gate, or both sampled.
    fn eval_episode(&mut self, seed: u64, k: u64, policy: EvalPolicy) -> Result<EpisodeRow> {
        let saved = self.counters.clone();
        self.counters.episode = k;
        self.start_episode(seed, Acting::Eval(policy))?;
        while !self.env_step(Acting::Eval(policy))?.1 {}
        let row = self.finish_episode();
        self.counters = saved;
        Ok(row)
    }
    fn records_graph(&self) -> bool {
        true
    }

    /// As `eval_episode`, recording before each step the agents, their positions and the
    /// edges v they act with.
    fn eval_trace(&mut self, seed: u64, k: u64, policy: EvalPolicy) -> Result<Traced> {
        let saved = self.counters.clone();
        self.counters.episode = k;
        self.start_episode(seed, Acting::Eval(policy))?;
        let mut trace = Vec::new();
        loop {
            trace.push(self.trace_step(trace.len()));
            if self.env_step(Acting::Eval(policy))?.1 {
                break;
            }
        }
        let row = self.finish_episode();
        self.counters = saved;
        Ok((row, trace))
    }
}

impl Trainable for Trainer {
    type Config = SmalConfig;

    fn config(_name: &str, env: &str, table: &toml::Table) -> Result<SmalConfig> {
        SmalConfig::from_table_for(table, env)
    }
    fn fresh(spec: RunSpec) -> Result<Self> {
        Trainer::new(spec)
    }
    fn restore(path: &Path) -> Result<Self> {
        super::checkpoint::restore(path)
    }
    /// Both learners at the default config (`ac`: one update of `batch` every `update_every`
    /// env steps; `pg`: rollouts of `pg.rollout` steps, `pg.epochs` × `pg.minibatches` Adam
    /// steps), after a warm-up of 1000 env steps (one rollout for `pg`).
    fn bench(env: &str, seconds: f64) -> Result<Vec<BenchFigure>> {
        let mut out = Vec::new();
        let d = SmalConfig::default();
        let notes = [
            format!("batch {} every {} steps", d.batch, d.update_every),
            format!(
                "rollouts of {} steps, {} epochs x {} minibatches",
                d.pg.rollout, d.pg.epochs, d.pg.minibatches
            ),
        ];
        for ((label, learner), note) in [("ac", Learner::Ac), ("pg", Learner::Pg)]
            .into_iter()
            .zip(notes)
        {
            let smal = SmalConfig {
                learner,
                warmup: 1000,
                checkpoint_every: usize::MAX / 2,
                ..Default::default()
            };
            let mut tr = Trainer::new(RunSpec {
                env: env.to_string(),
                env_toml: String::new(),
                seed: 0,
                steps: 1000.max(d.pg.rollout as u64),
                algo: smal,
            })?;
            let rate = crate::algos::core::run::bench_rate(&mut tr, seconds)?;
            out.push(BenchFigure {
                algo: format!("smal/{label}"),
                note,
                detail: serde_json::json!({}),
                env_steps_per_s: rate,
            });
        }
        Ok(out)
    }
}

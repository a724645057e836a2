//! The `maddpg` and `cmaddpg` entries in [`crate::algos::registry`]: the trainer as an
//! [`Algorithm`] and a [`Trainable`] (config, fresh start, resume, benchmark).

use std::path::Path;

use super::config::MaddpgConfig;
use super::train::{RunSpec, Trainer, UPDATE_COLUMNS};
use super::Result;
use crate::algos::core::algorithm::common_algorithm_methods;
use crate::algos::core::{Acting, Algorithm, EpisodeRow, EvalPolicy};
use crate::algos::registry::{BenchFigure, Entry, Trainable};

/// The `maddpg` entry.
pub static MADDPG: Entry<Trainer> = Entry::new(
    "maddpg",
    "MADDPG: per-agent actors, centralised critics",
    "maddpg",
    true,
);

/// The `cmaddpg` entry: the `[maddpg]` table with `centralised = true`.
pub static CMADDPG: Entry<Trainer> = Entry::new(
    "cmaddpg",
    "centralised MADDPG: one actor and critic on all agents, team reward",
    "maddpg",
    false,
);

impl Algorithm for Trainer {
    fn name(&self) -> &'static str {
        self.spec.algo_name()
    }
    common_algorithm_methods!(UPDATE_COLUMNS);
    /// The Gaussian mean, or tanh without noise (sampled: the exploration noise at the
    /// checkpoint's scale); `edges` 0 (no graph).
    fn eval_episode(&mut self, seed: u64, k: u64, policy: EvalPolicy) -> Result<EpisodeRow> {
        let saved = self.counters.clone();
        self.counters.episode = k;
        self.start_episode(seed)?;
        while !self.env_step(Acting::Eval(policy))?.1 {}
        let row = self.finish_episode();
        self.counters = saved;
        Ok(row)
    }
}

impl Trainable for Trainer {
    type Config = MaddpgConfig;

    /// The registry name decides `centralised` (`cmaddpg`: true), so run directories,
    /// `config.toml` and checkpoints always name the algorithm that ran; a table that says
    /// otherwise is refused.
    fn config(name: &str, _env: &str, table: &toml::Table) -> Result<MaddpgConfig> {
        let mut cfg = MaddpgConfig::from_table(table)?;
        let centralised = name == "cmaddpg";
        if table.contains_key("centralised") && cfg.centralised != centralised {
            return Err(crate::algos::core::AlgoError::config(
                "centralised",
                format!(
                    "is set by the algorithm: use --algo {} instead",
                    if cfg.centralised { "cmaddpg" } else { "maddpg" }
                ),
            ));
        }
        cfg.centralised = centralised;
        cfg.validate()?;
        Ok(cfg)
    }
    fn fresh(spec: RunSpec) -> Result<Self> {
        Trainer::new(spec)
    }
    fn restore(path: &Path) -> Result<Self> {
        super::checkpoint::restore(path)
    }
    /// The schedule a PyTorch framework uses by default (BenchMARL: batch 128, one update
    /// every 10 env steps; about 150 env-steps/s on this machine kind on Waterworld), after a
    /// warm-up of 1000 env steps. The bare product rate measured just before is part of the
    /// figure: this shared machine's speed varies by up to 1.5× over an hour.
    fn bench(env: &str, seconds: f64) -> Result<Vec<BenchFigure>> {
        let machine = crate::nn::bench::run(&crate::nn::bench::BenchOptions {
            seconds: 1.0,
            ..crate::nn::bench::BenchOptions::default()
        })?;
        let maddpg = MaddpgConfig {
            warmup: 1000,
            batch: 128,
            update_every: 10,
            checkpoint_every: usize::MAX / 2,
            ..Default::default()
        };
        let mut tr = Trainer::new(RunSpec {
            env: env.to_string(),
            env_toml: String::new(),
            seed: 0,
            steps: 1000,
            algo: maddpg,
        })?;
        let rate = crate::algos::core::run::bench_rate(&mut tr, seconds)?;
        Ok(vec![BenchFigure {
            algo: "maddpg".into(),
            note: format!(
                "batch 128 every 10 steps; {:.1}× the ~150 of a PyTorch framework on \
                 waterworld; bare products here now {:.0} GFLOP/s per thread",
                rate / 150.0,
                machine.peak_gflops
            ),
            detail: serde_json::json!({
                "batch": 128, "update_every": 10, "machine_gemm_gflops": machine.peak_gflops
            }),
            env_steps_per_s: rate,
        }])
    }
}

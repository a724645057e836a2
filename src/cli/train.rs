//! `smal train`: train SMAL on an env in a run directory, or resume one.

use super::outln;
use crate::algos::smal::run::{train_in_dir, Progress};
use crate::algos::smal::train::EpisodeRow;
use crate::algos::smal::{RunSpec, SmalConfig};
use anyhow::{bail, Context};
use serde::{Deserialize, Serialize};
use std::io::IsTerminal;
use std::path::PathBuf;

/// Arguments of `smal train`.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// env name (waterworld, multiant, …; signal and share are the tiny test envs)
    #[arg(long, default_value = "waterworld")]
    pub env: String,
    /// TOML file with `[env]` and `[smal]` (or `[algo]`) tables
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// the run's seed
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// total env steps (default 200 000; with --resume, the stored budget)
    #[arg(long)]
    pub steps: Option<u64>,
    /// parent directory of the run directory
    #[arg(long, default_value = "runs")]
    pub out: PathBuf,
    /// continue the run in this directory from its last resumable checkpoint
    #[arg(long)]
    pub resume: Option<PathBuf>,
}

/// The run config file.
#[derive(Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainFile {
    /// what was run (written into the run directory; ignored when read from `--config`)
    pub run: Option<RunTable>,
    /// the env's config table
    pub env: Option<toml::Table>,
    /// SMAL hyper-parameters
    pub smal: Option<SmalConfig>,
    /// the same as `smal`
    pub algo: Option<SmalConfig>,
}

/// The `[run]` table of a saved config.
#[derive(Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunTable {
    /// env name
    pub env: String,
    /// seed
    pub seed: u64,
    /// total env steps
    pub steps: u64,
}

struct Bar {
    bar: Option<indicatif::ProgressBar>,
}

impl Progress for Bar {
    fn step(&mut self, step: u64, total: u64, last: Option<&EpisodeRow>, sps: f64) {
        if let Some(b) = &self.bar {
            b.set_length(total);
            b.set_position(step);
            if step.is_multiple_of(100) {
                let msg = last.map_or(String::new(), |e| {
                    format!(
                        "{sps:.0} steps/s  return {:.2}  edges {:.2}",
                        e.team_return, e.edges
                    )
                });
                b.set_message(msg);
            }
        }
    }
    fn line(&mut self, text: &str) {
        match &self.bar {
            Some(b) => b.suspend(|| eprintln!("{text}")),
            None => eprintln!("{text}"),
        }
    }
}

/// Parses a run config file: unknown keys are errors that name the key.
pub fn parse_file(text: &str) -> anyhow::Result<TrainFile> {
    toml::from_str(text).map_err(|e| anyhow::anyhow!("{}", e.message().trim()))
}

/// Runs `smal train`.
pub fn run(args: &TrainArgs) -> anyhow::Result<()> {
    let steps = args.steps.unwrap_or(200_000);
    let mut bar = Bar {
        bar: std::io::stderr().is_terminal().then(|| {
            let b = indicatif::ProgressBar::new(args.steps.unwrap_or(0));
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{bar:30} {pos}/{len} {elapsed_precise} {msg}",
                )
                .expect("template"),
            );
            b
        }),
    };
    if let Some(dir) = &args.resume {
        let tr = train_in_dir(dir, None, Some(args.steps), &mut bar).context("resume")?;
        if let Some(b) = &bar.bar {
            b.finish_and_clear();
        }
        outln!("resumed run {} to step {}", dir.display(), tr.counters.step);
        return Ok(());
    }
    let file = match &args.config {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read {}", p.display()))?;
            parse_file(&text).with_context(|| format!("config {}", p.display()))?
        }
        None => TrainFile::default(),
    };
    if file.smal.is_some() && file.algo.is_some() {
        bail!("config: give either [smal] or [algo], not both");
    }
    let smal = file.smal.or(file.algo).unwrap_or_default();
    let env_table = file.env.unwrap_or_default();
    let env_toml = toml::to_string(&env_table)?;
    let spec = RunSpec {
        env: args.env.clone(),
        env_toml,
        seed: args.seed,
        steps,
        smal: smal.clone(),
    };
    let saved = TrainFile {
        run: Some(RunTable {
            env: args.env.clone(),
            seed: args.seed,
            steps,
        }),
        env: Some(env_table),
        smal: Some(smal),
        algo: None,
    };
    let config_toml = toml::to_string(&saved)?;
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let dir = crate::record::claim_run_dir(
        &args.out,
        &crate::record::run_name(&args.env, "smal", args.seed, now),
    )?;
    outln!("run directory {}", dir.display());
    outln!("config:\n{config_toml}");
    let tr = train_in_dir(&dir, Some((&spec, &config_toml)), None, &mut bar).context("train")?;
    if let Some(b) = &bar.bar {
        b.finish_and_clear();
    }
    outln!(
        "done: {} env steps, {} updates, {} episodes",
        tr.counters.step,
        tr.counters.updates,
        tr.counters.episode
    );
    let returns = crate::record::curve::read_column(&dir.join("episodes.csv"), "team_return")?;
    outln!(
        "{}",
        crate::record::curve::ascii(&returns, 60, 12, "team return per episode").trim_end()
    );
    outln!("{}", dir.display());
    Ok(())
}

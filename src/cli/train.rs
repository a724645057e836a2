//! `smal train`: train any registered algorithm (SMAL, MADDPG, C-MADDPG, IC3Net, PS-TRPO) on
//! an env in a run directory, or resume one. Everything algorithm-specific comes from
//! [`crate::algos::registry`].

use super::outln;
use crate::algos::core::run::Progress;
use crate::algos::core::{EpisodeRow, RunSpec};
use crate::algos::registry;
use anyhow::{bail, Context};
use std::io::IsTerminal;
use std::path::PathBuf;

/// Arguments of `smal train`.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// the algorithm (ignored with --resume: the run's own): smal, maddpg, cmaddpg, ic3net,
    /// trpo
    #[arg(long, default_value = "smal", value_parser = algo_name)]
    pub algo: String,
    /// env name (waterworld, multiant, …; signal and share are the tiny test envs)
    #[arg(long, default_value = "waterworld")]
    pub env: String,
    /// TOML file with `[env]` and the algorithm's table (`[smal]`, `[maddpg]`, `[ic3net]`,
    /// `[trpo]`, or `[algo]`)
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

/// A registered algorithm's name, or an error listing them.
pub fn algo_name(s: &str) -> Result<String, String> {
    registry::find(s)
        .map(|a| a.name().to_string())
        .map_err(|e| e.to_string())
}

/// A run config file: `[run]` (written into run directories; ignored when read), `[env]`, and
/// at most one algorithm table.
#[derive(Debug, Default)]
pub struct TrainFile {
    /// the env's config table
    pub env: toml::Table,
    /// the algorithm table given (its name and keys)
    pub algo: Option<(String, toml::Table)>,
}

/// Parses a run config file: unknown tables and unknown keys are errors that name them.
pub fn parse_file(text: &str) -> anyhow::Result<TrainFile> {
    let top: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| anyhow::anyhow!("{}", e.message().trim()))?;
    let mut tables: Vec<&str> = registry::ALL.iter().map(|a| a.table()).collect();
    tables.sort_unstable();
    tables.dedup();
    let mut file = TrainFile::default();
    for (key, value) in top {
        let toml::Value::Table(t) = value else {
            bail!("`{key}` must be a table ([{key}])");
        };
        match key.as_str() {
            "run" => {}
            "env" => file.env = t,
            k if k == "algo" || tables.contains(&k) => {
                if let Some((prev, _)) = &file.algo {
                    bail!("give one algorithm table, not both [{prev}] and [{k}]");
                }
                file.algo = Some((key, t));
            }
            _ => bail!(
                "unknown table [{key}]: expected [run], [env], [algo] or one of [{}]",
                tables.join("], [")
            ),
        }
    }
    Ok(file)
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
        let tr = registry::resume(dir, args.steps, &mut bar).context("resume")?;
        if let Some(b) = &bar.bar {
            b.finish_and_clear();
        }
        outln!(
            "resumed {} run {} to step {}",
            tr.name(),
            dir.display(),
            tr.counters().step
        );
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
    let kind = registry::find(&args.algo)?;
    let table = match file.algo {
        Some((name, t)) if name == "algo" || name == kind.table() => t,
        Some((name, _)) => bail!(
            "config has a [{name}] table but --algo is {}: use [{}] or [algo]",
            kind.name(),
            kind.table()
        ),
        None => toml::Table::new(),
    };
    let resolved = kind
        .resolve(&args.env, &table)
        .with_context(|| format!("config [{}]", kind.table()))?;
    let spec = RunSpec {
        env: args.env.clone(),
        env_toml: toml::to_string(&file.env)?,
        seed: args.seed,
        steps,
        algo: resolved.clone(),
    };
    // a config or env the algorithm cannot run fails here, before the run directory is made
    let mut tr = kind.fresh(spec).context("train")?;
    let mut saved = toml::Table::new();
    let mut run_table = toml::Table::new();
    run_table.insert("algo".into(), kind.name().into());
    run_table.insert("env".into(), args.env.clone().into());
    run_table.insert("seed".into(), toml::Value::Integer(args.seed as i64));
    run_table.insert("steps".into(), toml::Value::Integer(steps as i64));
    saved.insert("run".into(), toml::Value::Table(run_table));
    saved.insert("env".into(), toml::Value::Table(file.env));
    saved.insert(kind.table().into(), toml::Value::Table(resolved));
    let config_toml = toml::to_string(&saved)?;
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let name = crate::record::run_name(&args.env, kind.name(), args.seed, now);
    let dir = crate::record::claim_run_dir(&args.out, &name)?;
    outln!("run directory {}", dir.display());
    outln!("config:\n{config_toml}");
    registry::train_fresh(&dir, tr.as_mut(), &config_toml, &mut bar).context("train")?;
    if let Some(b) = &bar.bar {
        b.finish_and_clear();
    }
    let c = tr.counters();
    outln!(
        "done: {} env steps, {} updates, {} episodes",
        c.step,
        c.updates,
        c.episode
    );
    let returns = crate::record::curve::read_column(&dir.join("episodes.csv"), "team_return")?;
    outln!(
        "{}",
        crate::record::curve::ascii(&returns, 60, 12, "team return per episode").trim_end()
    );
    outln!("{}", dir.display());
    Ok(())
}

//! `smal train`: train SMAL, MADDPG, C-MADDPG, IC3Net or PS-TRPO on an env in a run
//! directory, or resume one.

use super::outln;
use crate::algos::ic3net::{self, Ic3netConfig};
use crate::algos::maddpg::{self, MaddpgConfig};
use crate::algos::run::Progress;
use crate::algos::smal::run::train_in_dir;
use crate::algos::smal::train::EpisodeRow;
use crate::algos::smal::{RunSpec, SmalConfig};
use crate::algos::trpo::{self, TrpoConfig};
use anyhow::{bail, Context};
use serde::{Deserialize, Serialize};
use std::io::IsTerminal;
use std::path::PathBuf;

/// The algorithms `smal train` runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Algo {
    /// Structural Multi-Agent Learning
    Smal,
    /// MADDPG: per-agent actors, centralised critics
    Maddpg,
    /// centralised MADDPG: one actor and critic on all agents, team reward
    Cmaddpg,
    /// PS-TRPO: one shared Gaussian policy, each agent's trajectory its own path
    Trpo,
    /// IC3Net: shared LSTM policy with gated communication, REINFORCE (continuous port)
    Ic3net,
}

impl Algo {
    /// The name in run directories and configs.
    pub fn name(self) -> &'static str {
        match self {
            Algo::Smal => "smal",
            Algo::Maddpg => "maddpg",
            Algo::Cmaddpg => "cmaddpg",
            Algo::Trpo => "trpo",
            Algo::Ic3net => "ic3net",
        }
    }
}

/// Arguments of `smal train`.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// the algorithm (ignored with --resume: the run's own)
    #[arg(long, value_enum, default_value = "smal")]
    pub algo: Algo,
    /// env name (waterworld, multiant, …; signal and share are the tiny test envs)
    #[arg(long, default_value = "waterworld")]
    pub env: String,
    /// TOML file with `[env]` and `[smal]` / `[maddpg]` / `[ic3net]` / `[trpo]` (or `[algo]`) tables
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
    /// MADDPG / C-MADDPG hyper-parameters (`preset = "official"` picks the official defaults)
    pub maddpg: Option<toml::Table>,
    /// PS-TRPO hyper-parameters (`preset = "trpo_baselines"` picks the baselines defaults)
    pub trpo: Option<toml::Table>,
    /// IC3Net hyper-parameters (`preset = "ic3net_reference"` restores γ = 1)
    pub ic3net: Option<toml::Table>,
    /// the hyper-parameters of the algorithm given by `--algo`
    pub algo: Option<toml::Table>,
}

fn default_algo() -> String {
    "smal".into()
}

/// The `[run]` table of a saved config.
#[derive(Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunTable {
    /// the algorithm (`smal`, `maddpg`, `cmaddpg`, `ic3net` or `trpo`)
    #[serde(default = "default_algo")]
    pub algo: String,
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
        let ckpt = crate::algos::run::last_resumable(dir).context("resume")?;
        let algo = crate::algos::run::algo_of(&ckpt)?;
        let step = if algo == "smal" {
            train_in_dir(dir, None, Some(args.steps), &mut bar)
                .context("resume")?
                .counters
                .step
        } else if algo == "trpo" {
            trpo::train_in_dir(dir, None, Some(args.steps), &mut bar)
                .context("resume")?
                .counters
                .step
        } else if algo == "ic3net" {
            ic3net::train_in_dir(dir, None, Some(args.steps), &mut bar)
                .context("resume")?
                .counters
                .step
        } else {
            maddpg::train_in_dir(dir, None, Some(args.steps), &mut bar)
                .context("resume")?
                .counters
                .step
        };
        if let Some(b) = &bar.bar {
            b.finish_and_clear();
        }
        outln!("resumed {algo} run {} to step {step}", dir.display());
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
    let given = [
        ("smal", file.smal.is_some()),
        ("maddpg", file.maddpg.is_some()),
        ("trpo", file.trpo.is_some()),
        ("ic3net", file.ic3net.is_some()),
        ("algo", file.algo.is_some()),
    ];
    let tables: Vec<&str> = given.iter().filter(|g| g.1).map(|g| g.0).collect();
    if tables.len() > 1 {
        bail!("config: give one of [smal], [maddpg], [ic3net], [trpo] or [algo], not {tables:?}");
    }
    let algo = args.algo;
    let expected = match algo {
        Algo::Smal => "smal",
        Algo::Trpo => "trpo",
        Algo::Ic3net => "ic3net",
        Algo::Maddpg | Algo::Cmaddpg => "maddpg",
    };
    if let Some(t) = tables.first().filter(|t| **t != "algo" && **t != expected) {
        bail!(
            "config has a [{t}] table but --algo is {}: use [{expected}] or [algo]",
            algo.name()
        );
    }
    let env_table = file.env.unwrap_or_default();
    let env_toml = toml::to_string(&env_table)?;
    let run_table = RunTable {
        algo: algo.name().into(),
        env: args.env.clone(),
        seed: args.seed,
        steps,
    };
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let name = crate::record::run_name(&args.env, algo.name(), args.seed, now);
    let (dir, counters) = if algo == Algo::Smal {
        let smal: SmalConfig = match file.algo {
            Some(t) => toml::Value::Table(t)
                .try_into()
                .map_err(|e: toml::de::Error| anyhow::anyhow!("{}", e.message().trim()))
                .context("config [algo]")?,
            None => file.smal.unwrap_or_default(),
        };
        let spec = RunSpec {
            env: args.env.clone(),
            env_toml,
            seed: args.seed,
            steps,
            smal: smal.clone(),
        };
        let saved = TrainFile {
            run: Some(run_table),
            env: Some(env_table),
            smal: Some(smal),
            ..Default::default()
        };
        let config_toml = toml::to_string(&saved)?;
        let dir = crate::record::claim_run_dir(&args.out, &name)?;
        outln!("run directory {}", dir.display());
        outln!("config:\n{config_toml}");
        let tr =
            train_in_dir(&dir, Some((&spec, &config_toml)), None, &mut bar).context("train")?;
        let c = &tr.counters;
        (dir, (c.step, c.updates, c.episode))
    } else if algo == Algo::Trpo {
        let table = file.trpo.or(file.algo).unwrap_or_default();
        let cfg = TrpoConfig::from_table(&table).context("config [trpo]")?;
        let spec = trpo::RunSpec {
            env: args.env.clone(),
            env_toml,
            seed: args.seed,
            steps,
            trpo: cfg.clone(),
        };
        let saved = TrainFile {
            run: Some(run_table),
            env: Some(env_table),
            trpo: Some(toml::Value::try_from(&cfg)?.try_into()?),
            ..Default::default()
        };
        let config_toml = toml::to_string(&saved)?;
        let dir = crate::record::claim_run_dir(&args.out, &name)?;
        outln!("run directory {}", dir.display());
        outln!("config:\n{config_toml}");
        let tr = trpo::train_in_dir(&dir, Some((&spec, &config_toml)), None, &mut bar)
            .context("train")?;
        let c = &tr.counters;
        (dir, (c.step, c.updates, c.episode))
    } else if algo == Algo::Ic3net {
        let table = file.ic3net.or(file.algo).unwrap_or_default();
        let cfg = Ic3netConfig::from_table(&table).context("config [ic3net]")?;
        let spec = ic3net::RunSpec {
            env: args.env.clone(),
            env_toml,
            seed: args.seed,
            steps,
            ic3net: cfg.clone(),
        };
        let saved = TrainFile {
            run: Some(run_table),
            env: Some(env_table),
            ic3net: Some(toml::Value::try_from(&cfg)?.try_into()?),
            ..Default::default()
        };
        let config_toml = toml::to_string(&saved)?;
        let dir = crate::record::claim_run_dir(&args.out, &name)?;
        outln!("run directory {}", dir.display());
        outln!("config:\n{config_toml}");
        let tr = ic3net::train_in_dir(&dir, Some((&spec, &config_toml)), None, &mut bar)
            .context("train")?;
        let c = &tr.counters;
        (dir, (c.step, c.updates, c.episode))
    } else {
        let table = file.maddpg.or(file.algo).unwrap_or_default();
        let mut cfg = MaddpgConfig::from_table(&table).context("config [maddpg]")?;
        cfg.centralised = algo == Algo::Cmaddpg;
        cfg.validate()?;
        let spec = maddpg::RunSpec {
            env: args.env.clone(),
            env_toml,
            seed: args.seed,
            steps,
            maddpg: cfg.clone(),
        };
        // a config C-MADDPG cannot run fails before the run directory is made
        if cfg.centralised {
            maddpg::train::check_fixed_agents(&spec.env, &spec.env_toml).context("train")?;
        }
        let saved = TrainFile {
            run: Some(run_table),
            env: Some(env_table),
            maddpg: Some(toml::Value::try_from(&cfg)?.try_into()?),
            ..Default::default()
        };
        let config_toml = toml::to_string(&saved)?;
        let dir = crate::record::claim_run_dir(&args.out, &name)?;
        outln!("run directory {}", dir.display());
        outln!("config:\n{config_toml}");
        let tr = maddpg::train_in_dir(&dir, Some((&spec, &config_toml)), None, &mut bar)
            .context("train")?;
        let c = &tr.counters;
        (dir, (c.step, c.updates, c.episode))
    };
    if let Some(b) = &bar.bar {
        b.finish_and_clear();
    }
    outln!(
        "done: {} env steps, {} updates, {} episodes",
        counters.0,
        counters.1,
        counters.2
    );
    let returns = crate::record::curve::read_column(&dir.join("episodes.csv"), "team_return")?;
    outln!(
        "{}",
        crate::record::curve::ascii(&returns, 60, 12, "team return per episode").trim_end()
    );
    outln!("{}", dir.display());
    Ok(())
}

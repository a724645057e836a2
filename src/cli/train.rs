//! `smal train`: train any registered algorithm (SMAL, MADDPG, C-MADDPG, IC3Net, PS-TRPO) on
//! an env in a new run directory, or resume one (`--resume`), or bring the run in a given
//! directory to its end, whatever state it is in (`--run-dir`, what `smal sweep` runs).
//! Everything algorithm-specific comes from [`crate::algos::registry`]. A finished run leaves
//! `done` in its directory; `--resume` and `--run-dir` hold the directory's lock
//! ([`crate::record::run_state`]) while they train.
//!
//! Before anything trains, the output directory (`--out`, `--run-dir`, `--resume`) is tried by
//! making a file in it; a run directory is never overwritten: `--run-dir` on another run's
//! directory, or on a directory with files that are no run's, is refused, and `--force`
//! removes a run directory's old run (only a directory with `config.toml`) to start afresh. A
//! run that stops for a full disk says so and how to continue.

use super::outln;
use crate::algos::core::run::Progress;
use crate::algos::core::{AlgoError, Algorithm, EpisodeRow, RunSpec};
use crate::algos::registry::{self, RunFile};
use crate::config_file::{friendlier, ConfigFile};
use crate::record::run_state::{self, RunLock};
use anyhow::{bail, Context};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

/// Arguments of `smal train`.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// the algorithm (ignored with --resume: the run's own): smal, maddpg, cmaddpg, ic3net,
    /// trpo [default: the config's `[run] algo`, else smal]
    #[arg(long, value_parser = algo_name)]
    pub algo: Option<String>,
    /// env name (waterworld, multiant, …; signal and share are the tiny test envs) or a model
    /// file [default: the config's `[run] env`, else waterworld]
    #[arg(long)]
    pub env: Option<String>,
    /// TOML file with `[env]`, the algorithm's table (`[smal]`, `[maddpg]`, `[ic3net]`,
    /// `[trpo]`, or `[algo]`) and `[run]` (`algo`, `env`, `seed`, `steps`: used where no flag
    /// gives them, so a run directory's `config.toml` starts that run again)
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// the run's seed [default: the config's `[run] seed`, else 0]
    #[arg(long)]
    pub seed: Option<u64>,
    /// total env steps [default: the config's `[run] steps`, else 200 000; with --resume, the
    /// stored budget]
    #[arg(long)]
    pub steps: Option<u64>,
    /// parent directory of the run directory
    #[arg(long, default_value = "runs")]
    pub out: PathBuf,
    /// continue the run in this directory from its last resumable checkpoint
    #[arg(long, conflicts_with = "run_dir")]
    pub resume: Option<PathBuf>,
    /// train in exactly this directory (instead of a new one under --out), as `smal sweep`
    /// does: a fresh run if it holds no resume point, else a resume from its last one to
    /// --steps, and nothing if its run is done; it must hold a run of this config or none
    #[arg(long, conflicts_with = "out")]
    pub run_dir: Option<PathBuf>,
    /// with --run-dir: remove the run the directory holds (its config.toml, metrics,
    /// checkpoints and done marker; other files stay) and start afresh; a directory without
    /// config.toml that holds other files is still refused
    #[arg(long, requires = "run_dir")]
    pub force: bool,
}

/// A registered algorithm's name, or an error listing them.
pub fn algo_name(s: &str) -> Result<String, String> {
    registry::find(s)
        .map(|a| a.name().to_string())
        .map_err(|e| e.to_string())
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

/// A fresh run as the command line describes it, checked but not built.
struct Plan {
    /// the algorithm
    kind: &'static dyn registry::AlgoKind,
    /// env, seed, budget and the resolved algorithm table
    spec: RunSpec<toml::Table>,
    /// the run's `config.toml`: `[run]`, `[env]` and the resolved algorithm table
    config_toml: String,
    /// the config file it came from, if any
    source: Option<ConfigFile>,
    /// the file's name for the algorithm's table (`smal`, `algo`, …)
    section: String,
}

impl Plan {
    /// The trainer (a bad config or an env the algorithm cannot run fails here, before the
    /// run directory is made).
    fn build(self) -> anyhow::Result<(Box<dyn Algorithm>, String)> {
        let tr = self
            .kind
            .fresh(self.spec)
            .map_err(|e| locate(e, self.source.as_ref(), &self.section, "train"))?;
        Ok((tr, self.config_toml))
    }
}

/// An error of a config value, at its line of `source` when the config came from a file: the
/// algorithm's keys are looked up in table `section` (the file's name for it), the env's in
/// `[env]`. Other errors, and every error of a run without a file, get `context`.
pub fn locate(
    err: AlgoError,
    source: Option<&ConfigFile>,
    section: &str,
    context: &str,
) -> anyhow::Error {
    let Some(src) = source else {
        return anyhow::Error::from(err).context(context.to_string());
    };
    match &err {
        AlgoError::Config { key, message } => {
            src.value_error(section, key, &friendlier(message)).into()
        }
        AlgoError::Env(crate::envs::EnvError::Config { key, message }) => {
            src.value_error("env", key, &friendlier(message)).into()
        }
        _ => anyhow::Error::from(err).context(context.to_string()),
    }
}

/// The steps of a run without `--steps` or `[run] steps`.
const DEFAULT_STEPS: u64 = 200_000;

/// The fresh run of `args`: reads the config file and resolves the algorithm's table; the
/// algorithm, env, seed and budget are the flags', else the config's `[run]`, else defaults.
fn plan(args: &TrainArgs) -> anyhow::Result<Plan> {
    let source = args.config.as_deref().map(ConfigFile::read).transpose()?;
    let file = match &source {
        Some(src) => RunFile::from_table(src.table.clone()).map_err(|e| match e {
            // an unknown or doubled table: the error's key is the table's name; a `[run]`
            // key's: `run.KEY`
            AlgoError::Config { key, message } => {
                let (table, k) = key.split_once('.').unwrap_or((key.as_str(), ""));
                anyhow::Error::from(src.value_error(table, k, &message))
            }
            e => e.into(),
        })?,
        None => RunFile::default(),
    };
    let algo = args
        .algo
        .clone()
        .or(file.run.algo.clone())
        .unwrap_or_else(|| "smal".into());
    let env = args
        .env
        .clone()
        .or(file.run.env.clone())
        .unwrap_or_else(|| "waterworld".into());
    let seed = args.seed.or(file.run.seed).unwrap_or(0);
    let steps = args.steps.or(file.run.steps).unwrap_or(DEFAULT_STEPS);
    let kind = registry::find(&algo)?;
    let section = match &file.algo {
        Some((name, _)) => name.clone(),
        None => kind.table().to_string(),
    };
    let table = match file.algo {
        Some((name, t)) if name == "algo" || name == kind.table() => t,
        Some((name, _)) => {
            let message = format!(
                "a [{name}] table, but the algorithm is {} (--algo, or the config's [run] \
                 algo): pass --algo for [{name}], or name the table [{}] or [algo]",
                kind.name(),
                kind.table()
            );
            return Err(match &source {
                Some(src) => src.value_error(&name, "", &message).into(),
                None => anyhow::anyhow!(message),
            });
        }
        None => toml::Table::new(),
    };
    let resolved = kind
        .resolve(&env, &table)
        .map_err(|e| locate(e, source.as_ref(), &section, &format!("config [{section}]")))?;
    let spec = RunSpec {
        env: env.clone(),
        env_toml: toml::to_string(&file.env)?,
        seed,
        steps,
        algo: resolved.clone(),
    };
    let mut saved = toml::Table::new();
    let mut run_table = toml::Table::new();
    run_table.insert("algo".into(), kind.name().into());
    run_table.insert("env".into(), env.into());
    run_table.insert("seed".into(), toml::Value::Integer(seed as i64));
    run_table.insert("steps".into(), toml::Value::Integer(steps as i64));
    saved.insert("run".into(), toml::Value::Table(run_table));
    saved.insert("env".into(), toml::Value::Table(file.env));
    saved.insert(kind.table().into(), toml::Value::Table(resolved));
    Ok(Plan {
        kind,
        spec,
        config_toml: toml::to_string(&saved)?,
        source,
        section,
    })
}

/// Whether every key that both tables hold has the same value in both (nested tables compared
/// key by key): a key only one of them has, such as a default that a newer build added, is no
/// difference.
fn agree(have: &toml::Table, want: &toml::Table) -> bool {
    want.iter().all(|(k, w)| match (have.get(k), w) {
        (Some(toml::Value::Table(h)), toml::Value::Table(w)) => agree(h, w),
        (Some(h), w) => h == w,
        (None, _) => true,
    })
}

/// Refuses a run directory whose `config.toml` is another run's than `config_toml`.
fn check_same_run(dir: &Path, config_toml: &str) -> anyhow::Result<()> {
    let path = dir.join("config.toml");
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Ok(());
    };
    let have: toml::Table = text
        .parse()
        .with_context(|| format!("{}: not a run config", path.display()))?;
    let want: toml::Table = config_toml.parse()?;
    if !agree(&have, &want) {
        bail!(
            "{} holds a run of another config than this command's; remove the directory or \
             train elsewhere",
            dir.display()
        );
    }
    Ok(())
}

/// Takes the training lock of `dir`, or says who holds it.
fn lock(dir: &Path) -> anyhow::Result<RunLock> {
    RunLock::acquire(dir, std::time::Duration::from_secs(1))?.with_context(|| {
        format!(
            "another smal process is training in {} (it holds {})",
            dir.display(),
            run_state::LOCK_FILE
        )
    })
}

/// Refuses a directory that holds no run but files that are not a run's or a sweep's (see
/// [`crate::record::foreign_entries`]; the `--config` file may be one of them).
fn refuse_foreign(dir: &Path, config: Option<&Path>, force: bool) -> anyhow::Result<()> {
    let also: Vec<&Path> = config.into_iter().collect();
    let foreign = crate::record::foreign_entries(dir, &also)?;
    if foreign.is_empty() {
        return Ok(());
    }
    let shown = foreign
        .iter()
        .take(5)
        .cloned()
        .collect::<Vec<_>>()
        .join(", ");
    let more = match foreign.len() {
        n if n > 5 => format!(" and {} more", n - 5),
        _ => String::new(),
    };
    bail!(
        "{} is not a run directory (it has no {}) and holds other files ({shown}{more}); \
         {}give a new or empty directory",
        dir.display(),
        crate::record::CONFIG_FILE,
        if force {
            "--force removes only a run directory's run: "
        } else {
            ""
        }
    )
}

/// An error of training in `dir` with `context`; one caused by a full disk says where, that
/// the last complete checkpoint is intact, and how to go on.
fn explain(e: AlgoError, dir: &Path, context: &str) -> anyhow::Error {
    match &e {
        AlgoError::Io { path, source } if source.kind() == std::io::ErrorKind::StorageFull => {
            anyhow::anyhow!(
                "{}: no space left on device: the run stopped; its last complete checkpoint in \
                 {} is intact (checkpoints are written to a temporary file, then renamed); free \
                 some space, then go on with `smal train --resume {}`",
                path.display(),
                dir.display(),
                dir.display()
            )
        }
        _ => anyhow::Error::from(e).context(context.to_string()),
    }
}

/// A fresh run of the trainer `tr` (`config_toml` its config) in `dir`, which exists, holds
/// no other run and is locked.
fn fresh_in(
    dir: &Path,
    (mut tr, config_toml): (Box<dyn Algorithm>, String),
    bar: &mut Bar,
) -> anyhow::Result<()> {
    outln!("run directory {} (fresh)", dir.display());
    outln!("config:\n{config_toml}");
    registry::train_fresh(dir, tr.as_mut(), &config_toml, bar)
        .map_err(|e| explain(e, dir, "train"))?;
    finish(bar, tr.as_ref(), dir)
}

/// Resumes the run in `dir` (locked) to `steps`.
fn resume_in(dir: &Path, steps: Option<u64>, bar: &mut Bar) -> anyhow::Result<()> {
    let tr = registry::resume(dir, steps, bar).map_err(|e| explain(e, dir, "resume"))?;
    resumed(bar, tr.as_ref(), dir)
}

/// Runs `smal train`.
pub fn run(args: &TrainArgs) -> anyhow::Result<()> {
    if args.force && args.run_dir.is_none() {
        // clap's `requires` lets it through beside --out, which conflicts with --run-dir
        bail!("--force needs --run-dir DIR: --out always makes a new run directory");
    }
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
        if !dir.is_dir() {
            bail!("{}: no such run directory", dir.display());
        }
        crate::record::ensure_writable_dir(dir)?;
        let _lock = lock(dir)?;
        return resume_in(dir, args.steps, &mut bar);
    }
    if let Some(dir) = &args.run_dir {
        // the config is checked, and a new directory's trainer built, before anything is made
        // on disk
        let plan = plan(args)?;
        let steps = plan.spec.steps;
        if !dir.exists() {
            let built = plan.build()?;
            crate::record::ensure_writable_dir(dir)?;
            let _lock = lock(dir)?;
            return fresh_in(dir, built, &mut bar);
        }
        crate::record::ensure_writable_dir(dir)?;
        let is_run = crate::record::is_run_dir(dir);
        if !is_run {
            refuse_foreign(dir, args.config.as_deref(), args.force)?;
        }
        let _lock = lock(dir)?;
        if args.force {
            // built first: a config that fails leaves the old run in place
            let built = plan.build()?;
            if is_run {
                let removed = crate::record::remove_run(dir)?;
                outln!(
                    "--force: removed the run in {} ({})",
                    dir.display(),
                    removed.join(", ")
                );
            }
            return fresh_in(dir, built, &mut bar);
        }
        if is_run {
            check_same_run(dir, &plan.config_toml)?;
        }
        if let Some(done) = run_state::read_done(dir)? {
            outln!(
                "run {} is done already ({} env steps, {} episodes)",
                dir.display(),
                done.step,
                done.episodes
            );
            return Ok(());
        }
        if !crate::algos::core::run::resume_candidates(dir)?.is_empty() {
            return resume_in(dir, Some(steps), &mut bar);
        }
        return fresh_in(dir, plan.build()?, &mut bar);
    }
    let plan = plan(args)?;
    let (env, seed) = (plan.spec.env.clone(), plan.spec.seed);
    let (mut tr, config_toml) = plan.build()?;
    crate::record::ensure_writable_dir(&args.out)?;
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let name = crate::record::run_name(&env, tr.name(), seed, now);
    let dir = crate::record::claim_run_dir(&args.out, &name)?;
    // held while it trains, as with --run-dir: a `--resume` of this directory from another
    // process is refused instead of training into the same files
    let _lock = lock(&dir)?;
    outln!("run directory {}", dir.display());
    outln!("config:\n{config_toml}");
    registry::train_fresh(&dir, tr.as_mut(), &config_toml, &mut bar)
        .map_err(|e| explain(e, &dir, "train"))?;
    finish(&bar, tr.as_ref(), &dir)
}

/// The end of a resumed run: the step it reached and the whole run's text learning curve.
fn resumed(bar: &Bar, tr: &dyn Algorithm, dir: &Path) -> anyhow::Result<()> {
    if let Some(b) = &bar.bar {
        b.finish_and_clear();
    }
    outln!(
        "resumed {} run {} to step {}",
        tr.name(),
        dir.display(),
        tr.counters().step
    );
    print_curve(dir)
}

/// The text learning curve of the run in `dir`: team return per episode, from its first
/// episode (`episodes.csv`), so a resumed run shows what a fresh one would.
fn print_curve(dir: &Path) -> anyhow::Result<()> {
    let returns = crate::record::curve::read_column(&dir.join("episodes.csv"), "team_return")?;
    outln!(
        "{}",
        crate::record::curve::ascii(&returns, 60, 12, "team return per episode").trim_end()
    );
    Ok(())
}

/// The end of a fresh run: counters, the text learning curve, the directory.
fn finish(bar: &Bar, tr: &dyn Algorithm, dir: &Path) -> anyhow::Result<()> {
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
    print_curve(dir)?;
    outln!("{}", dir.display());
    Ok(())
}

//! The algorithm registry, beside the env registry: every algorithm `smal train`, `smal eval`
//! and `smal bench train` can run, found by name. An entry parses its config table (presets
//! included), starts a fresh run, restores one from a checkpoint and benchmarks its schedule;
//! the CLI holds no per-algorithm branch.
//!
//! An algorithm joins by implementing [`Trainable`] for its trainer (in its `algo.rs`) and
//! adding one [`Entry`] to [`ALL`].

use std::path::Path;

use serde::de::DeserializeOwned;
use serde::Serialize;

use super::core::run::{self, Progress};
use super::core::{AlgoError, Algorithm, Result, RunSpec};
use crate::record::run_state;

/// One benchmark figure of a training schedule.
#[derive(Clone, Debug, Serialize)]
pub struct BenchFigure {
    /// the method as printed (`smal/pg`, `maddpg`, …)
    pub algo: String,
    /// the schedule in words (printed after the rate)
    pub note: String,
    /// the schedule's settings and any extra measurements (joined into the JSON row)
    pub detail: serde_json::Value,
    /// env steps per second, updates included
    pub env_steps_per_s: f64,
}

/// What an algorithm's trainer implements to join the registry.
pub trait Trainable: Algorithm + Sized + 'static {
    /// Its hyper-parameters.
    type Config: Clone + Serialize + DeserializeOwned;
    /// Parses its config table for the registry name `name` and the env `env` (its
    /// `--env` argument, which picks the default preset where the algorithm has one per env;
    /// presets resolved, values checked); unknown keys are errors that name the key.
    fn config(name: &str, env: &str, table: &toml::Table) -> Result<Self::Config>;
    /// A fresh trainer; a bad config or an env the algorithm cannot run is an error here,
    /// before any file is written.
    fn fresh(spec: RunSpec<Self::Config>) -> Result<Self>;
    /// The trainer a checkpoint holds.
    fn restore(path: &Path) -> Result<Self>;
    /// Training speed on `env` at the algorithm's benchmark schedule(s), about `seconds` each.
    fn bench(env: &str, seconds: f64) -> Result<Vec<BenchFigure>>;
}

/// A registered algorithm, as the CLI sees it.
pub trait AlgoKind: Sync {
    /// Its name (`--algo`, run directories, checkpoints).
    fn name(&self) -> &'static str;
    /// One line on what it is.
    fn about(&self) -> &'static str;
    /// The config table it reads (`[smal]`, `[maddpg]`, …; `[algo]` is accepted too).
    fn table(&self) -> &'static str;
    /// The config table `table` for a run on `env` (its `--env` argument), parsed and
    /// checked, as saved in a run's `config.toml` (every key, presets resolved).
    fn resolve(&self, env: &str, table: &toml::Table) -> Result<toml::Table>;
    /// A fresh trainer for `spec` (its config a table that [`AlgoKind::resolve`] accepts).
    fn fresh(&self, spec: RunSpec<toml::Table>) -> Result<Box<dyn Algorithm>>;
    /// The trainer in a checkpoint.
    fn restore(&self, path: &Path) -> Result<Box<dyn Algorithm>>;
    /// Training speed on `env` at the benchmark schedule(s).
    fn bench(&self, env: &str, seconds: f64) -> Result<Vec<BenchFigure>>;
}

/// A registry entry for the trainer `T`.
pub struct Entry<T> {
    name: &'static str,
    about: &'static str,
    table: &'static str,
    bench: bool,
    trainer: std::marker::PhantomData<fn() -> T>,
}

impl<T> Entry<T> {
    /// An entry named `name` reading the table `[table]`; `bench` false leaves it out of
    /// `smal bench train` (C-MADDPG, whose schedule is MADDPG's).
    pub const fn new(
        name: &'static str,
        about: &'static str,
        table: &'static str,
        bench: bool,
    ) -> Self {
        Self {
            name,
            about,
            table,
            bench,
            trainer: std::marker::PhantomData,
        }
    }
}

fn to_table<C: Serialize>(cfg: &C, section: &str) -> Result<toml::Table> {
    match toml::Value::try_from(cfg) {
        Ok(toml::Value::Table(t)) => Ok(t),
        Ok(_) => Err(AlgoError::config(section, "does not serialise to a table")),
        Err(e) => Err(AlgoError::config(section, e.to_string())),
    }
}

impl<T: Trainable> AlgoKind for Entry<T> {
    fn name(&self) -> &'static str {
        self.name
    }
    fn about(&self) -> &'static str {
        self.about
    }
    fn table(&self) -> &'static str {
        self.table
    }
    fn resolve(&self, env: &str, table: &toml::Table) -> Result<toml::Table> {
        to_table(&T::config(self.name, env, table)?, self.table)
    }
    fn fresh(&self, spec: RunSpec<toml::Table>) -> Result<Box<dyn Algorithm>> {
        let algo = T::config(self.name, &spec.env, &spec.algo)?;
        let spec = RunSpec {
            env: spec.env,
            env_toml: spec.env_toml,
            seed: spec.seed,
            steps: spec.steps,
            algo,
        };
        Ok(Box::new(T::fresh(spec)?))
    }
    fn restore(&self, path: &Path) -> Result<Box<dyn Algorithm>> {
        Ok(Box::new(T::restore(path)?))
    }
    fn bench(&self, env: &str, seconds: f64) -> Result<Vec<BenchFigure>> {
        if self.bench {
            T::bench(env, seconds)
        } else {
            Ok(Vec::new())
        }
    }
}

/// Every registered algorithm, in the order of the paper's Figure 4.
pub static ALL: &[&dyn AlgoKind] = &[
    &super::smal::algo::ENTRY,
    &super::maddpg::algo::MADDPG,
    &super::maddpg::algo::CMADDPG,
    &super::ic3net::algo::ENTRY,
    &super::trpo::algo::ENTRY,
];

/// The registered names.
pub fn names() -> Vec<&'static str> {
    ALL.iter().map(|a| a.name()).collect()
}

/// The algorithm named `name`; the error lists the known names.
pub fn find(name: &str) -> Result<&'static dyn AlgoKind> {
    ALL.iter()
        .copied()
        .find(|a| a.name() == name)
        .ok_or_else(|| {
            AlgoError::config(
                "algo",
                format!("unknown algorithm {name:?}; known: {}", names().join(", ")),
            )
        })
}

/// The config table names of the registered algorithms (`[smal]`, `[maddpg]`, …), sorted, each
/// once.
pub fn tables() -> Vec<&'static str> {
    let mut tables: Vec<&str> = ALL.iter().map(|a| a.table()).collect();
    tables.sort_unstable();
    tables.dedup();
    tables
}

/// The `[run]` table of a run config file: what a run directory's `config.toml` records of
/// the command that started it. `smal train --config` uses each key the command line does not
/// give (a flag wins over the file), so a run's own `config.toml` starts the same run again.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunKeys {
    /// the algorithm (`--algo`), a registered name
    pub algo: Option<String>,
    /// the env (`--env`): a name or a model file
    pub env: Option<String>,
    /// the seed (`--seed`)
    pub seed: Option<u64>,
    /// the budget in env steps (`--steps`), ≥ 1
    pub steps: Option<u64>,
}

impl RunKeys {
    /// The keys of `[run]`.
    pub const KEYS: [&'static str; 4] = ["algo", "env", "seed", "steps"];

    /// Reads a `[run]` table; errors name the key as `run.KEY`.
    fn from_table(t: toml::Table) -> Result<RunKeys> {
        let mut run = RunKeys::default();
        for (key, value) in t {
            let at = format!("run.{key}");
            let count = |least: i64| match &value {
                toml::Value::Integer(n) if *n >= least => Ok(*n as u64),
                toml::Value::Integer(n) => Err(AlgoError::config(
                    &at,
                    format!("must be an integer ≥ {least}, got {n}"),
                )),
                v => Err(AlgoError::config(
                    &at,
                    format!("must be an integer ≥ {least}, got {}", v.type_str()),
                )),
            };
            let text = || match &value {
                toml::Value::String(s) => Ok(s.clone()),
                v => Err(AlgoError::config(
                    &at,
                    format!("must be a string, got {}", v.type_str()),
                )),
            };
            match key.as_str() {
                "algo" => {
                    let name = text()?;
                    find(&name).map_err(|e| match e {
                        AlgoError::Config { message, .. } => AlgoError::config(&at, message),
                        e => e,
                    })?;
                    run.algo = Some(name);
                }
                "env" => {
                    let name = text()?;
                    let known = crate::envs::registry::ALL_ENVS;
                    let tiny = ["signal", "share"];
                    if !known.contains(&name.as_str())
                        && !tiny.contains(&name.as_str())
                        && !crate::envs::registry::is_model_path(&name)
                    {
                        let hint = crate::config_file::did_you_mean(&name, known)
                            .map(|m| format!(": did you mean `{m}`?"))
                            .unwrap_or_default();
                        return Err(AlgoError::config(
                            &at,
                            format!(
                                "unknown env `{name}`{hint} (the envs are {}, or a path to an \
                                 MJCF/URDF model file)",
                                known.join(", ")
                            ),
                        ));
                    }
                    run.env = Some(name);
                }
                "seed" => run.seed = Some(count(0)?),
                "steps" => run.steps = Some(count(1)?),
                _ => {
                    let hint = crate::config_file::did_you_mean(&key, Self::KEYS)
                        .map(|m| format!(": did you mean `{m}`?"))
                        .unwrap_or_else(|| format!("; expected one of {}", Self::KEYS.join(", ")));
                    return Err(AlgoError::config(&at, format!("unknown key `{key}`{hint}")));
                }
            }
        }
        Ok(run)
    }
}

/// A run config file, as `smal train --config` reads it: `[run]` ([`RunKeys`]), `[env]`, and
/// at most one algorithm table.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunFile {
    /// the `[run]` table
    pub run: RunKeys,
    /// the env's config table
    pub env: toml::Table,
    /// the algorithm table given: its name (`algo` or an algorithm's table) and keys
    pub algo: Option<(String, toml::Table)>,
}

impl RunFile {
    /// Parses a run config file: unknown tables and unknown keys are errors that name them.
    pub fn parse(text: &str) -> Result<RunFile> {
        let top: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| AlgoError::config("toml", e.message().trim()))?;
        Self::from_table(top)
    }

    /// A run config file's tables, already parsed (by [`crate::config_file::ConfigFile`]).
    pub fn from_table(top: toml::Table) -> Result<RunFile> {
        let tables = tables();
        let mut file = RunFile::default();
        for (key, value) in top {
            let toml::Value::Table(t) = value else {
                return Err(AlgoError::config(
                    &key,
                    format!("`{key}` must be a table ([{key}])"),
                ));
            };
            match key.as_str() {
                "run" => file.run = RunKeys::from_table(t)?,
                "env" => file.env = t,
                k if k == "algo" || tables.contains(&k) => {
                    if let Some((prev, _)) = &file.algo {
                        return Err(AlgoError::config(
                            k,
                            format!("give one algorithm table, not both [{prev}] and [{k}]"),
                        ));
                    }
                    file.algo = Some((key, t));
                }
                _ => {
                    let mut known = vec!["run", "env", "algo"];
                    known.extend(tables.iter().copied());
                    let hint = crate::config_file::did_you_mean(&key, known)
                        .map(|m| format!(" (did you mean [{m}]?)"))
                        .unwrap_or_default();
                    return Err(AlgoError::config(
                        &key,
                        format!(
                            "unknown table{hint}; expected [run], [env], [algo] or one of [{}]",
                            tables.join("], [")
                        ),
                    ));
                }
            }
        }
        Ok(file)
    }
}

/// Starts a fresh run of `tr` in `dir`: writes `config_toml` as `config.toml` and new metrics
/// files, trains to the budget, then leaves the `done` marker.
pub fn train_fresh(
    dir: &Path,
    tr: &mut dyn Algorithm,
    config_toml: &str,
    progress: &mut dyn Progress,
) -> Result<()> {
    run::prepare_fresh(dir, config_toml)?;
    run_state::clear_done(dir)?;
    run::drive(dir, tr, false, progress)?;
    mark_done(dir, tr)
}

/// Writes the `done` marker of a run that reached its budget.
fn mark_done(dir: &Path, tr: &dyn Algorithm) -> Result<()> {
    let c = tr.counters();
    run_state::write_done(
        dir,
        &run_state::Done {
            step: c.step,
            episodes: c.episode,
            updates: c.updates,
        },
    )?;
    Ok(())
}

/// Resumes the run in `dir` from its newest resumable checkpoint, whichever algorithm wrote
/// it: cuts the metrics files back to the checkpoint's step and trains to `steps` total (or
/// the stored budget); the `done` marker is removed first and written again at the end.
///
/// A checkpoint that fails its integrity checks (`nn::checkpoint::verify`: truncated, a header
/// that does not parse, a checksum that does not match) or that cannot be restored is skipped
/// with a warning naming it and why, and the previous one is tried; the metrics files are cut
/// back to the step of the one used.
pub fn resume(
    dir: &Path,
    steps: Option<u64>,
    progress: &mut dyn Progress,
) -> Result<Box<dyn Algorithm>> {
    let mut skipped = Vec::new();
    let mut found = None;
    for path in run::resume_candidates(dir)? {
        match restore_resume_point(&path) {
            Ok(Some(tr)) => {
                found = Some((path, tr));
                break;
            }
            // intact, but not a resume point
            Ok(None) => {}
            Err(e) => {
                // the error, led by the file's name unless it names it already
                let (name, why) = (path.display().to_string(), e.to_string());
                let why = match why.contains(&name) {
                    true => why,
                    false => format!("{name}: {why}"),
                };
                progress.line(&format!(
                    "warning: cannot resume from {why}; trying the previous checkpoint"
                ));
                skipped.push(why);
            }
        }
    }
    let Some((path, mut tr)) = found else {
        return Err(match skipped.is_empty() {
            true => run::no_resume_point(dir),
            false => AlgoError::Checkpoint {
                path: dir.to_path_buf(),
                message: format!("no checkpoint to resume from: {}", skipped.join("; ")),
            },
        });
    };
    progress.line(&format!("resuming from {}", path.display()));
    if let Some(s) = steps {
        tr.set_budget(s);
    }
    run_state::clear_done(dir)?;
    run::drive(dir, tr.as_mut(), true, progress)?;
    mark_done(dir, tr.as_ref())?;
    Ok(tr)
}

/// The trainer in the checkpoint `path` if it is an intact resume point, `None` if it is an
/// intact checkpoint that is not one.
fn restore_resume_point(path: &Path) -> Result<Option<Box<dyn Algorithm>>> {
    let meta = crate::nn::checkpoint::verify(path)?;
    if !run::resumable_flag(&meta.config) {
        return Ok(None);
    }
    Ok(Some(restore(path)?))
}

/// The trainer in a checkpoint file, whichever algorithm wrote it.
pub fn restore(path: &Path) -> Result<Box<dyn Algorithm>> {
    find(&run::algo_of(path)?)?.restore(path)
}

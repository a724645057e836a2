//! A sweep expanded into runs: the cartesian product of its axes, each run with a stable name,
//! a run directory under the sweep's output directory, its merged config (`train.toml`) and the
//! one `smal train` command that starts, resumes or skips it.
//!
//! Names read `{env}__{algo}__{label}={value}…__seed={seed}` with the config axes that apply to
//! the run in key order (`waterworld__smal__lambda=0.1__share_messages=true__seed=2`); they
//! depend on the values only, never on the time or the order of the runs, and hold only
//! `[A-Za-z0-9._+=-]`, so they are safe as directory names.

use std::collections::{BTreeMap, HashSet};
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use super::file::{value_text, Axis, SweepFile};
use super::{io_err, Result, SweepError};
use crate::algos::registry;
use crate::record::run_state;

/// One run of a sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct Run {
    /// the run's name, also its directory's
    pub name: String,
    /// env name or model path
    pub env: String,
    /// the algorithm's registry name
    pub algo: &'static str,
    /// the run's seed
    pub seed: u64,
    /// env-step budget
    pub steps: u64,
    /// the values of the config axes that apply to the run, by dotted key, in key order
    pub values: Vec<(String, toml::Value)>,
    /// the run's config file (`train.toml`): `[run]` (algo, env, seed, steps: what the command
    /// line says too), `[env]` and the algorithm's table, merged from the base
    /// tables and the run's axis values, as `smal train --config` reads it
    pub config_toml: String,
}

impl Run {
    /// What makes two runs the same run: algorithm, env, seed, budget, the `[env]` table and
    /// the algorithm's table with its preset resolved (every key, defaults included), as TOML
    /// text. Runs with equal identities train bit for bit alike (seeded determinism), however
    /// their sweep files spell the config (Table 1's both-shares row and Table 2's learned
    /// graph are one run).
    pub fn identity(&self) -> Result<String> {
        let bad = |message: String| SweepError::Key {
            path: PathBuf::from(format!("{}/train.toml", self.name)),
            key: "config".into(),
            message,
        };
        let kind = registry::find(self.algo).map_err(|e| bad(e.to_string()))?;
        let top: toml::Table = self
            .config_toml
            .parse()
            .map_err(|e: toml::de::Error| bad(e.to_string()))?;
        let table = |name: &str| match top.get(name) {
            Some(toml::Value::Table(t)) => t.clone(),
            _ => toml::Table::new(),
        };
        let resolved = kind
            .resolve(&self.env, &table(kind.table()))
            .map_err(|e| bad(e.to_string()))?;
        let mut id = toml::Table::new();
        id.insert("algo".into(), self.algo.into());
        id.insert("env".into(), self.env.clone().into());
        id.insert("seed".into(), toml::Value::Integer(self.seed as i64));
        id.insert("steps".into(), toml::Value::Integer(self.steps as i64));
        id.insert("env_table".into(), toml::Value::Table(table("env")));
        id.insert("algo_table".into(), toml::Value::Table(resolved));
        toml::to_string(&id).map_err(|e| bad(e.to_string()))
    }
}

/// Where a run stands, as its directory shows it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// finished: its directory holds the `done` marker
    Done,
    /// a process holds its training lock now (on this machine, or wherever the shared
    /// filesystem passes `flock` locks)
    Running,
    /// started and stopped before its end (or running where the lock cannot be seen); the
    /// next start resumes it from its last checkpoint
    Partial,
    /// not started
    Pending,
}

impl Status {
    /// The lowercase name (`done`, `running`, `partial`, `pending`).
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Done => "done",
            Status::Running => "running",
            Status::Partial => "partial",
            Status::Pending => "pending",
        }
    }
}

/// A sweep file expanded into its runs, with the directory they live in.
#[derive(Clone, Debug)]
pub struct Sweep {
    /// the parsed sweep file
    pub file: SweepFile,
    /// the sweep's output directory: one run directory per run, and the collected tables
    pub out: PathBuf,
    /// the runs, env outermost, then algorithm, config axes in key order, seed innermost
    pub runs: Vec<Run>,
}

/// The output directory of a sweep when none is given: `runs/sweeps/<file stem>`.
pub fn default_out(file: &SweepFile) -> PathBuf {
    Path::new("runs").join("sweeps").join(&file.name)
}

/// Characters of a name part: ASCII letters and digits, `.`, `-`, `+` and `_`; others
/// become `_` (and so does a leading `.`).
fn clean(s: &str, keep_dot: bool) -> String {
    let mut out: String = s
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric()
                || c == '-'
                || c == '+'
                || c == '_'
                || (keep_dot && c == '.')
            {
                c
            } else {
                '_'
            }
        })
        .collect();
    if out.starts_with('.') {
        out.replace_range(..1, "_");
    }
    out
}

/// A value as a name shows it: strings bare, floats in Rust's shortest form (`0.1`, `1e-5`).
fn value_name(v: &toml::Value) -> String {
    let text = match v {
        toml::Value::String(s) => s.clone(),
        toml::Value::Float(x) => format!("{x:?}"),
        toml::Value::Integer(n) => n.to_string(),
        toml::Value::Boolean(b) => b.to_string(),
        other => value_text(other),
    };
    clean(&text, true)
}

/// The name of a run.
pub fn run_name(env: &str, algo: &str, values: &[(&Axis, &toml::Value)], seed: u64) -> String {
    let mut parts = vec![clean(env, false), algo.to_string()];
    for (axis, v) in values {
        parts.push(format!("{}={}", clean(&axis.label, true), value_name(v)));
    }
    parts.push(format!("seed={seed}"));
    parts.join("__")
}

/// Sets `path` inside `table` to `value`, making the nested tables on the way.
fn set(
    table: &mut toml::Table,
    path: &[String],
    value: &toml::Value,
) -> std::result::Result<(), String> {
    let (first, rest) = path.split_first().ok_or("empty key")?;
    if rest.is_empty() {
        table.insert(first.clone(), value.clone());
        return Ok(());
    }
    match table
        .entry(first.clone())
        .or_insert_with(|| toml::Value::Table(toml::Table::new()))
    {
        toml::Value::Table(t) => set(t, rest, value),
        other => Err(format!(
            "`{first}` is {} in the base config, not a table",
            value_text(other)
        )),
    }
}

/// The last complete row's `step` of an `episodes.csv` (its second column), if any.
pub fn last_step(path: &Path) -> Option<u64> {
    let mut f = std::fs::File::open(path).ok()?;
    let len = f.metadata().ok()?.len();
    let from = len.saturating_sub(8192);
    f.seek(SeekFrom::Start(from)).ok()?;
    let mut tail = String::new();
    f.take(8192).read_to_string(&mut tail).ok()?;
    let end = tail.rfind('\n')?;
    tail[..end].lines().last()?.split(',').nth(1)?.parse().ok()
}

impl Sweep {
    /// Reads the sweep file at `path` and expands it; `out` is the output directory (default
    /// [`default_out`]).
    pub fn load(path: &Path, out: Option<&Path>) -> Result<Sweep> {
        let file = SweepFile::load(path)?;
        let out = out.map_or_else(|| default_out(&file), Path::to_path_buf);
        Sweep::new(file, out)
    }

    /// Expands `file` into its runs and checks every run's config through its algorithm and
    /// env, before any file is written: a value refused on its own is an error naming its
    /// axis, a combination refused an error naming the run.
    pub fn new(file: SweepFile, out: PathBuf) -> Result<Sweep> {
        let mut checked_env: HashSet<(String, String)> = HashSet::new();
        let check_env = |env: &str, text: &str, seen: &mut HashSet<(String, String)>| {
            if seen.contains(&(env.to_string(), text.to_string())) {
                return Ok(());
            }
            crate::envs::registry::make(env, Some(text))?;
            seen.insert((env.to_string(), text.to_string()));
            Ok::<(), crate::algos::core::AlgoError>(())
        };
        let base_algo = |table: &str| {
            let mut t = file.tables.get("algo").cloned().unwrap_or_default();
            if let Some(own) = file.tables.get(table) {
                crate::algos::core::config::merge_into(&mut t, own);
            }
            t
        };
        let key_err = |axis: &Axis, message: String| SweepError::Key {
            path: file.path.clone(),
            key: format!("axes.{}", axis.key),
            message,
        };

        // --- each axis value on its own ---
        for axis in &file.axes {
            for v in &axis.values {
                let what = |e: String| key_err(axis, format!("value {}: {e}", value_text(v)));
                if axis.table == "env" {
                    let mut t = file.env.clone();
                    set(&mut t, &axis.path, v).map_err(what)?;
                    let text = toml::to_string(&t).map_err(|e| what(e.to_string()))?;
                    for env in &file.envs {
                        check_env(env, &text, &mut checked_env).map_err(|e| {
                            key_err(axis, format!("value {} (env {env}): {e}", value_text(v)))
                        })?;
                    }
                    continue;
                }
                for algo in &file.algos {
                    let kind = registry::find(algo).map_err(|e| what(e.to_string()))?;
                    if !axis.applies_to(kind.table()) {
                        continue;
                    }
                    let mut t = base_algo(kind.table());
                    set(&mut t, &axis.path, v).map_err(what)?;
                    for env in &file.envs {
                        kind.resolve(env, &t).map_err(|e| {
                            key_err(axis, format!("value {} ({algo}): {e}", value_text(v)))
                        })?;
                    }
                }
            }
        }

        // --- the product ---
        let mut runs = Vec::new();
        let mut resolved: HashSet<(String, String)> = HashSet::new();
        for env in &file.envs {
            for &algo in &file.algos {
                let kind = registry::find(algo).map_err(|e| SweepError::Key {
                    path: file.path.clone(),
                    key: "axes.algo".into(),
                    message: e.to_string(),
                })?;
                let axes: Vec<&Axis> = file
                    .axes
                    .iter()
                    .filter(|a| a.applies_to(kind.table()))
                    .collect();
                let combos: usize = axes.iter().map(|a| a.values.len()).product();
                for c in 0..combos {
                    // the c-th combination, the last axis fastest
                    let mut rest = c;
                    let mut picked: Vec<(&Axis, &toml::Value)> = vec![];
                    for a in axes.iter().rev() {
                        picked.push((a, &a.values[rest % a.values.len()]));
                        rest /= a.values.len();
                    }
                    picked.reverse();
                    let mut env_table = file.env.clone();
                    let mut algo_table = base_algo(kind.table());
                    for (a, v) in &picked {
                        let target = if a.table == "env" {
                            &mut env_table
                        } else {
                            &mut algo_table
                        };
                        set(target, &a.path, v)
                            .map_err(|e| key_err(a, format!("value {}: {e}", value_text(v))))?;
                    }
                    let first = run_name(env, algo, &picked, file.seeds[0]);
                    let run_err = |source| SweepError::Run {
                        path: file.path.clone(),
                        run: first.clone(),
                        refusal: Box::new(source),
                    };
                    let env_text = toml::to_string(&env_table).unwrap_or_default();
                    check_env(env, &env_text, &mut checked_env).map_err(run_err)?;
                    let algo_text = toml::to_string(&algo_table).unwrap_or_default();
                    if resolved.insert((format!("{env} {algo}"), algo_text)) {
                        kind.resolve(env, &algo_table).map_err(run_err)?;
                    }
                    for &seed in &file.seeds {
                        // `[run]` documents the run (the command line gives the same values)
                        // and makes a changed budget a changed config
                        let mut run_table = toml::Table::new();
                        run_table.insert("algo".into(), algo.into());
                        run_table.insert("env".into(), env.clone().into());
                        run_table.insert("seed".into(), toml::Value::Integer(seed as i64));
                        run_table.insert("steps".into(), toml::Value::Integer(file.steps as i64));
                        let mut top = toml::Table::new();
                        top.insert("run".into(), toml::Value::Table(run_table));
                        top.insert("env".into(), toml::Value::Table(env_table.clone()));
                        top.insert(kind.table().into(), toml::Value::Table(algo_table.clone()));
                        let config_toml = toml::to_string(&top).map_err(|e| SweepError::Key {
                            path: file.path.clone(),
                            key: "axes".into(),
                            message: e.to_string(),
                        })?;
                        runs.push(Run {
                            name: run_name(env, algo, &picked, seed),
                            env: env.clone(),
                            algo,
                            seed,
                            steps: file.steps,
                            values: picked
                                .iter()
                                .map(|(a, v)| (a.key.clone(), (*v).clone()))
                                .collect(),
                            config_toml,
                        });
                    }
                }
            }
        }

        // --- names: distinct, short enough for a directory ---
        let mut seen: BTreeMap<&str, usize> = BTreeMap::new();
        for (k, r) in runs.iter().enumerate() {
            if r.name.len() > 200 {
                return Err(SweepError::Key {
                    path: file.path.clone(),
                    key: "axes".into(),
                    message: format!(
                        "run name of {} characters (at most 200): {}",
                        r.name.len(),
                        r.name
                    ),
                });
            }
            if let Some(&j) = seen.get(r.name.as_str()) {
                return Err(SweepError::Key {
                    path: file.path.clone(),
                    key: "axes".into(),
                    message: format!(
                        "two runs would share the directory name {} (values {:?} and {:?}): \
                         use values that differ in letters or digits",
                        r.name, runs[j].values, r.values
                    ),
                });
            }
            seen.insert(&r.name, k);
        }
        Ok(Sweep { file, out, runs })
    }

    /// The run directory of `run`.
    pub fn dir(&self, run: &Run) -> PathBuf {
        self.out.join(&run.name)
    }

    /// The run named `name`.
    pub fn run(&self, name: &str) -> Option<&Run> {
        self.runs.iter().find(|r| r.name == name)
    }

    /// The arguments of the `smal` binary that train `run` in the directory `dir`: `train
    /// --run-dir DIR --env E --algo A --config DIR/train.toml --seed S --steps N`, which
    /// starts the run, resumes it from its last checkpoint, or does nothing if it is done.
    pub fn train_args(run: &Run, dir: &Path) -> Vec<String> {
        let d = dir.display().to_string();
        vec![
            "train".into(),
            "--run-dir".into(),
            d,
            "--env".into(),
            run.env.clone(),
            "--algo".into(),
            run.algo.into(),
            "--config".into(),
            dir.join("train.toml").display().to_string(),
            "--seed".into(),
            run.seed.to_string(),
            "--steps".into(),
            run.steps.to_string(),
        ]
    }

    /// Makes every run directory with its `train.toml`, after trying that the output directory
    /// can be written in (it is made if need be). A directory whose `train.toml` differs
    /// (the sweep file, its base or its budget changed since the run started) is refused,
    /// leaving it as it is.
    pub fn prepare(&self) -> Result<()> {
        crate::record::ensure_writable_dir(&self.out)?;
        for run in &self.runs {
            let dir = self.dir(run);
            let path = dir.join("train.toml");
            match std::fs::read_to_string(&path) {
                Ok(text) if text == run.config_toml => continue,
                Ok(_) => {
                    return Err(SweepError::RunDir {
                        dir,
                        message: "its train.toml is not this sweep's config of the run (the \
                                  sweep file changed since it started): remove the directory to \
                                  run it again, or give another --out"
                            .into(),
                    })
                }
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(source) => return Err(SweepError::Io { path, source }),
            }
            std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
            crate::record::atomic_write(&path, run.config_toml.as_bytes())?;
        }
        Ok(())
    }

    /// Where `run` stands.
    pub fn status(&self, run: &Run) -> Result<Status> {
        let dir = self.dir(run);
        if run_state::read_done(&dir)?.is_some() {
            Ok(Status::Done)
        } else if run_state::is_locked(&dir) {
            Ok(Status::Running)
        } else if dir.join("episodes.csv").exists() {
            Ok(Status::Partial)
        } else {
            Ok(Status::Pending)
        }
    }

    /// Env steps of `run` done so far: its budget when done, else the step of the last
    /// episode it logged (a resume may redo a few from its checkpoint).
    pub fn steps_done(&self, run: &Run) -> u64 {
        let dir = self.dir(run);
        if matches!(run_state::read_done(&dir), Ok(Some(_))) {
            return run.steps;
        }
        last_step(&dir.join("episodes.csv"))
            .unwrap_or(0)
            .min(run.steps)
    }
}

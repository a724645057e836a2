//! Run directories on disk, found under the paths a user gives, and grouped so that the runs of
//! one group differ only by seed. A run directory is a folder with `episodes.csv` and
//! `config.toml` (whose `[run]` table names `env`, `algo` and `seed`); `updates.csv` is
//! optional.

use super::{PlotError, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One run directory and its configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct Run {
    /// the run directory
    pub dir: PathBuf,
    /// `[run] env`: the env name (or model path)
    pub env: String,
    /// `[run] algo`: the algorithm name
    pub algo: String,
    /// `[run] seed`
    pub seed: u64,
    /// every value of `config.toml` by dotted key (`run.seed`, `smal.lambda`,
    /// `smal.pg.clip`, …), as TOML text without the quotes of strings
    pub config: BTreeMap<String, String>,
}

impl Run {
    /// Reads the run directory `dir` (its `config.toml`).
    pub fn read(dir: &Path) -> Result<Self> {
        let path = dir.join("config.toml");
        let text = std::fs::read_to_string(&path).map_err(|error| PlotError::Io {
            path: path.clone(),
            error,
        })?;
        let bad = |message: String| PlotError::Config {
            path: path.clone(),
            message,
        };
        let table: toml::Table = text.parse().map_err(|e| bad(format!("{e}")))?;
        let run = table
            .get("run")
            .and_then(|v| v.as_table())
            .ok_or_else(|| bad("no [run] table".into()))?;
        let string = |key: &str| {
            run.get(key)
                .and_then(|v| v.as_str())
                .map(str::to_string)
                .ok_or_else(|| bad(format!("[run] has no string {key:?}")))
        };
        let seed = run
            .get("seed")
            .and_then(|v| v.as_integer())
            .and_then(|s| u64::try_from(s).ok())
            .ok_or_else(|| bad("[run] has no non-negative integer \"seed\"".into()))?;
        let mut config = BTreeMap::new();
        flatten("", &table, &mut config);
        Ok(Self {
            dir: dir.to_path_buf(),
            env: string("env")?,
            algo: string("algo")?,
            seed,
            config,
        })
    }

    /// The run's `episodes.csv`.
    pub fn episodes(&self) -> PathBuf {
        self.dir.join("episodes.csv")
    }

    /// The run's `updates.csv` (it may not exist).
    pub fn updates(&self) -> PathBuf {
        self.dir.join("updates.csv")
    }
}

fn flatten(prefix: &str, table: &toml::Table, out: &mut BTreeMap<String, String>) {
    for (k, v) in table {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Table(t) => flatten(&key, t, out),
            toml::Value::String(s) => {
                out.insert(key, s.clone());
            }
            other => {
                out.insert(key, other.to_string());
            }
        }
    }
}

/// Whether `dir` is a run directory (holds `episodes.csv` and `config.toml`).
pub fn is_run_dir(dir: &Path) -> bool {
    dir.join("episodes.csv").is_file() && dir.join("config.toml").is_file()
}

/// The run directories among `paths`: each path is a run directory, a folder searched
/// recursively for run directories (a run directory's own subfolders are not searched), or a
/// file inside a run directory (`runs/*/episodes.csv`). Sorted by path, each once.
pub fn find_runs(paths: &[PathBuf]) -> Result<Vec<Run>> {
    let mut dirs = Vec::new();
    for p in paths {
        if let Err(error) = std::fs::metadata(p) {
            return Err(PlotError::Io {
                path: p.clone(),
                error,
            });
        }
        if p.is_file() {
            if let Some(parent) = p.parent().filter(|d| is_run_dir(d)) {
                dirs.push(parent.to_path_buf());
            }
            continue;
        }
        collect(p, &mut dirs, 0)?;
    }
    let mut seen = std::collections::HashSet::new();
    dirs.retain(|d| seen.insert(std::fs::canonicalize(d).unwrap_or_else(|_| d.clone())));
    dirs.sort();
    if dirs.is_empty() {
        return Err(PlotError::NoRuns {
            paths: paths.to_vec(),
        });
    }
    dirs.iter().map(|d| Run::read(d)).collect()
}

/// Folders deeper than this below a given path are not searched (a guard against link loops).
const MAX_DEPTH: usize = 32;

fn collect(dir: &Path, out: &mut Vec<PathBuf>, depth: usize) -> Result<()> {
    if is_run_dir(dir) {
        out.push(dir.to_path_buf());
        return Ok(());
    }
    if depth >= MAX_DEPTH {
        return Ok(());
    }
    let io = |error| PlotError::Io {
        path: dir.to_path_buf(),
        error,
    };
    let mut subdirs = Vec::new();
    for e in std::fs::read_dir(dir).map_err(io)? {
        let e = e.map_err(io)?;
        if e.file_type().map_err(io)?.is_dir() {
            subdirs.push(e.path());
        }
    }
    subdirs.sort();
    for d in subdirs {
        collect(&d, out, depth + 1)?;
    }
    Ok(())
}

/// Runs whose configurations are equal but for `run.seed`.
#[derive(Clone, Debug, PartialEq)]
pub struct RunGroup {
    /// the legend text: `{env} · {algo}`, then the settings that tell it from the other groups
    /// of the same env and algorithm (`lambda=0.01`), then the number of seeds
    pub label: String,
    /// the env of every run
    pub env: String,
    /// the algorithm of every run
    pub algo: String,
    /// the settings (dotted key, value) in which this group differs from another group of the
    /// same env and algorithm
    pub differs: Vec<(String, String)>,
    /// the runs, by seed
    pub runs: Vec<Run>,
}

impl RunGroup {
    /// The seeds of the runs, in order.
    pub fn seeds(&self) -> Vec<u64> {
        self.runs.iter().map(|r| r.seed).collect()
    }
}

/// At most this many differing settings are named in a group's label.
const LABEL_SETTINGS: usize = 3;

/// Groups `runs` so that the runs of a group differ only by seed (every other key of their
/// `config.toml` is equal), in the order of each group's first run; runs in a group are sorted
/// by seed, then path.
pub fn group_by_seed(runs: Vec<Run>) -> Vec<RunGroup> {
    let key = |r: &Run| {
        let mut c = r.config.clone();
        c.remove("run.seed");
        c
    };
    let mut groups: Vec<(BTreeMap<String, String>, Vec<Run>)> = Vec::new();
    for r in runs {
        let k = key(&r);
        match groups.iter_mut().find(|(g, _)| *g == k) {
            Some((_, members)) => members.push(r),
            None => groups.push((k, vec![r])),
        }
    }
    // the settings that tell groups of the same env and algorithm apart: keys every such
    // group has, with values that are not all equal
    let mut out = Vec::with_capacity(groups.len());
    for (k, (config, mut members)) in groups.iter().cloned().enumerate() {
        members.sort_by(|a, b| (a.seed, &a.dir).cmp(&(b.seed, &b.dir)));
        let (env, algo) = (members[0].env.clone(), members[0].algo.clone());
        let siblings: Vec<&BTreeMap<String, String>> = groups
            .iter()
            .enumerate()
            .filter(|(j, (_, m))| *j != k && m[0].env == env && m[0].algo == algo)
            .map(|(_, (c, _))| c)
            .collect();
        let differs: Vec<(String, String)> = config
            .iter()
            .filter(|(key, value)| {
                siblings
                    .iter()
                    .any(|s| s.get(*key).is_some_and(|v| v != *value))
                    && siblings.iter().all(|s| s.contains_key(*key))
            })
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        let label = label(&env, &algo, &differs, &members);
        out.push(RunGroup {
            label,
            env,
            algo,
            differs,
            runs: members,
        });
    }
    out
}

fn label(env: &str, algo: &str, differs: &[(String, String)], runs: &[Run]) -> String {
    let mut s = format!("{env} · {algo}");
    // a setting is named by its last key part unless two differing settings share it
    for (k, (key, value)) in differs.iter().enumerate() {
        if k == LABEL_SETTINGS {
            s.push_str(" …");
            break;
        }
        let short = key.rsplit('.').next().unwrap_or(key);
        let unique = differs
            .iter()
            .filter(|(o, _)| o.rsplit('.').next() == Some(short))
            .count()
            == 1;
        let name = if unique { short } else { key.as_str() };
        s.push_str(&format!(" {name}={value}"));
    }
    let mut seeds: Vec<u64> = runs.iter().map(|r| r.seed).collect();
    seeds.sort();
    seeds.dedup();
    let n = runs.len();
    if seeds.len() == n {
        s.push_str(&format!(" ({n} seed{})", if n == 1 { "" } else { "s" }));
    } else {
        s.push_str(&format!(" ({n} runs, {} seeds)", seeds.len()));
    }
    s
}

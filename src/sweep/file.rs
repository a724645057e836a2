//! The sweep file: a base config, a budget, the axes to vary and the Slurm resources.
//!
//! ```toml
//! base = "../ant1.toml"   # optional: a `smal train --config` file, relative to this file
//! steps = 200000          # env steps of every run
//!
//! [env]                   # base [env] table (over the base file's)
//! n_pursuers = 4
//! [smal]                  # base table of one algorithm ([algo]: of every algorithm)
//! lambda = 0.01
//!
//! [axes]                  # the cartesian product of these
//! env = ["waterworld"]    # default "waterworld"
//! algo = ["smal"]         # default "smal"
//! seeds = [0, 1, 2]       # default [0]
//! "smal.share_messages" = [true, false]   # any key of [env], [algo] or an algorithm's table
//! smal.pg.rollout = [1024, 2048]          # the same as "smal.pg.rollout"
//!
//! [slurm]                 # resources of each array task (see [`SlurmConfig`])
//! time = "12:00:00"
//! ```
//!
//! Tables merge key by key, nested tables too: the base file's, then this file's, then the
//! run's axis values. An algorithm's run reads `[algo]` with its own table over it; an axis on
//! `smal.*` applies to the runs of the algorithms that read `[smal]` only, one on `algo.*` or
//! `env.*` to every run. Unknown keys, values of the wrong kind, and tables no algorithm of the
//! sweep reads are errors naming the file and the key.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::slurm::SlurmConfig;
use super::{Result, SweepError};
use crate::algos::registry::{self, RunFile};

/// One varied config key.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    /// the dotted key (`smal.lambda`, `env.n_pursuers`, `smal.pg.rollout`)
    pub key: String,
    /// the table it sets: `env`, `algo` or an algorithm's table (`smal`, `maddpg`, …)
    pub table: String,
    /// the key inside that table, one entry per nesting level (`["pg", "rollout"]`)
    pub path: Vec<String>,
    /// its values, in the file's order
    pub values: Vec<toml::Value>,
    /// what run names call it: the last segment of the key, or the whole key where the last
    /// segment is another axis's too (or `seed`)
    pub label: String,
}

impl Axis {
    /// Whether the axis applies to a run of an algorithm reading the table `algo_table`.
    pub fn applies_to(&self, algo_table: &str) -> bool {
        self.table == "env" || self.table == "algo" || self.table == algo_table
    }
}

/// A parsed sweep file.
#[derive(Clone, Debug)]
pub struct SweepFile {
    /// the file
    pub path: PathBuf,
    /// the sweep's name: the file's stem
    pub name: String,
    /// env steps of every run
    pub steps: u64,
    /// the envs (axis `env`): names or model paths
    pub envs: Vec<String>,
    /// the algorithms (axis `algo`), registry names
    pub algos: Vec<&'static str>,
    /// the seeds (axis `seeds`)
    pub seeds: Vec<u64>,
    /// the base `[env]` table: the base file's with this file's over it
    pub env: toml::Table,
    /// the base algorithm tables by name (`algo`, `smal`, …): the base file's with this
    /// file's over them
    pub tables: BTreeMap<String, toml::Table>,
    /// the varied config keys, sorted by key
    pub axes: Vec<Axis>,
    /// the resources of each Slurm array task
    pub slurm: SlurmConfig,
}

fn key_err(path: &Path, key: impl Into<String>, message: impl Into<String>) -> SweepError {
    SweepError::Key {
        path: path.to_path_buf(),
        key: key.into(),
        message: message.into(),
    }
}

/// A TOML value as a user wrote it (`0.1`, `true`, `"local"`).
pub fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => format!("{s:?}"),
        toml::Value::Float(x) => format!("{x:?}"),
        other => {
            // an inline array or table: serialise it as the value of a key and keep the value
            let mut t = toml::Table::new();
            t.insert("v".into(), other.clone());
            toml::to_string(&t)
                .ok()
                .and_then(|s| s.strip_prefix("v = ").map(|s| s.trim().to_string()))
                .unwrap_or_else(|| other.to_string())
        }
    }
}

impl SweepFile {
    /// Reads and parses the sweep file at `path`.
    pub fn load(path: &Path) -> Result<SweepFile> {
        let text = std::fs::read_to_string(path).map_err(super::io_err(path))?;
        Self::parse(path, &text)
    }

    /// Parses `text`, the sweep file at `path` (which names errors and anchors `base`).
    pub fn parse(path: &Path, text: &str) -> Result<SweepFile> {
        // line and column of a syntax error; nan, inf and integers beyond 64 bits refused
        let top = crate::config_file::ConfigFile::parse(path, text.to_string())
            .map_err(|e| SweepError::Syntax {
                path: path.to_path_buf(),
                message: match e {
                    crate::config_file::ConfigFileError::Syntax {
                        line,
                        column,
                        message,
                        ..
                    } => format!("line {line}, column {column}: {message}"),
                    e => e.to_string(),
                },
            })?
            .table;
        let algo_tables = registry::tables();
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "sweep".into());
        let mut steps = None;
        let mut base = None;
        let mut axes_table = toml::Table::new();
        let mut slurm_table = toml::Table::new();
        let mut inline: Vec<(String, toml::Table)> = Vec::new();
        let mut env = toml::Table::new();
        for (key, value) in &top {
            match (key.as_str(), value) {
                ("steps", toml::Value::Integer(n)) if *n > 0 => steps = Some(*n as u64),
                ("steps", _) => return Err(key_err(path, key, "must be a positive integer")),
                ("base", toml::Value::String(s)) => base = Some(s.clone()),
                ("base", _) => return Err(key_err(path, key, "must be the path of a config file")),
                ("axes", toml::Value::Table(t)) => axes_table = t.clone(),
                ("slurm", toml::Value::Table(t)) => slurm_table = t.clone(),
                ("env", toml::Value::Table(t)) => env = t.clone(),
                (k, toml::Value::Table(t)) if k == "algo" || algo_tables.contains(&k) => {
                    inline.push((key.clone(), t.clone()))
                }
                ("env" | "algo" | "seeds", _) => {
                    let table = if key == "seeds" {
                        String::new()
                    } else {
                        format!("; a top-level [{key}] is a config table")
                    };
                    return Err(key_err(
                        path,
                        key,
                        format!(
                            "the {key} axis goes in the [axes] table ([axes] {key} = …){table}"
                        ),
                    ));
                }
                _ => {
                    return Err(key_err(
                        path,
                        key,
                        format!(
                            "unknown key: expected base, steps, [axes], [slurm], [env], [algo] or \
                             one of [{}]",
                            algo_tables.join("], [")
                        ),
                    ))
                }
            }
        }
        let steps =
            steps.ok_or_else(|| key_err(path, "steps", "missing: the env steps of every run"))?;

        // --- axes: env, algo, seeds, then the dotted config keys ---
        let mut envs = vec!["waterworld".to_string()];
        let mut algos = vec!["smal"];
        let mut seeds = vec![0u64];
        let mut flat: Vec<(Vec<String>, toml::Value)> = Vec::new();
        for (key, value) in &axes_table {
            let here = format!("axes.{key}");
            match key.as_str() {
                // `env.KEY = […]` and `algo.KEY = […]` written without quotes are tables here
                "env" | "algo" if value.is_table() => {
                    flatten(path, vec![key.clone()], value, &mut flat)?
                }
                "env" => envs = strings(path, &here, value)?,
                "algo" => {
                    algos = strings(path, &here, value)?
                        .iter()
                        .map(|a| {
                            registry::find(a)
                                .map(|k| k.name())
                                .map_err(|e| key_err(path, &here, e.to_string()))
                        })
                        .collect::<Result<_>>()?;
                }
                "seeds" => {
                    let toml::Value::Array(list) = value else {
                        return Err(key_err(path, here, "must be a list of seeds ([0, 1, 2])"));
                    };
                    seeds = list
                        .iter()
                        .map(|v| match v {
                            toml::Value::Integer(s) if *s >= 0 => Ok(*s as u64),
                            _ => Err(key_err(
                                path,
                                &here,
                                format!("{} is not a seed (an integer ≥ 0)", value_text(v)),
                            )),
                        })
                        .collect::<Result<_>>()?;
                    distinct(path, &here, &list.to_vec())?;
                    if seeds.is_empty() {
                        return Err(key_err(path, here, "is empty: list at least one seed"));
                    }
                }
                _ => flatten(path, vec![key.clone()], value, &mut flat)?,
            }
        }
        let tables_read: Vec<&str> = algos
            .iter()
            .map(|a| registry::find(a).map(|k| k.table()).unwrap_or("algo"))
            .collect();
        let read_by_sweep = |t: &str| t == "algo" || tables_read.contains(&t);
        let mut axes = Vec::new();
        for (segments, value) in flat {
            let key = segments.join(".");
            let here = format!("axes.{key}");
            let table = segments[0].clone();
            if segments.len() < 2 {
                return Err(key_err(
                    path,
                    here,
                    "unknown axis: expected env, algo, seeds, or a config key as TABLE.KEY \
                     (env.…, algo.… or an algorithm's table)",
                ));
            }
            if table != "env" && table != "algo" && !algo_tables.contains(&table.as_str()) {
                return Err(key_err(
                    path,
                    here,
                    format!(
                        "unknown table `{table}`: a config axis is TABLE.KEY with TABLE one of \
                         env, algo, {}",
                        algo_tables.join(", ")
                    ),
                ));
            }
            if table != "env" && !read_by_sweep(&table) {
                return Err(key_err(
                    path,
                    here,
                    format!(
                        "no algorithm of this sweep ({}) reads [{table}]",
                        algos.join(", ")
                    ),
                ));
            }
            let toml::Value::Array(values) = value else {
                return Err(key_err(
                    path,
                    here,
                    format!("must be a list of values; a fixed value goes in the [{table}] table"),
                ));
            };
            if values.is_empty() {
                return Err(key_err(path, here, "an empty list gives no run"));
            }
            distinct(path, &here, &values)?;
            axes.push(Axis {
                key,
                table,
                path: segments[1..].to_vec(),
                values,
                label: String::new(),
            });
        }
        axes.sort_by(|a, b| a.key.cmp(&b.key));
        for k in 0..axes.len() {
            let last = axes[k].path.last().cloned().unwrap_or_default();
            let shared = last == "seed"
                || axes
                    .iter()
                    .enumerate()
                    .any(|(j, a)| j != k && a.path.last() == Some(&last));
            axes[k].label = if shared { axes[k].key.clone() } else { last };
        }

        // --- base tables: the base file's, then this file's over them ---
        let mut tables: BTreeMap<String, toml::Table> = BTreeMap::new();
        if let Some(b) = &base {
            let bpath = path.parent().unwrap_or(Path::new(".")).join(b);
            let text = std::fs::read_to_string(&bpath).map_err(|e| {
                key_err(
                    path,
                    "base",
                    format!("cannot read {}: {e}", bpath.display()),
                )
            })?;
            let rf = RunFile::parse(&text).map_err(|e| SweepError::Syntax {
                path: bpath.clone(),
                message: e.to_string(),
            })?;
            // a base's `[run]` (a run's own config.toml as the base) is checked, not used:
            // the sweep's `steps` and axes say what runs
            let RunFile {
                env: base_env,
                algo,
                run: _,
            } = rf;
            if let Some((t, keys)) = algo {
                if !read_by_sweep(&t) {
                    return Err(key_err(
                        path,
                        "base",
                        format!(
                            "{} has a [{t}] table, which no algorithm of this sweep ({}) reads",
                            bpath.display(),
                            algos.join(", ")
                        ),
                    ));
                }
                tables.insert(t, keys);
            }
            let mut merged = base_env;
            crate::algos::core::config::merge_into(&mut merged, &env);
            env = merged;
        }
        for (t, keys) in inline {
            if !read_by_sweep(&t) {
                return Err(key_err(
                    path,
                    &t,
                    format!(
                        "no algorithm of this sweep ({}) reads [{t}]",
                        algos.join(", ")
                    ),
                ));
            }
            crate::algos::core::config::merge_into(tables.entry(t).or_default(), &keys);
        }

        let slurm = SlurmConfig::from_table(path, slurm_table)?;
        Ok(SweepFile {
            path: path.to_path_buf(),
            name,
            steps,
            envs,
            algos,
            seeds,
            env,
            tables,
            axes,
            slurm,
        })
    }
}

/// A string or a list of strings (at least one, each once).
fn strings(path: &Path, key: &str, value: &toml::Value) -> Result<Vec<String>> {
    let list = match value {
        toml::Value::String(s) => vec![toml::Value::String(s.clone())],
        toml::Value::Array(a) if !a.is_empty() => a.clone(),
        _ => return Err(key_err(path, key, "must be a name or a list of names")),
    };
    distinct(path, key, &list)?;
    list.iter()
        .map(|v| match v {
            toml::Value::String(s) if !s.is_empty() => Ok(s.clone()),
            _ => Err(key_err(
                path,
                key,
                format!("{} is not a name", value_text(v)),
            )),
        })
        .collect()
}

/// Refuses a list that holds a value twice (two runs of one name).
fn distinct(path: &Path, key: &str, values: &[toml::Value]) -> Result<()> {
    for (i, v) in values.iter().enumerate() {
        if values[..i].contains(v) {
            return Err(key_err(
                path,
                key,
                format!("{} is listed twice", value_text(v)),
            ));
        }
    }
    Ok(())
}

/// The axes under `prefix`: a table is a level of dotted names (`[axes] smal.pg.rollout = …`
/// and `"smal.pg.rollout" = …` are the same axis), anything else an axis's list of values.
fn flatten(
    path: &Path,
    prefix: Vec<String>,
    value: &toml::Value,
    out: &mut Vec<(Vec<String>, toml::Value)>,
) -> Result<()> {
    let split: Vec<String> = prefix
        .iter()
        .flat_map(|s| s.split('.').map(str::to_string))
        .collect();
    if split.iter().any(|s| s.is_empty()) {
        return Err(key_err(
            path,
            format!("axes.{}", prefix.join(".")),
            "empty segment in a dotted key",
        ));
    }
    match value {
        toml::Value::Table(t) => {
            for (k, v) in t {
                let mut p = split.clone();
                p.push(k.clone());
                flatten(path, p, v, out)?;
            }
        }
        _ => {
            let key = split.join(".");
            if out.iter().any(|(s, _)| s.join(".") == key) {
                return Err(key_err(path, format!("axes.{key}"), "given twice"));
            }
            out.push((split, value.clone()));
        }
    }
    Ok(())
}

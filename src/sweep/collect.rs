//! The results of a sweep, from whatever its run directories hold (finished or not, trained
//! here or on a cluster): one row per run, and one per group of runs that differ only in their
//! seed, with the mean, standard deviation and 95% confidence interval over the finished seeds.
//!
//! [`Collection::write`] writes three files into the sweep's output directory, for plots and
//! reports to read:
//!
//! - `sweep.csv`, one row per run: `name,status,env,algo,seed,<axis keys…>,budget,steps,
//!   episodes,final_return,eval_return,eval_episodes`. `status` is `done`, `running`,
//!   `partial` or `pending`; an axis cell is empty where the axis does not apply to the run's
//!   algorithm; `final_return` is the mean team return of the run's last [`FINAL_EPISODES`]
//!   training episodes (`episodes.csv`), `eval_return` the mean team return over the episodes
//!   of its `eval_*.csv` files (`smal eval`), empty without one.
//! - `sweep_groups.csv`, one row per group: `group,env,algo,<axis keys…>,runs,done,
//!   final_return_mean,final_return_std,final_return_ci95,eval_return_mean,eval_return_std,
//!   eval_return_ci95`, over the group's `done` runs; `std` is the sample standard deviation
//!   (n − 1), `ci95` the half-width of Student's t interval, `t(0.975, n − 1) · std / √n`
//!   (both empty below two runs).
//! - `sweep.json`: `{"sweep", "dir", "final_episodes", "axes", "runs": [...], "groups":
//!   [...]}` with the same fields (numbers or null; axis values as TOML values).

use std::collections::BTreeMap;
use std::path::Path;

use serde::Serialize;

use super::plan::{Status, Sweep};
use super::Result;
use crate::record::run_state;

/// Training episodes at the end of a run whose mean team return is its final return.
pub const FINAL_EPISODES: usize = 20;

/// One run's results.
#[derive(Clone, Debug, Serialize)]
pub struct RunResult {
    /// the run's name (its directory's)
    pub name: String,
    /// where it stands
    pub status: Status,
    /// env name or model path
    pub env: String,
    /// the algorithm
    pub algo: String,
    /// the seed
    pub seed: u64,
    /// the values of the config axes that apply to it, by dotted key
    pub axes: BTreeMap<String, toml::Value>,
    /// env-step budget
    pub budget: u64,
    /// env steps done (of the last logged episode, or the final count when done)
    pub steps: u64,
    /// training episodes logged
    pub episodes: u64,
    /// mean team return of the last [`FINAL_EPISODES`] training episodes (fewer if it has
    /// fewer); none before its first episode
    pub final_return: Option<f64>,
    /// mean team return of its evaluation episodes (`eval_*.csv`), if it has any
    pub eval_return: Option<f64>,
    /// evaluation episodes behind `eval_return`
    pub eval_episodes: u64,
}

/// Mean, sample standard deviation and 95% confidence half-width of some numbers.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Stats {
    /// how many numbers
    pub n: usize,
    /// their mean
    pub mean: f64,
    /// sample standard deviation (n − 1); none below two numbers
    pub std: Option<f64>,
    /// half-width of the 95% Student-t interval of the mean; none below two numbers
    pub ci95: Option<f64>,
}

/// The 0.975 quantile of Student's t with `df` degrees of freedom (a table to 30, then the
/// Cornish-Fisher expansion, within 1e-3 of the exact value).
pub fn t975(df: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    if (1..=30).contains(&df) {
        return T[df - 1];
    }
    let (z, v) = (1.959_964_f64, df.max(1) as f64);
    z + (z.powi(3) + z) / (4.0 * v)
        + (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / (96.0 * v * v)
}

impl Stats {
    /// The statistics of `x` (none for an empty slice).
    pub fn of(x: &[f64]) -> Option<Stats> {
        if x.is_empty() {
            return None;
        }
        let n = x.len();
        let mean = x.iter().sum::<f64>() / n as f64;
        let (std, ci95) = if n >= 2 {
            let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
            let std = var.sqrt();
            (Some(std), Some(t975(n - 1) * std / (n as f64).sqrt()))
        } else {
            (None, None)
        };
        Some(Stats { n, mean, std, ci95 })
    }
}

/// Runs that differ only in their seed.
#[derive(Clone, Debug, Serialize)]
pub struct Group {
    /// the runs' name without its `__seed=S` part
    pub name: String,
    /// env name or model path
    pub env: String,
    /// the algorithm
    pub algo: String,
    /// the config axis values of its runs
    pub axes: BTreeMap<String, toml::Value>,
    /// its runs
    pub runs: usize,
    /// its finished runs
    pub done: usize,
    /// the seeds of its finished runs
    pub seeds: Vec<u64>,
    /// the final returns of its finished runs
    pub final_return: Option<Stats>,
    /// the evaluation returns of its finished runs that have one
    pub eval_return: Option<Stats>,
}

/// A sweep's results.
#[derive(Clone, Debug, Serialize)]
pub struct Collection {
    /// the sweep's name
    pub sweep: String,
    /// its output directory
    pub dir: String,
    /// training episodes behind each final return ([`FINAL_EPISODES`])
    pub final_episodes: usize,
    /// the config axes' dotted keys (the axis columns of the CSV files)
    pub axes: Vec<String>,
    /// every run, in the sweep's order
    pub runs: Vec<RunResult>,
    /// every group of seeds, in the order of their first run
    pub groups: Vec<Group>,
}

/// Episodes of an `episodes.csv` or `eval_*.csv` text: (steps of the last row, team returns),
/// a last line cut by a kill left out.
fn episodes(text: &str) -> (Option<u64>, Vec<f64>) {
    let complete = text.rfind('\n').map_or("", |i| &text[..i]);
    let mut lines = complete.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |name: &str| header.iter().position(|c| c.trim() == name);
    let (step_col, ret_col) = (col("step"), col("team_return"));
    let mut last = None;
    let mut returns = Vec::new();
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != header.len() {
            continue;
        }
        if let Some(r) = ret_col.and_then(|c| f[c].trim().parse::<f64>().ok()) {
            returns.push(r);
        }
        if let Some(s) = step_col.and_then(|c| f[c].trim().parse::<u64>().ok()) {
            last = Some(s);
        }
    }
    (last, returns)
}

/// The mean of `x` (none if empty).
fn mean(x: &[f64]) -> Option<f64> {
    (!x.is_empty()).then(|| x.iter().sum::<f64>() / x.len() as f64)
}

/// Reads every run directory of `sweep` into a [`Collection`]. Runs without a directory are
/// `pending`; nothing is written.
pub fn collect(sweep: &Sweep) -> Result<Collection> {
    let mut runs = Vec::new();
    for run in &sweep.runs {
        let dir = sweep.dir(run);
        let status = sweep.status(run)?;
        let text = std::fs::read_to_string(dir.join("episodes.csv")).unwrap_or_default();
        let (last, returns) = episodes(&text);
        let done = run_state::read_done(&dir)?;
        let mut eval = Vec::new();
        if let Ok(entries) = std::fs::read_dir(&dir) {
            let mut files: Vec<_> = entries
                .filter_map(|e| e.ok())
                .map(|e| e.path())
                .filter(|p| {
                    p.file_name()
                        .map(|n| n.to_string_lossy())
                        .is_some_and(|n| n.starts_with("eval_") && n.ends_with(".csv"))
                })
                .collect();
            files.sort();
            for f in files {
                let text = std::fs::read_to_string(&f).unwrap_or_default();
                eval.extend(episodes(&text).1);
            }
        }
        let tail = &returns[returns.len().saturating_sub(FINAL_EPISODES)..];
        runs.push(RunResult {
            name: run.name.clone(),
            status,
            env: run.env.clone(),
            algo: run.algo.to_string(),
            seed: run.seed,
            axes: run.values.iter().cloned().collect(),
            budget: run.steps,
            steps: done.as_ref().map_or(last.unwrap_or(0), |d| d.step),
            episodes: returns.len() as u64,
            final_return: mean(tail),
            eval_return: mean(&eval),
            eval_episodes: eval.len() as u64,
        });
    }
    // --- groups over seeds ---
    let mut groups: Vec<Group> = Vec::new();
    let mut members: Vec<Vec<usize>> = Vec::new();
    for (i, r) in runs.iter().enumerate() {
        let name = r
            .name
            .strip_suffix(&format!("__seed={}", r.seed))
            .unwrap_or(&r.name)
            .to_string();
        let k = groups
            .iter()
            .position(|g| g.name == name)
            .unwrap_or_else(|| {
                groups.push(Group {
                    name,
                    env: r.env.clone(),
                    algo: r.algo.clone(),
                    axes: r.axes.clone(),
                    runs: 0,
                    done: 0,
                    seeds: Vec::new(),
                    final_return: None,
                    eval_return: None,
                });
                members.push(Vec::new());
                groups.len() - 1
            });
        groups[k].runs += 1;
        if r.status == Status::Done {
            groups[k].done += 1;
            groups[k].seeds.push(r.seed);
            members[k].push(i);
        }
    }
    for (g, m) in groups.iter_mut().zip(&members) {
        let finals: Vec<f64> = m.iter().filter_map(|&i| runs[i].final_return).collect();
        let evals: Vec<f64> = m.iter().filter_map(|&i| runs[i].eval_return).collect();
        g.final_return = Stats::of(&finals);
        g.eval_return = Stats::of(&evals);
    }
    Ok(Collection {
        sweep: sweep.file.name.clone(),
        dir: sweep.out.display().to_string(),
        final_episodes: FINAL_EPISODES,
        axes: sweep.file.axes.iter().map(|a| a.key.clone()).collect(),
        runs,
        groups,
    })
}

/// A CSV cell: quoted when it holds a comma, a quote or a line break.
fn cell(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// An axis value in a CSV cell: strings bare, other values as TOML writes them.
fn axis_cell(v: Option<&toml::Value>) -> String {
    match v {
        None => String::new(),
        Some(toml::Value::String(s)) => cell(s),
        Some(toml::Value::Float(x)) => format!("{x:?}"),
        Some(other) => cell(&super::file::value_text(other)),
    }
}

fn num(x: Option<f64>) -> String {
    x.map_or(String::new(), |v| format!("{v:?}"))
}

impl Collection {
    /// `sweep.csv`: one row per run (columns in the [module docs](self)).
    pub fn runs_csv(&self) -> String {
        let mut head = vec!["name", "status", "env", "algo", "seed"];
        head.extend(self.axes.iter().map(String::as_str));
        head.extend([
            "budget",
            "steps",
            "episodes",
            "final_return",
            "eval_return",
            "eval_episodes",
        ]);
        let mut out = head.iter().map(|h| cell(h)).collect::<Vec<_>>().join(",") + "\n";
        for r in &self.runs {
            let mut row = vec![
                cell(&r.name),
                r.status.as_str().to_string(),
                cell(&r.env),
                r.algo.clone(),
                r.seed.to_string(),
            ];
            row.extend(self.axes.iter().map(|a| axis_cell(r.axes.get(a))));
            row.extend([
                r.budget.to_string(),
                r.steps.to_string(),
                r.episodes.to_string(),
                num(r.final_return),
                num(r.eval_return),
                r.eval_episodes.to_string(),
            ]);
            out.push_str(&(row.join(",") + "\n"));
        }
        out
    }

    /// `sweep_groups.csv`: one row per group of seeds (columns in the [module docs](self)).
    pub fn groups_csv(&self) -> String {
        let mut head = vec!["group", "env", "algo"];
        head.extend(self.axes.iter().map(String::as_str));
        head.extend([
            "runs",
            "done",
            "final_return_mean",
            "final_return_std",
            "final_return_ci95",
            "eval_return_mean",
            "eval_return_std",
            "eval_return_ci95",
        ]);
        let mut out = head.iter().map(|h| cell(h)).collect::<Vec<_>>().join(",") + "\n";
        let stats = |s: &Option<Stats>| {
            [
                num(s.as_ref().map(|s| s.mean)),
                num(s.as_ref().and_then(|s| s.std)),
                num(s.as_ref().and_then(|s| s.ci95)),
            ]
        };
        for g in &self.groups {
            let mut row = vec![cell(&g.name), cell(&g.env), g.algo.clone()];
            row.extend(self.axes.iter().map(|a| axis_cell(g.axes.get(a))));
            row.extend([g.runs.to_string(), g.done.to_string()]);
            row.extend(stats(&g.final_return));
            row.extend(stats(&g.eval_return));
            out.push_str(&(row.join(",") + "\n"));
        }
        out
    }

    /// `sweep.json`: the whole collection.
    pub fn json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_else(|e| format!("{{\"error\": {e:?}}}"))
    }

    /// Writes `sweep.csv`, `sweep_groups.csv` and `sweep.json` into `dir`.
    pub fn write(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).map_err(super::io_err(dir))?;
        crate::record::atomic_write(&dir.join("sweep.csv"), self.runs_csv().as_bytes())?;
        crate::record::atomic_write(&dir.join("sweep_groups.csv"), self.groups_csv().as_bytes())?;
        crate::record::atomic_write(&dir.join("sweep.json"), (self.json() + "\n").as_bytes())?;
        Ok(())
    }

    /// A summary for the terminal: each run's status, steps and returns, then each group's
    /// mean ± std and 95% interval.
    pub fn summary(&self) -> String {
        let fmt = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.3}"));
        let mut count: BTreeMap<&str, usize> = BTreeMap::new();
        for r in &self.runs {
            *count.entry(r.status.as_str()).or_default() += 1;
        }
        let mut s = format!(
            "sweep {}: {} runs ({})\n",
            self.sweep,
            self.runs.len(),
            count
                .iter()
                .map(|(k, n)| format!("{n} {k}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
        let width = self
            .runs
            .iter()
            .map(|r| r.name.len())
            .max()
            .unwrap_or(4)
            .max(4);
        s.push_str(&format!(
            "{:<width$}  {:<8} {:>21} {:>8} {:>12} {:>12}\n",
            "run", "status", "env steps", "episodes", "final return", "eval return"
        ));
        for r in &self.runs {
            s.push_str(&format!(
                "{:<width$}  {:<8} {:>21} {:>8} {:>12} {:>12}\n",
                r.name,
                r.status.as_str(),
                format!("{}/{}", r.steps, r.budget),
                r.episodes,
                fmt(r.final_return),
                fmt(r.eval_return),
            ));
        }
        let width = self
            .groups
            .iter()
            .map(|g| g.name.len())
            .max()
            .unwrap_or(5)
            .max(5);
        s.push_str(&format!(
            "\nover seeds (finished runs; final return = mean of the last {} training episodes)\n",
            self.final_episodes
        ));
        s.push_str(&format!(
            "{:<width$}  {:>7}  {:>28}  {:>28}\n",
            "group", "done", "final return mean ± std", "95% CI"
        ));
        for g in &self.groups {
            let (ms, ci) = match &g.final_return {
                Some(st) => (
                    format!(
                        "{:.3} ± {}",
                        st.mean,
                        st.std.map_or("-".into(), |v| format!("{v:.3}"))
                    ),
                    st.ci95.map_or("-".into(), |c| {
                        format!("[{:.3}, {:.3}]", st.mean - c, st.mean + c)
                    }),
                ),
                None => ("-".into(), "-".into()),
            };
            s.push_str(&format!(
                "{:<width$}  {:>7}  {:>28}  {:>28}",
                g.name,
                format!("{}/{}", g.done, g.runs),
                ms,
                ci
            ));
            if let Some(e) = &g.eval_return {
                s.push_str(&format!("  eval {:.3} (n = {})", e.mean, e.n));
            }
            s.push('\n');
        }
        s
    }
}

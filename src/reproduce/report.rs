//! The reports of `smal reproduce`: tables in the paper's layout (Markdown and CSV) and
//! figures (PNG and SVG), from whatever runs of the experiment's sweeps have finished.
//!
//! Every number is a group of runs that differ only in their seed: its mean over the
//! finished seeds and the half-width of the 95% Student-t interval of that mean
//! ([`crate::sweep::collect::Stats`]). A run's return is its final return: the mean team
//! return of its last [`FINAL_EPISODES`] training episodes (`sweep.csv`'s `final_return`).
//!
//! Figure 4's ratio. The paper divides each method's return by SMAL's. Returns can be
//! negative or near 0 (Multi-Walker's falls, a short run), where that quotient flips sign or
//! explodes, so the bars are [`normalised`] returns `(R − R_random) / (R_SMAL − R_random)`, with
//! `R_random` the mean team return of the uniform random policy on the same env config (what
//! `smal rollout --policy random` measures): SMAL is 1, random is 0, and for returns above a
//! random policy's that ordering is the paper's. The bar is left out when
//! `|R_SMAL − R_random|` is below [`RATIO_EPS`] · max(1, |R_SMAL|, |R_random|). The whiskers are the
//! method's 95% interval pushed through the same map with SMAL's and random's means held fixed.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::{io_err, paper, sweeps, Budget, Experiment, Result, ENVS, METHODS, TRACE_SEED};
use crate::algos::core::EvalPolicy;
use crate::plot::{self, BarSeries, Edge, GraphPanel, Node, PlotSpec, ScatterPoint, ScatterSeries};
use crate::sweep::collect::{Collection, Group, Stats, FINAL_EPISODES};
use crate::sweep::Sweep;

/// Relative size of `R_SMAL − R_random` below which Figure 4's ratio is undefined.
pub const RATIO_EPS: f64 = 0.01;

/// Edge weights below this are not drawn in Figure 6 (the paper: "no edge" is a zero edge).
pub const MIN_DRAWN_WEIGHT: f64 = 0.01;

/// `(r − random) / (smal − random)`: 1 at SMAL's return, 0 at the random policy's; none when
/// SMAL is within [`RATIO_EPS`] (relative) of random.
pub fn normalised(r: f64, random: f64, smal: f64) -> Option<f64> {
    let d = smal - random;
    let scale = 1f64.max(smal.abs()).max(random.abs());
    (d.abs() >= RATIO_EPS * scale && r.is_finite()).then(|| (r - random) / d)
}

/// The 95% interval `mean ± ci95` of `s` (none below two seeds).
pub fn interval(s: &Stats) -> Option<(f64, f64)> {
    s.ci95.map(|h| (s.mean - h, s.mean + h))
}

/// A table cell: `mean ± ci95 (n=K)`, `mean (n=1)`, or `—` without a finished run.
pub fn fmt_stats(s: Option<&Stats>) -> String {
    match s {
        None => "—".into(),
        Some(s) => match s.ci95 {
            Some(h) => format!("{:.2} ± {:.2} (n={})", s.mean, h, s.n),
            None => format!("{:.2} (n={})", s.mean, s.n),
        },
    }
}

fn num(x: Option<f64>) -> String {
    x.map_or(String::new(), |v| format!("{v:?}"))
}

fn axis<'g>(g: &'g Group, key: &str) -> Option<&'g toml::Value> {
    g.axes.get(key)
}

/// The final-return statistics of the group of `c` matching `pred`.
fn find(c: &Collection, pred: impl Fn(&Group) -> bool) -> Option<&Stats> {
    c.groups
        .iter()
        .find(|g| pred(g))
        .and_then(|g| g.final_return.as_ref())
}

/// One row of a [`PaperTable`]: its labels, our statistics per env (in [`ENVS`] order; none
/// without a finished run) and the paper's numbers.
pub type TableRow = (Vec<String>, Vec<Option<Stats>>, [f64; 3]);

/// A table in the paper's layout: row labels, then per env our cell and the paper's.
#[derive(Clone, Debug, PartialEq)]
pub struct PaperTable {
    /// the table's title
    pub title: String,
    /// names of the label columns
    pub label_columns: Vec<String>,
    /// rows: labels, our statistics per env (in [`ENVS`] order), the paper's numbers
    pub rows: Vec<TableRow>,
}

impl PaperTable {
    /// Markdown: the labels, then `ours` and `paper` columns for each env, and a note.
    pub fn markdown(&self) -> String {
        let mut s = format!("# {}\n\n|", self.title);
        for l in &self.label_columns {
            write!(s, " {l} |").unwrap();
        }
        for e in paper::ENV_NAMES {
            write!(s, " {e} (ours) | {e} (paper) |").unwrap();
        }
        s.push_str("\n|");
        for _ in 0..self.label_columns.len() + 2 * ENVS.len() {
            s.push_str("---|");
        }
        s.push('\n');
        for (labels, ours, theirs) in &self.rows {
            s.push('|');
            for l in labels {
                write!(s, " {l} |").unwrap();
            }
            for (o, p) in ours.iter().zip(theirs) {
                write!(s, " {} | {p:.2} |", fmt_stats(o.as_ref())).unwrap();
            }
            s.push('\n');
        }
        write!(
            s,
            "\nOurs: final return (mean team return of the last {FINAL_EPISODES} training \
             episodes of a run), mean ± half-width of the 95% Student-t interval over the \
             finished seeds (n); — where no run has finished. Paper: {}; means only.\n",
            paper::SOURCE
        )
        .unwrap();
        s
    }

    /// CSV, one row per cell: the labels, `env,n,mean,std,ci95,ci_low,ci_high,paper`.
    pub fn csv(&self) -> String {
        let mut s = String::new();
        for l in &self.label_columns {
            write!(s, "{},", l.to_lowercase().replace(' ', "_")).unwrap();
        }
        s.push_str("env,n,mean,std,ci95,ci_low,ci_high,paper\n");
        for (labels, ours, theirs) in &self.rows {
            for ((env, o), p) in ENVS.iter().zip(ours).zip(theirs) {
                for l in labels {
                    write!(s, "{l},").unwrap();
                }
                let iv = o.as_ref().and_then(interval);
                writeln!(
                    s,
                    "{env},{},{},{},{},{},{},{p:?}",
                    o.as_ref().map_or(0, |o| o.n),
                    num(o.as_ref().map(|o| o.mean)),
                    num(o.as_ref().and_then(|o| o.std)),
                    num(o.as_ref().and_then(|o| o.ci95)),
                    num(iv.map(|i| i.0)),
                    num(iv.map(|i| i.1)),
                )
                .unwrap();
            }
        }
        s
    }
}

fn tick(b: bool) -> String {
    if b { "✓" } else { "×" }.into()
}

/// Table 1 from the three envs' collections (in [`ENVS`] order; a missing env gives `—`).
pub fn table1(collections: &BTreeMap<String, Collection>) -> PaperTable {
    let rows = paper::TABLE1
        .iter()
        .map(|&((m, r), theirs)| {
            let ours = ENVS
                .iter()
                .map(|env| {
                    collections.get(*env).and_then(|c| {
                        find(c, |g| {
                            axis(g, "smal.share_messages") == Some(&toml::Value::Boolean(m))
                                && axis(g, "smal.share_rewards") == Some(&toml::Value::Boolean(r))
                        })
                        .cloned()
                    })
                })
                .collect();
            (vec![tick(m), tick(r)], ours, theirs)
        })
        .collect();
    PaperTable {
        title: "Table 1: ablation of shared messages and shared rewards (total rewards)".into(),
        label_columns: vec!["Shared messages".into(), "Shared rewards".into()],
        rows,
    }
}

/// Table 2 from the three envs' collections.
pub fn table2(collections: &BTreeMap<String, Collection>) -> PaperTable {
    let rows = paper::TABLE2
        .iter()
        .map(|&(kind, name, theirs)| {
            let ours = ENVS
                .iter()
                .map(|env| {
                    collections.get(*env).and_then(|c| {
                        find(c, |g| {
                            axis(g, "smal.graph") == Some(&toml::Value::String(kind.into()))
                        })
                        .cloned()
                    })
                })
                .collect();
            (vec![name.to_string()], ours, theirs)
        })
        .collect();
    PaperTable {
        title: "Table 2: learned graph against a mean graph, λ = 0 (total rewards)".into(),
        label_columns: vec!["Method".into()],
        rows,
    }
}

/// One bar of Figure 4.
#[derive(Clone, Debug, PartialEq)]
pub struct RatioBar {
    /// env
    pub env: String,
    /// method
    pub algo: String,
    /// the method's final-return statistics
    pub stats: Option<Stats>,
    /// the random policy's mean return
    pub random: Option<f64>,
    /// SMAL's mean final return
    pub smal: Option<f64>,
    /// the normalised return ([`normalised`])
    pub value: Option<f64>,
    /// its whiskers (the 95% interval through the same map), low ≤ high
    pub whiskers: Option<(f64, f64)>,
}

/// Figure 4's bars: per env and method, from the collections and the random returns.
pub fn ratio_bars(
    collections: &BTreeMap<String, Collection>,
    random: &BTreeMap<String, f64>,
) -> Vec<RatioBar> {
    let mut bars = Vec::new();
    for env in ENVS {
        let stats_of = |algo: &str| {
            collections
                .get(env)
                .and_then(|c| find(c, |g| g.algo == algo).cloned())
        };
        let smal = stats_of("smal").map(|s| s.mean);
        let rnd = random.get(env).copied();
        for algo in METHODS {
            let stats = stats_of(algo);
            let (value, whiskers) = match (&stats, smal, rnd) {
                (Some(s), Some(sm), Some(r)) => {
                    let v = normalised(s.mean, r, sm);
                    let w = interval(s).and_then(|(lo, hi)| {
                        let (a, b) = (normalised(lo, r, sm)?, normalised(hi, r, sm)?);
                        Some((a.min(b), a.max(b)))
                    });
                    (v, w)
                }
                _ => (None, None),
            };
            bars.push(RatioBar {
                env: env.into(),
                algo: algo.into(),
                stats,
                random: rnd,
                smal,
                value,
                whiskers,
            });
        }
    }
    bars
}

/// The mean team return of the uniform random policy on `env` with the `[env]` table
/// `env_toml`, over `episodes` episodes from seed 0 (as `smal rollout --policy random`).
pub fn random_return(env: &str, env_toml: &str, episodes: usize) -> Result<f64> {
    let mut e = crate::envs::registry::make(env, Some(env_toml))?;
    let eps = crate::envs::rollout::rollout(
        e.as_mut(),
        &crate::envs::rollout::Policy::Random,
        episodes.max(1),
        0,
        None,
    )?;
    Ok(eps.iter().map(|e| e.team_return).sum::<f64>() / eps.len() as f64)
}

/// The mean of a run's last [`FINAL_EPISODES`] `edges` values in its `episodes.csv`.
pub fn final_edges(run_dir: &Path) -> Option<f64> {
    let text = std::fs::read_to_string(run_dir.join("episodes.csv")).ok()?;
    let complete = &text[..text.rfind('\n')?];
    let mut lines = complete.lines();
    let header: Vec<&str> = lines.next()?.split(',').collect();
    let col = header.iter().position(|c| c.trim() == "edges")?;
    let vals: Vec<f64> = lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| f.len() == header.len())
        .filter_map(|f| f[col].trim().parse().ok())
        .collect();
    let tail = &vals[vals.len().saturating_sub(FINAL_EPISODES)..];
    (!tail.is_empty()).then(|| tail.iter().sum::<f64>() / tail.len() as f64)
}

/// One point of Figure 5: a λ value's edges and return over its finished seeds.
#[derive(Clone, Debug, PartialEq)]
pub struct LambdaPoint {
    /// env
    pub env: String,
    /// λ
    pub lambda: f64,
    /// edges (final mean per run) over seeds
    pub edges: Option<Stats>,
    /// final return over seeds
    pub ret: Option<Stats>,
}

/// Figure 5's points of one env's sweep.
pub fn lambda_points(sweep: &Sweep, c: &Collection) -> Vec<LambdaPoint> {
    let mut by: Vec<(f64, Vec<f64>, Vec<f64>)> = Vec::new();
    for (run, r) in sweep.runs.iter().zip(&c.runs) {
        let Some(lambda) = r.axes.get("smal.lambda").and_then(toml::Value::as_float) else {
            continue;
        };
        let k = match by.iter().position(|(l, _, _)| *l == lambda) {
            Some(k) => k,
            None => {
                by.push((lambda, Vec::new(), Vec::new()));
                by.len() - 1
            }
        };
        if r.status != crate::sweep::plan::Status::Done {
            continue;
        }
        if let (Some(e), Some(ret)) = (final_edges(&sweep.dir(run)), r.final_return) {
            by[k].1.push(e);
            by[k].2.push(ret);
        }
    }
    by.into_iter()
        .map(|(lambda, e, r)| LambdaPoint {
            env: r_env(c),
            lambda,
            edges: Stats::of(&e),
            ret: Stats::of(&r),
        })
        .collect()
}

fn r_env(c: &Collection) -> String {
    c.runs.first().map_or(String::new(), |r| r.env.clone())
}

/// Figure 6's trace as CSV: `t,agent,x,y,w0,…,w{K−1}`, one row per step and agent, `w_j` the
/// weight of the edge from agent j to this agent (empty where j is not acting), K one more
/// than the largest agent id.
pub fn trace_csv(trace: &[crate::algos::core::TraceStep]) -> String {
    let k = trace
        .iter()
        .flat_map(|s| s.agents.iter().map(|&a| a as usize + 1))
        .max()
        .unwrap_or(0);
    let mut s = String::from("t,agent,x,y");
    for j in 0..k {
        write!(s, ",w{j}").unwrap();
    }
    s.push('\n');
    for st in trace {
        let n = st.agents.len();
        for (i, &a) in st.agents.iter().enumerate() {
            let p = st.positions.get(i).copied().unwrap_or([f64::NAN; 2]);
            write!(s, "{},{a},{:?},{:?}", st.t, p[0], p[1]).unwrap();
            let mut row = vec![String::new(); k];
            for (j, &b) in st.agents.iter().enumerate() {
                row[b as usize] = format!("{:?}", st.weights[i * n + j]);
            }
            for w in row {
                write!(s, ",{w}").unwrap();
            }
            s.push('\n');
        }
    }
    s
}

/// One step of a trace read back: (agent, x, y, weights from each agent id).
type TraceRows = Vec<(usize, f64, f64, Vec<Option<f64>>)>;

/// Reads a [`trace_csv`] file: the steps in order.
pub fn read_trace(path: &Path) -> Result<Vec<(usize, TraceRows)>> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    let bad = |line: usize, message: &str| plot::PlotError::Csv {
        path: path.to_path_buf(),
        line,
        message: message.into(),
    };
    let mut steps: Vec<(usize, TraceRows)> = Vec::new();
    for (n, line) in text.lines().enumerate().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() < 4 {
            return Err(bad(n + 1, "fewer than 4 fields").into());
        }
        let t: usize = f[0]
            .parse()
            .map_err(|_| bad(n + 1, "t is not an integer"))?;
        let agent: usize = f[1].parse().map_err(|_| bad(n + 1, "agent is not an id"))?;
        let (x, y) = (
            f[2].parse().unwrap_or(f64::NAN),
            f[3].parse().unwrap_or(f64::NAN),
        );
        let w = f[4..].iter().map(|v| v.parse().ok()).collect();
        if steps.last().is_none_or(|(s, _)| *s != t) {
            steps.push((t, Vec::new()));
        }
        steps.last_mut().unwrap().1.push((agent, x, y, w));
    }
    Ok(steps)
}

/// Figure 6's panels from a trace: at each of `moments` evenly spread steps, the agents at
/// their positions (top row) and the graph among them on a circle (bottom row), edge width
/// the mean of the two directions' weights; `columns` is the number of moments.
pub fn trace_panels(steps: &[(usize, TraceRows)], moments: usize) -> (Vec<GraphPanel>, usize) {
    let m = moments.min(steps.len()).max(1);
    let picks: Vec<usize> = (0..m)
        .map(|k| ((2 * k + 1) * steps.len() / (2 * m)).min(steps.len().saturating_sub(1)))
        .collect();
    let mut top = Vec::new();
    let mut bottom = Vec::new();
    for &p in &picks {
        let Some((t, rows)) = steps.get(p) else {
            continue;
        };
        let nodes_at = |xy: &dyn Fn(usize, f64, f64) -> (f64, f64)| -> Vec<Node> {
            rows.iter()
                .enumerate()
                .map(|(k, (a, x, y, _))| {
                    let (x, y) = xy(k, *x, *y);
                    Node {
                        label: format!("{}", a + 1),
                        x,
                        y,
                        group: *a,
                    }
                })
                .collect()
        };
        let clamp = |v: f64| {
            if v.is_finite() {
                v.clamp(0.0, 1.0)
            } else {
                0.5
            }
        };
        top.push(GraphPanel {
            title: format!("agents at t = {t}"),
            nodes: nodes_at(&|_, x, y| (clamp(x), clamp(y))),
            edges: Vec::new(),
        });
        let circle = plot::graph::circle_layout(rows.len());
        let mut edges = Vec::new();
        for i in 0..rows.len() {
            for j in i + 1..rows.len() {
                let (ai, aj) = (rows[i].0, rows[j].0);
                let wij = rows[i].3.get(aj).copied().flatten().unwrap_or(0.0);
                let wji = rows[j].3.get(ai).copied().flatten().unwrap_or(0.0);
                let w = 0.5 * (wij.abs() + wji.abs());
                if w >= MIN_DRAWN_WEIGHT {
                    edges.push(Edge {
                        from: i,
                        to: j,
                        weight: w,
                    });
                }
            }
        }
        bottom.push(GraphPanel {
            title: format!("graph at t = {t}"),
            nodes: nodes_at(&|k, _, _| circle[k]),
            edges,
        });
    }
    let columns = top.len();
    top.extend(bottom);
    (top, columns)
}

fn write(path: &Path, text: &str) -> Result<PathBuf> {
    crate::record::atomic_write(path, text.as_bytes())?;
    Ok(path.to_path_buf())
}

/// Collects every sweep of `exp` (writing each one's `sweep.csv`, `sweep_groups.csv` and
/// `sweep.json`), keyed by env.
fn collect_all(out: &Path, exp: Experiment, budget: Budget) -> Result<Vec<(Sweep, Collection)>> {
    let mut all = Vec::new();
    for s in sweeps(out, exp, budget)? {
        let c = crate::sweep::collect(&s)?;
        std::fs::create_dir_all(&s.out).map_err(io_err(&s.out))?;
        c.write(&s.out)?;
        all.push((s, c));
    }
    Ok(all)
}

fn by_env(all: &[(Sweep, Collection)]) -> BTreeMap<String, Collection> {
    all.iter()
        .map(|(s, c)| (s.runs[0].env.clone(), c.clone()))
        .collect()
}

/// Writes experiment `exp`'s report into `out/<exp>/` from whatever has finished, and
/// returns the files written.
pub fn report(out: &Path, exp: Experiment, budget: Budget) -> Result<Vec<PathBuf>> {
    let dir = out.join(exp.name());
    std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
    let all = collect_all(out, exp, budget)?;
    let plan = budget.plan();
    let mut files = Vec::new();
    match exp {
        Experiment::Table1 | Experiment::Table2 => {
            let t = if exp == Experiment::Table1 {
                table1(&by_env(&all))
            } else {
                table2(&by_env(&all))
            };
            files.push(write(
                &dir.join(format!("{}.md", exp.name())),
                &t.markdown(),
            )?);
            files.push(write(&dir.join(format!("{}.csv", exp.name())), &t.csv())?);
        }
        Experiment::Fig3 => {
            let runs = plot::find_runs(&[dir.join("waterworld")])?;
            let mut groups = plot::group_by_seed(runs);
            // SMAL first, then the baselines in the paper's order
            groups.sort_by_key(|g| METHODS.iter().position(|m| *m == g.algo));
            let opts = plot::CurveOptions {
                smooth: if budget == Budget::Smoke { 1 } else { 10 },
                ..Default::default()
            };
            let metric: plot::Metric = "team_return".parse().expect("a metric name");
            let (series, mut spec) = plot::learning_curves(&groups, &metric, &opts)?;
            spec.title = "Figure 3: total agent rewards on Waterworld".into();
            for ext in ["png", "svg"] {
                files.push(plot::line_plot(
                    &series,
                    &spec,
                    opts.band.legend(),
                    &dir.join(format!("fig3.{ext}")),
                )?);
            }
        }
        Experiment::Fig4 => {
            let mut random = BTreeMap::new();
            let mut csv = String::from("env,episodes,random_return\n");
            for env in ENVS {
                let r = random_return(env, &super::env_table(env, &plan), plan.random_episodes)?;
                writeln!(csv, "{env},{},{r:?}", plan.random_episodes).unwrap();
                random.insert(env.to_string(), r);
            }
            files.push(write(&dir.join("random.csv"), &csv)?);
            let bars = ratio_bars(&by_env(&all), &random);
            let mut csv = String::from(
                "env,algo,n,mean,ci95,random_return,smal_return,normalised,low,high\n",
            );
            for b in &bars {
                writeln!(
                    csv,
                    "{},{},{},{},{},{},{},{},{},{}",
                    b.env,
                    b.algo,
                    b.stats.as_ref().map_or(0, |s| s.n),
                    num(b.stats.as_ref().map(|s| s.mean)),
                    num(b.stats.as_ref().and_then(|s| s.ci95)),
                    num(b.random),
                    num(b.smal),
                    num(b.value),
                    num(b.whiskers.map(|w| w.0)),
                    num(b.whiskers.map(|w| w.1)),
                )
                .unwrap();
            }
            files.push(write(&dir.join("fig4.csv"), &csv)?);
            let categories: Vec<String> = paper::ENV_NAMES.iter().map(|s| s.to_string()).collect();
            let series: Vec<BarSeries> = METHODS
                .iter()
                .map(|algo| {
                    let mine: Vec<&RatioBar> = bars.iter().filter(|b| b.algo == *algo).collect();
                    BarSeries {
                        label: algo.to_string(),
                        values: mine.iter().map(|b| b.value.unwrap_or(f64::NAN)).collect(),
                        intervals: Some(
                            mine.iter()
                                .map(|b| {
                                    b.whiskers.unwrap_or_else(|| {
                                        let v = b.value.unwrap_or(f64::NAN);
                                        (v, v)
                                    })
                                })
                                .collect(),
                        ),
                    }
                })
                .collect();
            let mut spec = PlotSpec::new(
                "Figure 4: normalised agent score",
                "environment",
                "(R − R_random) / (R_SMAL − R_random)",
            );
            spec.reference_y = Some(1.0);
            spec.note = Some(format!(
                "Final return R (mean of the last {FINAL_EPISODES} training episodes), mean \
                 over seeds, normalised so that SMAL is 1 and the uniform random policy 0 (the \
                 paper divides by SMAL's return; this stays meaningful when returns are \
                 negative). Whiskers: 95% t-interval over seeds through the same map."
            ));
            for ext in ["png", "svg"] {
                files.push(plot::bar_plot(
                    &categories,
                    &series,
                    &spec,
                    &dir.join(format!("fig4.{ext}")),
                )?);
            }
        }
        Experiment::Fig5 => {
            let mut csv = String::from(
                "env,lambda,n,edges_mean,edges_ci95,return_mean,return_std,return_ci95\n",
            );
            for (s, c) in &all {
                let env = s.runs[0].env.clone();
                let points = lambda_points(s, c);
                for p in &points {
                    writeln!(
                        csv,
                        "{env},{:?},{},{},{},{},{},{}",
                        p.lambda,
                        p.ret.as_ref().map_or(0, |r| r.n),
                        num(p.edges.as_ref().map(|e| e.mean)),
                        num(p.edges.as_ref().and_then(|e| e.ci95)),
                        num(p.ret.as_ref().map(|e| e.mean)),
                        num(p.ret.as_ref().and_then(|e| e.std)),
                        num(p.ret.as_ref().and_then(|e| e.ci95)),
                    )
                    .unwrap();
                }
                let pts: Vec<ScatterPoint> = points
                    .iter()
                    .filter_map(|p| {
                        let (e, r) = (p.edges.as_ref()?, p.ret.as_ref()?);
                        Some(ScatterPoint {
                            x: e.mean,
                            y: r.mean,
                            x_interval: interval(e),
                            y_interval: interval(r),
                            label: Some(format!("λ={}", p.lambda)),
                        })
                    })
                    .collect();
                if pts.is_empty() {
                    continue;
                }
                let mut spec = PlotSpec::new(
                    &format!("Figure 5: communication against return on {env}"),
                    "edges (non-zero edges per step, mean of the last episodes)",
                    "final return",
                );
                spec.note = Some(format!(
                    "One point per λ ({} values), mean over seeds; error bars: 95% \
                     t-intervals over seeds. Edges and return: means over each run's last \
                     {FINAL_EPISODES} training episodes.",
                    points.len()
                ));
                let series = [ScatterSeries {
                    label: format!("SMAL on {env}"),
                    points: pts,
                    connect: false,
                }];
                for ext in ["png", "svg"] {
                    files.push(plot::scatter_plot(
                        &series,
                        &spec,
                        &dir.join(format!("fig5_{env}.{ext}")),
                    )?);
                }
            }
            files.insert(0, write(&dir.join("fig5.csv"), &csv)?);
        }
        Experiment::Fig6 => {
            let (s, _) = &all[0];
            let run_dir = s.dir(&s.runs[0]);
            let trace_path = dir.join("trace.csv");
            if s.status(&s.runs[0])? == crate::sweep::plan::Status::Done {
                let ckpt = crate::record::checkpoints(&run_dir)?.pop().map(|(_, p)| p);
                if let Some(ckpt) = ckpt {
                    let mut tr = crate::algos::registry::restore(&ckpt)?;
                    let (_, trace) = tr.eval_trace(TRACE_SEED, 0, EvalPolicy::Mean)?;
                    files.push(write(&trace_path, &trace_csv(&trace))?);
                }
            }
            if trace_path.exists() {
                let steps = read_trace(&trace_path)?;
                let (panels, columns) = trace_panels(&steps, 4);
                let mut spec =
                    PlotSpec::new("Figure 6: graph inference on Waterworld, λ = 1", "", "");
                spec.note = Some(format!(
                    "One deterministic evaluation episode (seed {TRACE_SEED}) of the λ = 1 \
                     run. Top: the agents in the unit square. Bottom: the inferred graph, edge \
                     width ∝ weight (mean of both directions); weights below \
                     {MIN_DRAWN_WEIGHT} are not drawn."
                ));
                spec.height = plot::graph::suggested_height(spec.width, panels.len(), columns);
                for ext in ["png", "svg"] {
                    files.push(plot::graph_plot(
                        &panels,
                        columns,
                        &spec,
                        &dir.join(format!("fig6.{ext}")),
                    )?);
                }
            }
        }
    }
    for (s, _) in &all {
        for f in ["sweep.csv", "sweep_groups.csv", "sweep.json"] {
            files.push(s.out.join(f));
        }
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::collect::RunResult;
    use crate::sweep::plan::Status;

    fn group(env: &str, algo: &str, axes: &[(&str, toml::Value)], returns: &[f64]) -> Group {
        Group {
            name: format!("{env}__{algo}"),
            env: env.into(),
            algo: algo.into(),
            axes: axes
                .iter()
                .map(|(k, v)| (k.to_string(), v.clone()))
                .collect(),
            runs: returns.len(),
            done: returns.len(),
            seeds: (0..returns.len() as u64).collect(),
            final_return: Stats::of(returns),
            eval_return: None,
        }
    }

    fn collection(groups: Vec<Group>) -> Collection {
        Collection {
            sweep: "synthetic".into(),
            dir: "/nowhere".into(),
            final_episodes: FINAL_EPISODES,
            axes: Vec::new(),
            runs: Vec::<RunResult>::new(),
            groups,
        }
    }

    #[test]
    fn ci_is_the_student_t_half_width() {
        // 3 seeds: mean 2, sample std 1, t(0.975, 2) = 4.303, half-width 4.303 / √3
        let s = Stats::of(&[1.0, 2.0, 3.0]).unwrap();
        let (lo, hi) = interval(&s).unwrap();
        let h = 4.303 / 3f64.sqrt();
        assert!((lo - (2.0 - h)).abs() < 1e-12 && (hi - (2.0 + h)).abs() < 1e-12);
        assert_eq!(fmt_stats(Some(&s)), format!("2.00 ± {h:.2} (n=3)"));
        assert_eq!(fmt_stats(Stats::of(&[5.0]).as_ref()), "5.00 (n=1)");
        assert_eq!(fmt_stats(None), "—");
    }

    #[test]
    fn ratio_is_one_at_smal_zero_at_random_and_undefined_when_they_meet() {
        assert_eq!(normalised(10.0, 0.0, 10.0), Some(1.0));
        assert_eq!(normalised(-3.0, -3.0, 7.0), Some(0.0));
        // negative returns: halfway between random (−100) and SMAL (−20)
        assert_eq!(normalised(-60.0, -100.0, -20.0), Some(0.5));
        // the paper's plain quotient would give 3 here; better than SMAL must stay above 1
        assert!(normalised(-10.0, -100.0, -20.0).unwrap() > 1.0);
        assert_eq!(normalised(1.0, 5.0, 5.0), None);
        assert_eq!(normalised(1.0, 1000.0, 1005.0), None);
        assert_eq!(normalised(1.0, 0.0, 0.005), None);
        assert_eq!(normalised(1.0, 0.0, 0.5), Some(2.0));
    }

    #[test]
    fn table1_puts_each_group_in_its_paper_cell() {
        let b = toml::Value::Boolean;
        let mut cs = BTreeMap::new();
        cs.insert(
            "waterworld".to_string(),
            collection(vec![
                group(
                    "waterworld",
                    "smal",
                    &[
                        ("smal.share_messages", b(true)),
                        ("smal.share_rewards", b(false)),
                    ],
                    &[1.0, 3.0],
                ),
                group(
                    "waterworld",
                    "smal",
                    &[
                        ("smal.share_messages", b(true)),
                        ("smal.share_rewards", b(true)),
                    ],
                    &[10.0, 20.0, 30.0],
                ),
            ]),
        );
        let t = table1(&cs);
        assert_eq!(t.rows.len(), 4);
        // row 2 is (✓, ×), row 4 (✓, ✓); other envs have no runs
        assert_eq!(t.rows[1].1[0].as_ref().unwrap().mean, 2.0);
        assert_eq!(t.rows[3].1[0].as_ref().unwrap().n, 3);
        assert!(t.rows[0].1[0].is_none() && t.rows[3].1[1].is_none());
        assert_eq!(t.rows[3].2, [812.45, 70.68, 126.11]);
        let md = t.markdown();
        assert!(
            md.contains("| ✓ | ✓ | 20.00 ± 24.84 (n=3) | 812.45 |"),
            "{md}"
        );
        let csv = t.csv();
        assert_eq!(csv.lines().count(), 1 + 4 * 3);
        assert!(csv.contains("✓,×,waterworld,2,2.0,"));
    }

    #[test]
    fn ratio_bars_normalise_with_whiskers() {
        let mut cs = BTreeMap::new();
        cs.insert(
            "waterworld".to_string(),
            collection(vec![
                group("waterworld", "smal", &[], &[9.0, 11.0]),
                group("waterworld", "maddpg", &[], &[4.0, 6.0]),
            ]),
        );
        let random: BTreeMap<String, f64> = [("waterworld".to_string(), 0.0)].into();
        let bars = ratio_bars(&cs, &random);
        assert_eq!(bars.len(), ENVS.len() * METHODS.len());
        let smal = &bars[0];
        assert_eq!(smal.value, Some(1.0));
        let m = &bars[1];
        assert_eq!(m.value, Some(0.5));
        // maddpg: 5 ± 12.706·√2/√2 = 5 ± 12.706, over SMAL's 10
        let (lo, hi) = m.whiskers.unwrap();
        assert!(
            (lo - (5.0 - 12.706) / 10.0).abs() < 1e-9 && (hi - (5.0 + 12.706) / 10.0).abs() < 1e-9
        );
        // an env without random return or runs has no bar
        assert!(bars[5].value.is_none());
    }

    #[test]
    fn trace_round_trips_and_makes_two_rows_of_panels() {
        use crate::algos::core::TraceStep;
        let trace: Vec<TraceStep> = (0..8)
            .map(|t| TraceStep {
                t,
                agents: vec![0, 1, 2],
                positions: vec![[0.1, 0.2], [0.5, 0.5], [0.9, 0.8]],
                weights: vec![1.0, 0.5, 0.0, 0.5, 1.0, 0.002, 0.0, 0.004, 1.0],
                messages: Vec::new(),
                received: Vec::new(),
                message_dim: 0,
            })
            .collect();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("trace.csv");
        std::fs::write(&p, trace_csv(&trace)).unwrap();
        let steps = read_trace(&p).unwrap();
        assert_eq!(steps.len(), 8);
        assert_eq!(steps[3].1[1].3, vec![Some(0.5), Some(1.0), Some(0.002)]);
        let (panels, columns) = trace_panels(&steps, 4);
        assert_eq!((panels.len(), columns), (8, 4));
        // one edge drawn: 0-1 (0.5); 1-2 averages 0.003, below the threshold
        assert_eq!(panels[4].edges.len(), 1);
        assert_eq!(panels[4].edges[0].weight, 0.5);
        assert_eq!(panels[0].nodes[2].x, 0.9);
        let _ = Status::Done;
    }
}

//! Learning curves of run groups: one metric column of each run (from `episodes.csv` or
//! `updates.csv`) against env steps, smoothed per run by a trailing mean, resampled onto one
//! step grid per group by linear interpolation, then the mean over seeds with a min–max or
//! ±1 std band. The result is a [`Series`] per group and the [`PlotSpec`] that labels it.

use super::line::Series;
use super::runs::{Run, RunGroup};
use super::style::PlotSpec;
use super::table::Table;
use super::{PlotError, Result};

/// The band drawn around a group's mean.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Band {
    /// from the smallest to the largest value over seeds
    MinMax,
    /// mean ± 1 standard deviation over seeds (population, divided by n)
    Std,
    /// no band
    None,
}

impl Band {
    /// The legend text that says what the band is.
    pub fn legend(self) -> Option<&'static str> {
        match self {
            Band::MinMax => Some("shaded: min–max over seeds"),
            Band::Std => Some("shaded: mean ± 1 std over seeds"),
            Band::None => None,
        }
    }
}

impl std::str::FromStr for Band {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s.trim().to_ascii_lowercase().as_str() {
            "minmax" | "min-max" | "range" => Ok(Band::MinMax),
            "std" => Ok(Band::Std),
            "none" => Ok(Band::None),
            other => Err(format!(
                "unknown band {other:?}: expected minmax, std or none"
            )),
        }
    }
}

/// Which file of a run a metric is read from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// `episodes.csv` if its header has the column, else `updates.csv`
    Auto,
    /// `episodes.csv` only
    Episodes,
    /// `updates.csv` only
    Updates,
}

/// A metric to plot: a column name, optionally pinned to one file with an `episodes:` or
/// `updates:` prefix (`updates:edges`; both files have an `edges` column).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Metric {
    /// the column name (`team_return`, `reward/food`, `entropy`, …)
    pub column: String,
    /// where to look for it
    pub source: Source,
}

impl std::str::FromStr for Metric {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let s = s.trim();
        let (source, column) = if let Some(c) = s.strip_prefix("episodes:") {
            (Source::Episodes, c)
        } else if let Some(c) = s.strip_prefix("updates:") {
            (Source::Updates, c)
        } else {
            (Source::Auto, s)
        };
        if column.is_empty() {
            return Err(format!("empty metric name in {s:?}"));
        }
        Ok(Self {
            column: column.into(),
            source,
        })
    }
}

impl std::fmt::Display for Metric {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.source {
            Source::Auto => write!(f, "{}", self.column),
            Source::Episodes => write!(f, "episodes:{}", self.column),
            Source::Updates => write!(f, "updates:{}", self.column),
        }
    }
}

impl Metric {
    /// A file stem for the metric's image: every character other than a letter, a digit,
    /// `-` or `_` becomes `_` (`reward/food` → `reward_food`).
    pub fn file_stem(&self) -> String {
        self.to_string()
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                    c
                } else {
                    '_'
                }
            })
            .collect()
    }
}

/// How curves are computed.
#[derive(Clone, Debug, PartialEq)]
pub struct CurveOptions {
    /// the x column, in the same file as the metric (default `step`: env steps)
    pub x: String,
    /// trailing-mean window in rows (episodes or updates) applied to each run before
    /// resampling; 0 or 1: none (default 1)
    pub smooth: usize,
    /// the band around the mean (default min–max)
    pub band: Band,
    /// grid points when a group's runs were logged at different x values (default 200)
    pub points: usize,
}

impl Default for CurveOptions {
    fn default() -> Self {
        Self {
            x: "step".into(),
            smooth: 1,
            band: Band::MinMax,
            points: 200,
        }
    }
}

/// One run's metric: finite `(x, y)` rows sorted by x, then smoothed; each of shape (rows,).
pub fn run_curve(run: &Run, metric: &Metric, opts: &CurveOptions) -> Result<(Vec<f64>, Vec<f64>)> {
    let table = metric_table(run, metric)?;
    let xs = table.column(&opts.x)?;
    let ys = table.column(&metric.column)?;
    let mut rows: Vec<(f64, f64)> = xs
        .iter()
        .zip(ys)
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .map(|(&x, &y)| (x, y))
        .collect();
    if rows.is_empty() {
        return Err(PlotError::NoData {
            path: table.path.clone(),
            column: metric.column.clone(),
        });
    }
    rows.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (x, y): (Vec<f64>, Vec<f64>) = rows.into_iter().unzip();
    Ok((x, smooth(&y, opts.smooth)))
}

/// The table of `run` that holds `metric` (an error names the files looked in).
fn metric_table(run: &Run, metric: &Metric) -> Result<Table> {
    let (ep, up) = (run.episodes(), run.updates());
    match metric.source {
        Source::Episodes => Table::read(&ep),
        Source::Updates => Table::read(&up),
        Source::Auto => {
            let episodes = Table::read(&ep)?;
            if episodes.has(&metric.column) {
                return Ok(episodes);
            }
            let mut available = episodes.columns.clone();
            let mut paths = vec![ep];
            if up.is_file() {
                let updates = Table::read(&up)?;
                if updates.has(&metric.column) {
                    return Ok(updates);
                }
                available.extend(updates.columns.iter().filter(|c| !episodes.has(c)).cloned());
                paths.push(up);
            }
            Err(PlotError::MissingColumn {
                column: metric.column.clone(),
                paths,
                available,
            })
        }
    }
}

/// Trailing mean over `window` values (fewer at the start), shape of `values`; a window of 0
/// or 1 returns `values` unchanged.
pub fn smooth(values: &[f64], window: usize) -> Vec<f64> {
    if window <= 1 {
        return values.to_vec();
    }
    let mut out = Vec::with_capacity(values.len());
    let mut sum = 0.0;
    for (i, &v) in values.iter().enumerate() {
        sum += v;
        if i >= window {
            sum -= values[i - window];
        }
        out.push(sum / (i + 1).min(window) as f64);
    }
    out
}

/// Linear interpolation of the points `(x, y)` (x sorted ascending) at each grid value, shape
/// of `grid`; NaN outside `x[0]..=x[last]`. Repeated x values take the last of their y.
pub fn resample(x: &[f64], y: &[f64], grid: &[f64]) -> Vec<f64> {
    grid.iter()
        .map(|&g| {
            if x.is_empty() || g < x[0] || g > x[x.len() - 1] {
                return f64::NAN;
            }
            // first index with x > g
            let j = x.partition_point(|&v| v <= g);
            if j == 0 {
                return y[0];
            }
            let i = j - 1;
            if x[i] == g || j == x.len() {
                return y[i];
            }
            let t = (g - x[i]) / (x[j] - x[i]);
            y[i] + t * (y[j] - y[i])
        })
        .collect()
}

/// The grid a group's runs are resampled onto: where every run has data (from the largest
/// first x to the smallest last x); the runs' own x values if they are the same there, else
/// `points` evenly spaced values.
pub fn common_grid(curves: &[(Vec<f64>, Vec<f64>)], points: usize) -> Vec<f64> {
    let lo = curves
        .iter()
        .map(|(x, _)| x[0])
        .fold(f64::NEG_INFINITY, f64::max);
    let hi = curves
        .iter()
        .map(|(x, _)| x[x.len() - 1])
        .fold(f64::INFINITY, f64::min);
    if hi < lo {
        return Vec::new();
    }
    let inside = |x: &[f64]| -> Vec<f64> {
        x.iter()
            .copied()
            .filter(|v| (lo..=hi).contains(v))
            .collect()
    };
    let first = inside(&curves[0].0);
    if curves.iter().all(|(x, _)| inside(x) == first) {
        return first;
    }
    let n = points.max(2);
    (0..n)
        .map(|k| lo + (hi - lo) * k as f64 / (n - 1) as f64)
        .collect()
}

/// A group's curve: the mean over its runs at each grid x and the band, labelled with the
/// group's label.
pub fn group_series(group: &RunGroup, metric: &Metric, opts: &CurveOptions) -> Result<Series> {
    let curves = group
        .runs
        .iter()
        .map(|r| run_curve(r, metric, opts))
        .collect::<Result<Vec<_>>>()?;
    let grid = common_grid(&curves, opts.points);
    if grid.is_empty() {
        return Err(PlotError::Input {
            message: format!(
                "{}: the runs' {} ranges do not overlap ({})",
                group.label,
                opts.x,
                group
                    .runs
                    .iter()
                    .map(|r| r.dir.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        });
    }
    let values: Vec<Vec<f64>> = curves.iter().map(|(x, y)| resample(x, y, &grid)).collect();
    let n = values.len() as f64;
    let mut mean = Vec::with_capacity(grid.len());
    let (mut lo, mut hi) = (
        Vec::with_capacity(grid.len()),
        Vec::with_capacity(grid.len()),
    );
    for i in 0..grid.len() {
        let col: Vec<f64> = values.iter().map(|v| v[i]).collect();
        let m = col.iter().sum::<f64>() / n;
        mean.push(m);
        match opts.band {
            Band::MinMax => {
                lo.push(col.iter().copied().fold(f64::INFINITY, f64::min));
                hi.push(col.iter().copied().fold(f64::NEG_INFINITY, f64::max));
            }
            Band::Std | Band::None => {
                let sd = (col.iter().map(|v| (v - m).powi(2)).sum::<f64>() / n).sqrt();
                lo.push(m - sd);
                hi.push(m + sd);
            }
        }
    }
    let band = (opts.band != Band::None && group.runs.len() > 1).then_some((lo, hi));
    Ok(Series {
        label: group.label.clone(),
        x: grid,
        y: mean,
        band,
    })
}

/// The title and the y axis description (with its unit) of a metric column.
pub fn describe(column: &str) -> (String, String) {
    let (title, axis) = match column {
        "team_return" => (
            "Team return".into(),
            "team return (reward per episode)".into(),
        ),
        "agent_return" => (
            "Return per agent".into(),
            "agent return (reward per episode)".into(),
        ),
        "length" => ("Episode length".into(), "episode length (env steps)".into()),
        "edges" => (
            "Graph edges".into(),
            "edges (number of non-zero edges)".into(),
        ),
        "entropy" => ("Policy entropy".into(), "entropy (nats)".into()),
        "sps" => ("Training speed".into(), "env steps per second".into()),
        c if c.starts_with("reward/") => {
            let term = &c["reward/".len()..];
            (
                format!("Reward term {term}"),
                format!("{term} reward (sum per episode)"),
            )
        }
        c if c.starts_with("task/") => (
            format!("Task metric {}", &c["task/".len()..]),
            format!("{c} (per episode)"),
        ),
        c if c.ends_with("_loss") => (format!("Loss {c}"), format!("{c} (loss value)")),
        c => (c.to_string(), c.to_string()),
    };
    (title, axis)
}

/// The x axis description of an x column.
pub fn x_description(column: &str) -> String {
    match column {
        "step" => "env steps".into(),
        "episode" => "episodes".into(),
        "update" => "updates".into(),
        c => c.into(),
    }
}

/// The curves of `metric` for `groups` and the spec that labels them: title (with the env if
/// all groups share one), axes with units, a note saying what the line, the band and the
/// smoothing are.
pub fn learning_curves(
    groups: &[RunGroup],
    metric: &Metric,
    opts: &CurveOptions,
) -> Result<(Vec<Series>, PlotSpec)> {
    let series = groups
        .iter()
        .map(|g| group_series(g, metric, opts))
        .collect::<Result<Vec<_>>>()?;
    let (mut title, y_label) = describe(&metric.column);
    if let Some(first) = groups.first() {
        if groups.iter().all(|g| g.env == first.env) {
            title = format!("{title} on {}", first.env);
        }
    }
    let mut note = "Line: mean over the seeds of a group (runs equal but for the seed)".to_string();
    if let Some(b) = opts.band.legend() {
        note.push_str(&format!("; {b}"));
    }
    note.push_str(". Each run ");
    if opts.smooth > 1 {
        note.push_str(&format!(
            "smoothed by a trailing mean over {} rows of its CSV file, then ",
            opts.smooth
        ));
    }
    note.push_str(&format!(
        "interpolated linearly onto a grid of {} common to the group.",
        x_description(&opts.x)
    ));
    let mut spec = PlotSpec::new(&title, &x_description(&opts.x), &y_label);
    spec.note = Some(note);
    Ok((series, spec))
}

//! `smal plot`: learning curves from run directories' metrics files alone. Runs that differ
//! only by seed form one curve (mean over seeds, with a min–max or ±1 std band); one image per
//! metric and format in `--out`.

use super::outln;
use crate::plot::{self, Band, CurveOptions, Format, Metric};
use anyhow::Context;
use std::path::PathBuf;

/// Arguments of `smal plot`.
#[derive(Debug, clap::Args)]
pub struct PlotArgs {
    /// run directories, or folders searched recursively for run directories (a folder with
    /// episodes.csv and config.toml)
    #[arg(required = true, value_name = "RUN_OR_DIR")]
    pub paths: Vec<PathBuf>,
    /// output folder (created if missing)
    #[arg(long)]
    pub out: PathBuf,
    /// a column of episodes.csv or updates.csv (`team_return`, `reward/food`, `entropy`, …;
    /// `updates:edges` or `episodes:edges` picks the file); repeat for several images
    #[arg(long = "metric", value_name = "COL", default_value = "team_return")]
    pub metrics: Vec<Metric>,
    /// the x column, in the same file as the metric (`step`: env steps; `episode`, `update`)
    #[arg(long, default_value = "step")]
    pub x: String,
    /// trailing mean over this many rows (episodes or updates) of each run; 1: none
    #[arg(long, default_value_t = 1)]
    pub smooth: usize,
    /// the band around the mean over seeds: minmax, std (±1 population std) or none
    #[arg(long, default_value = "minmax")]
    pub band: Band,
    /// grid points when the runs of a group were logged at different steps
    #[arg(long, default_value_t = 200)]
    pub points: usize,
    /// image formats, comma-separated
    #[arg(long, value_delimiter = ',', default_value = "png,svg")]
    pub format: Vec<Format>,
    /// image width in px
    #[arg(long, default_value_t = 960)]
    pub width: u32,
    /// image height in px
    #[arg(long, default_value_t = 560)]
    pub height: u32,
}

/// Runs `smal plot`.
pub fn run(args: &PlotArgs) -> anyhow::Result<()> {
    let runs = plot::find_runs(&args.paths)?;
    let groups = plot::group_by_seed(runs);
    let n_runs: usize = groups.iter().map(|g| g.runs.len()).sum();
    let plural = |n: usize| if n == 1 { "" } else { "s" };
    outln!(
        "{n_runs} run{} in {} group{}:",
        plural(n_runs),
        groups.len(),
        plural(groups.len())
    );
    for g in &groups {
        let seeds: Vec<String> = g.seeds().iter().map(u64::to_string).collect();
        outln!("  {}: seeds {}", g.label, seeds.join(", "));
    }
    let opts = CurveOptions {
        x: args.x.clone(),
        smooth: args.smooth,
        band: args.band,
        points: args.points,
    };
    let mut metrics: Vec<&Metric> = Vec::new();
    for m in &args.metrics {
        if !metrics.contains(&m) {
            metrics.push(m);
        }
    }
    for m in metrics {
        let (series, mut spec) =
            plot::learning_curves(&groups, m, &opts).with_context(|| format!("metric {m}"))?;
        spec.width = args.width;
        spec.height = args.height;
        for f in &args.format {
            let path = args
                .out
                .join(format!("{}.{}", m.file_stem(), f.extension()));
            plot::line_plot(&series, &spec, opts.band.legend(), &path)?;
            outln!("wrote {}", path.display());
        }
    }
    Ok(())
}

//! `smal sweep FILE.toml`: the runs of a sweep file ([`crate::sweep`]) trained here a few at a
//! time, written as a Slurm job array (`--slurm`, `--submit`), listed (`--dry-run`) or
//! gathered into tables (`--collect`).

use super::outln;
use crate::sweep::{local, slurm, Sweep};
use anyhow::{bail, Context};
use std::path::PathBuf;

/// Arguments of `smal sweep`.
#[derive(Debug, clap::Args)]
pub struct SweepArgs {
    /// the sweep file: a base config, `steps`, `[axes]` (env, algo, seeds, dotted config
    /// keys) and `[slurm]`
    pub file: PathBuf,
    /// the sweep's output directory, one run directory per run (default
    /// runs/sweeps/<file stem>)
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// runs trained at once here (default: one per core; each gets cores / jobs threads)
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub jobs: Option<u64>,
    /// list the runs, where each stands and the command that trains it; change nothing
    /// (with --slurm: print the job script)
    #[arg(long)]
    pub dry_run: bool,
    /// write a Slurm job-array script, OUT/sweep.sbatch (one array task per run not done),
    /// instead of training here
    #[arg(long, conflicts_with_all = ["collect", "jobs"])]
    pub slurm: bool,
    /// submit the script with sbatch and print the job id
    #[arg(long, requires = "slurm", conflicts_with = "dry_run")]
    pub submit: bool,
    /// gather what has finished into OUT/sweep.csv, OUT/sweep_groups.csv and OUT/sweep.json
    /// and print a summary
    #[arg(long, conflicts_with_all = ["jobs", "dry_run"])]
    pub collect: bool,
    /// seconds between two progress lines
    #[arg(long, default_value_t = 10.0)]
    pub progress_every: f64,
}

/// A command line as a shell reads it.
fn shell_line(program: &str, args: &[String]) -> String {
    std::iter::once(program.to_string())
        .chain(args.iter().map(|a| slurm::sh_quote(a)))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Runs `smal sweep`.
pub fn run(args: &SweepArgs) -> anyhow::Result<()> {
    let sweep = Sweep::load(&args.file, args.out.as_deref())?;
    let program = std::env::current_exe().context("the path of this smal binary")?;
    if args.dry_run && !args.slurm {
        return dry_run(&sweep);
    }
    if args.collect {
        let c = crate::sweep::collect(&sweep)?;
        c.write(&sweep.out)?;
        outln!("{}", c.summary().trim_end());
        outln!(
            "wrote {}, {} and {}",
            sweep.out.join("sweep.csv").display(),
            sweep.out.join("sweep_groups.csv").display(),
            sweep.out.join("sweep.json").display()
        );
        return Ok(());
    }
    if args.slurm {
        if args.dry_run {
            let out = std::path::absolute(&sweep.out)?;
            let all: Vec<usize> = (0..sweep.runs.len()).collect();
            outln!("{}", slurm::script(&sweep, &program, &out, &all).trim_end());
            return Ok(());
        }
        let (script, pending) = slurm::write(&sweep, &program)?;
        outln!(
            "wrote {} ({} runs, {} in its array)",
            script.display(),
            sweep.runs.len(),
            pending
        );
        if !args.submit {
            outln!("submit it with: sbatch {}", script.display());
            return Ok(());
        }
        if pending == 0 {
            outln!("every run is done: nothing to submit");
            return Ok(());
        }
        let id = slurm::submit(&script)?;
        let jobs = sweep.out.join("slurm").join("jobs.txt");
        let mut text = std::fs::read_to_string(&jobs).unwrap_or_default();
        text.push_str(&format!("{id}\n"));
        crate::record::atomic_write(&jobs, text.as_bytes())?;
        outln!("submitted job {id}");
        return Ok(());
    }
    let mut opts = local::LocalOptions::for_cores(args.jobs.map(|j| j as usize));
    opts.progress_every = args.progress_every;
    let report = local::run(&sweep, &program, &opts, &mut |line| eprintln!("{line}"))?;
    let c = crate::sweep::collect(&sweep)?;
    c.write(&sweep.out)?;
    outln!("{}", c.summary().trim_end());
    outln!(
        "{} runs trained, {} done before; results in {}",
        report.finished,
        report.skipped,
        sweep.out.join("sweep.csv").display()
    );
    if !report.failed.is_empty() {
        bail!(
            "{} runs failed: {} (run the sweep again to retry them)",
            report.failed.len(),
            report
                .failed
                .iter()
                .map(|(n, _)| n.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    Ok(())
}

/// `--dry-run`: the runs, where each stands, and the command of the first.
fn dry_run(sweep: &Sweep) -> anyhow::Result<()> {
    outln!(
        "sweep {}: {} runs of {} env steps in {}",
        sweep.file.name,
        sweep.runs.len(),
        sweep.file.steps,
        sweep.out.display()
    );
    for run in &sweep.runs {
        outln!("{:<8} {}", sweep.status(run)?.as_str(), run.name);
    }
    if let Some(run) = sweep.runs.first() {
        let dir = sweep.dir(run);
        outln!(
            "each run is one command (it starts, resumes or skips the run), the first:\n  {}",
            shell_line("smal", &Sweep::train_args(run, &dir))
        );
        outln!(
            "with {}:\n{}",
            dir.join("train.toml").display(),
            run.config_toml.trim_end()
        );
    }
    Ok(())
}

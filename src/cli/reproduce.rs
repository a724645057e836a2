//! `smal reproduce EXP --budget B`: the paper's experiments (Tables 1-2, Figures 3-6) as
//! bundled sweeps ([`crate::reproduce`]), trained here (finished runs skipped, interrupted ones
//! resumed), then their reports, and `OUT/README.md` saying what ran where.

use super::outln;
use crate::reproduce::{report, reuse_finished, sweeps, Budget, Experiment};
use crate::sweep::local;
use anyhow::{bail, Context};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Which experiments.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Which {
    /// Table 1: shared messages × shared rewards
    Table1,
    /// Table 2: learned against mean graph
    Table2,
    /// Figure 3: learning curves on Waterworld
    Fig3,
    /// Figure 4: normalised scores per env
    Fig4,
    /// Figure 5: edges against return over λ
    Fig5,
    /// Figure 6: positions and inferred graph in one episode
    Fig6,
    /// every experiment above
    All,
}

/// Arguments of `smal reproduce`.
#[derive(Debug, clap::Args)]
pub struct ReproduceArgs {
    /// the experiment
    #[arg(value_enum)]
    pub experiment: Which,
    /// smoke: minutes, checks the machinery; quick: `all` in under 2 h on 2 cores; paper: the
    /// paper's A.2 settings and ten seeds (docs/reproduce.md has the costs)
    #[arg(long, value_enum)]
    pub budget: Budget,
    /// output directory (default runs/reproduce/<budget>)
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// runs trained at once (default: one per core; each gets cores / jobs threads)
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub jobs: Option<u64>,
    /// rebuild the reports from what has finished; train nothing
    #[arg(long)]
    pub report_only: bool,
}

/// Runs `smal reproduce`.
pub fn run(args: &ReproduceArgs) -> anyhow::Result<()> {
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("runs/reproduce").join(args.budget.name()));
    let exps: Vec<Experiment> = match args.experiment {
        Which::Table1 => vec![Experiment::Table1],
        Which::Table2 => vec![Experiment::Table2],
        Which::Fig3 => vec![Experiment::Fig3],
        Which::Fig4 => vec![Experiment::Fig4],
        Which::Fig5 => vec![Experiment::Fig5],
        Which::Fig6 => vec![Experiment::Fig6],
        Which::All => Experiment::ALL.to_vec(),
    };
    let program = std::env::current_exe().context("the path of this smal binary")?;
    let mut opts = local::LocalOptions::for_cores(args.jobs.map(|j| j as usize));
    opts.progress_every = 30.0;
    // every sweep of this budget, planned once: a run another experiment already trained is
    // reused (`--report-only` trains nothing and plans nothing)
    let mut all: Vec<(Experiment, crate::sweep::Sweep)> = Vec::new();
    if !args.report_only {
        for e in Experiment::ALL {
            all.extend(sweeps(&out, e, args.budget)?.into_iter().map(|s| (e, s)));
        }
    }
    let clock = Instant::now();
    let mut failed = Vec::new();
    let mut files = Vec::new();
    for exp in exps {
        let started = Instant::now();
        for (_, s) in all.iter().filter(|(e, _)| *e == exp) {
            for (name, from) in reuse_finished(s, all.iter().map(|(_, o)| o))? {
                eprintln!("{name}: the same run as {} (copied)", from.display());
            }
            let r = local::run(s, &program, &opts, &mut |line| eprintln!("{line}"))?;
            failed.extend(r.failed.into_iter().map(|(n, _)| n));
        }
        let written = report::report(&out, exp, args.budget)
            .with_context(|| format!("the report of {}", exp.name()))?;
        outln!(
            "{}: {} files in {} ({:.1} s)",
            exp.name(),
            written.len(),
            out.join(exp.name()).display(),
            started.elapsed().as_secs_f64()
        );
        files.extend(written);
    }
    let readme = out.join("README.md");
    crate::record::atomic_write(&readme, readme_text(&out, &files).as_bytes())?;
    outln!(
        "wrote {} ({:.1} s in all)",
        readme.display(),
        clock.elapsed().as_secs_f64()
    );
    if !failed.is_empty() {
        bail!(
            "{} runs failed: {} (run the command again to retry them)",
            failed.len(),
            failed.join(", ")
        );
    }
    Ok(())
}

/// Days since 1970-01-01 → (year, month, day), proleptic Gregorian (Howard Hinnant's
/// `civil_from_days`).
pub fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (yoe + era * 400 + i64::from(m <= 2), m, d)
}

fn now_utc() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs() as i64);
    let (y, m, d) = civil_from_days(secs.div_euclid(86_400));
    let s = secs.rem_euclid(86_400);
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02}:{:02} UTC",
        s / 3600,
        s / 60 % 60,
        s % 60
    )
}

fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

fn git_commit() -> String {
    std::process::Command::new("git")
        .args(["rev-parse", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".into())
}

/// `OUT/README.md`: the command, date, machine, commit and the report files.
fn readme_text(out: &Path, files: &[PathBuf]) -> String {
    let command: Vec<String> = std::env::args()
        .map(|a| crate::sweep::slurm::sh_quote(&a))
        .collect();
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .unwrap_or_else(|_| "unknown".into());
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut s = format!(
        "# smal reproduce\n\n\
         - command: `{}`\n- date: {}\n- machine: {host}, {}, {cores} cores\n- git commit: {}\n\n\
         Each experiment's folder holds its sweeps (`<env>/`, one run directory per run, with \
         `sweep.csv`, `sweep_groups.csv` and `sweep.json`) and its report files. Rerunning the \
         command skips finished runs; `--report-only` rebuilds the reports. See \
         docs/reproduce.md.\n\n## Files\n\n",
        command.join(" "),
        now_utc(),
        cpu_model(),
        git_commit()
    );
    for f in files {
        let rel = f.strip_prefix(out).unwrap_or(f);
        s.push_str(&format!("- `{}`\n", rel.display()));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::civil_from_days;

    #[test]
    fn civil_dates() {
        assert_eq!(civil_from_days(0), (1970, 1, 1));
        assert_eq!(civil_from_days(19_723), (2024, 1, 1));
        assert_eq!(civil_from_days(19_782), (2024, 2, 29));
    }
}

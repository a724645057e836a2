//! Runs a sweep on this machine: every run that is not done as a child process of the `smal`
//! binary (`smal train --run-dir …`, [`Sweep::train_args`]), at most `jobs` at once, each with
//! a rayon pool of `threads` threads (`RAYON_NUM_THREADS`) and its output appended to its
//! `train.log`.
//!
//! Finished runs are skipped, interrupted ones resume from their last checkpoint (the child
//! decides, from the run directory), and a run another process is training (its lock is held:
//! a child left running by a killed sweep, say) is waited for rather than started twice.
//! Progress over the whole sweep is reported as lines: runs done, running and left, env steps
//! done of the total.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use super::plan::{Run, Status, Sweep};
use super::{io_err, Result, SweepError};
use crate::record::run_state;

/// How a sweep runs here.
#[derive(Clone, Debug)]
pub struct LocalOptions {
    /// runs trained at once (≥ 1)
    pub jobs: usize,
    /// rayon threads of each run (`RAYON_NUM_THREADS`, ≥ 1); results do not depend on it
    pub threads: usize,
    /// seconds between two progress lines (a line is also printed whenever a run starts or
    /// ends)
    pub progress_every: f64,
}

impl LocalOptions {
    /// `jobs` runs at once (default: one per core) sharing the cores: each gets
    /// `max(1, cores / jobs)` threads.
    pub fn for_cores(jobs: Option<usize>) -> Self {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let jobs = jobs.unwrap_or(cores).max(1);
        LocalOptions {
            jobs,
            threads: (cores / jobs).max(1),
            progress_every: 10.0,
        }
    }
}

/// What a local sweep did.
#[derive(Clone, Debug, Default)]
pub struct LocalReport {
    /// runs that were done before it started
    pub skipped: usize,
    /// runs it trained to the end
    pub finished: usize,
    /// runs whose `smal train` failed: (name, what happened)
    pub failed: Vec<(String, String)>,
}

struct Job<'s> {
    run: &'s Run,
    child: Child,
    started: Instant,
}

/// The last `n` lines of a run's `train.log`, for a failure message.
fn log_tail(path: &Path, n: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

/// Trains every run of `sweep` that is not done with the binary `program` (the `smal`
/// executable), sending progress lines to `say`. Run directories are made first
/// ([`Sweep::prepare`]). A failed run does not stop the others; the report lists it.
pub fn run(
    sweep: &Sweep,
    program: &Path,
    opts: &LocalOptions,
    say: &mut dyn FnMut(&str),
) -> Result<LocalReport> {
    sweep.prepare()?;
    let mut report = LocalReport::default();
    let mut queue: Vec<&Run> = Vec::new();
    for run in &sweep.runs {
        match sweep.status(run)? {
            Status::Done => report.skipped += 1,
            _ => queue.push(run),
        }
    }
    // the queue is taken from the back: keep the sweep's order
    queue.reverse();
    let total: u64 = sweep.runs.iter().map(|r| r.steps).sum();
    let at_start: u64 = sweep.runs.iter().map(|r| sweep.steps_done(r)).sum();
    let clock = Instant::now();
    let mut last_line: Option<Instant> = None;
    let mut jobs: Vec<Job> = Vec::new();
    // runs another process is training: looked at again later
    let mut elsewhere: Vec<&Run> = Vec::new();
    say(&format!(
        "sweep {}: {} runs ({} done already), {} at once, {} threads each, in {}",
        sweep.file.name,
        sweep.runs.len(),
        report.skipped,
        opts.jobs,
        opts.threads,
        sweep.out.display()
    ));
    loop {
        // --- reap finished children ---
        let mut changed = false;
        let mut k = 0;
        while k < jobs.len() {
            let status = jobs[k].child.try_wait().map_err(|e| SweepError::Process {
                program: program.display().to_string(),
                message: e.to_string(),
            })?;
            let Some(status) = status else {
                k += 1;
                continue;
            };
            let job = jobs.swap_remove(k);
            let dir = sweep.dir(job.run);
            let secs = job.started.elapsed().as_secs_f64();
            if status.success() && run_state::read_done(&dir)?.is_some() {
                report.finished += 1;
                say(&format!("finished {} in {secs:.1} s", job.run.name));
            } else {
                let log = dir.join("train.log");
                let why = format!(
                    "smal train exited with {status}; the end of {}:\n{}",
                    log.display(),
                    log_tail(&log, 5)
                );
                say(&format!("FAILED {}: {why}", job.run.name));
                report.failed.push((job.run.name.clone(), why));
            }
            changed = true;
        }
        // --- runs trained elsewhere that have stopped go back to the queue ---
        let mut k = 0;
        while k < elsewhere.len() {
            match sweep.status(elsewhere[k])? {
                Status::Running => k += 1,
                Status::Done => {
                    say(&format!(
                        "{} was finished by another process",
                        elsewhere[k].name
                    ));
                    report.skipped += 1;
                    elsewhere.swap_remove(k);
                    changed = true;
                }
                _ => queue.push(elsewhere.swap_remove(k)),
            }
        }
        // --- start runs while there is room ---
        while jobs.len() < opts.jobs {
            let Some(run) = queue.pop() else { break };
            let dir = sweep.dir(run);
            match sweep.status(run)? {
                Status::Done => {
                    report.skipped += 1;
                    continue;
                }
                Status::Running => {
                    say(&format!(
                        "{} is being trained by another process; waiting for it",
                        run.name
                    ));
                    elsewhere.push(run);
                    continue;
                }
                Status::Partial => say(&format!("resuming {}", run.name)),
                Status::Pending => say(&format!("starting {}", run.name)),
            }
            let log_path = dir.join("train.log");
            let log = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(&log_path)
                .map_err(io_err(&log_path))?;
            let err = log.try_clone().map_err(io_err(&log_path))?;
            let child = Command::new(program)
                .args(Sweep::train_args(run, &dir))
                .env("RAYON_NUM_THREADS", opts.threads.to_string())
                .stdin(Stdio::null())
                .stdout(log)
                .stderr(err)
                .spawn()
                .map_err(|e| SweepError::Process {
                    program: program.display().to_string(),
                    message: format!("cannot start: {e}"),
                })?;
            jobs.push(Job {
                run,
                child,
                started: Instant::now(),
            });
            changed = true;
        }
        let finished = jobs.is_empty() && queue.is_empty() && elsewhere.is_empty();
        // --- progress ---
        let due = last_line.is_none_or(|t| t.elapsed().as_secs_f64() >= opts.progress_every);
        if changed || due || finished {
            let done: u64 = sweep.runs.iter().map(|r| sweep.steps_done(r)).sum();
            let n_done = report.skipped + report.finished;
            let left = sweep
                .runs
                .len()
                .saturating_sub(n_done + jobs.len() + report.failed.len());
            let secs = clock.elapsed().as_secs_f64();
            let rate = (done.saturating_sub(at_start)) as f64 / secs.max(1e-9);
            let eta = if rate > 0.0 && done < total {
                format!(", about {:.0} s left", (total - done) as f64 / rate)
            } else {
                String::new()
            };
            say(&format!(
                "[{:.0} s] runs: {n_done} done, {} running, {left} left{} | env steps {done}/{total} \
                 ({:.1}%){eta}",
                secs,
                jobs.len(),
                if report.failed.is_empty() {
                    String::new()
                } else {
                    format!(", {} failed", report.failed.len())
                },
                100.0 * done as f64 / total.max(1) as f64,
            ));
            last_line = Some(Instant::now());
        }
        if finished {
            return Ok(report);
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}

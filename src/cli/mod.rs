//! The `smal` command line. This is the only module that uses `anyhow`: library errors are
//! typed, and here they become one message and a non-zero exit status.

mod bench;
mod eval;
mod inspect;
mod models;
mod plot;
mod record;
mod reproduce;
mod rollout;
mod sweep;
mod train;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// smal: Structural Multi-Agent Learning on MuJoCo.
#[derive(Debug, Parser)]
#[command(name = "smal", version, about, long_about = None)]
pub struct Cli {
    /// what to do
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Show a model's bodies, joints, actuators, timestep, integrator and derived agents.
    Inspect(inspect::InspectArgs),
    /// Measure speed against a reference run in the same command.
    Bench(bench::BenchArgs),
    /// Generate robot files.
    Models(models::ModelsArgs),
    /// Drive an env with a fixed policy and record every step to CSV.
    Rollout(rollout::RolloutArgs),
    /// Train SMAL, MADDPG, C-MADDPG or IC3Net on an env (or resume a run).
    Train(train::TrainArgs),
    /// Evaluate a trained policy (SMAL, MADDPG, C-MADDPG, IC3Net, PS-TRPO): its mean, or sampled.
    Eval(eval::EvalArgs),
    /// Record a trained policy's episodes: an MCAP file for Foxglove and/or a video.
    Record(record::RecordArgs),
    /// Train the runs of a sweep file here, or as a Slurm job array; gather their results.
    Sweep(sweep::SweepArgs),
    /// Draw learning curves (PNG, SVG) from run directories, one curve per group of seeds.
    Plot(plot::PlotArgs),
    /// Run the paper's experiments (Tables 1-2, Figures 3-6) and write their reports.
    Reproduce(reproduce::ReproduceArgs),
}

/// Prints a line to stdout; a closed pipe (`smal … | head`) ends the program quietly.
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let mut out = std::io::stdout().lock();
        if let Err(e) = writeln!(out, $($arg)*) {
            if e.kind() == std::io::ErrorKind::BrokenPipe {
                std::process::exit(0);
            }
            return Err(e.into());
        }
    }};
}
pub(crate) use outln;

/// Parses the command line, runs it, and turns an error into a message and exit status 1
/// (2 for usage errors, from clap).
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", error_text(&e));
            ExitCode::FAILURE
        }
    }
}

/// An error and its causes, joined by `: ` as `{:#}` joins them, without the causes whose text
/// the line already holds: a library error that shows its source in its own message (`cannot
/// read FILE: stream did not contain valid UTF-8`) is not followed by that source again, and a
/// context that names a file is not repeated by an inner error that names it too.
pub fn error_text(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let part = cause.to_string();
        if text.contains(&part) {
            continue;
        }
        if text.is_empty() {
            text = part;
        } else if part.contains(&text) {
            // the cause says all the context said, and more
            text = part;
        } else {
            text.push_str(": ");
            text.push_str(&part);
        }
    }
    text
}

/// `n` and the noun, plural unless n = 1: `count(1, "episode")` is "1 episode".
pub(crate) fn count(n: usize, noun: &str) -> String {
    if n == 1 {
        format!("1 {noun}")
    } else {
        format!("{n} {noun}s")
    }
}

/// Runs a parsed command line on a worker of a rayon pool (as many threads as cores, or
/// `RAYON_NUM_THREADS`).
///
/// The learners' parallel sections (shards, groups) then start on the calling thread and only
/// the other halves go to the pool's other workers; called from outside a pool, each section
/// would instead be handed to a sleeping worker while the caller sleeps until it finishes,
/// two thread wake-ups per section (measured: about 3% of MADDPG's env-steps/s on 2 cores).
pub fn run(cli: Cli) -> anyhow::Result<()> {
    let pool = rayon::ThreadPoolBuilder::new()
        .thread_name(|k| format!("smal-{k}"))
        // the main thread's usual stack: model parsing and deep configs run here now
        .stack_size(8 << 20)
        .build()?;
    pool.install(|| run_command(cli))
}

fn run_command(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Inspect(a) => inspect::run(&a),
        Command::Bench(a) => bench::run(&a),
        Command::Models(a) => models::run(&a),
        Command::Rollout(a) => rollout::run(&a),
        Command::Train(a) => train::run(&a),
        Command::Eval(a) => eval::run(&a),
        Command::Record(a) => record::run(&a),
        Command::Sweep(a) => sweep::run(&a),
        Command::Plot(a) => plot::run(&a),
        Command::Reproduce(a) => reproduce::run(&a),
    }
}

#[cfg(test)]
mod tests {
    use super::error_text;
    use anyhow::Context as _;

    #[test]
    fn a_cause_already_shown_is_not_repeated() {
        let io = std::io::Error::new(std::io::ErrorKind::InvalidData, "not UTF-8");
        #[derive(Debug, thiserror::Error)]
        #[error("cannot read f.toml: {source}")]
        struct Read {
            source: std::io::Error,
        }
        let e = anyhow::Error::from(Read { source: io });
        assert_eq!(error_text(&e), "cannot read f.toml: not UTF-8");
        let e: anyhow::Result<()> = Err(anyhow::anyhow!("tensor w: expected [4, 4]"));
        let e = e.context("load x.safetensors").unwrap_err();
        assert_eq!(
            error_text(&e),
            "load x.safetensors: tensor w: expected [4, 4]"
        );
        let e: anyhow::Result<()> = Err(anyhow::anyhow!("checkpoint x.safetensors: damaged"));
        let e = e.context("x.safetensors").unwrap_err();
        assert_eq!(error_text(&e), "checkpoint x.safetensors: damaged");
    }
}

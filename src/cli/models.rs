//! `smal models`: generators of robot files.

use crate::envs::multiant::ring_ant_mjcf;
use anyhow::Context;

/// Arguments of `smal models`.
#[derive(Debug, clap::Args)]
pub struct ModelsArgs {
    /// which generator
    #[command(subcommand)]
    pub what: ModelsWhat,
}

/// The generators.
#[derive(Debug, clap::Subcommand)]
pub enum ModelsWhat {
    /// An N-leg ring ant (Gymnasium's settings, legs spaced evenly around the torso).
    Ant {
        /// number of legs (at least 3)
        #[arg(long)]
        legs: usize,
        /// output file (default: standard output)
        #[arg(short, long)]
        out: Option<std::path::PathBuf>,
    },
}

/// Runs a generator.
pub fn run(args: &ModelsArgs) -> anyhow::Result<()> {
    match &args.what {
        ModelsWhat::Ant { legs, out } => {
            anyhow::ensure!(
                *legs >= 3,
                "--legs: a ring ant needs at least 3 legs, not {legs}"
            );
            anyhow::ensure!(
                *legs <= 64,
                "--legs: at most 64 legs are supported, not {legs}"
            );
            let xml = ring_ant_mjcf(*legs);
            match out {
                Some(path) => {
                    std::fs::write(path, xml)
                        .with_context(|| format!("cannot write {}", path.display()))?;
                    eprintln!("wrote {} ({legs} legs)", path.display());
                }
                None => super::outln!("{}", xml.trim_end()),
            }
        }
    }
    Ok(())
}

//! `smal models`: generators of robot files.

use crate::envs::multiant::ring_ant_mjcf;
use crate::models::Source;
use crate::mujoco::Model;
use crate::urdf::MeshPaths;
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
    /// A URDF robot as the MJCF model smal trains (actuators, floor, start height; rules in
    /// `smal::urdf`), for a user to edit; options come from the URDF's sidecar, then the flags.
    Urdf {
        /// the URDF file
        file: std::path::PathBuf,
        /// output file (default: standard output); mesh paths are written relative to its folder
        #[arg(short, long)]
        out: Option<std::path::PathBuf>,
        /// a folder holding `package://` packages (repeatable; searched before the sidecar's
        /// `package_path` and `ROS_PACKAGE_PATH`)
        #[arg(long)]
        package_path: Vec<std::path::PathBuf>,
        /// free-floating base (true) or welded to the world (false); default: the sidecar's
        /// `floating_base`, else floating unless the file fixes its root link to `world`
        #[arg(long)]
        floating_base: Option<bool>,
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
        ModelsWhat::Urdf {
            file,
            out,
            package_path,
            floating_base,
        } => {
            let source = Source::File(file.clone());
            let sidecar = match source.sidecar()? {
                Some((path, text)) => crate::agents::Sidecar::parse(&path, &text)?,
                None => crate::agents::Sidecar::default(),
            };
            let mut opts = sidecar.urdf_options();
            let mut search = package_path.clone();
            search.append(&mut opts.package_path);
            opts.package_path = search;
            if floating_base.is_some() {
                opts.floating_base = *floating_base;
            }
            let text = std::fs::read_to_string(file)
                .with_context(|| format!("cannot read {}", file.display()))?;
            let built = crate::urdf::build(file, &text, &opts)?;
            for w in built.urdf.warnings() {
                eprintln!("smal: warning: {}: {w}", file.display());
            }
            match out {
                Some(path) => {
                    let dir = match path.parent() {
                        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
                        _ => std::path::PathBuf::from("."),
                    };
                    let xml = built.mjcf(MeshPaths::RelativeTo(&dir));
                    std::fs::write(path, &xml)
                        .with_context(|| format!("cannot write {}", path.display()))?;
                    // the file a user edits must load as it is
                    let back = Model::load(path).with_context(|| {
                        format!("{} was written but does not load", path.display())
                    })?;
                    eprintln!(
                        "wrote {} ({} bodies, {} joints, {} actuators)",
                        path.display(),
                        back.nbody(),
                        back.njnt(),
                        back.nu()
                    );
                }
                None => {
                    let dir = std::path::PathBuf::from(".");
                    super::outln!("{}", built.mjcf(MeshPaths::RelativeTo(&dir)).trim_end());
                }
            }
        }
    }
    Ok(())
}

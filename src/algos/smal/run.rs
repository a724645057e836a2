//! A SMAL training run in a run directory: `config.toml`, `episodes.csv`, `updates.csv` and
//! `ckpt_<step>.safetensors` (every `checkpoint_every` steps at an episode boundary, and at the
//! end), each checkpoint written atomically. [`train_in_dir`] starts or resumes one; the files
//! themselves are handled by the shared [`crate::algos::run`].

use std::path::Path;

use super::checkpoint;
use super::train::{RunSpec, Trainer};
use super::{AlgoError, Result};
pub use crate::algos::run::{episode_header, last_resumable, update_header, Progress, Quiet};

/// Trains in `dir`. Fresh (`resume = None`): writes `config_toml` as `config.toml` and new
/// metrics files. Resume (`Some(steps)`): restores the newest resumable checkpoint in `dir`,
/// cuts the metrics files back to its step and trains to `steps` total (or the stored budget).
pub fn train_in_dir(
    dir: &Path,
    spec: Option<(&RunSpec, &str)>,
    resume: Option<Option<u64>>,
    progress: &mut dyn Progress,
) -> Result<Trainer> {
    let mut tr = match (resume, spec) {
        (Some(steps), _) => {
            let path = last_resumable(dir)?;
            progress.line(&format!("resuming from {}", path.display()));
            let mut tr = checkpoint::restore(&path)?;
            if let Some(s) = steps {
                tr.spec.steps = s;
            }
            tr
        }
        (None, Some((spec, config_toml))) => {
            crate::algos::run::prepare_fresh(dir, config_toml)?;
            Trainer::new(spec.clone())?
        }
        (None, None) => {
            return Err(AlgoError::Config {
                key: "run".into(),
                message: "a fresh run needs its spec".into(),
            })
        }
    };
    crate::algos::run::drive(dir, &mut tr, resume.is_some(), progress)?;
    Ok(tr)
}

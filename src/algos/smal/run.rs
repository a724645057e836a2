//! A SMAL training run in a run directory: `config.toml`, `episodes.csv`, `updates.csv` and
//! `ckpt_<step>.safetensors` (every `checkpoint_every` steps at an episode boundary, and at the
//! end), each checkpoint written atomically. [`train_in_dir`] starts or resumes one; the files
//! themselves are handled by the shared [`crate::algos::run`].

use std::path::Path;

use super::checkpoint;
use super::train::{RunSpec, Trainer};
use super::Result;
pub use crate::algos::run::{episode_header, last_resumable, update_header, Progress, Quiet};

/// Trains in `dir`: [`crate::algos::run::train_in_dir`] for the SMAL trainer.
pub fn train_in_dir(
    dir: &Path,
    spec: Option<(&RunSpec, &str)>,
    resume: Option<Option<u64>>,
    progress: &mut dyn Progress,
) -> Result<Trainer> {
    crate::algos::run::train_in_dir(dir, spec, resume, progress)
}

impl crate::algos::run::Resumable for Trainer {
    type Spec = RunSpec;
    fn fresh(spec: &RunSpec) -> Result<Self> {
        Trainer::new(spec.clone())
    }
    fn restore(path: &Path) -> Result<Self> {
        checkpoint::restore(path)
    }
    fn set_budget(&mut self, steps: u64) {
        self.spec.steps = steps;
    }
}

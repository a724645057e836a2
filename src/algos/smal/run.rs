//! A SMAL training run in a run directory: `config.toml`, `episodes.csv`, `updates.csv` and
//! `ckpt_<step>.safetensors` (every `checkpoint_every` steps at an episode boundary, and at the
//! end), each checkpoint written atomically. [`train_in_dir`] starts or resumes one; the files
//! themselves are handled by the shared [`crate::algos::run`].

use super::checkpoint;
use super::train::{RunSpec, Trainer};
pub use crate::algos::run::{episode_header, last_resumable, update_header, Progress, Quiet};

crate::algos::run::resumable_trainer!(Trainer, RunSpec, checkpoint::restore);

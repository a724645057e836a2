//! The run-directory machinery shared by every algorithm: `config.toml`, `episodes.csv`,
//! `updates.csv` and `ckpt_<step>.safetensors` (atomic; only the newest resumable one is
//! kept, it carries the replay buffer), plain log lines and resume.
//!
//! An algorithm's trainer implements [`Algorithm`]; [`drive`] runs it into a directory. A
//! checkpoint's metadata (the single `"config"` key of `nn::checkpoint`) holds a top-level
//! `"resumable"` flag and, for every algorithm but SMAL, an `"algo"` name; [`algo_of`] reads it.

use std::path::{Path, PathBuf};

use super::smal::train::{EpisodeRow, Observer, UpdateRow};
use super::smal::{AlgoError, Result};
use crate::record::metrics::{fmt_f64, CsvWriter};
use crate::record::{self, RecordError};

impl From<RecordError> for AlgoError {
    fn from(e: RecordError) -> Self {
        match e {
            RecordError::Io { path, source } => AlgoError::Io { path, source },
            RecordError::Format { path, message } => AlgoError::Checkpoint { path, message },
        }
    }
}

/// A trainer that [`drive`] can run in a run directory.
pub trait Algorithm {
    /// The env's reward-term names (columns `reward/<term>` of `episodes.csv`).
    fn reward_terms(&self) -> Vec<String>;
    /// A plain log line every this many env steps.
    fn log_every(&self) -> u64;
    /// Env steps taken so far.
    fn step(&self) -> u64;
    /// Trains to the run's budget, sending rows and checkpoints to `obs` (a final checkpoint
    /// is always written).
    fn train(&mut self, obs: &mut dyn Observer) -> Result<()>;
}

/// A trainer that starts from its run spec or from a checkpoint: what [`train_in_dir`] needs.
pub trait Resumable: Algorithm + Sized {
    /// What a fresh run is built from (env, config, seed, budget).
    type Spec: Clone;
    /// A fresh trainer; a bad config or an env the algorithm cannot run is an error here,
    /// before any file is written.
    fn fresh(spec: &Self::Spec) -> Result<Self>;
    /// The trainer a checkpoint holds.
    fn restore(path: &Path) -> Result<Self>;
    /// Sets the total env-step budget (a resume may extend it).
    fn set_budget(&mut self, steps: u64);
}

/// Defines an algorithm's typed `train_in_dir` and implements [`Resumable`] for its trainer:
/// fresh from `<trainer>::new(spec.clone())`, restored by `$restore(path)`, the budget in
/// `spec.steps`. Used in each algorithm's module: `resumable_trainer!(Trainer, RunSpec,
/// checkpoint::restore);`.
macro_rules! resumable_trainer {
    ($trainer:ty, $spec:ty, $restore:path) => {
        /// Trains in `dir`: [`crate::algos::run::train_in_dir`] for this module's trainer.
        pub fn train_in_dir(
            dir: &std::path::Path,
            spec: Option<(&$spec, &str)>,
            resume: Option<Option<u64>>,
            progress: &mut dyn crate::algos::run::Progress,
        ) -> crate::algos::smal::Result<$trainer> {
            crate::algos::run::train_in_dir(dir, spec, resume, progress)
        }

        impl crate::algos::run::Resumable for $trainer {
            type Spec = $spec;
            fn fresh(spec: &$spec) -> crate::algos::smal::Result<Self> {
                <$trainer>::new(spec.clone())
            }
            fn restore(path: &std::path::Path) -> crate::algos::smal::Result<Self> {
                $restore(path)
            }
            fn set_budget(&mut self, steps: u64) {
                self.spec.steps = steps;
            }
        }
    };
}
pub(crate) use resumable_trainer;

/// Trains in `dir`. Fresh (`resume = None`): builds the trainer from `spec`, then writes its
/// `config_toml` as `config.toml` and new metrics files. Resume (`Some(steps)`): restores the
/// newest resumable checkpoint in `dir`, cuts the metrics files back to its step and trains to
/// `steps` total (or the stored budget).
pub fn train_in_dir<T: Resumable>(
    dir: &Path,
    spec: Option<(&T::Spec, &str)>,
    resume: Option<Option<u64>>,
    progress: &mut dyn Progress,
) -> Result<T> {
    let mut tr = match (resume, spec) {
        (Some(steps), _) => {
            let path = last_resumable(dir)?;
            progress.line(&format!("resuming from {}", path.display()));
            let mut tr = T::restore(&path)?;
            if let Some(s) = steps {
                tr.set_budget(s);
            }
            tr
        }
        (None, Some((spec, config_toml))) => {
            let tr = T::fresh(spec)?;
            prepare_fresh(dir, config_toml)?;
            tr
        }
        (None, None) => {
            return Err(AlgoError::Config {
                key: "run".into(),
                message: "a fresh run needs its spec".into(),
            })
        }
    };
    drive(dir, &mut tr, resume.is_some(), progress)?;
    Ok(tr)
}

/// An algorithm's checkpoint metadata `meta` as the single JSON entry of `nn::checkpoint`.
pub fn checkpoint_meta<M: serde::Serialize>(
    meta: &M,
    step: u64,
    rng: Option<crate::nn::checkpoint::RngState>,
) -> Result<crate::nn::checkpoint::CheckpointMeta> {
    Ok(crate::nn::checkpoint::CheckpointMeta {
        config: serde_json::to_value(meta).map_err(|e| AlgoError::Config {
            key: "checkpoint".into(),
            message: e.to_string(),
        })?,
        step,
        rng,
        optimizer: None,
    })
}

/// Reads an algorithm's metadata from a checkpoint; `what` names the kind in the error
/// ("a SMAL" gives "not a SMAL checkpoint: …").
pub fn read_algo_meta<M: serde::de::DeserializeOwned>(path: &Path, what: &str) -> Result<M> {
    let meta = crate::nn::checkpoint::read_meta(path)?;
    serde_json::from_value(meta.config).map_err(|e| AlgoError::Checkpoint {
        path: path.to_path_buf(),
        message: format!("not {what} checkpoint: {e}"),
    })
}

/// Mean and population standard deviation (0, 0 for an empty slice).
pub fn mean_std(x: &[f64]) -> (f64, f64) {
    let n = x.len().max(1) as f64;
    let m = x.iter().sum::<f64>() / n;
    (
        m,
        (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / n).sqrt(),
    )
}

/// Env steps per wall-clock second since the previous call (0 on the first), for the `sps`
/// column; `last` holds the previous call's time and step.
pub fn steps_per_second(last: &mut Option<(std::time::Instant, u64)>, step: u64) -> f64 {
    let now = std::time::Instant::now();
    let sps = match *last {
        Some((t, s)) => (step - s) as f64 / now.duration_since(t).as_secs_f64().max(1e-9),
        None => 0.0,
    };
    *last = Some((now, step));
    sps
}

/// Columns of `episodes.csv` for an env with these reward terms.
pub fn episode_header(terms: &[String]) -> Vec<String> {
    let mut h: Vec<String> = ["episode", "step", "length", "team_return", "agent_return"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    h.extend(terms.iter().map(|t| format!("reward/{t}")));
    h.push("edges".into());
    h
}

/// Columns of `updates.csv`; `sps` (wall-clock speed) is the only non-deterministic one.
pub fn update_header() -> Vec<String> {
    [
        "update",
        "step",
        "critic_loss",
        "actor_loss",
        "graph_loss",
        "j2",
        "entropy",
        "value",
        "edges",
        "graph_step",
        "sps",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

/// Progress shown to the user: called after every env step and for every log line.
pub trait Progress {
    /// After env step `step` of `total`; `last` is the latest finished episode.
    fn step(&mut self, step: u64, total: u64, last: Option<&EpisodeRow>, sps: f64);
    /// A plain log line (every `log_every` steps).
    fn line(&mut self, text: &str);
}

/// A [`Progress`] that shows nothing.
pub struct Quiet;

impl Progress for Quiet {
    fn step(&mut self, _: u64, _: u64, _: Option<&EpisodeRow>, _: f64) {}
    fn line(&mut self, _: &str) {}
}

/// The JSON of a checkpoint's single metadata key.
fn meta_json(path: &Path) -> Result<serde_json::Value> {
    Ok(crate::nn::checkpoint::read_meta(path)?.config)
}

/// Whether a checkpoint is a resume point (taken at an episode boundary with the buffer).
pub fn is_resumable(path: &Path) -> Result<bool> {
    Ok(meta_json(path)?
        .get("resumable")
        .and_then(|v| v.as_bool())
        .unwrap_or(false))
}

/// The algorithm that wrote a checkpoint: its `"algo"` metadata entry, or `smal` without one.
pub fn algo_of(path: &Path) -> Result<String> {
    Ok(meta_json(path)?
        .get("algo")
        .and_then(|v| v.as_str())
        .unwrap_or("smal")
        .to_string())
}

/// The newest checkpoint of a run directory from which a run can resume.
pub fn last_resumable(dir: &Path) -> Result<PathBuf> {
    for (_, path) in record::checkpoints(dir)?.into_iter().rev() {
        if is_resumable(&path)? {
            return Ok(path);
        }
    }
    Err(AlgoError::Checkpoint {
        path: dir.to_path_buf(),
        message: "no resumable checkpoint (taken at an episode boundary with the replay buffer)"
            .into(),
    })
}

/// Creates the run directory of a fresh run and writes `config.toml` into it.
pub fn prepare_fresh(dir: &Path, config_toml: &str) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|source| AlgoError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    record::atomic_write(&dir.join("config.toml"), config_toml.as_bytes())?;
    Ok(())
}

struct RunFiles<'p> {
    dir: PathBuf,
    episodes: CsvWriter,
    updates: CsvWriter,
    progress: &'p mut dyn Progress,
    last_ep: Option<EpisodeRow>,
    last_sps: f64,
    log_every: u64,
}

impl Observer for RunFiles<'_> {
    fn episode(&mut self, r: &EpisodeRow) -> Result<()> {
        let mut row = vec![
            r.episode.to_string(),
            r.step.to_string(),
            r.length.to_string(),
            fmt_f64(r.team_return),
            fmt_f64(r.agent_return),
        ];
        row.extend(r.terms.iter().map(|&t| fmt_f64(t)));
        row.push(fmt_f64(r.edges));
        self.episodes.row(&row)?;
        self.last_ep = Some(r.clone());
        Ok(())
    }

    fn update(&mut self, r: &UpdateRow) -> Result<()> {
        let l = &r.loss;
        self.updates.row(&[
            r.update.to_string(),
            r.step.to_string(),
            fmt_f64(l.critic),
            fmt_f64(l.actor),
            fmt_f64(l.graph),
            fmt_f64(l.j2),
            fmt_f64(l.entropy),
            fmt_f64(l.value),
            fmt_f64(r.edges),
            (r.graph_step as u8).to_string(),
            format!("{:.1}", r.sps),
        ])?;
        self.last_sps = r.sps;
        Ok(())
    }

    fn checkpoint(&mut self, step: u64, bytes: Vec<u8>, resumable: bool) -> Result<()> {
        let path = self.dir.join(record::checkpoint_name(step));
        record::atomic_write(&path, &bytes)?;
        // a resumable checkpoint carries the replay buffer (large): keep only the newest one
        if resumable {
            for (s, old) in record::checkpoints(&self.dir)? {
                if s < step && is_resumable(&old)? {
                    std::fs::remove_file(&old).map_err(|source| RecordError::Io {
                        path: old.clone(),
                        source,
                    })?;
                }
            }
        }
        self.progress.line(&format!(
            "checkpoint {} ({}, {:.1} MB)",
            path.display(),
            if resumable {
                "resumable"
            } else {
                "final, mid-episode"
            },
            bytes.len() as f64 / 1e6
        ));
        Ok(())
    }

    fn progress(&mut self, step: u64, total: u64) {
        self.progress
            .step(step, total, self.last_ep.as_ref(), self.last_sps);
        if step.is_multiple_of(self.log_every) || step == total {
            let ep = self
                .last_ep
                .as_ref()
                .map_or("no episode yet".to_string(), |e| {
                    format!(
                        "episode {} team return {:.3} edges {:.2}",
                        e.episode, e.team_return, e.edges
                    )
                });
            self.progress.line(&format!(
                "step {step}/{total}  {:.0} steps/s  {ep}",
                self.last_sps
            ));
        }
    }
}

/// Runs `tr` in `dir`: new metrics files for a fresh run, or (`resumed`) the files cut back to
/// the trainer's step and appended to.
pub fn drive(
    dir: &Path,
    tr: &mut dyn Algorithm,
    resumed: bool,
    progress: &mut dyn Progress,
) -> Result<()> {
    let terms = tr.reward_terms();
    let (eh, uh) = (episode_header(&terms), update_header());
    let (ep_path, up_path) = (dir.join("episodes.csv"), dir.join("updates.csv"));
    let (episodes, updates) = if resumed {
        let s = tr.step();
        (
            CsvWriter::resume(&ep_path, &eh, "step", s)?,
            CsvWriter::resume(&up_path, &uh, "step", s)?,
        )
    } else {
        (
            CsvWriter::create(&ep_path, &eh)?,
            CsvWriter::create(&up_path, &uh)?,
        )
    };
    let mut files = RunFiles {
        dir: dir.to_path_buf(),
        episodes,
        updates,
        progress,
        last_ep: None,
        last_sps: 0.0,
        log_every: tr.log_every(),
    };
    tr.train(&mut files)
}

/// The timed part of a training benchmark: calls `advance(target)` (train up to env step
/// `target`, return the step reached) in chunks of 500 env steps from `start` until `seconds`
/// have passed, and returns env steps per second, updates included.
pub fn timed_steps_per_second(
    seconds: f64,
    start: u64,
    mut advance: impl FnMut(u64) -> Result<u64>,
) -> Result<f64> {
    let clock = std::time::Instant::now();
    let mut step = start;
    while clock.elapsed().as_secs_f64() < seconds {
        step = advance(step + 500)?;
    }
    Ok((step - start) as f64 / clock.elapsed().as_secs_f64())
}

//! A training run in a run directory: `config.toml`, `episodes.csv`, `updates.csv` and
//! `ckpt_<step>.safetensors` (every `checkpoint_every` steps at an episode boundary, and at the
//! end), each checkpoint written atomically. [`train_in_dir`] starts or resumes one.

use std::path::{Path, PathBuf};

use super::checkpoint;
use super::train::{EpisodeRow, Observer, RunSpec, Trainer, UpdateRow};
use super::{AlgoError, Result};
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
                if s < step && checkpoint::read_meta(&old)?.resumable {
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

/// The newest checkpoint of a run directory from which a run can resume.
pub fn last_resumable(dir: &Path) -> Result<PathBuf> {
    for (_, path) in record::checkpoints(dir)?.into_iter().rev() {
        if checkpoint::read_meta(&path)?.resumable {
            return Ok(path);
        }
    }
    Err(AlgoError::Checkpoint {
        path: dir.to_path_buf(),
        message: "no resumable checkpoint (taken at an episode boundary with the replay buffer)"
            .into(),
    })
}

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
            std::fs::create_dir_all(dir).map_err(|source| AlgoError::Io {
                path: dir.to_path_buf(),
                source,
            })?;
            record::atomic_write(&dir.join("config.toml"), config_toml.as_bytes())?;
            Trainer::new(spec.clone())?
        }
        (None, None) => {
            return Err(AlgoError::Config {
                key: "run".into(),
                message: "a fresh run needs its spec".into(),
            })
        }
    };
    let terms = tr.env.spec().reward_terms.clone();
    let (eh, uh) = (episode_header(&terms), update_header());
    let (ep_path, up_path) = (dir.join("episodes.csv"), dir.join("updates.csv"));
    let (episodes, updates) = if resume.is_some() {
        let s = tr.counters.step;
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
        log_every: tr.spec.smal.log_every as u64,
    };
    tr.run(&mut files)?;
    Ok(tr)
}

//! The run-directory machinery shared by every algorithm: `config.toml`, `episodes.csv`,
//! `updates.csv` and `ckpt_<step>.safetensors` (atomic; only the newest two resumable ones are
//! kept, they carry the replay buffer: the previous one is where a resume goes when the newest
//! is damaged), plain log lines and resume.
//!
//! Any [`Algorithm`] runs into a directory through [`drive`] ([`crate::algos::registry`] starts
//! and resumes runs with it). A checkpoint's metadata (the single `"config"` key of
//! `nn::checkpoint`) holds a top-level `"resumable"` flag and an `"algo"` name (absent in
//! SMAL's, which is the default); [`algo_of`] reads it.

use std::path::{Path, PathBuf};

use super::divergence::DivergenceWatch;
use super::{AlgoError, Algorithm, EpisodeRow, Observer, Result, UpdateRow};
use crate::record::metrics::{fmt_f64, CsvWriter};
use crate::record::{self, RecordError};

impl From<RecordError> for AlgoError {
    fn from(e: RecordError) -> Self {
        match e {
            RecordError::Io { path, source }
            | RecordError::Unwritable {
                path,
                error: source,
            } => AlgoError::Io { path, source },
            RecordError::Format { path, message } => AlgoError::Checkpoint { path, message },
        }
    }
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

/// Columns of `episodes.csv` for an env with these reward terms and task metrics:
/// `episode,step,length,team_return,agent_return,reward/<term>…,task/<name>…,edges,
/// physics_faults`.
pub fn episode_header(terms: &[String], task: &[String]) -> Vec<String> {
    let mut h: Vec<String> = ["episode", "step", "length", "team_return", "agent_return"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    h.extend(terms.iter().map(|t| format!("reward/{t}")));
    h.extend(task.iter().map(|t| format!("task/{t}")));
    h.push("edges".into());
    h.push("physics_faults".into());
    h
}

/// Columns of `updates.csv`: `update`, `step`, the algorithm's named metrics, then `sps`
/// (wall-clock speed, the only non-deterministic column).
pub fn update_header(metrics: &[&str]) -> Vec<String> {
    let mut h = vec!["update".to_string(), "step".to_string()];
    h.extend(metrics.iter().map(|m| m.to_string()));
    h.push("sps".into());
    h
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
    Ok(resumable_flag(&meta_json(path)?))
}

/// The `"resumable"` flag of a checkpoint's metadata JSON (false without one).
pub fn resumable_flag(meta: &serde_json::Value) -> bool {
    meta.get("resumable")
        .and_then(|v| v.as_bool())
        .unwrap_or(false)
}

/// The algorithm that wrote a checkpoint: its `"algo"` metadata entry, or `smal` without one.
pub fn algo_of(path: &Path) -> Result<String> {
    Ok(meta_json(path)?
        .get("algo")
        .and_then(|v| v.as_str())
        .unwrap_or("smal")
        .to_string())
}

/// The checkpoints of a run directory a resume may start from, newest first: those whose
/// metadata says they are resumable, and those whose metadata cannot be read (a damaged file
/// may have been a resume point; [`crate::algos::registry::resume`] tries each in turn and
/// says why it skips one).
pub fn resume_candidates(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for (_, path) in record::checkpoints(dir)?.into_iter().rev() {
        if is_resumable(&path).unwrap_or(true) {
            out.push(path);
        }
    }
    Ok(out)
}

/// The error of a run directory without a resume point.
pub fn no_resume_point(dir: &Path) -> AlgoError {
    AlgoError::Checkpoint {
        path: dir.to_path_buf(),
        message: "no resumable checkpoint (taken at an episode boundary with the replay buffer)"
            .into(),
    }
}

/// Removes the resumable checkpoints of `dir` before `step` except the newest intact one (the
/// fallback of a resume); damaged files before `step` (see `nn::checkpoint::verify`) go too
/// and are returned with what is wrong with them. Non-resumable checkpoints (a run's final,
/// mid-episode one) stay.
fn prune_checkpoints(dir: &Path, step: u64) -> Result<Vec<(PathBuf, String)>> {
    let mut kept_previous = false;
    let mut damaged = Vec::new();
    for (s, old) in record::checkpoints(dir)?.into_iter().rev() {
        if s >= step {
            continue;
        }
        match crate::nn::checkpoint::verify(&old) {
            Ok(meta) if !resumable_flag(&meta.config) => continue,
            Ok(_) if !kept_previous => {
                kept_previous = true;
                continue;
            }
            Ok(_) => {}
            Err(e) => damaged.push((old.clone(), e.to_string())),
        }
        std::fs::remove_file(&old).map_err(|source| RecordError::Io {
            path: old.clone(),
            source,
        })?;
    }
    Ok(damaged)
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
    /// the env's task-metric names, for the log line
    task_names: Vec<String>,
    /// the physics-fault warning was shown
    warned_fault: bool,
    /// the value-fitting losses, for the divergence warning
    divergence: DivergenceWatch,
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
        row.extend(r.task.iter().map(|&t| fmt_f64(t)));
        row.push(fmt_f64(r.edges));
        row.push(r.physics_faults.to_string());
        self.episodes.row(&row)?;
        if r.physics_faults > 0 && !self.warned_fault {
            // once per run: a model that blows up often would otherwise flood the log
            self.warned_fault = true;
            self.progress.line(&format!(
                "warning: the physics blew up in episode {} (it ended at env step {}): a \
                 non-finite state or MuJoCo's bad qpos/qvel/qacc; the episode was truncated \
                 and training goes on. Column physics_faults of episodes.csv counts them; \
                 this warning is not repeated",
                r.episode, r.step
            ));
        }
        self.last_ep = Some(r.clone());
        Ok(())
    }

    fn update(&mut self, r: &UpdateRow) -> Result<()> {
        let mut row = vec![r.update.to_string(), r.step.to_string()];
        row.extend(r.metrics.0.iter().map(|&(_, v)| fmt_f64(v)));
        row.push(format!("{:.1}", r.sps));
        self.updates.row(&row)?;
        for d in self.divergence.observe(&r.metrics) {
            self.progress.line(&d.message(r.update, r.step));
        }
        self.last_sps = r.sps;
        Ok(())
    }

    fn checkpoint(&mut self, step: u64, bytes: Vec<u8>, resumable: bool) -> Result<()> {
        let path = self.dir.join(record::checkpoint_name(step));
        record::atomic_write(&path, &bytes)?;
        // a resumable checkpoint carries the replay buffer (large): keep it and the previous
        // one, the fallback should this one be damaged
        if resumable {
            for (bad, why) in prune_checkpoints(&self.dir, step)? {
                self.progress.line(&format!(
                    "warning: removed the damaged checkpoint {}: {why}",
                    bad.display()
                ));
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
                    let mut text =
                        format!("episode {} team return {:.3}", e.episode, e.team_return);
                    for (name, v) in self.task_names.iter().zip(&e.task) {
                        text.push_str(&format!(" {name} {}", fmt_task(*v)));
                    }
                    text.push_str(&format!(" edges {:.2}", e.edges));
                    text
                });
            self.progress.line(&format!(
                "step {step}/{total}  {:.0} steps/s  {ep}",
                self.last_sps
            ));
        }
    }
}

/// A task metric for a log line: a whole number (a count) as such, else with 3 decimals.
pub fn fmt_task(v: f64) -> String {
    if v.fract() == 0.0 && v.abs() < 1e15 {
        format!("{v:.0}")
    } else {
        format!("{v:.3}")
    }
}

/// Runs `tr` in `dir`: new metrics files for a fresh run, or (`resumed`) the files cut back to
/// the trainer's step and appended to. Temporary files a killed write left are removed first.
pub fn drive(
    dir: &Path,
    tr: &mut dyn Algorithm,
    resumed: bool,
    progress: &mut dyn Progress,
) -> Result<()> {
    let (terms, task_names) = (tr.reward_terms(), tr.task_metrics());
    let (eh, uh) = (
        episode_header(&terms, &task_names),
        update_header(&tr.update_columns()),
    );
    let (ep_path, up_path) = (dir.join("episodes.csv"), dir.join("updates.csv"));
    record::remove_temp_files(dir)?;
    let (episodes, updates) = if resumed {
        let s = tr.counters().step;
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
        task_names,
        warned_fault: false,
        divergence: DivergenceWatch::new(),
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

/// Training speed of `tr` with updates included: trains to its budget first (the warm-up),
/// then in chunks of 500 env steps for about `seconds`; env steps per second.
pub fn bench_rate(tr: &mut dyn Algorithm, seconds: f64) -> Result<f64> {
    tr.train(&mut super::NullObserver)?;
    let first = tr.counters().step;
    timed_steps_per_second(seconds, first, |target| {
        tr.set_budget(target);
        tr.train(&mut super::NullObserver)?;
        Ok(tr.counters().step)
    })
}

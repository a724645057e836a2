//! Looking at episodes: MCAP recordings for Foxglove and rendered videos.
//!
//! A [`Tap`] wraps any env (Gymnasium's wrapper pattern, as its `RecordVideo`): it passes
//! every call through and keeps a [`Frame`] per reset and step (the step's rewards, terms,
//! observations and alive set, the actions that led to it, every body's pose, or the plane's
//! discs) plus the episode's [`Scene`] (geoms, or the arena). A trainer's env is swapped for a
//! tapped one ([`crate::algos::core::Algorithm::replace_env`]) and its deterministic
//! evaluation runs unchanged; a fixed policy runs through [`crate::envs::rollout::rollout`] on
//! a tapped env. Algorithms with a graph add the edge weights and messages each step acted
//! with ([`crate::algos::core::TraceStep`]).
//!
//! The recorded episodes then go to sinks ([`EpisodeSink`]): one MCAP file
//! ([`McapRecorder`], channels and schemas in `docs/recording.md`), one MCAP file per episode
//! ([`McapDir`]), or a video ([`VideoWriter`]: MuJoCo's own renderer for MuJoCo envs, a 2-D
//! drawing for Waterworld; ffmpeg for MP4, a Rust GIF encoder otherwise).
//!
//! Not here: the command line (`smal record`, `--record` of `rollout` and `eval`), which lives
//! in `src/cli/record.rs`; run metrics and checkpoints, which are [`crate::record`].

mod foxglove;
mod frame;
mod mcap_file;
mod plane;
mod tap;
mod video;

pub use frame::{EpisodeTape, Frame, Geom, Scene, Shape};
pub use mcap_file::{McapDir, McapRecorder, RecordingSummary, TOPICS};
pub use tap::{Tap, Tape};
pub use video::{CameraChoice, VideoOptions, VideoWriter};

use crate::algos::core::{Algorithm, EpisodeRow, EvalPolicy, TraceStep};
use crate::envs::rollout::{rollout, Episode, Policy};
use crate::envs::MultiAgentEnv;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

/// Errors of recordings and videos.
#[derive(Debug, thiserror::Error)]
pub enum VisualError {
    /// A file could not be created, written or read.
    #[error("{path}: {message}")]
    Io {
        /// the file
        path: PathBuf,
        /// what went wrong
        message: String,
    },
    /// The MCAP writer failed.
    #[error("{path}: MCAP: {message}")]
    Mcap {
        /// the file
        path: PathBuf,
        /// the mcap crate's message
        message: String,
    },
    /// A bad option (frame size, fps, camera, file name).
    #[error("{option}: {message}")]
    Option {
        /// the option
        option: String,
        /// what is wrong
        message: String,
    },
    /// The env has nothing to draw or record ([`crate::envs::MultiAgentEnv::view`] is `None`).
    #[error("env {env} has no view to record (only MuJoCo and plane envs do)")]
    NoView {
        /// the env's name
        env: String,
    },
    /// The simulator or the renderer failed.
    #[error(transparent)]
    Mujoco(#[from] crate::mujoco::MjError),
    /// The algorithm failed while it played an episode.
    #[error(transparent)]
    Algo(#[from] crate::algos::core::AlgoError),
    /// The env failed.
    #[error(transparent)]
    Env(#[from] crate::envs::EnvError),
    /// The video encoder failed.
    #[error("{path}: video: {message}")]
    Video {
        /// the video file
        path: PathBuf,
        /// what went wrong
        message: String,
    },
}

/// Result type of recordings and videos.
pub type Result<T> = std::result::Result<T, VisualError>;

/// Where recorded episodes go: an MCAP file, a directory of them, a video.
pub trait EpisodeSink {
    /// Takes episode `k`; `graph` holds the graph each step acted with (step t's entry before
    /// its actions; empty for algorithms without a graph and fixed policies).
    fn episode(&mut self, k: usize, episode: &EpisodeTape, graph: &[TraceStep]) -> Result<()>;
    /// Finishes the output (summary section, video trailer); call once after the last episode.
    fn finish(&mut self) -> Result<()>;
}

/// The episodes a tape holds now, taken out of it.
fn drain(tape: &Arc<Mutex<Tape>>) -> Vec<EpisodeTape> {
    let mut t = tape.lock().unwrap_or_else(|e| e.into_inner());
    std::mem::take(&mut t.episodes)
}

/// Plays `episodes` evaluation episodes of `tr` acting with `policy` (episode k on the env
/// stream `copy_seed(seed, k)`, exactly as [`crate::algos::core::evaluate_with`]) on a tapped
/// copy of its env, and hands each to every sink with the graph it acted with (algorithms
/// that record one). `keep_model` keeps a model copy per episode (videos of MuJoCo envs need
/// it). The trainer gets its own env back afterwards, whatever happened. Returns the episodes'
/// rows.
pub fn record_algorithm(
    tr: &mut dyn Algorithm,
    episodes: usize,
    seed: u64,
    policy: EvalPolicy,
    keep_model: bool,
    sinks: &mut [&mut dyn EpisodeSink],
) -> Result<Vec<EpisodeRow>> {
    let (name, toml) = tr.env_source();
    let config = (!toml.trim().is_empty()).then_some(toml.as_str());
    let env = crate::envs::registry::make(&name, config)?;
    let tap = Tap::new(env, keep_model);
    let tape = tap.tape();
    let own = tr.replace_env(Box::new(tap))?;
    let played = play(tr, episodes, seed, policy, &tape, sinks);
    tr.replace_env(own)?;
    played
}

fn play(
    tr: &mut dyn Algorithm,
    episodes: usize,
    seed: u64,
    policy: EvalPolicy,
    tape: &Arc<Mutex<Tape>>,
    sinks: &mut [&mut dyn EpisodeSink],
) -> Result<Vec<EpisodeRow>> {
    let mut rows = Vec::with_capacity(episodes);
    let spec_name = tr.env_source().0;
    for k in 0..episodes {
        let (row, trace) = if tr.records_graph() {
            tr.eval_trace(seed, k as u64, policy)?
        } else {
            (tr.eval_episode(seed, k as u64, policy)?, Vec::new())
        };
        let tapes = drain(tape);
        let ep = tapes.last().ok_or_else(|| VisualError::NoView {
            env: spec_name.clone(),
        })?;
        for sink in sinks.iter_mut() {
            sink.episode(k, ep, &trace)?;
        }
        rows.push(row);
    }
    for sink in sinks.iter_mut() {
        sink.finish()?;
    }
    Ok(rows)
}

/// The sinks a command writes episodes to: its MCAP recording and its video, those it has.
pub fn sinks<'a>(
    mcap: &'a mut Option<McapRecorder>,
    video: &'a mut Option<VideoWriter>,
) -> Vec<&'a mut dyn EpisodeSink> {
    let mut out: Vec<&'a mut dyn EpisodeSink> = Vec::new();
    if let Some(m) = mcap.as_mut() {
        out.push(m);
    }
    if let Some(v) = video.as_mut() {
        out.push(v);
    }
    out
}

/// Runs a fixed policy on a tapped `env` ([`rollout`]: the same episodes, seeds and CSV as
/// `smal rollout`) and hands every episode to every sink (no graph).
pub fn record_rollout(
    env: Box<dyn MultiAgentEnv>,
    policy: &Policy,
    episodes: usize,
    seed: u64,
    csv: Option<&mut dyn std::io::Write>,
    keep_model: bool,
    sinks: &mut [&mut dyn EpisodeSink],
) -> Result<Vec<Episode>> {
    let name = env.spec().name.clone();
    let mut tap = Tap::new(env, keep_model);
    let tape = tap.tape();
    let result = rollout(&mut tap, policy, episodes, seed, csv)?;
    let tapes = drain(&tape);
    if tapes.len() != result.len() {
        return Err(VisualError::NoView { env: name });
    }
    for (k, ep) in tapes.iter().enumerate() {
        for sink in sinks.iter_mut() {
            sink.episode(k, ep, &[])?;
        }
    }
    for sink in sinks.iter_mut() {
        sink.finish()?;
    }
    Ok(result)
}

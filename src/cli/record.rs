//! `smal record`: a trained policy's deterministic episodes as an MCAP file for Foxglove
//! and/or a video; and the recording options `smal rollout` and `smal eval` share.

use super::outln;
use crate::algos::registry;
use crate::visual::{
    record_algorithm, CameraChoice, McapRecorder, RecordingSummary, VideoOptions, VideoWriter,
};
use anyhow::Context;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Video options (`--video` and how it is drawn).
#[derive(Debug, clap::Args)]
pub struct VideoArgs {
    /// video file: .mp4 (or any container ffmpeg knows) through ffmpeg, .gif written here;
    /// without ffmpeg an .mp4 request writes the .gif beside it
    #[arg(long)]
    pub video: Option<PathBuf>,
    /// frame width, pixels (even)
    #[arg(long, default_value_t = 640)]
    pub width: usize,
    /// frame height, pixels (even)
    #[arg(long, default_value_t = 480)]
    pub height: usize,
    /// frames per second (default: the env's rate, at most 30; steps are skipped to keep
    /// playback at simulation time)
    #[arg(long)]
    pub fps: Option<f64>,
    /// MuJoCo camera: track (follows the robot's root body), free (the whole scene) or the
    /// index of a camera in the model
    #[arg(long, default_value = "track")]
    pub camera: String,
    /// camera distance, m (default: from the model's size)
    #[arg(long)]
    pub distance: Option<f64>,
    /// camera azimuth, degrees (90: side view, +x runs left to right)
    #[arg(long, default_value_t = 90.0, allow_hyphen_values = true)]
    pub azimuth: f64,
    /// camera elevation, degrees (negative: from above)
    #[arg(long, default_value_t = -20.0, allow_hyphen_values = true)]
    pub elevation: f64,
}

impl VideoArgs {
    /// The video writer asked for, if any (options checked).
    pub fn writer(&self) -> anyhow::Result<Option<VideoWriter>> {
        let Some(path) = &self.video else {
            return Ok(None);
        };
        let opts = VideoOptions {
            path: path.clone(),
            width: self.width,
            height: self.height,
            fps: self.fps,
            camera: self.camera.parse::<CameraChoice>()?,
            distance: self.distance,
            azimuth: self.azimuth,
            elevation: self.elevation,
        };
        Ok(Some(VideoWriter::new(opts)?))
    }
}

/// Arguments of `smal record`.
#[derive(Debug, clap::Args)]
pub struct RecordArgs {
    /// a run directory (its newest checkpoint) or a checkpoint file
    pub run: PathBuf,
    /// episodes to record (deterministic policy, as `smal eval`)
    #[arg(long, default_value_t = 1)]
    pub episodes: usize,
    /// seed of the episodes (episode k: env stream copy_seed(seed, k), as `smal eval`)
    #[arg(long, default_value_t = 12345)]
    pub seed: u64,
    /// act with sampled actions and gates (the training distribution), as `smal eval --sample`
    #[arg(long)]
    pub sample: bool,
    /// MCAP file to write (open it in Foxglove; channels in docs/recording.md)
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// video options
    #[command(flatten)]
    pub video: VideoArgs,
}

/// The newest checkpoint of a run directory, or the file itself.
pub fn checkpoint_of(run: &Path) -> anyhow::Result<PathBuf> {
    if run.is_dir() {
        crate::record::checkpoints(run)?
            .pop()
            .map(|(_, p)| p)
            .with_context(|| format!("no checkpoint in {}", run.display()))
    } else {
        Ok(run.to_path_buf())
    }
}

/// Prints what a recording holds.
pub fn print_summary(s: &RecordingSummary) -> anyhow::Result<()> {
    outln!(
        "recording {}: {}, {} messages on {} topics, {:.2} s (open it in Foxglove)",
        s.path.display(),
        super::count(s.episodes, "episode"),
        s.messages,
        s.per_topic.len(),
        s.end_time
    );
    Ok(())
}

/// Prints what a video holds.
pub fn print_video(v: &VideoWriter) -> anyhow::Result<()> {
    if let Some(note) = &v.note {
        outln!("note: {note}");
    }
    outln!("video {}: {} frames", v.written.display(), v.frames);
    Ok(())
}

/// Runs `smal record`.
pub fn run(args: &RecordArgs) -> anyhow::Result<()> {
    if args.out.is_none() && args.video.video.is_none() {
        anyhow::bail!("nothing to write: give --out FILE.mcap, --video FILE.mp4|FILE.gif or both");
    }
    if args.episodes == 0 {
        anyhow::bail!("--episodes: record at least 1 episode");
    }
    let policy = super::eval::policy(args.sample);
    let ckpt = checkpoint_of(&args.run)?;
    let mut tr = registry::restore(&ckpt).with_context(|| format!("load {}", ckpt.display()))?;
    let mut meta = BTreeMap::from([
        ("command".to_string(), "smal record".to_string()),
        ("checkpoint".to_string(), ckpt.display().to_string()),
        ("algorithm".to_string(), tr.name().to_string()),
        ("step".to_string(), tr.counters().step.to_string()),
        ("seed".to_string(), args.seed.to_string()),
        ("policy".to_string(), policy.name().to_string()),
    ]);
    meta.insert("episodes".into(), args.episodes.to_string());
    let mut mcap = match &args.out {
        Some(p) => Some(McapRecorder::create(p, &meta)?),
        None => None,
    };
    let mut video = args.video.writer()?;
    let keep_model = video.is_some();
    let mut sinks = crate::visual::sinks(&mut mcap, &mut video);
    let rows = record_algorithm(
        tr.as_mut(),
        args.episodes,
        args.seed,
        policy,
        keep_model,
        &mut sinks,
    )
    .with_context(|| format!("record {}", ckpt.display()))?;
    outln!("{} checkpoint {}", tr.name(), ckpt.display());
    for (k, r) in rows.iter().enumerate() {
        outln!(
            "  episode {k}: return {:.4}, length {}, edges {:.3}",
            r.team_return,
            r.length,
            r.edges
        );
    }
    if let Some(m) = &mcap {
        print_summary(m.summary())?;
    }
    if let Some(v) = &video {
        print_video(v)?;
    }
    Ok(())
}

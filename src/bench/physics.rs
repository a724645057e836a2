//! `smal bench physics`: steps a model through the safe layer with `mujoco-testspeed`'s own
//! control pattern, runs `mujoco-testspeed` on the same file with the same step count, and
//! reports both rates and their ratio.
//!
//! The control is testspeed's: for actuator j at step i, `center + radius·ctrlnoise·(2·H(i, j+2) − 1)`
//! with `H` = `mju_Halton`, `center`/`radius` the middle and half-width of a limited actuator's
//! ctrlrange (0 and 1 otherwise), ctrlnoise 0.01; keyframe "test" is applied when present.

use crate::models::Source;
use crate::mujoco::{halton, Data, MjError, Model, ObjType};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// Errors of the physics benchmark.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// The model could not be loaded or stepped.
    #[error(transparent)]
    Mujoco(#[from] MjError),
    /// The model or its sidecar could not be loaded.
    #[error(transparent)]
    Models(#[from] crate::models::ModelsError),
    /// `mujoco-testspeed` could not be run or its output not read.
    #[error("mujoco-testspeed: {0} (install the Debian package libmujoco-samples)")]
    Testspeed(String),
    /// An I/O error on a temporary file.
    #[error("{0}")]
    Io(#[from] std::io::Error),
}

/// Options of the physics benchmark.
#[derive(Clone, Debug)]
pub struct PhysicsOptions {
    /// model to step (a path, or a bundled name)
    pub model: String,
    /// physics steps per run
    pub steps: usize,
    /// alternating rounds of (smal, testspeed); the median of each is reported
    pub rounds: usize,
    /// control noise amplitude, as testspeed's `ctrlnoise` (default 0.01)
    pub ctrlnoise: f64,
}

impl Default for PhysicsOptions {
    fn default() -> Self {
        PhysicsOptions {
            model: "ant".into(),
            steps: 20_000,
            rounds: 3,
            ctrlnoise: 0.01,
        }
    }
}

/// The result of the physics benchmark.
#[derive(Clone, Debug, Serialize)]
pub struct PhysicsReport {
    /// what was benchmarked
    pub bench: &'static str,
    /// the model file
    pub model: String,
    /// physics steps per run
    pub steps: usize,
    /// rounds run
    pub rounds: usize,
    /// smal's rate, physics steps/s (median over rounds)
    pub smal_steps_per_s: f64,
    /// mujoco-testspeed's rate, physics steps/s (median over rounds)
    pub testspeed_steps_per_s: f64,
    /// smal / testspeed
    pub ratio: f64,
    /// every round's smal rate
    pub smal_rounds: Vec<f64>,
    /// every round's testspeed rate
    pub testspeed_rounds: Vec<f64>,
}

impl std::fmt::Display for PhysicsReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "physics: {} x {} steps, {} rounds (medians)",
            self.model, self.steps, self.rounds
        )?;
        writeln!(
            f,
            "  smal (safe layer)  {:>10.0} steps/s",
            self.smal_steps_per_s
        )?;
        writeln!(
            f,
            "  mujoco-testspeed   {:>10.0} steps/s",
            self.testspeed_steps_per_s
        )?;
        write!(f, "  ratio              {:>10.3}", self.ratio)
    }
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    let n = s.len();
    if n == 0 {
        0.0
    } else if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

/// Steps `model` `steps` times with testspeed's control pattern; returns steps/s.
pub fn smal_rate(model: &Model, steps: usize, ctrlnoise: f64) -> Result<f64, MjError> {
    let mut data = Data::new(model)?;
    if let Ok(key) = model.id(ObjType::Key, "test") {
        let (nq, nv, na) = (model.nq(), model.nv(), model.na());
        data.qpos_mut()
            .copy_from_slice(&model.key_qpos()[key * nq..(key + 1) * nq]);
        data.qvel_mut()
            .copy_from_slice(&model.key_qvel()[key * nv..(key + 1) * nv]);
        data.act_mut()
            .copy_from_slice(&model.key_act()[key * na..(key + 1) * na]);
    }
    let nu = model.nu();
    let limited: Vec<bool> = model
        .actuator_ctrllimited()
        .iter()
        .map(|&l| l != 0)
        .collect();
    let range = model.actuator_ctrlrange().to_vec();
    let start = Instant::now();
    for i in 0..steps {
        // testspeed's pseudo-random control noise
        if ctrlnoise != 0.0 {
            let ctrl = data.ctrl_mut();
            for j in 0..nu {
                let (mut center, mut radius) = (0.0, 1.0);
                if limited[j] {
                    center = (range[2 * j + 1] + range[2 * j]) / 2.0;
                    radius = (range[2 * j + 1] - range[2 * j]) / 2.0;
                }
                radius *= ctrlnoise;
                ctrl[j] = center + radius * (2.0 * halton(i, j + 2) - 1.0);
            }
        }
        data.step(1)?;
    }
    Ok(steps as f64 / start.elapsed().as_secs_f64())
}

/// Runs `mujoco-testspeed FILE STEPS 1 CTRLNOISE`; returns its "Steps per second".
pub fn testspeed_rate(file: &Path, steps: usize, ctrlnoise: f64) -> Result<f64, BenchError> {
    let out = Command::new("mujoco-testspeed")
        .arg(file)
        .arg(steps.to_string())
        .arg("1")
        .arg(ctrlnoise.to_string())
        .stdin(std::process::Stdio::null())
        .output()
        .map_err(|e| BenchError::Testspeed(format!("cannot run: {e}")))?;
    let text = String::from_utf8_lossy(&out.stdout);
    text.lines()
        .find_map(|l| {
            let l = l.trim();
            l.strip_prefix("Steps per second")
                .and_then(|r| r.trim_start().strip_prefix(':'))
                .and_then(|v| v.trim().parse::<f64>().ok())
        })
        .ok_or_else(|| {
            BenchError::Testspeed(format!(
                "no \"Steps per second\" in its output: {}",
                text.trim()
            ))
        })
}

/// A file on disk holding the model, for testspeed: the user's path, or the bundled copy
/// written into a temporary folder (with every other bundled file, for includes).
fn model_file(source: &Source) -> Result<(PathBuf, Option<PathBuf>), BenchError> {
    match source {
        Source::File(p) => Ok((p.clone(), None)),
        Source::Bundled(name) => {
            let dir = std::env::temp_dir().join(format!("smal-bench-{}", std::process::id()));
            for (n, bytes) in crate::models::BUNDLED {
                let p = dir.join(n);
                if let Some(parent) = p.parent() {
                    std::fs::create_dir_all(parent)?;
                }
                std::fs::write(&p, bytes)?;
            }
            Ok((dir.join(name), Some(dir)))
        }
    }
}

/// Runs the physics benchmark.
pub fn run(opts: &PhysicsOptions) -> Result<PhysicsReport, BenchError> {
    let source = Source::resolve(&opts.model)?;
    let model = source.load()?;
    let (file, tmp) = model_file(&source)?;
    let mut ours = Vec::new();
    let mut theirs = Vec::new();
    let result = (|| {
        for _ in 0..opts.rounds.max(1) {
            ours.push(smal_rate(&model, opts.steps, opts.ctrlnoise)?);
            theirs.push(testspeed_rate(&file, opts.steps, opts.ctrlnoise)?);
        }
        Ok::<(), BenchError>(())
    })();
    if let Some(dir) = tmp {
        let _ = std::fs::remove_dir_all(dir);
    }
    result?;
    let (a, b) = (median(&ours), median(&theirs));
    Ok(PhysicsReport {
        bench: "physics",
        model: source.display(),
        steps: opts.steps,
        rounds: ours.len(),
        smal_steps_per_s: a,
        testspeed_steps_per_s: b,
        ratio: a / b,
        smal_rounds: ours,
        testspeed_rounds: theirs,
    })
}

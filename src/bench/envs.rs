//! `smal bench envs`: env steps per second with random actions, on 1 and 2 threads, and
//! Multi-Ant against `mujoco-testspeed` on the same model in the same run (an env step is
//! `frame_skip` physics steps plus the env's own work).

use super::physics::{testspeed_rate, BenchError};
use crate::envs::registry::{make, ALL_ENVS};
use crate::envs::vec::VecEnv;
use crate::envs::MultiAgentEnv;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::time::Instant;

/// Options of the env benchmark.
#[derive(Clone, Debug)]
pub struct EnvsOptions {
    /// envs to run (default: all)
    pub envs: Vec<String>,
    /// wall-clock seconds per measurement (default 2)
    pub seconds: f64,
}

impl Default for EnvsOptions {
    fn default() -> Self {
        EnvsOptions {
            envs: ALL_ENVS.iter().map(|s| s.to_string()).collect(),
            seconds: 2.0,
        }
    }
}

/// One env's rates.
#[derive(Clone, Debug, Serialize)]
pub struct EnvRate {
    /// env name
    pub env: String,
    /// agents at reset
    pub agents: usize,
    /// env steps/s, one env on one thread
    pub steps_per_s_1_thread: f64,
    /// env steps/s summed over 2 copies on 2 threads
    pub steps_per_s_2_threads: f64,
    /// env steps/s, one thread, driven by testspeed's control pattern (Multi-Ant only), so the
    /// physics is in the same regime as testspeed's (the ant stands instead of tumbling)
    pub steps_per_s_testspeed_controls: Option<f64>,
    /// physics steps/s of `mujoco-testspeed` on the same model (MuJoCo envs only)
    pub testspeed_physics_steps_per_s: Option<f64>,
    /// physics steps per env step (MuJoCo envs only)
    pub frame_skip: Option<usize>,
    /// (env steps/s with testspeed's controls × frame_skip) / testspeed's physics steps/s
    pub ratio_to_testspeed: Option<f64>,
}

/// The env benchmark's result.
#[derive(Clone, Debug, Serialize)]
pub struct EnvsReport {
    /// what was benchmarked
    pub bench: &'static str,
    /// one entry per env
    pub envs: Vec<EnvRate>,
}

impl std::fmt::Display for EnvsReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "envs: env steps/s with random actions; Multi-Ant also with testspeed's controls, \
             compared with mujoco-testspeed's physics steps/s / 5"
        )?;
        writeln!(
            f,
            "  {:<14} {:>6} {:>12} {:>12} {:>12} {:>12} {:>7}",
            "env", "agents", "1 thread", "2 threads", "ts controls", "testspeed", "ratio"
        )?;
        for e in &self.envs {
            let ts = e
                .testspeed_physics_steps_per_s
                .map(|v| format!("{v:.0}"))
                .unwrap_or_else(|| "-".into());
            let r = e
                .ratio_to_testspeed
                .map(|v| format!("{v:.3}"))
                .unwrap_or_else(|| "-".into());
            let tc = e
                .steps_per_s_testspeed_controls
                .map(|v| format!("{v:.0}"))
                .unwrap_or_else(|| "-".into());
            writeln!(
                f,
                "  {:<14} {:>6} {:>12.0} {:>12.0} {:>12} {:>12} {:>7}",
                e.env, e.agents, e.steps_per_s_1_thread, e.steps_per_s_2_threads, tc, ts, r
            )?;
        }
        Ok(())
    }
}

/// Steps `env` with random actions for about `seconds`; returns env steps/s.
fn rate(env: &mut dyn MultiAgentEnv, seconds: f64, seed: u64) -> crate::envs::Result<f64> {
    let act_dim = env.spec().act_dim;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut actions = Vec::new();
    let mut alive = env.reset(seed)?.alive.len();
    let mut steps = 0usize;
    let mut episode = 0;
    let start = Instant::now();
    loop {
        for _ in 0..100 {
            actions.clear();
            actions.extend((0..alive * act_dim).map(|_| rng.random_range(-1.0..=1.0)));
            let s = env.step(&actions)?;
            steps += 1;
            alive = s.alive.len();
            if s.done() {
                episode += 1;
                alive = env.reset(seed + episode)?.alive.len();
            }
        }
        if start.elapsed().as_secs_f64() >= seconds {
            break;
        }
    }
    Ok(steps as f64 / start.elapsed().as_secs_f64())
}

/// Steps Multi-Ant with `mujoco-testspeed`'s control pattern (Halton noise of amplitude 0.01
/// around the middle of each ctrlrange, one value per env step) for about `seconds`.
fn rate_testspeed_controls(env: &mut dyn MultiAgentEnv, seconds: f64) -> crate::envs::Result<f64> {
    let act_dim = env.spec().act_dim;
    let mut alive = env.reset(0)?.alive.len();
    let mut actions = Vec::new();
    let mut steps = 0usize;
    let start = Instant::now();
    loop {
        for _ in 0..100 {
            actions.clear();
            actions.extend(
                (0..alive * act_dim)
                    .map(|j| 0.01 * (2.0 * crate::mujoco::halton(steps, j + 2) - 1.0)),
            );
            let s = env.step(&actions)?;
            steps += 1;
            alive = s.alive.len();
            if s.done() {
                alive = env.reset(steps as u64)?.alive.len();
            }
        }
        if start.elapsed().as_secs_f64() >= seconds {
            break;
        }
    }
    Ok(steps as f64 / start.elapsed().as_secs_f64())
}

/// Runs the env benchmark.
pub fn run(opts: &EnvsOptions) -> Result<EnvsReport, BenchError> {
    let mut out = Vec::new();
    for name in &opts.envs {
        let env_err = |e: crate::envs::EnvError| BenchError::Testspeed(format!("{name}: {e}"));
        // one thread
        let mut env = make(name, None).map_err(env_err)?;
        let agents = env.reset(0).map_err(env_err)?.alive.len();
        let one = rate(env.as_mut(), opts.seconds, 1).map_err(env_err)?;
        // two copies on two threads
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .map_err(|e| BenchError::Testspeed(e.to_string()))?;
        let mut v = VecEnv::make(name, None, 2).map_err(env_err)?;
        let rates: Vec<f64> = pool.install(|| {
            use rayon::prelude::*;
            v.envs_mut()
                .par_iter_mut()
                .enumerate()
                .map(|(k, e)| rate(e.as_mut(), opts.seconds, 10 + k as u64).unwrap_or(0.0))
                .collect()
        });
        let two: f64 = rates.iter().sum();
        // the MuJoCo reference, for Multi-Ant
        let (ts, fs, tc) = if name == "multiant" {
            let fs = 5;
            let file = crate::models::Source::resolve("ant")?;
            let path = match &file {
                crate::models::Source::File(p) => p.clone(),
                crate::models::Source::Bundled(n) => {
                    let dir = std::env::temp_dir()
                        .join(format!("smal-bench-envs-{}", std::process::id()));
                    std::fs::create_dir_all(&dir)?;
                    let p = dir.join(n);
                    std::fs::write(&p, crate::models::bundled(n).unwrap_or_default())?;
                    p
                }
            };
            let tc = rate_testspeed_controls(env.as_mut(), opts.seconds).map_err(env_err)?;
            let steps = ((tc * fs as f64 * opts.seconds) as usize).max(1000);
            let ts = testspeed_rate(&path, steps, 0.01)?;
            (Some(ts), Some(fs), Some(tc))
        } else {
            (None, None, None)
        };
        out.push(EnvRate {
            env: name.clone(),
            agents,
            steps_per_s_1_thread: one,
            steps_per_s_2_threads: two,
            steps_per_s_testspeed_controls: tc,
            testspeed_physics_steps_per_s: ts,
            frame_skip: fs,
            ratio_to_testspeed: ts.zip(fs).zip(tc).map(|((t, f), c)| c * f as f64 / t),
        });
    }
    Ok(EnvsReport {
        bench: "envs",
        envs: out,
    })
}

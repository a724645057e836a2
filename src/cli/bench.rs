//! `smal bench`: speed measured against a reference in the same run, reported as ratios.

use crate::bench::envs::{self, EnvsOptions};
use crate::bench::physics::{self, PhysicsOptions};

/// Arguments of `smal bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// which benchmark
    #[command(subcommand)]
    pub what: BenchWhat,
}

/// The benchmarks.
#[derive(Debug, clap::Subcommand)]
pub enum BenchWhat {
    /// MuJoCo stepping through the safe layer vs mujoco-testspeed on the same model.
    Physics {
        /// model file or bundled name
        #[arg(long, default_value = "ant")]
        model: String,
        /// physics steps per run
        #[arg(long, default_value_t = 20_000)]
        steps: usize,
        /// alternating rounds; medians are reported
        #[arg(long, default_value_t = 3)]
        rounds: usize,
        /// also print a one-line JSON summary
        #[arg(long)]
        json: bool,
    },
    /// Forward + backward of the paper's MLP against bare matrix products of the same shapes.
    Nn {
        /// seconds of measurement
        #[arg(long, default_value_t = 2.0)]
        seconds: f64,
        /// batch size
        #[arg(long, default_value_t = 250)]
        batch: usize,
        /// also print a one-line JSON summary
        #[arg(long)]
        json: bool,
    },
    /// SMAL training env-steps/s, updates included, at the default schedule (one update of
    /// batch 250 every 25 env steps); on Waterworld also MADDPG and IC3Net.
    Train {
        /// envs to run (default: waterworld, multiwalker, multiant)
        #[arg(long = "env")]
        envs: Vec<String>,
        /// seconds per env
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// methods to run (smal, maddpg, ic3net, trpo; default: all)
        #[arg(long = "algo", value_parser = ["smal", "maddpg", "ic3net", "trpo"])]
        algos: Vec<String>,
        /// also print a one-line JSON summary
        #[arg(long)]
        json: bool,
    },
    /// Env steps/s with random actions on 1 and 2 threads; Multi-Ant against mujoco-testspeed.
    Envs {
        /// envs to run (default: all)
        #[arg(long = "env")]
        envs: Vec<String>,
        /// seconds per measurement
        #[arg(long, default_value_t = 2.0)]
        seconds: f64,
        /// also print a one-line JSON summary
        #[arg(long)]
        json: bool,
    },
}

/// Runs a benchmark and prints its report (and a JSON line with `--json`).
pub fn run(args: &BenchArgs) -> anyhow::Result<()> {
    match &args.what {
        BenchWhat::Physics {
            model,
            steps,
            rounds,
            json,
        } => {
            let report = physics::run(&PhysicsOptions {
                model: model.clone(),
                steps: *steps,
                rounds: *rounds,
                ..PhysicsOptions::default()
            })?;
            super::outln!("{report}");
            if *json {
                super::outln!("{}", serde_json::to_string(&report)?);
            }
        }
        BenchWhat::Nn {
            seconds,
            batch,
            json,
        } => {
            let report = crate::nn::bench::run(&crate::nn::bench::BenchOptions {
                seconds: *seconds,
                batch: *batch,
                ..crate::nn::bench::BenchOptions::default()
            })?;
            super::outln!("{report}");
            if *json {
                super::outln!("{}", serde_json::to_string(&report)?);
            }
        }
        BenchWhat::Train {
            envs: names,
            seconds,
            algos,
            json,
        } => {
            let wants = |a: &str| algos.is_empty() || algos.iter().any(|x| x == a);
            let names: Vec<String> = if names.is_empty() {
                crate::envs::registry::ALL_ENVS
                    .iter()
                    .map(|s| s.to_string())
                    .collect()
            } else {
                names.clone()
            };
            let mut rows = Vec::new();
            use crate::algos::smal::config::Learner;
            super::outln!("train: env steps/s including updates");
            if wants("smal") {
                super::outln!(
                    "  SMAL ac: batch 250 every 25 steps; pg, the default: rollouts of 1000 \
                     steps, 4 epochs"
                );
            }
            for name in names.iter().filter(|_| wants("smal")) {
                for (label, learner) in [("ac", Learner::Ac), ("pg", Learner::Pg)] {
                    let rate = crate::algos::smal::bench_train(name, learner, *seconds)?;
                    super::outln!("  {name:<14} smal/{label}  {rate:>10.0}");
                    rows.push(serde_json::json!({
                        "env": name, "algo": format!("smal/{label}"), "env_steps_per_s": rate
                    }));
                }
            }
            // MADDPG at the schedule a PyTorch framework uses by default (BenchMARL: batch 128,
            // one update every 10 env steps; about 150 env-steps/s on this machine)
            let waterworld = names.iter().any(|n| n == "waterworld");
            if waterworld && wants("maddpg") {
                // this shared machine's speed varies by up to 1.5× over an hour; the bare
                // product rate measured just before says which phase a figure came from
                let machine = crate::nn::bench::run(&crate::nn::bench::BenchOptions {
                    seconds: 1.0,
                    ..crate::nn::bench::BenchOptions::default()
                })?;
                let rate = crate::algos::maddpg::bench_train("waterworld", *seconds, 128, 10)?;
                super::outln!(
                    "  {:<14} maddpg    {rate:>10.0}  (batch 128 every 10 steps; {:.1}× the \
                     ~150 of a PyTorch framework; bare products here now {:.0} GFLOP/s per \
                     thread)",
                    "waterworld",
                    rate / 150.0,
                    machine.peak_gflops
                );
                rows.push(serde_json::json!({
                    "env": "waterworld", "algo": "maddpg", "batch": 128, "update_every": 10,
                    "env_steps_per_s": rate, "machine_gemm_gflops": machine.peak_gflops
                }));
            }
            // IC3Net at its default schedule: one update per 8000 env steps of whole episodes
            if waterworld && wants("ic3net") {
                let rate = crate::algos::ic3net::bench_train("waterworld", *seconds)?;
                super::outln!(
                    "  {:<14} ic3net    {rate:>10.0}  (one update per 8000 steps)",
                    "waterworld"
                );
                rows.push(serde_json::json!({
                    "env": "waterworld", "algo": "ic3net", "batch_steps": 8000,
                    "env_steps_per_s": rate
                }));
            }
            // PS-TRPO at its default iteration (12 000 agent-steps, then one TRPO update)
            if waterworld && wants("trpo") {
                let rate = crate::algos::trpo::bench_train("waterworld", *seconds)?;
                super::outln!(
                    "  {:<14} trpo      {rate:>10.0}  (12 000 agent-steps per iteration)",
                    "waterworld"
                );
                rows.push(serde_json::json!({
                    "env": "waterworld", "algo": "trpo", "batch": 12_000,
                    "env_steps_per_s": rate
                }));
            }
            if *json {
                super::outln!("{}", serde_json::json!({ "bench": "train", "runs": rows }));
            }
        }
        BenchWhat::Envs {
            envs: names,
            seconds,
            json,
        } => {
            let mut opts = EnvsOptions {
                seconds: *seconds,
                ..EnvsOptions::default()
            };
            if !names.is_empty() {
                opts.envs = names.clone();
            }
            let report = envs::run(&opts)?;
            super::outln!("{report}");
            if *json {
                super::outln!("{}", serde_json::to_string(&report)?);
            }
        }
    }
    Ok(())
}

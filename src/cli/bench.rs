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
    /// Training env-steps/s, updates included, of every registered algorithm at its benchmark
    /// schedule (SMAL: both learners; MADDPG: batch 128 every 10 steps; IC3Net: one update per
    /// 8000 steps; PS-TRPO: 12 000 agent-steps per iteration).
    Train {
        /// envs to run (default: waterworld, multiwalker, multiant)
        #[arg(long = "env")]
        envs: Vec<String>,
        /// seconds per env and schedule
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// methods to run (smal, maddpg, ic3net, trpo; default: all)
        #[arg(long = "algo", value_parser = super::train::algo_name)]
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
            let names: Vec<String> = if names.is_empty() {
                crate::envs::registry::ALL_ENVS
                    .iter()
                    .map(|s| s.to_string())
                    .collect()
            } else {
                names.clone()
            };
            let mut rows = Vec::new();
            super::outln!("train: env steps/s including updates");
            for kind in crate::algos::registry::ALL {
                if !(algos.is_empty() || algos.iter().any(|a| a == kind.name())) {
                    continue;
                }
                for name in &names {
                    for fig in kind.bench(name, *seconds)? {
                        super::outln!(
                            "  {name:<14} {:<10} {:>10.0}  ({})",
                            fig.algo,
                            fig.env_steps_per_s,
                            fig.note
                        );
                        let mut row = serde_json::json!({
                            "env": name, "algo": fig.algo, "env_steps_per_s": fig.env_steps_per_s
                        });
                        if let (Some(r), Some(d)) = (row.as_object_mut(), fig.detail.as_object()) {
                            r.extend(d.clone());
                        }
                        rows.push(row);
                    }
                }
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

//! `smal rollout`: drive any env with a fixed policy and record every step.

use crate::envs::registry;
use crate::envs::rollout::{mean_std, rollout, ActionOrder, Policy};
use crate::visual::{record_rollout, McapRecorder};
use anyhow::Context;
use std::io::Write;

/// Arguments of `smal rollout`.
#[derive(Debug, clap::Args)]
pub struct RolloutArgs {
    /// env name (waterworld, multiwalker, multiant) or a model file
    #[arg(long)]
    pub env: String,
    /// TOML file with the env's config (keys of the env's config table)
    #[arg(long)]
    pub config: Option<std::path::PathBuf>,
    /// zero, random, or actions:FILE.csv (a recorded rollout)
    #[arg(long, default_value = "random")]
    pub policy: String,
    /// order of the a0, a1, … columns of actions:FILE.csv: `agent` (an agent's action slots,
    /// one row per step and agent) or `actuator` (the model's actuators in its order, one row
    /// per step, as Gymnasium records actions); `act/<actuator>` columns are read by name
    #[arg(long, value_enum, default_value_t = ActionOrder::Agent)]
    pub action_order: ActionOrder,
    /// number of episodes
    #[arg(long, default_value_t = 1)]
    pub episodes: usize,
    /// seed of the first episode's stream
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// CSV file with one row per step and agent
    #[arg(long)]
    pub out: Option<std::path::PathBuf>,
    /// also print the per-episode summary as JSON
    #[arg(long)]
    pub json: bool,
    /// also record the episodes as one MCAP file (open it in Foxglove)
    #[arg(long)]
    pub record: Option<std::path::PathBuf>,
    /// video options
    #[command(flatten)]
    pub video: super::record::VideoArgs,
}

/// Runs the rollout and prints mean ± std of the team return.
pub fn run(args: &RolloutArgs) -> anyhow::Result<()> {
    let config = match &args.config {
        Some(p) => Some(
            std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?,
        ),
        None => None,
    };
    // the same file as `smal train --config` works too: use its [env] table (none: the
    // env's defaults); any other file is the env's own config
    let config = match config {
        Some(text) => match toml::from_str::<toml::Table>(&text) {
            Ok(t) => match t.get("env") {
                Some(toml::Value::Table(env)) => Some(toml::to_string(env)?),
                _ if is_train_config(&t) => None,
                _ => Some(text),
            },
            Err(_) => Some(text),
        },
        None => None,
    };
    let mut env = registry::make(&args.env, config.as_deref())
        .with_context(|| format!("cannot build env {:?}", args.env))?;
    let policy = Policy::parse(&args.policy, args.action_order)?;
    let mut file = match &args.out {
        Some(p) => Some(std::io::BufWriter::new(
            std::fs::File::create(p).with_context(|| format!("cannot create {}", p.display()))?,
        )),
        None => None,
    };
    let spec = env.spec().clone();
    let mut mcap = match &args.record {
        Some(p) => {
            let meta = std::collections::BTreeMap::from([
                ("command".to_string(), "smal rollout".to_string()),
                ("policy".to_string(), args.policy.clone()),
                ("seed".to_string(), args.seed.to_string()),
                ("episodes".to_string(), args.episodes.to_string()),
            ]);
            Some(McapRecorder::create(p, &meta)?)
        }
        None => None,
    };
    let mut video = args.video.writer()?;
    let csv = file.as_mut().map(|w| w as &mut dyn Write);
    let episodes = if mcap.is_some() || video.is_some() {
        let keep_model = video.is_some();
        let mut sinks = crate::visual::sinks(&mut mcap, &mut video);
        record_rollout(
            env,
            &policy,
            args.episodes,
            args.seed,
            csv,
            keep_model,
            &mut sinks,
        )?
    } else {
        rollout(env.as_mut(), &policy, args.episodes, args.seed, csv)?
    };
    if let Some(mut w) = file {
        w.flush()?;
    }
    let returns: Vec<f64> = episodes.iter().map(|e| e.team_return).collect();
    let lengths: Vec<f64> = episodes.iter().map(|e| e.steps as f64).collect();
    let (m, s) = mean_std(&returns);
    let (lm, _) = mean_std(&lengths);
    super::outln!(
        "{} policy={} episodes={} seed={}: team return {m:.3} ± {s:.3}, length {lm:.1}",
        spec.name,
        args.policy,
        args.episodes,
        args.seed
    );
    for (k, t) in spec.reward_terms.iter().enumerate() {
        let v: Vec<f64> = episodes.iter().map(|e| e.term_returns[k]).collect();
        let (tm, ts) = mean_std(&v);
        super::outln!("  reward/{t}: {tm:.3} ± {ts:.3}");
    }
    for (k, m) in spec.task_metrics.iter().enumerate() {
        let v: Vec<f64> = episodes.iter().map(|e| e.task[k]).collect();
        let (tm, ts) = mean_std(&v);
        super::outln!("  task/{} ({}): {tm:.3} ± {ts:.3}", m.name, m.unit);
    }
    super::outln!(
        "  spaces: up to {} agents, obs {}, act {} in [-1, 1], dt {} s, max_steps {}",
        spec.max_agents,
        spec.obs_dim,
        spec.act_dim,
        spec.dt,
        spec.max_steps
    );
    if args.json {
        super::outln!("{}", serde_json::to_string(&episodes)?);
    }
    if let Some(m) = &mcap {
        super::record::print_summary(m.summary())?;
    }
    if let Some(v) = &video {
        super::record::print_video(v)?;
    }
    Ok(())
}

/// Whether a parsed file is a `smal train --config` file (it has a `[run]`, `[algo]` or an
/// algorithm's table) rather than an env's config.
fn is_train_config(t: &toml::Table) -> bool {
    let algo_tables = crate::algos::registry::tables();
    t.iter().any(|(k, v)| {
        v.is_table() && (k == "run" || k == "algo" || algo_tables.contains(&k.as_str()))
    })
}

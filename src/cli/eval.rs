//! `smal eval`: the deterministic policy (mean action, deterministic gate) of a checkpoint or
//! of a run directory's newest checkpoint, of whichever algorithm wrote it (SMAL, MADDPG,
//! C-MADDPG, IC3Net or PS-TRPO), or with `--sample` the policy training acts with (sampled
//! actions and gates: CleanRL's evaluation protocol); mean ± std of the team return, of each
//! task metric and of the edge count (0 without a graph), and a per-episode CSV
//! `episode,length,team_return,task/<name>…,edges`.

use super::outln;
use crate::algos::core::{evaluate_with, summarize, EvalPolicy};
use crate::algos::registry;
use crate::visual::{record_algorithm, McapDir};
use anyhow::Context;
use std::path::PathBuf;

/// Arguments of `smal eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// a run directory (its newest checkpoint) or a checkpoint file
    pub run: PathBuf,
    /// episodes to run
    #[arg(long, default_value_t = 10)]
    pub episodes: usize,
    /// seed of the evaluation episodes (the env streams and, with `--sample`, the noise)
    #[arg(long, default_value_t = 12345)]
    pub seed: u64,
    /// act with sampled actions and gates (the training distribution; MADDPG: its exploration
    /// noise at the checkpoint's scale) instead of the mean
    #[arg(long)]
    pub sample: bool,
    /// per-episode CSV (default: `eval_<seed>.csv` beside the checkpoint)
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// also keep one MCAP recording per episode, `DIR/episode_<k>.mcap` (for Foxglove)
    #[arg(long)]
    pub record: Option<PathBuf>,
}

/// The policy of a `--sample` flag.
pub fn policy(sample: bool) -> EvalPolicy {
    if sample {
        EvalPolicy::Sample
    } else {
        EvalPolicy::Mean
    }
}

/// Runs `smal eval`.
pub fn run(args: &EvalArgs) -> anyhow::Result<()> {
    let policy = policy(args.sample);
    let ckpt = super::record::checkpoint_of(&args.run)?;
    let mut tr =
        registry::restore(&ckpt).with_context(|| format!("checkpoint {}", ckpt.display()))?;
    let (algo, step) = (tr.name(), tr.counters().step);
    let mut recorded = None;
    let ev = match &args.record {
        // the same episodes as `evaluate`, played on a tapped env
        Some(dir) => {
            let meta = std::collections::BTreeMap::from([
                ("command".to_string(), "smal eval".to_string()),
                ("checkpoint".to_string(), ckpt.display().to_string()),
                ("algorithm".to_string(), algo.to_string()),
                ("step".to_string(), step.to_string()),
                ("seed".to_string(), args.seed.to_string()),
                ("policy".to_string(), policy.name().to_string()),
            ]);
            let mut sink = McapDir::create(dir, &meta)?;
            let rows = record_algorithm(
                tr.as_mut(),
                args.episodes,
                args.seed,
                policy,
                false,
                &mut [&mut sink],
            )
            .with_context(|| format!("record {}", ckpt.display()))?;
            recorded = Some(sink.written);
            summarize(tr.task_metrics(), &rows)
        }
        None => evaluate_with(tr.as_mut(), args.episodes, args.seed, policy)?,
    };
    let out = args.out.clone().unwrap_or_else(|| {
        ckpt.parent()
            .unwrap_or(std::path::Path::new("."))
            .join(format!("eval_{}.csv", args.seed))
    });
    let mut csv = String::from("episode,length,team_return");
    for name in &ev.task_names {
        csv.push_str(&format!(",task/{name}"));
    }
    csv.push_str(",edges,physics_faults\n");
    for (k, ((((r, e), l), task), f)) in ev
        .returns
        .iter()
        .zip(&ev.edges)
        .zip(&ev.lengths)
        .zip(&ev.task)
        .zip(&ev.physics_faults)
        .enumerate()
    {
        csv.push_str(&format!("{k},{l},{r:?}"));
        for v in task {
            csv.push_str(&format!(",{v:?}"));
        }
        csv.push_str(&format!(",{e:?},{f}\n"));
    }
    crate::record::atomic_write(&out, csv.as_bytes())?;
    outln!(
        "{algo} checkpoint {} (step {step}), {} policy",
        ckpt.display(),
        policy.name()
    );
    outln!(
        "return {:.4} ± {:.4}   edges {:.3} ± {:.3}   over {}",
        ev.return_mean,
        ev.return_std,
        ev.edges_mean,
        ev.edges_std,
        super::count(args.episodes, "episode")
    );
    for ((name, m), sd) in ev.task_names.iter().zip(&ev.task_mean).zip(&ev.task_std) {
        outln!("  task/{name}: {m:.4} ± {sd:.4}");
    }
    let faults = ev.physics_faults.iter().filter(|&&f| f > 0).count();
    if faults > 0 {
        outln!(
            "warning: the physics blew up in {faults} of {} (they were truncated)",
            super::count(args.episodes, "episode")
        );
    }
    outln!("per-episode CSV {}", out.display());
    if let (Some(dir), Some(files)) = (&args.record, &recorded) {
        let messages: u64 = files.iter().map(|f| f.messages).sum();
        outln!(
            "recordings {}: {} episode_<k>.mcap, {messages} messages (open them in Foxglove)",
            dir.display(),
            super::count(files.len(), "file")
        );
    }
    Ok(())
}

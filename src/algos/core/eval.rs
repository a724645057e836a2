//! One evaluation loop for every algorithm: deterministic (or sampled) episodes, mean ± std.

use super::run::mean_std;
use super::{Algorithm, EvalPolicy, Result};
use serde::Serialize;

/// Mean ± std of evaluation episodes.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EvalSummary {
    /// team return per episode
    pub returns: Vec<f64>,
    /// mean non-zero edges per episode (0 without a graph)
    pub edges: Vec<f64>,
    /// episode lengths
    pub lengths: Vec<usize>,
    /// physics blow-ups per episode (0 or 1: a blow-up truncates the episode)
    pub physics_faults: Vec<u64>,
    /// names of the env's task metrics (the `task/<name>` columns)
    pub task_names: Vec<String>,
    /// the task metrics of each episode, shape (episodes, n_task), units of the env's spec
    pub task: Vec<Vec<f64>>,
    /// mean over episodes of each task metric, shape (n_task,)
    pub task_mean: Vec<f64>,
    /// standard deviation over episodes of each task metric, shape (n_task,)
    pub task_std: Vec<f64>,
    /// mean of `returns`
    pub return_mean: f64,
    /// standard deviation of `returns`
    pub return_std: f64,
    /// mean of `edges`
    pub edges_mean: f64,
    /// standard deviation of `edges`
    pub edges_std: f64,
}

/// Runs `episodes` episodes with the deterministic policy, episode k seeded from
/// `copy_seed(seed, k)`; the trainer's state is left as it was.
pub fn evaluate(tr: &mut dyn Algorithm, episodes: usize, seed: u64) -> Result<EvalSummary> {
    evaluate_with(tr, episodes, seed, EvalPolicy::Mean)
}

/// [`evaluate`] acting with `policy`.
pub fn evaluate_with(
    tr: &mut dyn Algorithm,
    episodes: usize,
    seed: u64,
    policy: EvalPolicy,
) -> Result<EvalSummary> {
    let mut rows = Vec::with_capacity(episodes);
    for k in 0..episodes as u64 {
        rows.push(tr.eval_episode(seed, k, policy)?);
    }
    Ok(summarize(tr.task_metrics(), &rows))
}

/// Mean ± std over evaluation episodes' rows (from [`evaluate`], or any loop over
/// [`Algorithm::eval_episode`] / [`Algorithm::eval_trace`]); `task_names` as
/// [`Algorithm::task_metrics`].
pub fn summarize(task_names: Vec<String>, rows: &[super::EpisodeRow]) -> EvalSummary {
    let returns: Vec<f64> = rows.iter().map(|r| r.team_return).collect();
    let edges: Vec<f64> = rows.iter().map(|r| r.edges).collect();
    let lengths: Vec<usize> = rows.iter().map(|r| r.length).collect();
    let physics_faults: Vec<u64> = rows.iter().map(|r| r.physics_faults).collect();
    let task: Vec<Vec<f64>> = rows.iter().map(|r| r.task.clone()).collect();
    let (return_mean, return_std) = mean_std(&returns);
    let (edges_mean, edges_std) = mean_std(&edges);
    let (task_mean, task_std) = (0..task_names.len())
        .map(|m| mean_std(&task.iter().map(|t| t[m]).collect::<Vec<_>>()))
        .unzip();
    EvalSummary {
        returns,
        edges,
        lengths,
        physics_faults,
        task_names,
        task,
        task_mean,
        task_std,
        return_mean,
        return_std,
        edges_mean,
        edges_std,
    }
}

//! One evaluation loop for every algorithm: deterministic episodes, mean ± std.

use super::run::mean_std;
use super::{Algorithm, Result};
use serde::Serialize;

/// Mean ± std of deterministic evaluation episodes.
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
    let (mut returns, mut edges, mut lengths) = (Vec::new(), Vec::new(), Vec::new());
    let (mut task, mut physics_faults) = (Vec::new(), Vec::new());
    for k in 0..episodes as u64 {
        let row = tr.eval_episode(seed, k)?;
        physics_faults.push(row.physics_faults);
        returns.push(row.team_return);
        edges.push(row.edges);
        lengths.push(row.length);
        task.push(row.task);
    }
    let (return_mean, return_std) = mean_std(&returns);
    let (edges_mean, edges_std) = mean_std(&edges);
    let task_names = tr.task_metrics();
    let (task_mean, task_std) = (0..task_names.len())
        .map(|m| mean_std(&task.iter().map(|t| t[m]).collect::<Vec<_>>()))
        .unzip();
    Ok(EvalSummary {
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
    })
}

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
    for k in 0..episodes as u64 {
        let row = tr.eval_episode(seed, k)?;
        returns.push(row.team_return);
        edges.push(row.edges);
        lengths.push(row.length);
    }
    let (return_mean, return_std) = mean_std(&returns);
    let (edges_mean, edges_std) = mean_std(&edges);
    Ok(EvalSummary {
        returns,
        edges,
        lengths,
        return_mean,
        return_std,
        edges_mean,
        edges_std,
    })
}

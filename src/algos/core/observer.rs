//! The rows a training loop emits ([`EpisodeRow`], [`UpdateRow`] with named [`Metrics`]) and
//! the [`Observer`] that receives them with the checkpoints.

use super::Result;

/// One finished episode.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeRow {
    /// episode index from 0
    pub episode: u64,
    /// env steps taken in the run when it ended
    pub step: u64,
    /// its length in env steps
    pub length: usize,
    /// Σ over agents and steps of the raw rewards
    pub team_return: f64,
    /// team return / number of distinct agents that took part
    pub agent_return: f64,
    /// Σ over agents and steps of each reward term (the env's `reward_terms` order)
    pub terms: Vec<f64>,
    /// the episode's task metrics (the env's `task_metrics` order, units there): each the
    /// sum or the mean over steps of [`crate::envs::Step::task`]
    /// ([`crate::envs::EnvSpec::episode_task`])
    pub task: Vec<f64>,
    /// mean over steps of the number of non-zero edges (0 without a graph)
    pub edges: f64,
    /// steps on which the physics blew up (a non-finite state, or MuJoCo's bad qpos, qvel or
    /// qacc): 0 or 1, since a blow-up truncates the episode
    pub physics_faults: u64,
}

/// Named scalars of one update, in the order of the algorithm's
/// [`super::Algorithm::update_columns`] (the way Brax's losses return a metrics dictionary).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Metrics(pub Vec<(&'static str, f64)>);

impl Metrics {
    /// Appends `name = value`.
    pub fn push(&mut self, name: &'static str, value: f64) -> &mut Self {
        self.0.push((name, value));
        self
    }

    /// The value named `name`, if present.
    pub fn get(&self, name: &str) -> Option<f64> {
        self.0.iter().find(|(n, _)| *n == name).map(|(_, v)| *v)
    }

    /// The names, in order.
    pub fn names(&self) -> Vec<&'static str> {
        self.0.iter().map(|(n, _)| *n).collect()
    }
}

impl<const N: usize> From<[(&'static str, f64); N]> for Metrics {
    fn from(pairs: [(&'static str, f64); N]) -> Self {
        Metrics(pairs.to_vec())
    }
}

/// One update.
#[derive(Clone, Debug, PartialEq)]
pub struct UpdateRow {
    /// update index from 0
    pub update: u64,
    /// env steps taken when it ran
    pub step: u64,
    /// the update's named scalars (the columns of `updates.csv` between `step` and `sps`)
    pub metrics: Metrics,
    /// env steps per second of wall time since the last update row (not deterministic)
    pub sps: f64,
}

/// Where the training loop sends what it produces.
pub trait Observer {
    /// An episode ended.
    fn episode(&mut self, row: &EpisodeRow) -> Result<()>;
    /// An update ran.
    fn update(&mut self, row: &UpdateRow) -> Result<()>;
    /// A checkpoint is due: `bytes` is the file; `resumable` is true at episode boundaries.
    fn checkpoint(&mut self, step: u64, bytes: Vec<u8>, resumable: bool) -> Result<()>;
    /// Called after every env step (for progress display).
    fn progress(&mut self, _step: u64, _total: u64) {}
    /// Whether checkpoints should be built at all (false skips their serialisation).
    fn wants_checkpoints(&self) -> bool {
        true
    }
}

/// An observer that drops everything (benchmarks).
pub struct NullObserver;

impl Observer for NullObserver {
    fn episode(&mut self, _: &EpisodeRow) -> Result<()> {
        Ok(())
    }
    fn update(&mut self, _: &UpdateRow) -> Result<()> {
        Ok(())
    }
    fn checkpoint(&mut self, _: u64, _: Vec<u8>, _: bool) -> Result<()> {
        Ok(())
    }
    fn wants_checkpoints(&self) -> bool {
        false
    }
}

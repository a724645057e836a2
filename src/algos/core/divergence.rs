//! [`DivergenceWatch`]: notices a value function that diverges, from the rows of
//! `updates.csv`, so that a run whose critic has blown up says so in its log.
//!
//! Only a non-finite loss stops a run (the learners refuse NaN). A critic can also diverge
//! while staying finite: C-MADDPG's critic on Multi-Ant went from a loss of about 2 to 4e22
//! within 100 000 env steps, MADDPG's on Multi-Walker from about 13 to 1e20 (docs/results.md),
//! and what the policy learned from there on was worthless, with nothing in the log to say so.
//!
//! The watch cuts each value-fitting loss column into blocks of [`BLOCK`] updates and compares
//! each block's median with the median of the [`REFERENCE_BLOCKS`] block medians before it; a
//! block over [`FACTOR`] times that reference is a divergence, reported once per column.
//! Medians make it blind to single spikes (PS-TRPO's baseline fit jumps 30 000-fold for one
//! update on Waterworld and is back the next), and the long reference keeps a steady climb
//! (a factor 2 every 20 updates) from dragging its own yardstick along. Measured on every
//! `updates.csv` of the benchmarks (docs/results/ and their full-length originals): the
//! healthy runs' worst block is 325 times its reference; the three diverging critics
//! (C-MADDPG on Multi-Ant and on Multi-Walker with `terminate_on_fall`, MADDPG on
//! Multi-Walker) pass 10 000 at 1.53M, 195k and 2.19M env steps, on their way to 1e20 and
//! more. A resumed run starts its history afresh.

use std::collections::VecDeque;

use super::Metrics;

/// The value-fitting loss columns of the algorithms' `updates.csv`: the critics' squared TD
/// error (SMAL, MADDPG, C-MADDPG), IC3Net's value loss, PS-TRPO's baseline fit.
pub const WATCHED: [&str; 3] = ["critic_loss", "value_loss", "baseline_mse"];

/// Updates per block.
pub const BLOCK: usize = 50;

/// Block medians the reference is the median of (the most recent ones before the block
/// judged): 2 000 updates.
pub const REFERENCE_BLOCKS: usize = 40;

/// Blocks before the first one judged.
pub const MIN_BLOCKS: usize = 2;

/// A block median this many times the reference is a divergence.
pub const FACTOR: f64 = 1e4;

/// A reference below this is read as this (a loss near 0, e.g. a critic fitted to a zero
/// reward, makes any small rise look like a huge factor).
pub const FLOOR: f64 = 1e-3;

/// One watched column that diverged.
#[derive(Clone, Debug, PartialEq)]
pub struct Divergence {
    /// the column's name in `updates.csv`
    pub column: &'static str,
    /// the median |loss| of the block that tripped the watch
    pub value: f64,
    /// the median of the block medians before it (at least [`FLOOR`])
    pub reference: f64,
}

impl Divergence {
    /// The warning for the run's log; `update` and `step` locate the block's last row.
    pub fn message(&self, update: u64, step: u64) -> String {
        format!(
            "warning: {col} has diverged: its median over the {BLOCK} updates to update \
             {update} (env step {step}) is {:.3e}, over {FACTOR:.0e} times its level of \
             {:.3} over the updates before. A policy trained on this critic from here on is \
             not to be trusted; a lower critic learning rate or a tighter max_grad_norm \
             usually helps. This warning is not repeated for {col}",
            self.value,
            self.reference,
            col = self.column
        )
    }
}

/// The recent history of each watched column and whether it has warned.
#[derive(Debug, Default)]
pub struct DivergenceWatch {
    columns: Vec<Column>,
}

#[derive(Debug)]
struct Column {
    name: &'static str,
    /// |loss| of the block in progress
    block: Vec<f64>,
    /// medians of the last [`REFERENCE_BLOCKS`] complete blocks
    medians: VecDeque<f64>,
    warned: bool,
}

impl DivergenceWatch {
    /// A watch with no history.
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes one update's metrics; returns the columns that diverged at this update (each
    /// column at most once per watch).
    pub fn observe(&mut self, metrics: &Metrics) -> Vec<Divergence> {
        let mut out = Vec::new();
        for &(name, value) in &metrics.0 {
            if !WATCHED.contains(&name) || !value.is_finite() {
                continue;
            }
            let i = match self.columns.iter().position(|c| c.name == name) {
                Some(i) => i,
                None => {
                    self.columns.push(Column {
                        name,
                        block: Vec::with_capacity(BLOCK),
                        medians: VecDeque::with_capacity(REFERENCE_BLOCKS + 1),
                        warned: false,
                    });
                    self.columns.len() - 1
                }
            };
            let col = &mut self.columns[i];
            col.block.push(value.abs());
            if col.block.len() < BLOCK {
                continue;
            }
            let m = median(&mut col.block);
            col.block.clear();
            if !col.warned && col.medians.len() >= MIN_BLOCKS {
                let mut before: Vec<f64> = col.medians.iter().copied().collect();
                let reference = median(&mut before).max(FLOOR);
                if m > FACTOR * reference {
                    col.warned = true;
                    out.push(Divergence {
                        column: name,
                        value: m,
                        reference,
                    });
                }
            }
            col.medians.push_back(m);
            if col.medians.len() > REFERENCE_BLOCKS {
                col.medians.pop_front();
            }
        }
        out
    }
}

/// The median of `v` (the upper one of an even count), sorting it; 0 when empty.
fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(loss: f64) -> Metrics {
        Metrics::from([("critic_loss", loss), ("actor_loss", -1e30)])
    }

    /// Feeds `losses`; the update indices at which a warning came.
    fn warnings(w: &mut DivergenceWatch, losses: impl IntoIterator<Item = f64>) -> Vec<usize> {
        let mut at = Vec::new();
        for (i, loss) in losses.into_iter().enumerate() {
            if !w.observe(&row(loss)).is_empty() {
                at.push(i);
            }
        }
        at
    }

    #[test]
    fn a_steady_climb_warns_once() {
        let mut w = DivergenceWatch::new();
        // a noisy but healthy critic (losses 1-4, a 100-fold spike now and then), then
        // C-MADDPG's course on Multi-Ant: the loss doubles every 20 updates to 4e22
        let healthy = (0..3000).map(|i| {
            if i % 97 == 50 {
                300.0
            } else {
                1.0 + (i % 4) as f64
            }
        });
        let climb = (0..1500).map(|i| (3.0 * 2f64.powf(i as f64 / 20.0)).min(4e22));
        let at = warnings(&mut w, healthy.chain(climb));
        assert_eq!(at.len(), 1, "{at:?}");
        // 10 000-fold of the level 3 is passed by update 3000 + 20·log2(1e4) ≈ 3266; the
        // block ends by 3300
        assert!((3250..3300).contains(&at[0]), "{at:?}");
    }

    #[test]
    fn single_spikes_and_slow_growth_do_not_warn() {
        let mut w = DivergenceWatch::new();
        // PS-TRPO's baseline on Waterworld: 1-2, one update at 64 531 every 60
        let spikes = (0..1000).map(|i| if i % 60 == 7 { 64_531.0 } else { 1.5 });
        // a critic whose loss grows 1000-fold over 5 000 updates as the rewards grow
        let growth = (0..5000).map(|i| 1.5 * 1000f64.powf(i as f64 / 5000.0));
        assert!(warnings(&mut w, spikes.chain(growth)).is_empty());
    }

    #[test]
    fn the_message_names_the_column_and_step() {
        let d = Divergence {
            column: "critic_loss",
            value: 2.8e6,
            reference: 98.1,
        };
        let text = d.message(61_390, 1_534_975);
        assert!(text.contains("critic_loss has diverged"), "{text}");
        assert!(text.contains("env step 1534975"), "{text}");
        assert!(text.contains("2.800e6"), "{text}");
    }

    #[test]
    fn a_reference_near_zero_is_floored() {
        let mut w = DivergenceWatch::new();
        let col = |v: f64| Metrics::from([("value_loss", v)]);
        for _ in 0..MIN_BLOCKS * BLOCK {
            assert!(w.observe(&col(0.0)).is_empty());
        }
        // floor 1e-3: a block at 5 is under 1e4 x 1e-3 = 10, one at 11 is over
        let mut hits = 0;
        for _ in 0..BLOCK {
            hits += w.observe(&col(5.0)).len();
        }
        assert_eq!(hits, 0);
        for _ in 0..BLOCK {
            hits += w.observe(&col(11.0)).len();
        }
        assert_eq!(hits, 1);
    }
}

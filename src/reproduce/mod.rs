//! `smal reproduce`: the paper's experiments (Tables 1-2, Figures 3-6) as bundled sweeps at
//! three budgets, and the reports drawn from whatever runs have finished.
//!
//! Each experiment is one sweep per env, generated here from the experiment's axes and the
//! budget ([`sweep_text`]: a readable sweep file, the same format as `configs/sweeps/`), run
//! in `DIR/<exp>/<env>/` by [`crate::sweep::local`], and one report ([`report`]) written to
//! `DIR/<exp>/`. Per env because the episode-length key differs (`max_cycles` for Waterworld
//! and Multi-Walker, `max_steps` for Multi-Ant) and a sweep's `[env]` table is shared by its
//! runs. The paper's own numbers live in [`paper`]. What this module does not do: train (the
//! sweep's child processes do) or draw (it fills [`crate::plot`]'s inputs).

pub mod paper;
pub mod report;

use std::path::{Path, PathBuf};

use crate::sweep::{Status, Sweep, SweepFile};

/// Errors of the reproduction: its sweeps, figures, env rollouts and files.
#[derive(Debug, thiserror::Error)]
pub enum ReproduceError {
    /// A sweep could not be planned, run or collected.
    #[error(transparent)]
    Sweep(#[from] crate::sweep::SweepError),
    /// A figure could not be drawn.
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
    /// A checkpoint could not be evaluated (Figure 6).
    #[error(transparent)]
    Algo(#[from] crate::algos::core::AlgoError),
    /// An env could not be built or stepped (the random policy of Figure 4).
    #[error(transparent)]
    Env(#[from] crate::envs::EnvError),
    /// Run files could not be read.
    #[error(transparent)]
    Record(#[from] crate::record::RecordError),
    /// Reading or writing a report file failed.
    #[error("{path}: {error}")]
    Io {
        /// the file
        path: PathBuf,
        /// the error
        error: std::io::Error,
    },
}

/// Result type of the reproduction.
pub type Result<T> = std::result::Result<T, ReproduceError>;

pub(crate) fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> ReproduceError + '_ {
    move |error| ReproduceError::Io {
        path: path.to_path_buf(),
        error,
    }
}

/// The three envs of the paper, in its column order.
pub const ENVS: [&str; 3] = ["waterworld", "multiwalker", "multiant"];

/// SMAL and the four baselines, in the order of Figures 3 and 4.
pub const METHODS: [&str; 5] = ["smal", "maddpg", "cmaddpg", "ic3net", "trpo"];

/// The ten λ values of Figure 5: 0, then nine log-spaced from 10⁻³ to 10 (half decades).
pub const LAMBDAS: [f64; 10] = [
    0.0, 0.001, 0.00316, 0.01, 0.0316, 0.1, 0.316, 1.0, 3.16, 10.0,
];

/// The seed of Figure 6's evaluation episode.
pub const TRACE_SEED: u64 = 12345;

/// One of the paper's experiments.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Experiment {
    /// Table 1: shared messages × shared rewards on the three envs
    Table1,
    /// Table 2: the learned graph against a mean (uniform, fully connected) graph
    Table2,
    /// Figure 3: learning curves of SMAL and the four baselines on Waterworld
    Fig3,
    /// Figure 4: final returns normalised by SMAL's, per env
    Fig4,
    /// Figure 5: edges against return for ten values of λ, per env
    Fig5,
    /// Figure 6: one Waterworld episode at λ = 1, positions beside the inferred graph
    Fig6,
}

impl Experiment {
    /// Every experiment, in the paper's order.
    pub const ALL: [Experiment; 6] = [
        Experiment::Table1,
        Experiment::Table2,
        Experiment::Fig3,
        Experiment::Fig4,
        Experiment::Fig5,
        Experiment::Fig6,
    ];

    /// The name of its folder and report files (`table1`, `fig3`, …).
    pub fn name(self) -> &'static str {
        match self {
            Experiment::Table1 => "table1",
            Experiment::Table2 => "table2",
            Experiment::Fig3 => "fig3",
            Experiment::Fig4 => "fig4",
            Experiment::Fig5 => "fig5",
            Experiment::Fig6 => "fig6",
        }
    }

    /// The envs it runs on (one sweep each).
    pub fn envs(self) -> &'static [&'static str] {
        match self {
            Experiment::Fig3 | Experiment::Fig6 => &ENVS[..1],
            _ => &ENVS,
        }
    }
}

/// How much training each run gets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Budget {
    /// every experiment in well under 3 minutes on 2 cores: 400 env steps, episodes of 50
    /// steps, 2 seeds; checks the machinery, learns nothing (the test suite runs it)
    Smoke,
    /// `all` in under 2 hours on 2 cores: 60 000 env steps, episodes of 500, 3 seeds
    Quick,
    /// the paper's A.2: SMAL's `paper` preset, the baselines' publication presets,
    /// 2 000 000 env steps, episodes of 500, 10 seeds
    Paper,
}

/// The numbers behind a [`Budget`].
#[derive(Clone, Debug, PartialEq)]
pub struct BudgetPlan {
    /// env steps of every run
    pub steps: u64,
    /// the seeds of every group
    pub seeds: Vec<u64>,
    /// episode length in env steps (`max_cycles`, or `max_steps` for Multi-Ant)
    pub episode: usize,
    /// episodes of the random policy behind Figure 4's normalisation
    pub random_episodes: usize,
    /// SMAL's `paper` preset and the baselines' publication presets
    pub paper_presets: bool,
}

impl Budget {
    /// The name (`smoke`, `quick`, `paper`).
    pub fn name(self) -> &'static str {
        match self {
            Budget::Smoke => "smoke",
            Budget::Quick => "quick",
            Budget::Paper => "paper",
        }
    }

    /// Its numbers.
    pub fn plan(self) -> BudgetPlan {
        match self {
            Budget::Smoke => BudgetPlan {
                steps: 400,
                seeds: vec![0, 1],
                episode: 50,
                random_episodes: 2,
                paper_presets: false,
            },
            Budget::Quick => BudgetPlan {
                steps: 60_000,
                seeds: vec![0, 1, 2],
                episode: 500,
                random_episodes: 10,
                paper_presets: false,
            },
            Budget::Paper => BudgetPlan {
                steps: 2_000_000,
                seeds: (0..10).collect(),
                episode: 500,
                random_episodes: 10,
                paper_presets: true,
            },
        }
    }
}

/// The `[env]` table of an env at a budget: the episode length, and on Multi-Walker
/// `terminate_on_fall = true` (PettingZoo's default: a fall ends the episode for all, so the
/// agent set is fixed, which C-MADDPG needs; every method gets the same env).
pub fn env_table(env: &str, plan: &BudgetPlan) -> String {
    match env {
        "multiant" => format!("max_steps = {}\n", plan.episode),
        "multiwalker" => format!("max_cycles = {}\nterminate_on_fall = true\n", plan.episode),
        _ => format!("max_cycles = {}\n", plan.episode),
    }
}

fn toml_list<T: std::fmt::Display>(xs: &[T]) -> String {
    let items: Vec<String> = xs.iter().map(|x| x.to_string()).collect();
    format!("[{}]", items.join(", "))
}

/// The sweep file of experiment `exp` on `env` at `plan`, as text.
pub fn sweep_text(exp: Experiment, env: &str, plan: &BudgetPlan) -> String {
    let mut smal = String::new();
    if plan.paper_presets {
        smal.push_str("preset = \"paper\"\n");
    }
    let algos: Vec<&str> = match exp {
        Experiment::Fig3 | Experiment::Fig4 => METHODS.to_vec(),
        _ => vec!["smal"],
    };
    let seeds = match exp {
        Experiment::Fig6 => vec![plan.seeds[0]],
        _ => plan.seeds.clone(),
    };
    let mut axes = String::new();
    match exp {
        Experiment::Table1 => {
            smal.push_str("lambda = 0.0\n");
            axes.push_str("\"smal.share_messages\" = [false, true]\n");
            axes.push_str("\"smal.share_rewards\" = [false, true]\n");
        }
        Experiment::Table2 => {
            smal.push_str("lambda = 0.0\n");
            axes.push_str("\"smal.graph\" = [\"learned\", \"mean\"]\n");
        }
        Experiment::Fig3 | Experiment::Fig4 => smal.push_str("lambda = 0.0\n"),
        Experiment::Fig5 => {
            let values: Vec<String> = LAMBDAS.iter().map(|l| format!("{l:?}")).collect();
            axes.push_str(&format!("\"smal.lambda\" = [{}]\n", values.join(", ")));
        }
        Experiment::Fig6 => smal.push_str("lambda = 1.0\n"),
    }
    let mut text = format!(
        "# smal reproduce {exp}: {env} (generated by src/reproduce/mod.rs)\nsteps = {}\n\n\
         [env]\n{}\n[smal]\n{smal}",
        plan.steps,
        env_table(env, plan),
        exp = exp.name(),
    );
    if plan.paper_presets && algos.len() > 1 {
        // the baselines' publication presets (docs/algorithms/<algo>.md)
        text.push_str("\n[maddpg]\npreset = \"official\"\n");
        text.push_str("\n[ic3net]\npreset = \"ic3net_reference\"\n");
        text.push_str("\n[trpo]\npreset = \"trpo_baselines\"\n");
    }
    let quoted: Vec<String> = algos.iter().map(|a| format!("\"{a}\"")).collect();
    text.push_str(&format!(
        "\n[axes]\nenv = \"{env}\"\nalgo = {}\nseeds = {}\n{axes}",
        toml_list(&quoted),
        toml_list(&seeds)
    ));
    text
}

/// The folder of experiment `exp`'s sweep on `env` under the output directory `out`.
pub fn sweep_dir(out: &Path, exp: Experiment, env: &str) -> PathBuf {
    out.join(exp.name()).join(env)
}

/// The planned sweep of `exp` on `env` at `budget`, in [`sweep_dir`] (nothing is written).
pub fn sweep(out: &Path, exp: Experiment, env: &str, budget: Budget) -> Result<Sweep> {
    let text = sweep_text(exp, env, &budget.plan());
    let virtual_path = PathBuf::from(format!("{}_{env}.toml", exp.name()));
    let file = SweepFile::parse(&virtual_path, &text)?;
    Ok(Sweep::new(file, sweep_dir(out, exp, env))?)
}

/// Every sweep of `exp` at `budget`, one per env.
pub fn sweeps(out: &Path, exp: Experiment, budget: Budget) -> Result<Vec<Sweep>> {
    exp.envs()
        .iter()
        .map(|env| sweep(out, exp, env, budget))
        .collect()
}

/// Fills each not-yet-started run of `sweep` that a finished run of another sweep in `others`
/// already trained (same [`crate::sweep::Run::identity`]): that run's files, all but its
/// `train.toml` and lock, are copied into the run's directory, `done` last, so the sweep finds
/// the run finished. Experiments share runs: Table 1's both-shares row, Table 2's learned
/// graph, Figure 4's SMAL bars and Figure 5's λ = 0 are one run per env and seed, and Figure
/// 3 is Figure 4's Waterworld. Returns (run name, the directory copied) per run filled.
pub fn reuse_finished<'a>(
    sweep: &Sweep,
    others: impl IntoIterator<Item = &'a Sweep>,
) -> Result<Vec<(String, PathBuf)>> {
    let mut done: std::collections::HashMap<String, PathBuf> = Default::default();
    for o in others.into_iter().filter(|o| o.out != sweep.out) {
        for r in &o.runs {
            if o.status(r)? == Status::Done {
                done.entry(r.identity()?).or_insert_with(|| o.dir(r));
            }
        }
    }
    let mut filled = Vec::new();
    for r in &sweep.runs {
        if sweep.status(r)? != Status::Pending {
            continue;
        }
        if let Some(src) = done.get(&r.identity()?) {
            copy_run(src, &sweep.dir(r))?;
            filled.push((r.name.clone(), src.clone()));
        }
    }
    Ok(filled)
}

/// Copies the finished run directory `src` into `dir`: every file but `train.toml` (the
/// sweep's own) and `.lock`, the `done` marker last.
fn copy_run(src: &Path, dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let mut names = Vec::new();
    for e in std::fs::read_dir(src).map_err(io_err(src))? {
        let e = e.map_err(io_err(src))?;
        if e.file_type().map_err(io_err(&e.path()))?.is_file() {
            names.push(e.file_name());
        }
    }
    names.retain(|n| n != "train.toml" && n != ".lock" && n != "done");
    names.push("done".into());
    for n in names {
        let to = dir.join(&n);
        std::fs::copy(src.join(&n), &to).map_err(io_err(&to))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_sweep_plans_at_every_budget() {
        let out = Path::new("/nonexistent/reproduce");
        for budget in [Budget::Smoke, Budget::Quick, Budget::Paper] {
            let plan = budget.plan();
            for exp in Experiment::ALL {
                for s in sweeps(out, exp, budget).unwrap() {
                    let per_seed = match exp {
                        Experiment::Table1 => 4,
                        Experiment::Table2 => 2,
                        Experiment::Fig3 | Experiment::Fig4 => 5,
                        Experiment::Fig5 => 10,
                        Experiment::Fig6 => 1,
                    };
                    let seeds = if exp == Experiment::Fig6 {
                        1
                    } else {
                        plan.seeds.len()
                    };
                    assert_eq!(s.runs.len(), per_seed * seeds, "{exp:?} {budget:?}");
                    assert!(s.runs.iter().all(|r| r.steps == plan.steps));
                }
            }
        }
    }
}

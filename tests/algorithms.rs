//! The registry conformance suite: every algorithm of `algos::registry::ALL`, with the tiny
//! settings of its entry in [`CASES`], goes through the same checks.
//!
//! 1. `smal train` on every paper env (a run directory with `config.toml`, `episodes.csv` with
//!    the env's `reward/<term>` and `task/<name>` columns, `updates.csv` with the algorithm's `update_columns()`
//!    and a checkpoint), then `smal eval` on it.
//! 2. A run interrupted and resumed (`smal train --resume`) equals a run straight through:
//!    metrics bit for bit but the `sps` column, and the same final checkpoint file.
//! 3. A run is the same on 1 and 3 rayon threads.
//! 4. A short run on the tiny `signal` env beats the uniform random policy by a margin.
//! 5. Config errors: unknown keys, impossible values and another algorithm's table are refused,
//!    naming the key or table, and so is an env an algorithm cannot run, before any run
//!    directory is made.
//! 6. Observation normalisation (on in every variant's defaults, so the resume and
//!    thread-count checks above cover it): the stats are those of the observations acted on,
//!    a checkpoint keeps them exactly, evaluation leaves them as they are, and a checkpoint
//!    that lacks them while its config says `obs_norm = true` is refused, naming the file.
//!
//! Then what is particular to one algorithm (presets, modes, the tiny `share` env on which only
//! a team reward pays). SMAL's own learning tests (messages, shared rewards, sparsity) are in
//! `tests/learning.rs`, the TRPO step's trust region in `tests/trpo_update.rs`.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use smal::algos::core::normalize::{NormState, RunningStats};
use smal::algos::core::run::Quiet;
use smal::algos::core::{
    evaluate, evaluate_with, EpisodeRow, EvalPolicy, NullObserver, Observer, RunSpec, UpdateRow,
};
use smal::algos::registry::{self, AlgoKind};
use smal::envs::rollout::{rollout, Policy};
use smal::envs::vec::copy_seed;

mod common;
use common::{on_threads, only_run, smal, strip_sps};

/// One variant of an algorithm's tiny settings (the keys added to [`Case::keys`]).
struct Variant {
    /// how the messages name it
    label: &'static str,
    /// extra keys of the algorithm's table
    keys: &'static str,
    /// update rows after a [`SMOKE_STEPS`]-step run on a paper env (None: at least one)
    smoke_updates: Option<usize>,
    /// it needs a fixed set of agents: its paper-env runs keep every agent, and an env whose
    /// agents leave or join is refused
    fixed_agents: bool,
}

/// A learning run on `signal` ([`LEARN_ENV`]).
struct Learn {
    /// how the messages name it
    label: &'static str,
    /// the algorithm's table
    keys: &'static str,
    /// env-step budget
    steps: u64,
    /// the evaluated return must beat the random policy's by this much
    margin: f64,
    /// the algorithm must learn to talk: messages sent (mean edges per step > 1) and a return
    /// above −6, which no decentralised policy reaches without messages (the silent optimum
    /// is −7.68)
    talks: bool,
}

/// An algorithm's tiny settings and what the suite expects of it.
struct Case {
    /// the registry name
    algo: &'static str,
    /// keys of its table in every smoke, resume and thread-count run (tiny networks, updates
    /// every few steps, a resume point every 100 env steps)
    keys: &'static str,
    /// each variant runs every smoke, resume and thread-count check
    variants: &'static [Variant],
    /// a value its config refuses, and the key the error must name
    bad_value: (&'static str, &'static str),
    /// its learning runs on `signal`
    learn: &'static [Learn],
}

const CASES: &[Case] = &[
    Case {
        algo: "smal",
        keys: "hidden = 16\nh_dim = 3\nm_dim = 3\ng_dim = 4\nwarmup = 20\nupdate_every = 10\n\
               batch = 8\nbuffer = 2000\nshards = 3\ncheckpoint_every = 100\nlog_every = 20\n\
               graph_schedule = { infer_every = 2, train_every = 30 }\npg = { rollout = 20, anneal_lr = false }\n",
        variants: &[
            Variant {
                label: "pg",
                keys: "learner = \"pg\"\n",
                smoke_updates: Some(2),
                fixed_agents: false,
            },
            Variant {
                label: "ac",
                keys: "learner = \"ac\"\n",
                smoke_updates: Some(3),
                fixed_agents: false,
            },
        ],
        bad_value: ("g_dim = 0\n", "g_dim"),
        learn: &[
            Learn {
                label: "ac",
                keys: "learner = \"ac\"\nhidden = 32\nh_dim = 4\nm_dim = 4\ng_dim = 8\n\
                       warmup = 200\nupdate_every = 2\nbatch = 64\nbuffer = 20000\n\
                       lr_policy = 3e-3\nlr_critic = 3e-3\ngamma = 0.5\n",
                steps: 3000,
                margin: 3.0,
                talks: true,
            },
            Learn {
                label: "pg",
                keys: "learner = \"pg\"\nhidden = 32\nh_dim = 4\nm_dim = 4\ng_dim = 8\n\
                       lr_policy = 3e-3\nlr_critic = 3e-3\ngamma = 0.5\n\
                       pg = { rollout = 200 }\n",
                steps: 6000,
                margin: 3.0,
                talks: true,
            },
            Learn {
                label: "pg, clipped Gaussian",
                keys: "learner = \"pg\"\nhidden = 32\nh_dim = 4\nm_dim = 4\ng_dim = 8\n\
                       lr_policy = 3e-3\nlr_critic = 3e-3\ngamma = 0.5\n\
                       action_bound = \"clip\"\nstate_dependent_std = false\n\
                       init_sigma = 0.5\npg = { rollout = 200 }\n",
                steps: 6000,
                margin: 3.0,
                talks: true,
            },
            Learn {
                label: "pg, CleanRL's log σ, optimiser and single clip",
                keys: "learner = \"pg\"\nhidden = 32\nh_dim = 4\nm_dim = 4\ng_dim = 8\n\
                       lr_policy = 3e-3\nlr_critic = 3e-3\ngamma = 0.5\n\
                       action_bound = \"clip\"\nstate_dependent_std = false\n\
                       log_std_squash = false\ninit_sigma = 0.5\nadam_eps = 1e-5\n\
                       clip_joint = true\nmax_grad_norm = 0.5\n\
                       pg = { rollout = 200, vf_coef = 0.25 }\n",
                steps: 6000,
                margin: 3.0,
                talks: true,
            },
        ],
    },
    Case {
        algo: "maddpg",
        keys: "hidden = 16\nwarmup = 20\nupdate_every = 10\nbatch = 8\nbuffer = 2000\n\
               checkpoint_every = 100\nlog_every = 20\n",
        variants: &[
            Variant {
                label: "gaussian",
                keys: "",
                smoke_updates: Some(3),
                fixed_agents: false,
            },
            Variant {
                label: "tanh",
                keys: "actor = \"tanh\"\n",
                smoke_updates: Some(3),
                fixed_agents: false,
            },
        ],
        bad_value: ("batch = 0\n", "batch"),
        learn: &[
            Learn {
                label: "gaussian",
                keys: MADDPG_LEARN,
                steps: 3000,
                margin: 3.0,
                talks: false,
            },
            Learn {
                label: "tanh",
                keys: concat!(
                    "hidden = 32\nwarmup = 200\nbatch = 64\nupdate_every = 4\nbuffer = 20000\n",
                    "actor = \"tanh\"\nnoise_anneal_steps = 3000\n"
                ),
                steps: 3000,
                margin: 3.0,
                talks: false,
            },
        ],
    },
    Case {
        algo: "cmaddpg",
        keys: "hidden = 16\nwarmup = 20\nupdate_every = 10\nbatch = 8\nbuffer = 2000\n\
               checkpoint_every = 100\nlog_every = 20\n",
        variants: &[
            Variant {
                label: "gaussian",
                keys: "",
                smoke_updates: Some(3),
                fixed_agents: true,
            },
            Variant {
                label: "tanh",
                keys: "actor = \"tanh\"\n",
                smoke_updates: Some(3),
                fixed_agents: true,
            },
        ],
        bad_value: ("tau = 2.0\n", "tau"),
        learn: &[Learn {
            label: "gaussian",
            keys: MADDPG_LEARN,
            steps: 3000,
            margin: 3.0,
            talks: false,
        }],
    },
    Case {
        algo: "ic3net",
        keys: "hidden = 16\nbatch_steps = 20\ncheckpoint_every = 100\nlog_every = 20\n\
               lr = 0.01\n",
        variants: &[Variant {
            label: "default",
            keys: "",
            smoke_updates: Some(2),
            fixed_agents: false,
        }],
        bad_value: ("detach_gap = 0\n", "detach_gap"),
        learn: &[Learn {
            label: "default",
            // messages arrive one step later (and not before the first gates are sampled), so
            // a listener can reach reward 0 from the second step on. At this seed IC3Net
            // learns to talk; at others it may settle on silence (the gate is trained by
            // REINFORCE alone, with C = 0 at init), which still beats random.
            keys: "hidden = 64\nbatch_steps = 400\nlr = 3e-3\n",
            steps: 20_000,
            margin: 3.0,
            talks: true,
        }],
    },
    Case {
        algo: "trpo",
        // an iteration every 4 signal episodes (60 agent-steps, 20 env steps)
        keys: "hidden = 16\nbatch = 60\nmax_path = 10\nvf_minibatch = 16\n\
               checkpoint_every = 100\nlog_every = 20\n",
        variants: &[
            Variant {
                label: "gupta",
                keys: "",
                smoke_updates: None,
                fixed_agents: false,
            },
            Variant {
                label: "trpo_baselines",
                keys: "preset = \"trpo_baselines\"\n",
                smoke_updates: None,
                fixed_agents: false,
            },
            Variant {
                label: "centralised",
                keys: "sharing = \"centralised\"\n",
                smoke_updates: None,
                fixed_agents: true,
            },
        ],
        bad_value: ("max_kl = -1.0\n", "max_kl"),
        learn: &[
            Learn {
                label: "gupta",
                keys: "hidden = 32\nbatch = 480\n",
                steps: 8000,
                margin: 3.0,
                talks: false,
            },
            Learn {
                label: "trpo_baselines",
                keys: "preset = \"trpo_baselines\"\nhidden = 32\nbatch = 480\n",
                steps: 8000,
                margin: 3.0,
                talks: false,
            },
        ],
    },
];

/// MADDPG's (and C-MADDPG's) learning settings.
const MADDPG_LEARN: &str =
    "hidden = 32\nwarmup = 200\nbatch = 64\nupdate_every = 4\nbuffer = 20000\n";

/// Env steps of a smoke run on a paper env.
const SMOKE_STEPS: u64 = 40;
/// The env of the resume and thread-count runs: 3 agents, 5-step episodes.
const SIGNAL: &str = "n_agents = 3\nepisode_len = 5";
/// The env of the learning runs. `signal` (3 agents, 4 steps): the listeners cannot see the
/// goal, so without messages their best action is 0 (team return −7.68); uniform random
/// actions give −11.0 on the evaluation episodes. `share`: only a team reward pays the helper
/// to act (team return 6 at a_helper = 1); random gives −1.1; local rewards give ≈ 0.
const LEARN_ENV: &str = "n_agents = 3\nepisode_len = 4";
/// Seed and number of the evaluation episodes (the random policy's too).
const EVAL_SEED: u64 = 999;
const EVAL_EPISODES: usize = 40;

/// The case of the registered algorithm `name`.
fn case(name: &str) -> &'static Case {
    CASES.iter().find(|c| c.algo == name).unwrap_or_else(|| {
        panic!(
            "algorithm {name:?} is registered but has no entry in CASES of tests/algorithms.rs: \
             add one (tiny settings, variants, a bad value, learning runs)"
        )
    })
}

/// The registered algorithms, each with its case.
fn all() -> Vec<(&'static dyn AlgoKind, &'static Case)> {
    registry::ALL.iter().map(|&k| (k, case(k.name()))).collect()
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn parse(keys: &str) -> toml::Table {
    keys.parse()
        .unwrap_or_else(|e| panic!("bad test table {keys:?}: {e}"))
}

/// A run config file: the algorithm's table `[table]` with `keys`, and the env's TOML `env`
/// as its `[env]` table.
fn file_text(table: &str, keys: &str, env: &str) -> String {
    let mut top = toml::Table::new();
    top.insert(table.into(), toml::Value::Table(parse(keys)));
    top.insert("env".into(), toml::Value::Table(parse(env)));
    toml::to_string(&top).unwrap()
}

/// Writes `dir/name` with [`file_text`].
fn config_file(dir: &Path, name: &str, env: &str, table: &str, keys: &str) -> PathBuf {
    common::write(dir, name, &file_text(table, keys, env))
}

/// `smal train` in `cwd` with the config file `c.toml`.
fn train(
    cwd: &Path,
    algo: &str,
    env: &str,
    steps: u64,
    seed: u64,
    out: &str,
) -> (bool, String, String) {
    let (steps, seed) = (steps.to_string(), seed.to_string());
    smal(
        cwd,
        &[
            "train", "--algo", algo, "--env", env, "--config", "c.toml", "--steps", &steps,
            "--seed", &seed, "--out", out,
        ],
    )
}

/// The paper envs with tiny episodes; with `fixed`, every agent stays to the end, else
/// waterworld's pursuers leave and join and multiwalker's walkers leave when they fall.
fn paper_envs(fixed: bool) -> [(&'static str, &'static str); 3] {
    [
        (
            "waterworld",
            if fixed {
                "max_cycles = 15\n"
            } else {
                "max_cycles = 15\n[[schedule]]\nafter_step = 6\nn_pursuers = 3\n\
                 [[schedule]]\nafter_step = 10\nn_pursuers = 4\n"
            },
        ),
        (
            "multiwalker",
            if fixed {
                "max_cycles = 15\nterminate_on_fall = true\n"
            } else {
                "max_cycles = 15\nterminate_on_fall = false\n"
            },
        ),
        ("multiant", "max_steps = 15\n"),
    ]
}

/// The header of `episodes.csv` for an env with these reward terms and task metrics.
fn episode_header(terms: &[String], task: &[String]) -> String {
    let mut h = vec![
        "episode".to_string(),
        "step".into(),
        "length".into(),
        "team_return".into(),
        "agent_return".into(),
    ];
    h.extend(terms.iter().map(|t| format!("reward/{t}")));
    h.extend(task.iter().map(|t| format!("task/{t}")));
    h.push("edges".into());
    h.push("physics_faults".into());
    h.join(",")
}

/// The number in `ckpt_<step>.safetensors` on the line of `text` that contains `marker`.
fn ckpt_step_after(text: &str, marker: &str) -> Option<u64> {
    let line = text.lines().find(|l| l.contains(marker))?;
    let rest = &line[line.find("ckpt_")? + 5..];
    rest[..rest.find('.')?].parse().ok()
}

/// The values of column `name` of a CSV text.
fn column(csv: &str, name: &str) -> Vec<String> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let k = header
        .iter()
        .position(|h| *h == name)
        .unwrap_or_else(|| panic!("no column {name} in {header:?}"));
    lines
        .map(|l| l.split(',').nth(k).unwrap_or("").to_string())
        .collect()
}

// ---------------------------------------------------------------------------------------------
// the cases themselves

#[test]
fn every_registered_algorithm_has_a_case_and_every_case_is_registered() {
    assert_eq!(all().len(), registry::ALL.len());
    for c in CASES {
        assert!(
            registry::find(c.algo).is_ok(),
            "CASES has an entry for {:?}, which is not registered",
            c.algo
        );
        assert!(!c.variants.is_empty() && !c.learn.is_empty(), "{}", c.algo);
    }
}

// ---------------------------------------------------------------------------------------------
// 1. train on every paper env, then eval

/// `smal train` for `SMOKE_STEPS` on `env`, then the run directory's files, then `smal eval`.
fn smoke(kind: &dyn AlgoKind, c: &Case, v: &Variant, env: &str, env_table: &str) {
    let (name, what) = (
        kind.name(),
        format!("{} ({}) on {env}", kind.name(), v.label),
    );
    let tmp = tempfile::tempdir().unwrap();
    let keys = format!("{}{}", c.keys, v.keys);
    config_file(tmp.path(), "c.toml", env_table, kind.table(), &keys);
    let (ok, out, err) = train(tmp.path(), name, env, SMOKE_STEPS, 0, "runs");
    assert!(ok, "{what}:\n{out}\n{err}");
    assert!(
        out.contains("hidden = 16") && out.contains(&format!("[{}]", kind.table())),
        "{what}: the config is printed at start:\n{out}"
    );
    assert!(
        err.contains(&format!("step {SMOKE_STEPS}/{SMOKE_STEPS}")),
        "{what}: plain log lines when stderr is not a terminal:\n{err}"
    );
    let run = only_run(&tmp.path().join("runs"));
    assert!(
        run.file_name()
            .unwrap()
            .to_string_lossy()
            .starts_with(&format!("{env}__{name}__0__")),
        "{what}: {}",
        run.display()
    );
    let final_ckpt = format!("ckpt_{SMOKE_STEPS}.safetensors");
    for f in ["config.toml", "episodes.csv", "updates.csv", &final_ckpt] {
        assert!(
            run.join(f).exists(),
            "{what}: {f} missing in {}",
            run.display()
        );
    }
    let cfg = read(&run.join("config.toml"));
    assert!(
        cfg.contains(&format!("algo = \"{name}\"")) && cfg.contains(&format!("[{}]", kind.table())),
        "{what}: {cfg}"
    );

    // episodes.csv: the env's reward terms and task metrics as columns, every row complete
    let env_spec = smal::envs::registry::make(env, Some(env_table))
        .unwrap()
        .spec()
        .clone();
    let (terms, task) = (env_spec.reward_terms.clone(), env_spec.task_names());
    assert!(!terms.is_empty(), "{env} names its reward terms");
    assert!(!task.is_empty(), "{env} names its task metrics");
    let episodes = read(&run.join("episodes.csv"));
    let header = episode_header(&terms, &task);
    assert_eq!(episodes.lines().next(), Some(header.as_str()), "{what}");
    assert!(episodes.lines().count() >= 2, "{what}: {episodes}");
    let width = header.split(',').count();
    assert!(
        episodes.lines().all(|l| l.split(',').count() == width),
        "{what}: {episodes}"
    );
    // a mean metric is the sum / length: the torso's forward_speed · length · dt = distance
    if env == "multiant" {
        let f = |c: &str| -> Vec<f64> {
            column(&episodes, c)
                .iter()
                .map(|v| v.parse().unwrap())
                .collect()
        };
        let (speed, dist, len) = (f("task/forward_speed"), f("task/distance"), f("length"));
        for k in 0..speed.len() {
            let moved = speed[k] * len[k] * env_spec.dt;
            assert!((moved - dist[k]).abs() < 1e-9, "{what}: row {k}");
        }
    }
    // the log line shows the last episode's task metrics
    let last_line = err
        .lines()
        .rev()
        .find(|l| l.contains("steps/s"))
        .unwrap_or("");
    for t in &task {
        assert!(last_line.contains(&format!(" {t} ")), "{what}: {last_line}");
    }

    // updates.csv: update, step, the algorithm's named metrics, sps
    let tr = kind
        .fresh(RunSpec {
            env: env.into(),
            env_toml: env_table.into(),
            seed: 0,
            steps: SMOKE_STEPS,
            algo: parse(&keys),
        })
        .unwrap();
    let columns = tr.update_columns();
    assert!(!columns.is_empty(), "{what}: no update columns");
    let header = format!("update,step,{},sps", columns.join(","));
    let updates = read(&run.join("updates.csv"));
    assert_eq!(updates.lines().next(), Some(header.as_str()), "{what}");
    let rows: Vec<&str> = updates.lines().skip(1).collect();
    match v.smoke_updates {
        Some(n) => assert_eq!(rows.len(), n, "{what}: {updates}"),
        None => assert!(
            !rows.is_empty() && rows.len() <= SMOKE_STEPS as usize,
            "{what}: {updates}"
        ),
    }
    let width = columns.len() + 3;
    for r in &rows {
        assert!(
            r.split(',').count() == width && !r.contains("NaN") && !r.contains("inf"),
            "{what}: {updates}"
        );
    }

    // smal eval on the run directory
    let (ok, out, err) = smal(
        tmp.path(),
        &[
            "eval",
            run.to_str().unwrap(),
            "--episodes",
            "2",
            "--seed",
            "5",
        ],
    );
    assert!(ok, "eval {what}:\n{out}\n{err}");
    assert!(
        out.contains(&format!("{name} checkpoint")) && out.contains("return") && out.contains('±'),
        "eval {what}: {out}"
    );
    let eval_csv = read(&run.join("eval_5.csv"));
    assert_eq!(
        eval_csv.lines().count(),
        1 + 2,
        "eval {what}: one row per episode"
    );
    let task_cols: Vec<String> = task.iter().map(|t| format!("task/{t}")).collect();
    assert_eq!(
        eval_csv.lines().next(),
        Some(
            format!(
                "episode,length,team_return,{},edges,physics_faults",
                task_cols.join(",")
            )
            .as_str()
        ),
        "eval {what}: the task metrics as columns"
    );
    for t in &task {
        assert!(
            out.contains(&format!("task/{t}:")),
            "eval {what} prints {t}: {out}"
        );
    }
}

#[test]
fn every_algorithm_trains_on_every_paper_env_and_evaluates() {
    for (kind, c) in all() {
        for v in c.variants {
            for (env, table) in paper_envs(v.fixed_agents) {
                smoke(kind, c, v, env, table);
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// 2. an interrupted and resumed run equals a run straight through

/// Straight run to this step.
const FULL: u64 = 430;
/// The interrupted run's budget: mid-episode (5-step episodes), so its final checkpoint is not
/// a resume point, and the resume starts from an earlier one.
const PART: u64 = 263;

#[test]
fn every_algorithm_resumes_bit_for_bit() {
    for (kind, c) in all() {
        for v in c.variants {
            let (name, what) = (kind.name(), format!("{} ({})", kind.name(), v.label));
            let tmp = tempfile::tempdir().unwrap();
            let keys = format!("{}{}", c.keys, v.keys);
            config_file(tmp.path(), "c.toml", SIGNAL, kind.table(), &keys);
            let (ok, out, err) = train(tmp.path(), name, "signal", FULL, 7, "straight");
            assert!(ok, "{what}:\n{out}\n{err}");
            let a = only_run(&tmp.path().join("straight"));
            let (ok, out, err) = train(tmp.path(), name, "signal", PART, 7, "resumed");
            assert!(ok, "{what}:\n{out}\n{err}");
            let b = only_run(&tmp.path().join("resumed"));
            assert!(
                b.join(format!("ckpt_{PART}.safetensors")).exists(),
                "{what}"
            );
            let (ok, out, err) = smal(
                tmp.path(),
                &[
                    "train",
                    "--resume",
                    b.to_str().unwrap(),
                    "--steps",
                    &FULL.to_string(),
                ],
            );
            assert!(ok, "{what}:\n{out}\n{err}");
            assert!(
                out.contains(&format!("resumed {name} run")),
                "{what}: {out}"
            );
            // from a resume point inside the interrupted run's budget
            let from = ckpt_step_after(&err, "resuming from")
                .unwrap_or_else(|| panic!("{what}: no resume line in {err}"));
            assert!(0 < from && from < PART, "{what}: resumed from step {from}");
            eprintln!("{what}: resumed from step {from}");

            let ep_a = read(&a.join("episodes.csv"));
            assert_eq!(ep_a.lines().count() as u64, 1 + FULL / 5, "{what}");
            assert!(
                ep_a == read(&b.join("episodes.csv")),
                "{what}: episodes differ"
            );
            let up_a = read(&a.join("updates.csv"));
            let up_b = read(&b.join("updates.csv"));
            assert!(up_a.lines().count() > 5, "{what}: {up_a}");
            assert_eq!(strip_sps(&up_a), strip_sps(&up_b), "{what}: updates differ");
            // the final checkpoints are the same file: parameters, optimisers, buffers, RNG
            let ckpt = format!("ckpt_{FULL}.safetensors");
            let (fa, fb) = (
                std::fs::read(a.join(&ckpt)).unwrap(),
                std::fs::read(b.join(&ckpt)).unwrap(),
            );
            assert!(fa == fb, "{what}: final checkpoints differ");
            // and the run moved: the trained policy evaluates differently from a fresh one, and
            // some update metric changes from update to update
            let mut done = registry::restore(&a.join(&ckpt)).unwrap();
            let mut fresh = kind
                .fresh(RunSpec {
                    env: "signal".into(),
                    env_toml: SIGNAL.into(),
                    seed: 7,
                    steps: FULL,
                    algo: parse(&keys),
                })
                .unwrap();
            let (e1, e0) = (
                evaluate(done.as_mut(), 2, EVAL_SEED).unwrap(),
                evaluate(fresh.as_mut(), 2, EVAL_SEED).unwrap(),
            );
            assert!(
                common::bits(&e1.returns) != common::bits(&e0.returns),
                "{what}: the trained policy returns what the fresh one does: {:?}",
                e1.returns
            );
            let columns = done.update_columns();
            assert!(
                columns.iter().any(|m| {
                    let v = column(&up_a, m);
                    v.windows(2).any(|w| w[0] != w[1])
                }),
                "{what}: every update metric is constant:\n{up_a}"
            );
            if name == "smal" && v.label == "ac" {
                // the learning defaults' ac state is in the compared file: both critics and
                // their targets, log α (moved from ln alpha) with its Adam state
                let tr = smal::algos::smal::checkpoint::restore(&a.join(&ckpt)).unwrap();
                let c2 = tr
                    .stores
                    .critic
                    .ids()
                    .filter(|&id| tr.stores.critic.name(id).starts_with("critic2."));
                assert!(tr.arch.critic2.is_some() && c2.count() > 0, "{what}");
                assert_eq!(tr.stores.target.len(), tr.stores.critic.len(), "{what}");
                let id = tr
                    .stores
                    .alpha
                    .id("log_alpha")
                    .expect("log α in the checkpoint");
                let log_alpha = f64::from(tr.stores.alpha.value(id)[(0, 0)]);
                assert!(
                    (log_alpha - tr.arch.cfg.alpha.ln()).abs() > 1e-3 && tr.opt_alpha.t > 0,
                    "{what}: log α {log_alpha}, {} Adam steps",
                    tr.opt_alpha.t
                );
                let alpha = column(&up_a, "alpha");
                assert!(alpha.windows(2).any(|w| w[0] != w[1]), "{what}: α constant");
            }
            if name == "trpo" {
                // most TRPO steps were accepted
                let acc = column(&up_a, "accepted");
                let n = acc.iter().filter(|x| x.parse::<f64>() == Ok(1.0)).count();
                assert!(
                    3 * n >= 2 * acc.len(),
                    "{what}: {n} of {} steps accepted",
                    acc.len()
                );
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// 3. the same bits on any thread count

/// A run of `steps` on `SIGNAL` in `dir` through the library: (episodes.csv, updates.csv
/// without sps, the final checkpoint's bytes).
fn library_run(
    kind: &dyn AlgoKind,
    keys: &str,
    steps: u64,
    dir: &Path,
) -> (String, String, Vec<u8>) {
    let mut tr = kind
        .fresh(RunSpec {
            env: "signal".into(),
            env_toml: SIGNAL.into(),
            seed: 7,
            steps,
            algo: parse(keys),
        })
        .unwrap();
    registry::train_fresh(dir, tr.as_mut(), "", &mut Quiet).unwrap();
    assert_eq!(tr.counters().step, steps);
    (
        read(&dir.join("episodes.csv")),
        strip_sps(&read(&dir.join("updates.csv"))),
        std::fs::read(dir.join(format!("ckpt_{steps}.safetensors"))).unwrap(),
    )
}

#[test]
fn every_algorithm_gives_the_same_run_on_1_and_3_threads() {
    for (kind, c) in all() {
        for v in c.variants {
            let what = format!("{} ({})", kind.name(), v.label);
            let keys = format!("{}{}", c.keys, v.keys);
            let one = on_threads(1, |dir| library_run(kind, &keys, 300, dir));
            let three = on_threads(3, |dir| library_run(kind, &keys, 300, dir));
            assert!(one.1.lines().count() > 5, "{what}: {}", one.1);
            assert!(
                one.0 == three.0,
                "{what}: episodes differ between 1 and 3 threads"
            );
            assert_eq!(
                one.1, three.1,
                "{what}: updates differ between 1 and 3 threads"
            );
            assert!(
                one.2 == three.2,
                "{what}: checkpoints differ between 1 and 3 threads"
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------
// 4. learning on the tiny signal env

/// The uniform random policy's mean return on the evaluation episodes.
fn random_return(env: &str) -> f64 {
    let mut e = smal::envs::registry::make(env, Some(LEARN_ENV)).unwrap();
    let eps = rollout(e.as_mut(), &Policy::Random, EVAL_EPISODES, EVAL_SEED, None).unwrap();
    eps.iter().map(|e| e.team_return).sum::<f64>() / eps.len() as f64
}

/// Trains `algo` on `env` ([`LEARN_ENV`]) from seed 1 and evaluates it: (mean return, mean
/// edges).
fn trained(algo: &str, env: &str, keys: &str, steps: u64) -> (f64, f64) {
    let mut tr = registry::find(algo)
        .unwrap()
        .fresh(RunSpec {
            env: env.into(),
            env_toml: LEARN_ENV.into(),
            seed: 1,
            steps,
            algo: parse(keys),
        })
        .unwrap();
    tr.train(&mut NullObserver).unwrap();
    let ev = evaluate(tr.as_mut(), EVAL_EPISODES, EVAL_SEED).unwrap();
    (ev.return_mean, ev.edges_mean)
}

#[test]
fn every_algorithm_beats_random_on_signal() {
    let r = random_return("signal");
    let mut failed = Vec::new();
    for (kind, c) in all() {
        for l in c.learn {
            let clock = std::time::Instant::now();
            let (t, edges) = trained(kind.name(), "signal", l.keys, l.steps);
            let what = format!("{} ({})", kind.name(), l.label);
            eprintln!(
                "signal: random {r:.3}, {what} {t:.3} with {edges:.2} edges per step after {} \
                 steps ({:.1} s)",
                l.steps,
                clock.elapsed().as_secs_f64()
            );
            if t <= r + l.margin {
                failed.push(format!("{what}: {t:.3} vs random {r:.3}"));
            }
            if l.talks && !(t > -6.0 && edges > 1.0) {
                failed.push(format!(
                    "{what} does not talk: {t:.3}, {edges:.2} edges per step"
                ));
            }
        }
    }
    assert!(
        failed.is_empty(),
        "not better than random by the margin: {failed:?}"
    );
}

// ---------------------------------------------------------------------------------------------
// 5. config errors, before any run directory is made

/// `smal train` with `text` as the config file must fail naming `needle`, leaving no `runs`.
fn refused(algo: &str, env: &str, text: &str, needle: &str) {
    let tmp = tempfile::tempdir().unwrap();
    common::write(tmp.path(), "c.toml", text);
    let (ok, out, err) = train(tmp.path(), algo, env, 100, 0, "runs");
    assert!(!ok, "{algo} on {env} with {text:?} ran:\n{out}");
    assert!(
        err.contains(needle),
        "{algo} with {text:?}: the error names {needle:?}: {err}"
    );
    assert!(
        !tmp.path().join("runs").exists(),
        "{algo} with {text:?}: no run directory made"
    );
}

#[test]
fn every_algorithm_refuses_bad_configs_before_making_a_run_directory() {
    for (kind, c) in all() {
        let (name, table) = (kind.name(), kind.table());
        // an unknown key, an unknown preset (the unknown key `preset` where there are none),
        // an impossible value
        refused(
            name,
            "signal",
            &format!("[{table}]\nno_such_key = 1\n"),
            "no_such_key",
        );
        refused(
            name,
            "signal",
            &format!("[{table}]\npreset = \"no_such_preset\"\n"),
            "preset",
        );
        let (bad, key) = c.bad_value;
        refused(name, "signal", &format!("[{table}]\n{bad}"), key);
        // another algorithm's table
        let other = registry::ALL
            .iter()
            .map(|k| k.table())
            .find(|t| *t != table)
            .unwrap();
        refused(
            name,
            "signal",
            &format!("[{other}]\nhidden = 16\n"),
            &format!("[{other}]"),
        );
        // an env whose agents leave or join (waterworld with a [[schedule]], multiwalker with
        // terminate_on_fall = false), for a variant that needs a fixed set of agents
        for v in c.variants.iter().filter(|v| v.fixed_agents) {
            for (env, t) in paper_envs(false).into_iter().take(2) {
                let text = file_text(table, &format!("{}{}", c.keys, v.keys), t);
                refused(name, env, &text, "fixed set of agents");
            }
        }
    }
    // C-MADDPG's error says how to fix the config
    refused(
        "cmaddpg",
        "multiwalker",
        "[maddpg]\nhidden = 16\n[env]\nterminate_on_fall = false\n",
        "terminate_on_fall",
    );
    // unknown tables, two algorithm tables
    refused("smal", "signal", "[enviro]\nx = 1\n", "enviro");
    refused(
        "smal",
        "signal",
        "[smal]\nhidden = 16\n[trpo]\nhidden = 16\n",
        "one algorithm table",
    );
}

// ---------------------------------------------------------------------------------------------
// 6. observation normalisation

/// Env steps of the normalisation runs on `SIGNAL` (whole 5-step episodes).
const NORM_STEPS: u64 = 40;

/// The normaliser state in the checkpoint at `path`.
fn norm_state(path: &Path) -> NormState {
    let meta = smal::nn::checkpoint::read_meta(path).unwrap();
    serde_json::from_value(meta.config["norm"].clone())
        .unwrap_or_else(|e| panic!("{}: no normaliser state: {e}", path.display()))
}

/// The stats of `signal`'s observations over the first `steps` env steps of a run with `seed`
/// (its observations do not depend on the actions): one update per step with every agent's
/// row, as a learner makes them; and every row seen.
fn signal_stats(seed: u64, steps: u64) -> (RunningStats, Vec<f64>) {
    let mut env = smal::envs::registry::make("signal", Some(SIGNAL)).unwrap();
    let dim = env.spec().obs_dim;
    let (mut stats, mut rows) = (RunningStats::new(dim), Vec::new());
    let (mut k, mut t) = (0, 0);
    while t < steps {
        env.reset(copy_seed(seed, k)).unwrap();
        k += 1;
        loop {
            let last = env.last().clone();
            stats.update(&last.obs);
            rows.extend_from_slice(&last.obs);
            t += 1;
            let zeros = vec![0.0; last.alive.len() * env.spec().act_dim];
            if env.step(&zeros).unwrap().done() || t == steps {
                break;
            }
        }
    }
    (stats, rows)
}

/// Keeps the bytes of the last checkpoint it is sent.
#[derive(Default)]
struct LastCheckpoint(Option<Vec<u8>>);

impl Observer for LastCheckpoint {
    fn episode(&mut self, _: &EpisodeRow) -> smal::algos::core::Result<()> {
        Ok(())
    }
    fn update(&mut self, _: &UpdateRow) -> smal::algos::core::Result<()> {
        Ok(())
    }
    fn checkpoint(&mut self, _: u64, bytes: Vec<u8>, _: bool) -> smal::algos::core::Result<()> {
        self.0 = Some(bytes);
        Ok(())
    }
}

#[test]
fn every_algorithm_normalises_by_the_observations_it_acted_on_and_evaluates_frozen() {
    let (want, rows) = signal_stats(7, NORM_STEPS);
    for (kind, c) in all() {
        for v in c.variants {
            let what = format!("{} ({})", kind.name(), v.label);
            let tmp = tempfile::tempdir().unwrap();
            let keys = format!("{}{}", c.keys, v.keys);
            let spec = RunSpec {
                env: "signal".into(),
                env_toml: SIGNAL.into(),
                seed: 7,
                steps: NORM_STEPS,
                algo: parse(&keys),
            };
            let mut tr = kind.fresh(spec).unwrap();
            registry::train_fresh(tmp.path(), tr.as_mut(), "", &mut Quiet).unwrap();
            let ckpt = tmp.path().join(format!("ckpt_{NORM_STEPS}.safetensors"));
            let stats = norm_state(&ckpt)
                .obs_stats(want.mean.len())
                .unwrap_or_else(|| {
                    panic!(
                        "{what}: no observation stats in the checkpoint: its defaults must have \
                     obs_norm on, or the resume and thread-count checks do not cover it"
                    )
                });
            // the same updates as a learner that takes in every acting agent's row per step
            assert_eq!(stats, want, "{what}");
            // which are the observations' mean and variance (up to the 1e-4 prior sample)
            for i in 0..want.mean.len() {
                let col: Vec<f64> = rows.iter().skip(i).step_by(2).copied().collect();
                let m = col.iter().sum::<f64>() / col.len() as f64;
                let var = col.iter().map(|x| (x - m).powi(2)).sum::<f64>() / col.len() as f64;
                assert!((stats.mean[i] - m).abs() < 1e-5, "{what}: mean {i}");
                assert!((stats.var[i] - var).abs() < 1e-4, "{what}: var {i}");
            }
            // evaluation reads the stats frozen: the restored learner evaluates as the trained
            // one, and after evaluating its checkpoint holds the same stats
            let mut back = registry::restore(&ckpt).unwrap();
            let (e0, e1) = (
                evaluate(tr.as_mut(), 3, EVAL_SEED).unwrap(),
                evaluate(back.as_mut(), 3, EVAL_SEED).unwrap(),
            );
            assert_eq!(
                common::bits(&e0.returns),
                common::bits(&e1.returns),
                "{what}"
            );
            // a sampled evaluation draws from streams of its own seed and episode: the same
            // episodes from the trained and the restored learner, not the mean's, and nothing
            // the learner keeps moves (the stats below are read after it)
            let sample = EvalPolicy::Sample;
            let (s0, s1) = (
                evaluate_with(tr.as_mut(), 3, EVAL_SEED, sample).unwrap(),
                evaluate_with(back.as_mut(), 3, EVAL_SEED, sample).unwrap(),
            );
            assert_eq!(
                common::bits(&s0.returns),
                common::bits(&s1.returns),
                "{what}: sampled"
            );
            assert_ne!(
                common::bits(&s0.returns),
                common::bits(&e0.returns),
                "{what}: the sampled evaluation acted as the mean"
            );
            let again = evaluate(back.as_mut(), 3, EVAL_SEED).unwrap();
            assert_eq!(
                common::bits(&again.returns),
                common::bits(&e1.returns),
                "{what}: a sampled evaluation moved the mean's"
            );
            let mut last = LastCheckpoint::default();
            back.train(&mut last).unwrap();
            let after = common::write_bytes(tmp.path(), "after.safetensors", &last.0.unwrap());
            assert_eq!(norm_state(&after), norm_state(&ckpt), "{what}");
        }
    }
}

/// The checkpoint bytes with the normaliser state taken out of their metadata, as a file
/// written before the state was kept.
fn without_norm(bytes: &[u8]) -> Vec<u8> {
    let (_, header) = safetensors::SafeTensors::read_metadata(bytes).unwrap();
    let text = &header.metadata().as_ref().unwrap()["config"];
    let mut meta: serde_json::Value = serde_json::from_str(text).unwrap();
    let algo = meta["config"].as_object_mut().unwrap();
    assert!(algo.remove("norm").is_some(), "a norm key in {text}");
    let st = safetensors::SafeTensors::deserialize(bytes).unwrap();
    let info = HashMap::from([("config".to_string(), meta.to_string())]);
    safetensors::serialize(st.tensors(), Some(info)).unwrap()
}

#[test]
fn every_algorithm_refuses_a_checkpoint_without_the_stats_its_config_needs() {
    for (kind, c) in all() {
        let tmp = tempfile::tempdir().unwrap();
        let keys = format!("{}{}obs_norm = true\n", c.keys, c.variants[0].keys);
        let mut tr = kind
            .fresh(RunSpec {
                env: "signal".into(),
                env_toml: SIGNAL.into(),
                seed: 7,
                steps: 10,
                algo: parse(&keys),
            })
            .unwrap();
        registry::train_fresh(tmp.path(), tr.as_mut(), "", &mut Quiet).unwrap();
        let bytes = std::fs::read(tmp.path().join("ckpt_10.safetensors")).unwrap();
        let old = common::write_bytes(tmp.path(), "old.safetensors", &without_norm(&bytes));
        let e = registry::restore(&old)
            .err()
            .unwrap_or_else(|| panic!("{}: restored without stats", kind.name()))
            .to_string();
        assert!(
            e.contains("old.safetensors") && e.contains("obs_norm"),
            "{}: {e}",
            kind.name()
        );
    }
}

// ---------------------------------------------------------------------------------------------
// what is particular to one algorithm

/// `smal train` for a few steps on `signal` with `text`; the printed output.
fn printed_config(algo: &str, text: &str) -> String {
    let tmp = tempfile::tempdir().unwrap();
    common::write(tmp.path(), "c.toml", text);
    let (ok, out, err) = train(tmp.path(), algo, "signal", 16, 0, "runs");
    assert!(ok, "{out}\n{err}");
    out
}

#[test]
fn presets_are_resolved_under_the_tables_keys() {
    // MADDPG's official preset, with the file's overrides
    let out = printed_config(
        "maddpg",
        "[maddpg]\npreset = \"official\"\nhidden = 16\nbatch = 32\n",
    );
    assert!(out.contains("preset = \"official\"") && out.contains("clip = \"per_tensor\""));
    assert!(
        out.contains("hidden = 16")
            && out.contains("batch = 32")
            && out.contains("lr_actor = 0.01"),
        "{out}"
    );
    // IC3Net's reference preset restores γ = 1
    let out = printed_config(
        "ic3net",
        "[ic3net]\npreset = \"ic3net_reference\"\nhidden = 8\nbatch_steps = 8\n",
    );
    assert!(
        out.contains("gamma = 1.0") && out.contains("hidden = 8"),
        "{out}"
    );
    // TRPO's baselines preset: tanh, observation normalisation, an MLP baseline
    let out = printed_config(
        "trpo",
        "[trpo]\npreset = \"trpo_baselines\"\nhidden = 8\nbatch = 20\n",
    );
    assert!(
        out.contains("activation = \"tanh\"")
            && out.contains("obs_norm = true")
            && out.contains("baseline = \"mlp\"")
            && out.contains("hidden = 8"),
        "{out}"
    );
    // `cmaddpg` is the [maddpg] table with centralised = true; the algorithm's name decides,
    // so a table that says otherwise is refused rather than mislabelling the run
    let out = printed_config("cmaddpg", "[maddpg]\nhidden = 8\n");
    assert!(out.contains("centralised = true"), "{out}");
    for (algo, says) in [("maddpg", "true"), ("cmaddpg", "false")] {
        let tmp = tempfile::tempdir().unwrap();
        common::write(
            tmp.path(),
            "c.toml",
            &format!("[maddpg]\ncentralised = {says}\nhidden = 8\n"),
        );
        let (ok, out, err) = train(tmp.path(), algo, "signal", 16, 0, "runs");
        assert!(!ok && err.contains("centralised"), "{algo}: {out}\n{err}");
        assert!(
            !tmp.path().join("runs").exists(),
            "{algo}: a run directory was made"
        );
    }
    // [algo] is accepted for any algorithm
    let out = printed_config("smal", "[algo]\nhidden = 8\nwarmup = 8\n");
    assert!(
        out.contains("[smal]") && out.contains("hidden = 8"),
        "{out}"
    );
}

/// The `ac` learner's keys: SAC's twin critics, learned α and replay ratio in the learning
/// defaults, A.2's single critic and fixed α in `paper`; bad values are refused naming the
/// key; a config saved before the keys existed reads them as off (the run it describes had
/// neither).
#[test]
fn smal_ac_keys_have_their_presets_and_checks() {
    use smal::algos::smal::config::SmalConfig;
    let table = |text: &str| text.parse::<toml::Table>().unwrap();
    let d = SmalConfig::from_table_for(&table("learner = \"ac\""), "multiant").unwrap();
    assert!(
        d.twin_q && d.autotune && d.target_entropy.is_none(),
        "{d:?}"
    );
    assert_eq!(
        (d.batch, d.update_every, d.lr_alpha, d.alpha),
        (256, 4, 1e-3, 0.01)
    );
    let p = SmalConfig::from_table(&table("preset = \"paper\"\nlearner = \"ac\"")).unwrap();
    assert!(!p.twin_q && !p.autotune, "{p:?}");
    assert_eq!(
        (p.batch, p.update_every, p.warmup, p.alpha),
        (250, 25, 10_000, 0.01)
    );
    let t = SmalConfig::from_table(&table("target_entropy = -0.5")).unwrap();
    assert_eq!(t.target_entropy, Some(-0.5));
    for (bad, key) in [
        ("lr_alpha = 0.0", "lr_alpha"),
        ("lr_alpha = -1e-3", "lr_alpha"),
        ("target_entropy = nan", "target_entropy"),
        ("learner = \"ac\"\nalpha = 0.0", "alpha"),
        ("learner = \"ac\"\naction_bound = \"clip\"", "action_bound"),
        ("action_bound = \"sigmoid\"", "action_bound"),
        ("adam_eps = 0.0", "adam_eps"),
        ("pg = { vf_coef = -1.0 }", "pg.vf_coef"),
    ] {
        let e = SmalConfig::from_table(&table(bad)).unwrap_err().to_string();
        assert!(e.contains(key), "{bad}: {e}");
    }
    // a fixed α of 0 stays allowed, and pg has no α to learn
    SmalConfig::from_table(&table("learner = \"ac\"\nalpha = 0.0\nautotune = false")).unwrap();
    SmalConfig::from_table(&table("learner = \"pg\"\nalpha = 0.0")).unwrap();
    // an old checkpoint's config: every key of today's but the new ones
    let mut old = toml::Table::try_from(SmalConfig::default()).unwrap();
    for k in [
        "twin_q",
        "autotune",
        "action_bound",
        "log_std_squash",
        "pi_reads_h",
        "adam_eps",
        "clip_joint",
    ] {
        assert!(old.remove(k).is_some());
    }
    let c: SmalConfig = toml::Value::Table(old).try_into().unwrap();
    assert!(!c.twin_q && !c.autotune);
    assert_eq!(c.action_bound, smal::algos::smal::config::ActionBound::Tanh);
    // the networks and optimisers such a config was trained with
    assert!(c.log_std_squash && c.pi_reads_h && !c.clip_joint);
    assert_eq!(c.adam_eps, 1e-8);
    // the saved config round-trips, an absent target entropy included
    let back: SmalConfig = toml::Value::try_from(d.clone())
        .unwrap()
        .try_into()
        .unwrap();
    assert_eq!(back, d);
}

#[test]
fn smal_starts_from_the_envs_preset_unless_the_table_names_one() {
    use smal::algos::smal::config::{Preset, SmalConfig};
    let table = |text: &str| text.parse::<toml::Table>().unwrap();
    for (env, want) in [
        ("waterworld", Preset::Waterworld),
        ("multiwalker", Preset::Multiwalker),
        ("multiant", Preset::Multiant),
        ("signal", Preset::Default),
        ("models/ant.xml", Preset::Default),
    ] {
        let c = SmalConfig::from_table_for(&table(""), env).unwrap();
        assert_eq!(c.preset, want, "{env}");
        // a table's own preset wins, and its keys still override
        let c = SmalConfig::from_table_for(&table("preset = \"paper\"\nhidden = 8"), env).unwrap();
        assert_eq!(
            (c.preset, c.hidden, c.gamma),
            (Preset::Paper, 8, 0.95),
            "{env}"
        );
    }
    // the learner and discount each env preset measured best with (docs/results.md, tuning
    // record)
    use smal::algos::smal::config::{Hidden, Learner};
    for (env, want) in [
        ("waterworld", (Learner::Ac, 0.99)),
        ("multiwalker", (Learner::Pg, 0.99)),
        ("multiant", (Learner::Ac, 0.95)),
        ("signal", (Learner::Pg, 0.99)),
    ] {
        let c = SmalConfig::from_table_for(&table(""), env).unwrap();
        assert_eq!((c.learner, c.gamma), want, "{env}");
        // PPO's value clipping, off on Multi-Walker only, which also has tanh hidden layers,
        // 1024-step rollouts in 16 minibatches, the scaled reward clipped at ±30 and an
        // annealed entropy bonus of 0.004 (docs/results.md, tuning record)
        let mw = env == "multiwalker";
        assert_eq!(c.pg.clip_value, !mw, "{env}");
        assert_eq!(c.activation == Hidden::Tanh, mw, "{env}");
        assert_eq!(
            (c.pg.rollout, c.pg.minibatches),
            if mw { (1024, 16) } else { (2048, 32) },
            "{env}"
        );
        assert_eq!(
            (c.reward_clip, c.pg.entropy_coef, c.pg.anneal_entropy),
            if mw {
                (30.0, 0.004, true)
            } else {
                (10.0, 0.0, false)
            },
            "{env}"
        );
    }
    // the CLI saves the env's preset in the run's config.toml
    let tmp = tempfile::tempdir().unwrap();
    common::write(tmp.path(), "c.toml", "[smal]\nhidden = 8\n");
    let (ok, out, err) = train(tmp.path(), "smal", "waterworld", 16, 0, "runs");
    assert!(
        ok && out.contains("preset = \"waterworld\""),
        "{out}\n{err}"
    );
}

#[test]
fn cmaddpg_team_reward_beats_random_and_maddpg_on_share() {
    let r = random_return("share");
    let (c, _) = trained("cmaddpg", "share", MADDPG_LEARN, 3000);
    let (m, _) = trained("maddpg", "share", MADDPG_LEARN, 3000);
    eprintln!("share: random {r:.3}, maddpg {m:.3}, cmaddpg {c:.3}");
    assert!(c > r + 4.0, "cmaddpg {c} vs random {r}");
    // the helper acts only under the team reward
    assert!(c > m + 4.0, "cmaddpg {c} vs maddpg {m}");
}

#[test]
fn centralised_trpo_team_reward_beats_random_and_shared_on_share() {
    let r = random_return("share");
    let run = |sharing: &str| {
        let keys = format!("hidden = 32\nbatch = 480\nsharing = \"{sharing}\"\n");
        trained("trpo", "share", &keys, 8000).0
    };
    let (c, s, k) = (run("centralised"), run("shared"), run("concurrent"));
    eprintln!("share: random {r:.3}, shared {s:.3}, concurrent {k:.3}, centralised {c:.3}");
    assert!(c > r + 4.0, "centralised {c} vs random {r}");
    // the helper acts only under the team reward
    assert!(c > s + 4.0, "centralised {c} vs shared {s}");
    // local rewards: nobody pays for the others, so everyone drifts towards staying still
    // (≈ 0); within this budget that only just beats random
    assert!(s > r && k > r, "shared {s} / concurrent {k} vs random {r}");
}

//! Driving an env with a fixed policy and recording every step: the engine of `smal rollout`.
//!
//! The CSV has one row per step and acting agent:
//!
//! `episode,t,agent,a0..a{act_dim−1},reward,reward/<term>…,task/<name>…,terminated,truncated`,
//! with `t` counting from 1. The reward terms are the agent's; the task metrics are the step's
//! values ([`super::Step::task`]), the same on every agent row of a step (sum them over one row
//! per step, not over agents). The same file can be read back as a recorded action sequence
//! ([`Policy::from_csv`]), so any env can be replayed against a reference implementation.

use super::vec::copy_seed;
use super::{AgentId, EnvError, MultiAgentEnv, Result};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

/// A fixed policy.
#[derive(Clone, Debug)]
pub enum Policy {
    /// every action 0
    Zero,
    /// every entry uniform in [−1, 1], from a seeded stream per episode
    Random,
    /// recorded actions keyed by (episode, t, agent)
    Actions(BTreeMap<(usize, usize, AgentId), Vec<f64>>),
}

impl Policy {
    /// Parses `zero`, `random` or `actions:FILE.csv`.
    pub fn parse(spec: &str) -> Result<Self> {
        match spec {
            "zero" => Ok(Policy::Zero),
            "random" => Ok(Policy::Random),
            _ => match spec.strip_prefix("actions:") {
                Some(path) => Self::from_csv(Path::new(path)),
                None => Err(EnvError::Config {
                    key: "policy".into(),
                    message: format!("{spec:?}: use zero, random or actions:FILE.csv"),
                }),
            },
        }
    }

    /// Reads recorded actions: a header with `episode`, `t`, `agent` and `a0`, `a1`, … columns
    /// (other columns are ignored), one row per step and agent.
    pub fn from_csv(path: &Path) -> Result<Self> {
        let err = |message: String| EnvError::Config {
            key: "policy".into(),
            message: format!("{}: {message}", path.display()),
        };
        let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
        let mut lines = text.lines().enumerate();
        let (_, header) = lines.next().ok_or_else(|| err("empty file".into()))?;
        let cols: Vec<&str> = header.split(',').map(str::trim).collect();
        let find = |name: &str| {
            cols.iter()
                .position(|c| *c == name)
                .ok_or_else(|| err(format!("no {name:?} column in the header")))
        };
        let (ce, ct, ca) = (find("episode")?, find("t")?, find("agent")?);
        let act_cols: Vec<usize> = (0..)
            .map_while(|k| cols.iter().position(|c| *c == format!("a{k}")))
            .collect();
        if act_cols.is_empty() {
            return Err(err("no a0 column in the header".into()));
        }
        let mut map = BTreeMap::new();
        for (i, line) in lines {
            if line.trim().is_empty() {
                continue;
            }
            let f: Vec<&str> = line.split(',').map(str::trim).collect();
            let get = |c: usize| {
                f.get(c)
                    .ok_or_else(|| err(format!("line {}: too few columns", i + 1)))
            };
            let num = |c: usize| -> Result<f64> {
                get(c)?
                    .parse::<f64>()
                    .map_err(|e| err(format!("line {}: column {}: {e}", i + 1, cols[c])))
            };
            let key = (num(ce)? as usize, num(ct)? as usize, num(ca)? as AgentId);
            let a = act_cols
                .iter()
                .map(|&c| num(c))
                .collect::<Result<Vec<_>>>()?;
            map.insert(key, a);
        }
        Ok(Policy::Actions(map))
    }
}

/// The outcome of one episode.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Episode {
    /// episode index
    pub episode: usize,
    /// the seed it was reset with
    pub seed: u64,
    /// env steps taken
    pub steps: usize,
    /// Σ over steps of the team reward
    pub team_return: f64,
    /// Σ over steps of each reward term, in `EnvSpec::reward_terms` order
    pub term_returns: Vec<f64>,
    /// the episode's task metrics (sum or mean over steps, [`super::EnvSpec::episode_task`]),
    /// in `EnvSpec::task_metrics` order, units there
    pub task: Vec<f64>,
    /// whether it ended by truncation (else by termination)
    pub truncated: bool,
}

/// Runs `episodes` episodes (episode e seeded with `copy_seed(seed, e)`), writing the CSV to
/// `out` when given.
pub fn rollout(
    env: &mut dyn MultiAgentEnv,
    policy: &Policy,
    episodes: usize,
    seed: u64,
    mut out: Option<&mut dyn Write>,
) -> Result<Vec<Episode>> {
    let spec = env.spec().clone();
    let io = |e: std::io::Error| EnvError::Config {
        key: "out".into(),
        message: e.to_string(),
    };
    if let Some(w) = out.as_deref_mut() {
        let mut header = String::from("episode,t,agent");
        for k in 0..spec.act_dim {
            header.push_str(&format!(",a{k}"));
        }
        header.push_str(",reward");
        for t in &spec.reward_terms {
            header.push_str(&format!(",reward/{t}"));
        }
        for m in &spec.task_metrics {
            header.push_str(&format!(",task/{}", m.name));
        }
        header.push_str(",terminated,truncated");
        writeln!(w, "{header}").map_err(io)?;
    }
    let mut result = Vec::with_capacity(episodes);
    let mut actions = Vec::new();
    let n_terms = spec.reward_terms.len();
    let mut task_sums = vec![0.0; spec.task_metrics.len()];
    for e in 0..episodes {
        let ep_seed = copy_seed(seed, e as u64);
        let mut rng = ChaCha8Rng::seed_from_u64(copy_seed(ep_seed, 0x5EED));
        let mut alive = env.reset(ep_seed)?.alive.clone();
        let mut ep = Episode {
            episode: e,
            seed: ep_seed,
            steps: 0,
            team_return: 0.0,
            term_returns: vec![0.0; n_terms],
            task: Vec::new(),
            truncated: false,
        };
        task_sums.fill(0.0);
        loop {
            let t = ep.steps + 1;
            actions.clear();
            for &id in &alive {
                match policy {
                    Policy::Zero => actions.extend(std::iter::repeat_n(0.0, spec.act_dim)),
                    Policy::Random => {
                        actions.extend((0..spec.act_dim).map(|_| rng.random_range(-1.0..=1.0)))
                    }
                    Policy::Actions(map) => {
                        let a = map.get(&(e, t, id)).ok_or_else(|| EnvError::Config {
                            key: "policy".into(),
                            message: format!(
                                "no recorded action for episode {e}, t {t}, agent {id}"
                            ),
                        })?;
                        if a.len() != spec.act_dim {
                            return Err(EnvError::Config {
                                key: "policy".into(),
                                message: format!(
                                    "the recorded action of agent {id} (episode {e}, t {t}) has {} \
                                     values; the env takes {}",
                                    a.len(),
                                    spec.act_dim
                                ),
                            });
                        }
                        actions.extend_from_slice(a);
                    }
                }
            }
            let step = env.step(&actions)?;
            ep.steps = step.t;
            ep.team_return += step.team_reward;
            for (acc, v) in ep.term_returns.iter_mut().zip(&step.terms) {
                *acc += v;
            }
            for (acc, v) in task_sums.iter_mut().zip(&step.task) {
                *acc += v;
            }
            if let Some(w) = out.as_deref_mut() {
                for (k, &id) in step.acted.iter().enumerate() {
                    let mut line = format!("{e},{t},{id}");
                    // acted agents were alive at the start: their actions are in alive order
                    for a in &actions[k * spec.act_dim..(k + 1) * spec.act_dim] {
                        line.push_str(&format!(",{a}"));
                    }
                    line.push_str(&format!(",{}", step.reward[k]));
                    for v in &step.agent_terms[k * n_terms..(k + 1) * n_terms] {
                        line.push_str(&format!(",{v}"));
                    }
                    for v in &step.task {
                        line.push_str(&format!(",{v}"));
                    }
                    line.push_str(&format!(
                        ",{},{}",
                        step.terminated[k] as u8, step.truncated as u8
                    ));
                    writeln!(w, "{line}").map_err(io)?;
                }
            }
            if step.done() {
                ep.truncated = step.truncated;
                ep.task = spec.episode_task(&task_sums, ep.steps);
                break;
            }
            alive.clone_from(&step.alive);
        }
        result.push(ep);
    }
    Ok(result)
}

/// Mean and (population) standard deviation.
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (0.0, 0.0);
    }
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n;
    (m, var.sqrt())
}

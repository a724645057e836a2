//! Driving an env with a fixed policy and recording every step: the engine of `smal rollout`.
//!
//! The CSV has one row per step and acting agent:
//!
//! `episode,t,agent,a0..a{act_dim−1},reward,reward/<term>…,task/<name>…,terminated,truncated`,
//! with `t` counting from 1. For an env made of a MuJoCo robot ([`MultiAgentEnv::actuators`])
//! the action columns are named by actuator instead, `act/<actuator>` for every actuator in the
//! model's order, and each agent's row fills the columns of its own actuators (the others stay
//! empty). The reward terms are the agent's; the task metrics are the step's values
//! ([`super::Step::task`]), the same on every agent row of a step (sum them over one row per
//! step, not over agents). The same file can be read back as a recorded action sequence
//! ([`Policy::from_csv`]), so any env can be replayed against a reference implementation.
//!
//! Recorded actions come in two orders ([`ActionOrder`]): per agent (`a0…` are an agent's
//! action slots, one row per step and agent; the default), or per actuator (one row per step,
//! `a0…a{nu−1}` the model's actuators in its order, as Gymnasium records them; an `agent`
//! column is not needed). `act/<actuator>` columns are read by name in either order.

use super::vec::copy_seed;
use super::{ActuatorMap, AgentId, EnvError, MultiAgentEnv, Result};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

/// The order of the action columns of a recorded file.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum ActionOrder {
    /// `a0…` are one agent's action slots, one row per step and agent
    #[default]
    Agent,
    /// `a0…a{nu−1}` are the model's actuators in its order, one row per step
    Actuator,
}

/// Recorded actions by actuator: per (episode, t), one value per actuator column (`None` where
/// a row left it empty).
#[derive(Clone, Debug, PartialEq)]
pub struct ByActuator {
    /// the actuator names of `act/<name>` columns, or `None` for positional `a0…` columns in
    /// the model's actuator order
    pub names: Option<Vec<String>>,
    /// values per (episode, t), one per column
    pub steps: BTreeMap<(usize, usize), Vec<Option<f64>>>,
    /// the file, for messages
    pub path: std::path::PathBuf,
}

/// A fixed policy.
#[derive(Clone, Debug)]
pub enum Policy {
    /// every action 0
    Zero,
    /// every entry uniform in [−1, 1], from a seeded stream per episode
    Random,
    /// recorded actions keyed by (episode, t, agent), in the agent's slot order
    Actions(BTreeMap<(usize, usize, AgentId), Vec<f64>>),
    /// recorded actions by actuator
    Actuators(ByActuator),
}

impl Policy {
    /// Parses `zero`, `random` or `actions:FILE.csv` (columns in `order`).
    pub fn parse(spec: &str, order: ActionOrder) -> Result<Self> {
        match spec {
            "zero" => Ok(Policy::Zero),
            "random" => Ok(Policy::Random),
            _ => match spec.strip_prefix("actions:") {
                Some(path) => Self::from_csv(Path::new(path), order),
                None => Err(EnvError::Config {
                    key: "policy".into(),
                    message: format!("{spec:?}: use zero, random or actions:FILE.csv"),
                }),
            },
        }
    }

    /// Reads recorded actions: a header with `episode`, `t` and either `act/<actuator>`
    /// columns (read by name) or `a0`, `a1`, … columns (an agent's slots with an `agent`
    /// column, or the actuators in model order with [`ActionOrder::Actuator`]); other columns
    /// are ignored.
    pub fn from_csv(path: &Path, order: ActionOrder) -> Result<Self> {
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
        let (ce, ct) = (find("episode")?, find("t")?);
        let named: Vec<(usize, String)> = cols
            .iter()
            .enumerate()
            .filter_map(|(i, c)| c.strip_prefix("act/").map(|n| (i, n.to_string())))
            .collect();
        let act_cols: Vec<usize> = if named.is_empty() {
            (0..)
                .map_while(|k| cols.iter().position(|c| *c == format!("a{k}")))
                .collect()
        } else {
            named.iter().map(|(i, _)| *i).collect()
        };
        if act_cols.is_empty() {
            return Err(err("no a0 or act/<actuator> column in the header".into()));
        }
        let by_actuator = !named.is_empty() || order == ActionOrder::Actuator;
        let ca = if by_actuator {
            None
        } else {
            Some(find("agent")?)
        };
        let mut slots = BTreeMap::new();
        let mut steps: BTreeMap<(usize, usize), Vec<Option<f64>>> = BTreeMap::new();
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
            let (e, t) = (num(ce)? as usize, num(ct)? as usize);
            match ca {
                Some(ca) => {
                    let a = act_cols
                        .iter()
                        .map(|&c| num(c))
                        .collect::<Result<Vec<_>>>()?;
                    slots.insert((e, t, num(ca)? as AgentId), a);
                }
                None => {
                    let row = steps
                        .entry((e, t))
                        .or_insert_with(|| vec![None; act_cols.len()]);
                    for (k, &c) in act_cols.iter().enumerate() {
                        if get(c)?.is_empty() {
                            continue;
                        }
                        let v = num(c)?;
                        match row[k] {
                            Some(old) if old.to_bits() != v.to_bits() => {
                                return Err(err(format!(
                                    "line {}: column {} gives {v} for episode {e}, t {t}, \
                                     which an earlier row gave as {old}",
                                    i + 1,
                                    cols[c]
                                )))
                            }
                            _ => row[k] = Some(v),
                        }
                    }
                }
            }
        }
        if by_actuator {
            Ok(Policy::Actuators(ByActuator {
                names: (!named.is_empty()).then(|| named.into_iter().map(|(_, n)| n).collect()),
                steps,
                path: path.to_path_buf(),
            }))
        } else {
            Ok(Policy::Actions(slots))
        }
    }
}

impl ByActuator {
    /// For each actuator of `map` (model order), the column of this file that holds it.
    fn columns(&self, map: &ActuatorMap) -> Result<Vec<Option<usize>>> {
        let err = |message: String| EnvError::Config {
            key: "policy".into(),
            message: format!("{}: {message}", self.path.display()),
        };
        match &self.names {
            Some(names) => {
                if let Some(n) = names.iter().find(|n| !map.names.contains(n)) {
                    return Err(err(format!(
                        "column act/{n} names no actuator of the model (actuators: {})",
                        map.names.join(", ")
                    )));
                }
                Ok(map
                    .names
                    .iter()
                    .map(|a| names.iter().position(|n| n == a))
                    .collect())
            }
            None => {
                let width = self.steps.values().next().map_or(0, Vec::len);
                if width != map.names.len() {
                    return Err(err(format!(
                        "has {width} action columns a0…, but the model has {} actuators \
                         ({}): in actuator order there is one column per actuator",
                        map.names.len(),
                        map.names.join(", ")
                    )));
                }
                Ok((0..width).map(Some).collect())
            }
        }
    }

    /// The action row of agent `id` at (episode `e`, step `t`), shape (act_dim,); padded slots 0.
    fn row(
        &self,
        map: &ActuatorMap,
        columns: &[Option<usize>],
        (e, t, id): (usize, usize, AgentId),
        act_dim: usize,
        out: &mut Vec<f64>,
    ) -> Result<()> {
        let err = |message: String| EnvError::Config {
            key: "policy".into(),
            message: format!("{}: {message}", self.path.display()),
        };
        let values = self
            .steps
            .get(&(e, t))
            .ok_or_else(|| err(format!("no recorded actions for episode {e}, t {t}")))?;
        let slots = map
            .slots
            .get(id as usize)
            .ok_or_else(|| err(format!("the env has no agent {id}")))?;
        for k in 0..act_dim {
            let v = match slots.get(k) {
                None => 0.0,
                Some(&a) => columns[a].and_then(|c| values[c]).ok_or_else(|| {
                    err(format!(
                        "no value for actuator {:?} (agent {id}) at episode {e}, t {t}",
                        map.names[a]
                    ))
                })?,
            };
            out.push(v);
        }
        Ok(())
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
    let map = env.actuators();
    let columns = match (policy, &map) {
        (Policy::Actuators(by), Some(m)) => by.columns(m)?,
        (Policy::Actuators(by), None) => {
            return Err(EnvError::Config {
                key: "policy".into(),
                message: format!(
                    "{}: actions by actuator need an env made of a MuJoCo robot; {} has no \
                     actuators",
                    by.path.display(),
                    spec.name
                ),
            })
        }
        _ => Vec::new(),
    };
    if let Some(w) = out.as_deref_mut() {
        let mut header = String::from("episode,t,agent");
        match &map {
            Some(m) => {
                for n in &m.names {
                    header.push_str(&format!(",act/{n}"));
                }
            }
            None => {
                for k in 0..spec.act_dim {
                    header.push_str(&format!(",a{k}"));
                }
            }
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
                    Policy::Actuators(by) => {
                        let m = map.as_ref().expect("checked above");
                        by.row(m, &columns, (e, t, id), spec.act_dim, &mut actions)?;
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
                    let row = &actions[k * spec.act_dim..(k + 1) * spec.act_dim];
                    match &map {
                        Some(m) => {
                            let mut cells = vec![String::new(); m.names.len()];
                            if let Some(slots) = m.slots.get(id as usize) {
                                for (slot, &a) in slots.iter().enumerate() {
                                    cells[a] = format!("{}", row[slot]);
                                }
                            }
                            for c in cells {
                                line.push(',');
                                line.push_str(&c);
                            }
                        }
                        None => {
                            for a in row {
                                line.push_str(&format!(",{a}"));
                            }
                        }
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

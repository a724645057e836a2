//! A ring buffer of multi-agent env steps: each record holds every agent alive at that step
//! (a variable number), so steps are sampled whole and the agents' coupling through messages
//! and the graph is kept. Capacity is counted in agent transitions; the oldest steps go first.
//!
//! A record carries what every algorithm stores (ids, observations, actions, log-probs,
//! rewards, flags, next observations, the episode link) plus an algorithm's own per-step data
//! in `extra: X` (SMAL's latent states, messages and graphs; `()` for MADDPG); the buffer knows
//! nothing of X. The common fields are flat `f32` vectors, row-major per agent (agent k's
//! observation is `obs[k·obs_dim .. (k+1)·obs_dim]`). A record knows the sequence number of the
//! previous step of its episode, which is how truncated back-propagation finds the previous
//! step's inputs.

use std::collections::{BTreeMap, VecDeque};

use nalgebra::DMatrix;

use crate::nn::params::ParamStore;

use rand::{Rng, RngExt};

/// One env step of every alive agent, with the algorithm's extras `X`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StepRecord<X> {
    /// agent ids, in alive order (n of them)
    pub ids: Vec<u32>,
    /// observations, (n, obs)
    pub obs: Vec<f32>,
    /// actions as stored by the algorithm (pre-tanh u for SMAL, the env's action for MADDPG),
    /// (n, act)
    pub u: Vec<f32>,
    /// log π(u) when acting, (n,) (empty where the algorithm keeps none)
    pub logp: Vec<f32>,
    /// raw rewards, (n,)
    pub r: Vec<f32>,
    /// terminated flags (1 or 0), (n,)
    pub done: Vec<f32>,
    /// next observations (zeros if the agent left), (n, obs)
    pub next_obs: Vec<f32>,
    /// sequence number of the previous step of the same episode, if any
    pub prev: Option<u64>,
    /// this step ended the episode (truncated, or no agent left)
    pub last: bool,
    /// the algorithm's own per-step data
    pub extra: X,
}

impl<X> StepRecord<X> {
    /// Agents in the step.
    pub fn n(&self) -> usize {
        self.ids.len()
    }
}

/// The ring of step records with extras `X`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Replay<X> {
    /// capacity in agent transitions
    pub capacity: usize,
    /// the records, oldest first after [`Replay::push`] wraps (ring order by `seq`)
    pub records: VecDeque<StepRecord<X>>,
    /// sequence number of `records[0]`
    pub first_seq: u64,
    /// agent transitions held
    pub agents: usize,
}

impl<X> Replay<X> {
    /// An empty buffer holding up to `capacity` agent transitions.
    pub fn new(capacity: usize) -> Self {
        Self {
            capacity,
            records: VecDeque::new(),
            first_seq: 0,
            agents: 0,
        }
    }

    /// Steps held.
    pub fn len(&self) -> usize {
        self.records.len()
    }

    /// Whether nothing is held.
    pub fn is_empty(&self) -> bool {
        self.records.is_empty()
    }

    /// The sequence number the next pushed record gets.
    pub fn next_seq(&self) -> u64 {
        self.first_seq + self.records.len() as u64
    }

    /// Appends a step, dropping the oldest steps beyond capacity; returns its sequence number.
    pub fn push(&mut self, rec: StepRecord<X>) -> u64 {
        let seq = self.next_seq();
        self.agents += rec.n();
        self.records.push_back(rec);
        while self.agents > self.capacity && self.records.len() > 1 {
            let old = self.records.pop_front().expect("non-empty");
            self.agents -= old.n();
            self.first_seq += 1;
        }
        seq
    }

    /// The record with sequence number `seq`, if still held.
    pub fn get(&self, seq: u64) -> Option<&StepRecord<X>> {
        if seq < self.first_seq {
            return None;
        }
        self.records.get((seq - self.first_seq) as usize)
    }

    /// Mutable access by sequence number.
    pub fn get_mut(&mut self, seq: u64) -> Option<&mut StepRecord<X>> {
        if seq < self.first_seq {
            return None;
        }
        self.records.get_mut((seq - self.first_seq) as usize)
    }

    /// Removes everything (the sequence numbers keep counting).
    pub fn clear(&mut self) {
        self.first_seq = self.next_seq();
        self.records.clear();
        self.agents = 0;
    }

    /// Draws whole steps uniformly (with replacement) until they hold at least `agents` agent
    /// transitions; returns their sequence numbers.
    pub fn sample<R: Rng>(&self, agents: usize, rng: &mut R) -> Vec<u64> {
        let mut out = Vec::new();
        let mut got = 0;
        if self.records.is_empty() {
            return out;
        }
        while got < agents {
            let k = rng.random_range(0..self.records.len());
            got += self.records[k].n().max(1);
            out.push(self.first_seq + k as u64);
        }
        out
    }
}

/// How the length of a buffer column's entry follows a record's agent count n.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Per {
    /// w entries per record
    Step,
    /// w per agent (n·w)
    Agent,
    /// w per ordered pair, self-pairs included (n²·w)
    Pair,
    /// w per ordered pair of distinct agents (n(n−1)·w)
    DistinctPair,
}

impl Per {
    fn count(self, n: usize) -> usize {
        match self {
            Per::Step => 1,
            Per::Agent => n,
            Per::Pair => n * n,
            Per::DistinctPair => n * n.saturating_sub(1),
        }
    }
}

/// One flat column of a buffer as a checkpoint stores it: its name, how its entries' lengths
/// follow n (the width w is recovered from the column's total length, so no dims are needed
/// to read it back), and how a record writes and reads it.
pub struct Column<X> {
    /// the name (`replay.<name>` in a checkpoint)
    pub name: &'static str,
    /// how an entry's length follows n
    pub per: Per,
    /// a record's entry
    pub get: fn(&StepRecord<X>) -> Vec<f32>,
    /// puts an entry back into a record
    pub set: fn(&mut StepRecord<X>, Vec<f32>),
}

/// An algorithm's per-step extras as buffer columns (none for `()`).
pub trait Extra: Default + Sized {
    /// The extras' columns.
    fn columns() -> Vec<Column<Self>>;
}

impl Extra for () {
    fn columns() -> Vec<Column<()>> {
        Vec::new()
    }
}

/// `prev` is stored as a flag: the previous step of an episode is always the previous record.
const PREV_MARK: u64 = u64::MAX;

fn flag(b: bool) -> Vec<f32> {
    vec![if b { 1.0 } else { 0.0 }]
}

/// Every column of a `Replay<X>`: the common fields, then X's.
pub fn columns<X: Extra>() -> Vec<Column<X>> {
    let mut c: Vec<Column<X>> = vec![
        Column {
            name: "ids",
            per: Per::Agent,
            get: |r| r.ids.iter().map(|&i| i as f32).collect(),
            set: |r, v| r.ids = v.iter().map(|&x| x as u32).collect(),
        },
        Column {
            name: "obs",
            per: Per::Agent,
            get: |r| r.obs.clone(),
            set: |r, v| r.obs = v,
        },
        Column {
            name: "u",
            per: Per::Agent,
            get: |r| r.u.clone(),
            set: |r, v| r.u = v,
        },
        Column {
            name: "logp",
            per: Per::Agent,
            get: |r| r.logp.clone(),
            set: |r, v| r.logp = v,
        },
        Column {
            name: "r",
            per: Per::Agent,
            get: |r| r.r.clone(),
            set: |r, v| r.r = v,
        },
        Column {
            name: "done",
            per: Per::Agent,
            get: |r| r.done.clone(),
            set: |r, v| r.done = v,
        },
        Column {
            name: "next_obs",
            per: Per::Agent,
            get: |r| r.next_obs.clone(),
            set: |r, v| r.next_obs = v,
        },
        Column {
            name: "prev",
            per: Per::Step,
            get: |r| flag(r.prev.is_some()),
            set: |r, v| r.prev = (v[0] > 0.5).then_some(PREV_MARK),
        },
        Column {
            name: "last",
            per: Per::Step,
            get: |r| flag(r.last),
            set: |r, v| r.last = v[0] > 0.5,
        },
    ];
    c.extend(X::columns());
    c
}

impl<X: Extra> Replay<X> {
    /// The buffer as named flat columns: `n` (agents per record) first, then [`columns`].
    pub fn to_columns(&self) -> Vec<(&'static str, Vec<f32>)> {
        let mut out = vec![("n", self.records.iter().map(|r| r.n() as f32).collect())];
        for c in columns::<X>() {
            out.push((c.name, self.records.iter().flat_map(c.get).collect()));
        }
        out
    }

    /// Rebuilds a buffer from the columns of [`Replay::to_columns`] (`get` returns a column
    /// by name); the error says which column does not fit.
    pub fn from_columns(
        capacity: usize,
        first_seq: u64,
        get: impl Fn(&str) -> Option<Vec<f32>>,
    ) -> Result<Self, String> {
        let missing = |name: &str| format!("replay column {name:?} is missing");
        let ns: Vec<usize> = get("n")
            .ok_or_else(|| missing("n"))?
            .iter()
            .map(|&x| x as usize)
            .collect();
        let mut records: Vec<StepRecord<X>> =
            ns.iter().map(|_| StepRecord::<X>::default()).collect();
        for c in columns::<X>() {
            let data = get(c.name).ok_or_else(|| missing(c.name))?;
            let units: usize = ns.iter().map(|&n| c.per.count(n)).sum();
            let width = data.len().checked_div(units).unwrap_or(0);
            if width * units != data.len() {
                return Err(format!(
                    "replay column {:?} has {} entries, not a multiple of {units}",
                    c.name,
                    data.len()
                ));
            }
            let mut at = 0;
            for (rec, &n) in records.iter_mut().zip(&ns) {
                let len = width * c.per.count(n);
                (c.set)(rec, data[at..at + len].to_vec());
                at += len;
            }
        }
        let mut replay = Replay::new(capacity);
        replay.first_seq = first_seq;
        for (k, mut rec) in records.into_iter().enumerate() {
            if rec.prev == Some(PREV_MARK) {
                rec.prev = (first_seq + k as u64).checked_sub(1);
            }
            replay.agents += rec.n();
            replay.records.push_back(rec);
        }
        Ok(replay)
    }
}

impl<X: Extra> Replay<X> {
    /// Adds the buffer's columns to a checkpoint store as `replay.<name>` row tensors, each
    /// with one pad entry so no tensor is empty; with `lens` (the stored lengths, for a
    /// template to read a checkpoint into), zeros of those lengths instead of the values.
    pub fn add_to_store(
        &self,
        out: &mut ParamStore<f32>,
        lens: Option<&BTreeMap<String, usize>>,
    ) -> crate::nn::Result<()> {
        for (name, data) in self.to_columns() {
            let mut row = match lens {
                Some(l) => vec![0.0; l.get(name).copied().unwrap_or(0)],
                None => data,
            };
            row.push(0.0);
            out.add(
                &format!("replay.{name}"),
                DMatrix::from_row_slice(1, row.len(), &row),
            )?;
        }
        Ok(())
    }

    /// The length of each column (what [`Replay::add_to_store`] needs to make a template).
    pub fn column_lens(&self) -> BTreeMap<String, usize> {
        self.to_columns()
            .into_iter()
            .map(|(name, data)| (name.to_string(), data.len()))
            .collect()
    }

    /// Reads a buffer back from the `replay.<name>` tensors of a checkpoint store.
    pub fn from_store(
        capacity: usize,
        first_seq: u64,
        store: &ParamStore<f32>,
    ) -> Result<Self, String> {
        Self::from_columns(capacity, first_seq, |name| {
            let v: Vec<f32> = store
                .value(store.id(&format!("replay.{name}"))?)
                .iter()
                .copied()
                .collect();
            Some(v[..v.len().saturating_sub(1)].to_vec())
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(n: usize, prev: Option<u64>, last: bool) -> StepRecord<()> {
        let f = |len: usize, k: f32| (0..len).map(|i| k + i as f32).collect::<Vec<f32>>();
        StepRecord {
            ids: (0..n as u32).collect(),
            obs: f(3 * n, 1.0),
            u: f(2 * n, 2.0),
            logp: Vec::new(),
            r: f(n, 3.0),
            done: vec![0.0; n],
            next_obs: f(3 * n, 4.0),
            prev,
            last,
            extra: (),
        }
    }

    #[test]
    fn columns_round_trip_with_varying_agent_counts() {
        let mut rp = Replay::<()>::new(100);
        rp.first_seq = 7;
        for (n, prev, last) in [(2, Some(6), false), (3, Some(7), true), (0, None, true)] {
            rp.records.push_back(rec(n, prev, last));
            rp.agents += n;
        }
        let cols: BTreeMap<&str, Vec<f32>> = rp.to_columns().into_iter().collect();
        let back = Replay::<()>::from_columns(100, 7, |n| cols.get(n).cloned()).unwrap();
        assert_eq!(back.records, rp.records);
        assert_eq!((back.agents, back.first_seq), (rp.agents, rp.first_seq));
        let mut bad = cols.clone();
        bad.get_mut("obs").unwrap().pop();
        let err = Replay::<()>::from_columns(100, 7, |n| bad.get(n).cloned()).unwrap_err();
        assert!(err.contains("\"obs\""), "{err}");
    }
}

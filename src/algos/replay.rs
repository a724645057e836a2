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

use std::collections::VecDeque;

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

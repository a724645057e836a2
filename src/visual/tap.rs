//! [`Tap`]: an env wrapper that keeps every reset and step ([`Tape`]).

use super::frame::{frame_of, scene_of, EpisodeTape};
use crate::envs::{AgentId, EnvSpec, MultiAgentEnv, Result, Step};
use std::sync::{Arc, Mutex, MutexGuard};

/// The episodes a [`Tap`] has seen, shared with whoever reads them.
#[derive(Debug, Default)]
pub struct Tape {
    /// finished and running episodes, oldest first
    pub episodes: Vec<EpisodeTape>,
}

/// Passes every call to the wrapped env and keeps a frame per reset and step in its [`Tape`].
/// The wrapped env's episodes are unchanged: same seed and actions, same steps.
pub struct Tap {
    inner: Box<dyn MultiAgentEnv>,
    tape: Arc<Mutex<Tape>>,
    keep_model: bool,
}

impl Tap {
    /// Wraps `inner`; with `keep_model` each episode also keeps a private copy of the model
    /// (MuJoCo envs), which videos need.
    pub fn new(inner: Box<dyn MultiAgentEnv>, keep_model: bool) -> Self {
        Tap {
            inner,
            tape: Arc::default(),
            keep_model,
        }
    }

    /// The shared tape: lock it to read or take the episodes recorded so far.
    pub fn tape(&self) -> Arc<Mutex<Tape>> {
        self.tape.clone()
    }

    fn lock(&self) -> MutexGuard<'_, Tape> {
        // a panic elsewhere cannot leave the tape half-written: each push is one operation
        self.tape.lock().unwrap_or_else(|e| e.into_inner())
    }
}

impl MultiAgentEnv for Tap {
    fn spec(&self) -> &EnvSpec {
        self.inner.spec()
    }

    fn reset(&mut self, seed: u64) -> Result<&Step> {
        self.inner.reset(seed)?;
        if let Some(view) = self.inner.view() {
            let model = match (&view, self.keep_model) {
                (crate::envs::View::Mujoco(v), true) => Some(v.data.model().try_clone()?),
                _ => None,
            };
            let frame = frame_of(&view, self.inner.last(), &[], self.inner.spec().dt);
            let episode = EpisodeTape {
                spec: self.inner.spec().clone(),
                seed,
                scene: scene_of(&view),
                frames: vec![frame],
                model,
            };
            self.lock().episodes.push(episode);
        }
        Ok(self.inner.last())
    }

    fn step(&mut self, actions: &[f64]) -> Result<&Step> {
        self.inner.step(actions)?;
        if let Some(view) = self.inner.view() {
            let frame = frame_of(&view, self.inner.last(), actions, self.inner.spec().dt);
            if let Some(ep) = self.lock().episodes.last_mut() {
                ep.frames.push(frame);
            }
        }
        Ok(self.inner.last())
    }

    fn last(&self) -> &Step {
        self.inner.last()
    }

    fn neighbours(&self) -> Vec<(AgentId, AgentId)> {
        self.inner.neighbours()
    }

    fn state(&self) -> Vec<f64> {
        self.inner.state()
    }

    fn state_bytes(&self) -> Vec<u8> {
        self.inner.state_bytes()
    }

    fn positions(&self) -> Vec<[f64; 2]> {
        self.inner.positions()
    }

    fn view(&self) -> Option<crate::envs::View<'_>> {
        self.inner.view()
    }

    fn actuators(&self) -> Option<crate::envs::ActuatorMap> {
        self.inner.actuators()
    }
}

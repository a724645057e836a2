//! # smal: Structural Multi-Agent Learning on MuJoCo
//!
//! A trainer for cooperative multi-agent continuous control. Agents carry a latent role `h`,
//! exchange messages `m` over a graph whose edges a relation network infers from the agents' `h`,
//! share rewards along those edges and learn by policy gradient, with a penalty that makes the
//! graph sparse (see `docs/algorithms/smal.md` and `../shared/spec/smal.md`).
//!
//! ## Architecture
//!
//! | module | what it does |
//! |---|---|
//! | [`mujoco`] | the safe layer over Debian's MuJoCo 2.2.2 (`mujoco-sys`); the only `unsafe` code |
//! | [`models`] | the robot files bundled from `models/`, and resolution of a name or a path to a file |
//! | [`urdf`] | URDF robots made trainable: an MJCF model with actuators, a floor and a start pose, compiled by MuJoCo |
//! | [`agents`] | one agent per subtree of the root body, or an explicit partition from a TOML sidecar |
//! | [`nn`] | networks, graph layers, distributions and optimisers on nalgebra, with hand-written backward passes |
//! | [`envs`] | the multi-agent environments on one contract |
//! | [`bench`](mod@bench) | the measurements behind `smal bench` |
//! | [`algos`] | SMAL and the baselines (MADDPG, C-MADDPG, IC3Net, PS-TRPO); `algos::core` holds what they share (errors, rows, the run driver, evaluation), `algos::registry` lists them |
//! | [`record`] | run directories, metrics CSV files, atomic writes, the `done` marker and training lock |
//! | [`sweep`] | sweep files expanded into runs, run here or as a Slurm job array, results gathered |
//! | [`reproduce`] | the paper's experiments (Tables 1-2, Figures 3-6) as bundled sweeps at three budgets, and their reports |
//! | [`plot`] | figures from files: learning curves of run directories (`smal plot`), bar, scatter and graph charts, PNG and SVG |
//! | [`visual`] | looking at episodes: MCAP recordings for Foxglove (`smal record`, `--record`) and videos through MuJoCo's own renderer or a 2-D drawing |
//! | [`config_file`] | config files as written: keys located by line, values TOML lets through refused, "did you mean" for unknown names |
//! | [`cli`] | the `smal` command line (the only place that uses `anyhow`) |
//!
//! Data flows from a model file (a path, or a bundled name) through [`mujoco::Model::load`] to
//! an environment that owns a [`mujoco::Data`], and from there into the learners.

#![deny(unsafe_code)]
#![warn(missing_docs)]

pub mod agents;
pub mod algos;
pub mod bench;
pub mod cli;
pub mod config_file;
pub mod envs;
pub mod models;
pub mod mujoco;
pub mod nn;
pub mod plot;
pub mod record;
pub mod reproduce;
pub mod sweep;
pub mod urdf;
pub mod visual;

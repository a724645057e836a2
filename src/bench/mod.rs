//! The measurements behind `smal bench`: each compares smal with a reference measured in the
//! same run and reports the ratio, never a timed assertion.

pub mod envs;
pub mod physics;

//! Shared helpers of the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// The repository root (where `models/` lives).
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The bundled ant on disk.
pub fn ant_path() -> PathBuf {
    root().join("models/ant.xml")
}

/// Writes `text` to `dir/name` and returns the path.
pub fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write test file");
    p
}

/// A deterministic control for step `i`, actuator `j`, in [-1, 1].
pub fn ctrl(i: usize, j: usize) -> f64 {
    (0.01 * i as f64 + j as f64).sin()
}

/// Bit patterns of a slice, for bitwise comparisons.
pub fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

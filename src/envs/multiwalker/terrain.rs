//! The terrain: PettingZoo's grass algorithm (hardcore off) on the episode RNG, and queries on
//! the resulting piecewise-linear chain.
//!
//! Vertex i lies at x_i = i · 14/30 m; the heightfield's columns fall on the vertices, so the
//! MuJoCo surface is the same chain as Box2D's edges.

use super::constants::{TERRAIN_GRASS, TERRAIN_HEIGHT, TERRAIN_STARTPAD, TERRAIN_STEP};
use rand::{Rng, RngExt};

/// numpy's `sign`: −1, 0 or +1 (0 at 0, unlike `f64::signum`).
pub fn sign(v: f64) -> f64 {
    if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// Terrain heights, m, shape (len,), at x_i = i · 14/30 m, drawn from `rng`:
/// ```text
/// y = 10/3; v = 0; counter = 20; oneshot = false
/// for i in 0..len:
///     if !oneshot: v = 0.8v + 0.01·sign(10/3 − y); if i > 20: v += U(−1, 1)/30; y += v
///     oneshot = false; y_i = y; counter −= 1
///     if counter == 0: counter = randint(5..=9); oneshot = true
/// ```
pub fn grass<R: Rng>(len: usize, rng: &mut R) -> Vec<f64> {
    let mut out = Vec::with_capacity(len);
    let mut y = TERRAIN_HEIGHT;
    let mut velocity = 0.0;
    let mut counter = TERRAIN_STARTPAD;
    let mut oneshot = false;
    for i in 0..len {
        if !oneshot {
            velocity = 0.8 * velocity + 0.01 * sign(TERRAIN_HEIGHT - y);
            if i > TERRAIN_STARTPAD {
                velocity += rng.random_range(-1.0..1.0) / 30.0;
            }
            y += velocity;
        }
        oneshot = false;
        out.push(y);
        counter -= 1;
        if counter == 0 {
            counter = rng.random_range(TERRAIN_GRASS / 2..TERRAIN_GRASS);
            oneshot = true;
        }
    }
    out
}

/// Flat terrain at `height` m, shape (len,).
pub fn flat(len: usize, height: f64) -> Vec<f64> {
    vec![height; len]
}

/// The x of vertex `i`, m.
pub fn vertex_x(i: usize) -> f64 {
    i as f64 * TERRAIN_STEP
}

/// Height of the chain at `x`, m (clamped to the end vertices outside the terrain).
pub fn height_at(heights: &[f64], x: f64) -> f64 {
    let n = heights.len();
    if n == 0 {
        return 0.0;
    }
    let u = x / TERRAIN_STEP;
    if u <= 0.0 {
        return heights[0];
    }
    let i = u.floor() as usize;
    if i + 1 >= n {
        return heights[n - 1];
    }
    let f = u - i as f64;
    heights[i] * (1.0 - f) + heights[i + 1] * f
}

/// Highest point of the chain for x in [x0, x1], m (the chain is linear between vertices, so
/// the maximum is at an end or a vertex).
pub fn max_height(heights: &[f64], x0: f64, x1: f64) -> f64 {
    let mut best = height_at(heights, x0).max(height_at(heights, x1));
    for (i, &h) in heights.iter().enumerate() {
        let x = vertex_x(i);
        if x >= x0 && x <= x1 {
            best = best.max(h);
        }
    }
    best
}

//! The lidar: 10 rays per walker through `mj_ray`, seeing the terrain and the other walkers,
//! never the package or the walker's own body.
//!
//! Ray k leaves the hull origin along (sin 0.15k, 0, −cos 0.15k) with the hull excluded and
//! geomgroup {terrain, walkers}. A hit on one of the walker's own legs is re-cast from just past
//! the point where the ray leaves that leg's box (computed from the geom's pose, exact for a
//! box), again with the hull excluded: a straight line leaves a convex box once, and a ray
//! leaving the convex hull never re-enters it, so four re-casts pass all four legs and the
//! walker never sees itself.

use super::constants::{LIDAR_MAX_RECASTS, LIDAR_RANGE, LIDAR_RAYS, LIDAR_STEP};
use crate::mujoco::{sys, Data, Model};
use std::ops::Deref;

/// Step past a leg's exit point before re-casting, m.
const RECAST_EPS: f64 = 1e-6;

/// A box geom of the walker's own legs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OwnBox {
    /// geom id
    pub geom: usize,
    /// half sizes, m, shape (3,)
    pub half: [f64; 3],
}

/// One reading of one ray.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RayHit {
    /// distance / 5.3333 m clipped to 1 (1 when nothing is hit within range)
    pub fraction: f64,
    /// the geom hit within range, `None` when nothing is
    pub geom: Option<usize>,
}

/// Unit direction of ray `k` in the world frame, shape (3,).
pub fn ray_dir(k: usize) -> [f64; 3] {
    let a = LIDAR_STEP * k as f64;
    [a.sin(), 0.0, -a.cos()]
}

/// Distance along `dir` (unit) from `pnt` at which the ray leaves box `b` (world frame, m).
fn box_exit<M: Deref<Target = Model>>(
    data: &Data<M>,
    b: &OwnBox,
    pnt: [f64; 3],
    dir: [f64; 3],
) -> f64 {
    let c = &data.geom_xpos()[3 * b.geom..3 * b.geom + 3];
    let r = &data.geom_xmat()[9 * b.geom..9 * b.geom + 9];
    let rel = [pnt[0] - c[0], pnt[1] - c[1], pnt[2] - c[2]];
    let mut exit = f64::INFINITY;
    for axis in 0..3 {
        // local coordinates: R^T (p − c), R^T d (xmat is row-major, world = R · local)
        let p = r[axis] * rel[0] + r[3 + axis] * rel[1] + r[6 + axis] * rel[2];
        let d = r[axis] * dir[0] + r[3 + axis] * dir[1] + r[6 + axis] * dir[2];
        if d > 1e-12 {
            exit = exit.min((b.half[axis] - p) / d);
        } else if d < -1e-12 {
            exit = exit.min((-b.half[axis] - p) / d);
        }
    }
    exit
}

/// Casts ray `dir` from `origin` for the walker with hull body `hull` and leg boxes `own`.
pub fn cast<M: Deref<Target = Model>>(
    data: &Data<M>,
    origin: [f64; 3],
    dir: [f64; 3],
    hull: usize,
    own: &[OwnBox],
    groups: &[u8; sys::mjNGROUP as usize],
) -> RayHit {
    let none = RayHit {
        fraction: 1.0,
        geom: None,
    };
    let mut start = 0.0;
    for _ in 0..=LIDAR_MAX_RECASTS {
        let p = [
            origin[0] + start * dir[0],
            origin[1] + start * dir[1],
            origin[2] + start * dir[2],
        ];
        let Some((d, g)) = data.ray_group(p, dir, groups, Some(hull), true) else {
            return none;
        };
        if start + d > LIDAR_RANGE {
            return none;
        }
        match own.iter().find(|b| b.geom == g) {
            // own leg: continue from just past where the ray leaves it
            Some(b) => start += box_exit(data, b, p, dir).max(d) + RECAST_EPS,
            None => {
                return RayHit {
                    fraction: ((start + d) / LIDAR_RANGE).min(1.0),
                    geom: Some(g),
                }
            }
        }
    }
    none
}

/// Casts the walker's 10 rays from `origin` into `out`.
pub fn scan<M: Deref<Target = Model>>(
    data: &Data<M>,
    origin: [f64; 3],
    hull: usize,
    own: &[OwnBox],
    groups: &[u8; sys::mjNGROUP as usize],
    out: &mut [RayHit; LIDAR_RAYS],
) {
    for (k, hit) in out.iter_mut().enumerate() {
        *hit = cast(data, origin, ray_dir(k), hull, own, groups);
    }
}

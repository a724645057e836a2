//! The pursuers' range sensors (spec 1.2, Sensors): K world-frame rays per pursuer, one
//! nearest-object reading per channel and ray, plus the wall channel.
//!
//! Ray k points along `s_k = (cos θ_k, sin θ_k)`, `θ_k = 2πk/K`. An object at c (radius ρ,
//! velocity u, speed scale U) seen from p (velocity v, V = pursuer_speed):
//! ```text
//! d = c − p;  proj = s_k·d;  sensed = proj ≥ 0 and proj − ρ ≤ R and |d|² − proj² ≤ ρ²
//! dist  = sensed ? clip(proj/R, 0, 1) : 1.0
//! speed = sensed ? s_k·(u − v)/(U + V) : 0.0
//! ```
//! Per channel a ray keeps the object of smallest `dist` (ties: lowest index). Objects farther
//! than `√((R + ρ)² + ρ²)` can be sensed by no ray and are skipped before the ray loop; the
//! result is the same as testing every ray against every object.

use std::f64::consts::PI;

/// The ray directions of one pursuer's sensors.
#[derive(Clone, Debug)]
pub struct Rays {
    /// cos θ_k, shape (K,)
    pub cos: Vec<f64>,
    /// sin θ_k, shape (K,)
    pub sin: Vec<f64>,
    /// sensor range R, units
    pub range: f64,
}

impl Rays {
    /// K rays at angles 2πk/K of length `range` (units).
    pub fn new(k: usize, range: f64) -> Self {
        let theta = |i: usize| 2.0 * PI * i as f64 / k as f64;
        Self {
            cos: (0..k).map(|i| theta(i).cos()).collect(),
            sin: (0..k).map(|i| theta(i).sin()).collect(),
            range,
        }
    }

    /// Number of rays K.
    pub fn len(&self) -> usize {
        self.cos.len()
    }

    /// Whether there are no rays.
    pub fn is_empty(&self) -> bool {
        self.cos.is_empty()
    }
}

/// One channel's objects, as seen by the sensors.
#[derive(Clone, Copy)]
pub struct Channel<'a> {
    /// centres, units, shape (n,)
    pub pos: &'a [[f64; 2]],
    /// velocities, units/s, shape (n,); `None` for objects at rest (obstacles)
    pub vel: Option<&'a [[f64; 2]]>,
    /// the objects' radius ρ, units
    pub radius: f64,
    /// 1/(U + V), s/units: the speed feature's scale
    pub inv_speed_scale: f64,
    /// an index to ignore (the observing pursuer itself in the pursuer channel)
    pub skip: Option<usize>,
}

/// Fills one channel for a pursuer at `p` (units) with velocity `v` (units/s): `dist` and
/// `speed`, each shape (K,), as in the module docs.
pub fn sense(
    rays: &Rays,
    p: [f64; 2],
    v: [f64; 2],
    ch: &Channel<'_>,
    dist: &mut [f64],
    speed: &mut [f64],
) {
    let k = rays.len();
    let dist = &mut dist[..k];
    let speed = &mut speed[..k];
    dist.fill(f64::INFINITY);
    speed.fill(0.0);
    let r = rays.range;
    let rho = ch.radius;
    let rho2 = rho * rho;
    let reach = r + rho;
    // a margin so that rounding never culls a sensed object
    let cull = (reach * reach + rho2) * (1.0 + 1e-9) + 1e-12;
    for (j, c) in ch.pos.iter().enumerate() {
        if ch.skip == Some(j) {
            continue;
        }
        let dx = c[0] - p[0];
        let dy = c[1] - p[1];
        let dd = dx * dx + dy * dy;
        if dd > cull {
            continue;
        }
        let (ux, uy) = match ch.vel {
            Some(vel) => (vel[j][0] - v[0], vel[j][1] - v[1]),
            None => (-v[0], -v[1]),
        };
        for i in 0..k {
            let (sx, sy) = (rays.cos[i], rays.sin[i]);
            let proj = sx * dx + sy * dy;
            if proj < 0.0 || proj - rho > r || dd - proj * proj > rho2 {
                continue;
            }
            let d = (proj / r).clamp(0.0, 1.0);
            if d < dist[i] {
                dist[i] = d;
                speed[i] = (sx * ux + sy * uy) * ch.inv_speed_scale;
            }
        }
    }
    for d in dist.iter_mut() {
        if *d == f64::INFINITY {
            *d = 1.0;
        }
    }
}

/// Fills the wall channel, shape (K,), for a pursuer at `p` (units): the fraction of each ray
/// inside the square, `ratio = min over axes of (clip(e, 0, 1) − p)/(R·s_k)` with
/// `e = p + R·s_k` (an axis with `|R·s_k| ≤ 1e-8` counts 1), and 1.0 when `ratio ≥ 1 − 1e-4`.
pub fn walls(rays: &Rays, p: [f64; 2], out: &mut [f64]) {
    let r = rays.range;
    for (i, o) in out[..rays.len()].iter_mut().enumerate() {
        let mut ratio = 1.0f64;
        for (s, x) in [(rays.cos[i], p[0]), (rays.sin[i], p[1])] {
            let rs = r * s;
            if rs.abs() > 1e-8 {
                let e = (x + rs).clamp(0.0, 1.0);
                ratio = ratio.min((e - x) / rs);
            }
        }
        *o = if ratio < 1.0 - 1e-4 { ratio } else { 1.0 };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Every ray against every object, straight from the spec's formulas.
    fn brute(rays: &Rays, p: [f64; 2], v: [f64; 2], ch: &Channel<'_>) -> (Vec<f64>, Vec<f64>) {
        let k = rays.len();
        let mut dist = vec![1.0; k];
        let mut speed = vec![0.0; k];
        for i in 0..k {
            let s = [rays.cos[i], rays.sin[i]];
            let mut best: Option<(f64, f64)> = None;
            for (j, c) in ch.pos.iter().enumerate() {
                if ch.skip == Some(j) {
                    continue;
                }
                let d = [c[0] - p[0], c[1] - p[1]];
                let proj = s[0] * d[0] + s[1] * d[1];
                let sensed = proj >= 0.0
                    && proj - ch.radius <= rays.range
                    && d[0] * d[0] + d[1] * d[1] - proj * proj <= ch.radius * ch.radius;
                if !sensed {
                    continue;
                }
                let dd = (proj / rays.range).clamp(0.0, 1.0);
                let u = ch.vel.map_or([0.0, 0.0], |vel| vel[j]);
                let sp = (s[0] * (u[0] - v[0]) + s[1] * (u[1] - v[1])) * ch.inv_speed_scale;
                if best.is_none_or(|(b, _)| dd < b) {
                    best = Some((dd, sp));
                }
            }
            if let Some((d, s)) = best {
                dist[i] = d;
                speed[i] = s;
            }
        }
        (dist, speed)
    }

    #[test]
    fn culled_sensing_equals_brute_force() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let rays = Rays::new(30, 0.2);
        let mut hits = 0;
        for _ in 0..2000 {
            let p = [rng.random::<f64>(), rng.random::<f64>()];
            let v = [rng.random::<f64>() - 0.5, rng.random::<f64>() - 0.5];
            let n = 12;
            let pos: Vec<[f64; 2]> = (0..n)
                .map(|_| {
                    let r = 0.3 * rng.random::<f64>();
                    let a = 6.3 * rng.random::<f64>();
                    [p[0] + r * a.cos(), p[1] + r * a.sin()]
                })
                .collect();
            let vel: Vec<[f64; 2]> = (0..n)
                .map(|_| [rng.random::<f64>() - 0.5, rng.random::<f64>() - 0.5])
                .collect();
            let ch = Channel {
                pos: &pos,
                vel: Some(&vel),
                radius: 0.03,
                inv_speed_scale: 1.0 / 0.3,
                skip: Some(3),
            };
            let mut d = vec![0.0; 30];
            let mut s = vec![0.0; 30];
            sense(&rays, p, v, &ch, &mut d, &mut s);
            let (bd, bs) = brute(&rays, p, v, &ch);
            assert_eq!(d, bd);
            assert_eq!(s, bs);
            hits += d.iter().filter(|x| **x < 1.0).count();
        }
        assert!(hits > 1000, "the scenes should sense things: {hits}");
    }

    #[test]
    fn wall_fraction() {
        let rays = Rays::new(4, 0.2);
        let mut out = vec![0.0; 4];
        // 0.05 from the right wall: ray 0 (+x) is a quarter inside; +y, −x, −y rays fully inside
        walls(&rays, [0.95, 0.5], &mut out);
        assert!((out[0] - 0.25).abs() < 1e-12, "{out:?}");
        assert_eq!(&out[1..], &[1.0, 1.0, 1.0]);
    }
}

//! Closed-form motion of circles in the unit square with exact-time-of-impact reflections off
//! the walls and the circular obstacles (spec 1.2, Physics step 3).
//!
//! Objects move in straight lines; a circle of radius ρ hits a wall when its centre reaches ρ
//! or 1 − ρ (that velocity component is negated) and an obstacle of radius R_o centred at o when
//! `|x − o| = R_o + ρ` (`v ← v − 2(v·n)n`, n the unit normal). Reflections are elastic: the
//! speed is preserved. Objects do not collide with each other. This module does not know about
//! pursuers, food or rewards.

/// Reflections handled for one object in one call before the rest of the interval is dropped
/// (a guard against numerical ping-pong; the spec's metric counts more than
/// [`MANY_EVENTS`]).
pub const MAX_EVENTS: u32 = 64;

/// More reflection events than this for one object in one substep is counted in the metrics.
pub const MANY_EVENTS: u32 = 8;

/// What the next event of a moving circle is.
#[derive(Clone, Copy)]
enum Hit {
    None,
    Wall(usize, f64),
    Obstacle(usize),
}

/// Moves one circle for `h` seconds, reflecting at the exact time of each impact, in time order.
///
/// - `pos`: centre, units, updated in place
/// - `vel`: velocity, units/s, updated in place (its norm is preserved)
/// - `rho`: the circle's radius, units
/// - `obstacles`: obstacle centres, units, shape (n_obstacles,)
/// - `obstacle_radius`: R_o, units
///
/// Returns the number of reflection events.
pub fn advance(
    pos: &mut [f64; 2],
    vel: &mut [f64; 2],
    rho: f64,
    h: f64,
    obstacles: &[[f64; 2]],
    obstacle_radius: f64,
) -> u32 {
    let reach = obstacle_radius + rho;
    let reach2 = reach * reach;
    let mut tau = h;
    let mut events = 0;
    while tau > 0.0 {
        if events >= MAX_EVENTS {
            // stay at the last impact point, which is inside the square
            break;
        }
        let mut t_hit = tau;
        let mut hit = Hit::None;
        // walls: the time the centre reaches ρ or 1 − ρ along each axis
        for axis in 0..2 {
            let v = vel[axis];
            let (wall, t) = if v > 0.0 {
                (1.0 - rho, (1.0 - rho - pos[axis]) / v)
            } else if v < 0.0 {
                (rho, (rho - pos[axis]) / v)
            } else {
                continue;
            };
            let t = t.max(0.0);
            if t < t_hit {
                t_hit = t;
                hit = Hit::Wall(axis, wall);
            }
        }
        // obstacles: the first root of |d + v t|² = (R_o + ρ)² while approaching
        for (j, o) in obstacles.iter().enumerate() {
            let dx = pos[0] - o[0];
            let dy = pos[1] - o[1];
            let b = dx * vel[0] + dy * vel[1];
            if b >= 0.0 {
                continue;
            }
            let a = vel[0] * vel[0] + vel[1] * vel[1];
            let c = dx * dx + dy * dy - reach2;
            let disc = b * b - a * c;
            if disc < 0.0 {
                continue;
            }
            // the smaller root (−b − √disc)/a written as c/(−b + √disc), stable for small c;
            // c < 0 (numerically inside) gives t < 0: reflect now
            let t = (c / (-b + disc.sqrt())).max(0.0);
            if t < t_hit {
                t_hit = t;
                hit = Hit::Obstacle(j);
            }
        }
        pos[0] += vel[0] * t_hit;
        pos[1] += vel[1] * t_hit;
        tau -= t_hit;
        match hit {
            Hit::None => break,
            Hit::Wall(axis, wall) => {
                pos[axis] = wall;
                vel[axis] = -vel[axis];
            }
            Hit::Obstacle(j) => {
                let o = obstacles[j];
                let nx = pos[0] - o[0];
                let ny = pos[1] - o[1];
                let n2 = nx * nx + ny * ny;
                if n2 > 0.0 {
                    let k = 2.0 * (vel[0] * nx + vel[1] * ny) / n2;
                    vel[0] -= k * nx;
                    vel[1] -= k * ny;
                } else {
                    vel[0] = -vel[0];
                    vel[1] = -vel[1];
                }
            }
        }
        events += 1;
    }
    events
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wall_reflection_at_exact_time() {
        // centre 0.1 from the right wall's contact line, speed 1: hits at t = 0.1, then 0.1 back
        let mut p = [0.8, 0.5];
        let mut v = [1.0, 0.0];
        let n = advance(&mut p, &mut v, 0.1, 0.2, &[], 0.0);
        assert_eq!(n, 1);
        assert!((p[0] - 0.8).abs() < 1e-12, "{p:?}");
        assert_eq!(v, [-1.0, 0.0]);
    }

    #[test]
    fn head_on_obstacle_reflects_back() {
        let mut p = [0.1, 0.5];
        let mut v = [1.0, 0.0];
        // contact when x = 0.5 − 0.1 − 0.05 = 0.35, at t = 0.25; 0.05 back after 0.3
        let n = advance(&mut p, &mut v, 0.05, 0.3, &[[0.5, 0.5]], 0.1);
        assert_eq!(n, 1);
        assert!((p[0] - 0.30).abs() < 1e-12, "{p:?}");
        assert!((v[0] + 1.0).abs() < 1e-12 && v[1].abs() < 1e-12);
    }

    #[test]
    fn oblique_obstacle_keeps_speed_and_stays_out() {
        let mut p = [0.2, 0.45];
        let mut v = [0.9f64, 0.1];
        let speed = (v[0] * v[0] + v[1] * v[1]).sqrt();
        advance(&mut p, &mut v, 0.02, 0.5, &[[0.5, 0.5]], 0.1);
        let s2 = (v[0] * v[0] + v[1] * v[1]).sqrt();
        assert!((speed - s2).abs() < 1e-12);
        let d = ((p[0] - 0.5f64).powi(2) + (p[1] - 0.5f64).powi(2)).sqrt();
        assert!(d >= 0.12 - 1e-12, "{d}");
    }
}

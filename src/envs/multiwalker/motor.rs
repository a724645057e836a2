//! The Box2D-style joint motor, emulated in Rust before every substep.
//!
//! Box2D drives a joint's velocity to `motorSpeed = SPEED·sign(a)` with an impulse capped at
//! `maxMotorTorque·dt = 80|a|·dt`. We apply the explicit velocity feedback
//! `τ = clip(k·(SPEED·sign(a) − q̇), −80|a|, +80|a|)` with `k = motor_gain·M_jj/h`, where `M_jj`
//! is the joint's diagonal of the joint-space inertia (`qM` at `dof_Madr`, from the previous
//! substep) and h the timestep: with gain 1 one substep would remove the whole velocity error
//! of an isolated joint; 0.5 (the default) stays stable when the joint is coupled to the hull.
//! a = 0 gives τ = 0 (limp).
//!
//! Stability: the feedback removes the fraction `motor_gain·M_jj·(M⁻¹)_jj` of the velocity
//! error per substep, and `M_jj·(M⁻¹)_jj ≥ 1` grows with the coupling: it is ≈ 4 for a knee
//! whose hip is limp, so 0.5 is near the edge there (the torque clip bounds any overshoot);
//! measured, a free knee settles within 1 % of its target speed in 2–5 env steps.

use super::constants::MOTOR_TORQUE;
use super::terrain::sign;

/// Torque of one motor, N·m: `clip(k·(speed·sign(a) − qdot), ±80·min(|a|, 1))`.
///
/// `a` is the action in [−1, 1], `speed` the target speed (rad/s), `qdot` the joint velocity
/// (rad/s) and `k` the feedback gain (N·m·s/rad).
pub fn motor_torque(a: f64, speed: f64, qdot: f64, k: f64) -> f64 {
    let limit = MOTOR_TORQUE * a.abs().min(1.0);
    (k * (speed * sign(a) - qdot)).clamp(-limit, limit)
}

/// Feedback gain `k = motor_gain·M_jj/h`, N·m·s/rad, from the inertia diagonal `m_jj`
/// (kg·m²) and the timestep `h` (s).
pub fn feedback_gain(motor_gain: f64, m_jj: f64, h: f64) -> f64 {
    motor_gain * m_jj / h
}

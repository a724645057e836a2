//! Discounted returns and generalised advantage estimation over agent transitions whose
//! successor (the same agent's next transition in the same episode) is given by index.

/// GAE(γ, λ): `A_t = δ_t + γλ · A_{next(t)}` with `δ_t = r_t + γ(1 − d_t) V(s'_t) − V(s_t)`.
///
/// All slices have one entry per transition; `next[t]` is the index (> t) of the same agent's
/// next transition, or `None` when the trajectory stops there (terminated, truncated, or the
/// rollout ended: then `V(s'_t)` bootstraps). Returns (advantages, return targets A + V).
pub fn gae(
    reward: &[f64],
    done: &[bool],
    value: &[f64],
    next_value: &[f64],
    next: &[Option<usize>],
    gamma: f64,
    lambda: f64,
) -> (Vec<f64>, Vec<f64>) {
    let n = reward.len();
    let mut adv = vec![0.0; n];
    for t in (0..n).rev() {
        let cont = if done[t] { 0.0 } else { 1.0 };
        let delta = reward[t] + gamma * cont * next_value[t] - value[t];
        let later = match next[t] {
            Some(k) if !done[t] => adv[k],
            _ => 0.0,
        };
        adv[t] = delta + gamma * lambda * later;
    }
    let ret = adv.iter().zip(value).map(|(a, v)| a + v).collect();
    (adv, ret)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gae_with_lambda_one_is_the_discounted_return_minus_value() {
        // r = 1, 1, 1 then terminated; V = 0: A_0 = 1 + γ + γ²
        let (adv, ret) = gae(
            &[1.0, 1.0, 1.0],
            &[false, false, true],
            &[0.0; 3],
            &[0.0; 3],
            &[Some(1), Some(2), None],
            0.5,
            1.0,
        );
        assert_eq!(adv, vec![1.75, 1.5, 1.0]);
        assert_eq!(ret, adv);
    }
}

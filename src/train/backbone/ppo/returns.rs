//! PPO's returns: generalized advantage estimation and the log reward
//! shaping of `ppo.reward_shaping: log`.

/// Generalized advantage estimation over one env's rollout.
///
/// `rewards[t]`, `values[t]` = V(s_t), `ends[t]` = the episode ended at step t
/// (so V(s_{t+1}) is not used there), `last_value` = V(s_T) for bootstrapping
/// the unfinished tail. Returns (advantages, returns = advantages + values).
pub fn gae(
    rewards: &[f64],
    values: &[f64],
    ends: &[bool],
    last_value: f64,
    gamma: f64,
    lambda: f64,
) -> (Vec<f64>, Vec<f64>) {
    let n = rewards.len();
    let mut adv = vec![0.0; n];
    let mut next_adv = 0.0;
    let mut next_value = last_value;
    for t in (0..n).rev() {
        let live = if ends[t] { 0.0 } else { 1.0 };
        let delta = rewards[t] + gamma * next_value * live - values[t];
        next_adv = delta + gamma * lambda * live * next_adv;
        adv[t] = next_adv;
        next_value = values[t];
    }
    let ret = adv.iter().zip(values).map(|(a, v)| a + v).collect();
    (adv, ret)
}

/// Table 10's reward shaping: `log(|r| + 1) · (2·1[r ≥ 0] − 1[r < 0])`.
pub fn shape_log(r: f64) -> f64 {
    let m = (r.abs() + 1.0).ln();
    if r >= 0.0 {
        2.0 * m
    } else {
        -m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gae_hand_computed() {
        // Three steps, the episode ends at step 1, the tail bootstraps from 0.5.
        let r = [1.0, 2.0, 3.0];
        let v = [0.1, 0.2, 0.3];
        let ends = [false, true, false];
        let (g, l) = (0.9, 0.8);
        let (adv, ret) = gae(&r, &v, &ends, 0.5, g, l);
        let d2 = 3.0 + 0.9 * 0.5 - 0.3; // 3.15
        let d1 = 2.0 - 0.2; // 1.8 (terminal)
        let d0 = 1.0 + 0.9 * 0.2 - 0.1; // 1.08
        let a2 = d2;
        let a1 = d1;
        let a0 = d0 + g * l * a1; // 1.08 + 0.72 * 1.8 = 2.376
        for (x, y) in adv.iter().zip([a0, a1, a2]) {
            assert!((x - y).abs() < 1e-12, "{adv:?}");
        }
        assert!((ret[0] - (a0 + 0.1)).abs() < 1e-12);
        assert!((a0 - 2.376).abs() < 1e-12);
    }

    #[test]
    fn gae_bd_targets_are_final_bd_with_lambda_one() {
        // γ = 1, λ = 1, BD as terminal reward: the return is the final BD.
        let r = [0.0, 0.0, 0.7];
        let v = [0.3, 0.1, 0.9];
        let (_, ret) = gae(&r, &v, &[false, false, true], 123.0, 1.0, 1.0);
        assert!(ret.iter().all(|x| (x - 0.7).abs() < 1e-12));
    }

    #[test]
    fn log_shaping() {
        assert_eq!(shape_log(0.0), 0.0);
        assert!((shape_log(1.0) - 2.0 * 2f64.ln()).abs() < 1e-12);
        assert!((shape_log(-1.0) + 2f64.ln()).abs() < 1e-12);
    }
}

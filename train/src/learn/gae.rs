//! Generalised advantage estimation (Schulman et al. 2016) over one environment's stretch
//! of a rollout, with the environment's ends told apart:
//!
//! - `terminal[t]`: the join attempt ended at step `t` (success, failure, collision,
//!   abandonment); nothing after it belongs to this trajectory and it does not bootstrap.
//! - `cut[t]`: the stretch ends after `t` without the attempt ending (the episode was
//!   truncated, the rollout ended, or the next step was a simulator fault and was dropped):
//!   `t` bootstraps from `next_value[t]`, the value of the state its action led to, but
//!   the recursion stops there.
//!
//! `delta_t = r_t + γ V(s'_t) (1 - terminal_t) - V(s_t)` and
//! `A_t = delta_t + γ λ (1 - terminal_t) (1 - cut_t) A_{t+1}`; the returns are `A + V`.

/// Advantages and returns of one stretch (all slices of the same length).
pub fn advantages(
    rewards: &[f32],
    values: &[f32],
    next_values: &[f32],
    terminal: &[bool],
    cut: &[bool],
    gamma: f32,
    lambda: f32,
) -> (Vec<f32>, Vec<f32>) {
    let n = rewards
        .len()
        .min(values.len())
        .min(next_values.len())
        .min(terminal.len())
        .min(cut.len());
    let mut adv = vec![0.0_f32; n];
    let mut running = 0.0_f32;
    for t in (0..n).rev() {
        let alive = if terminal[t] { 0.0 } else { 1.0 };
        let carry = if terminal[t] || cut[t] { 0.0 } else { 1.0 };
        let delta = rewards[t] + gamma * next_values[t] * alive - values[t];
        running = delta + gamma * lambda * carry * running;
        adv[t] = running;
    }
    let returns = adv.iter().zip(values).map(|(a, v)| a + v).collect();
    (adv, returns)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &[f32], b: &[f32]) {
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() < 1e-5, "{a:?} != {b:?}");
        }
    }

    #[test]
    fn by_hand_with_a_terminal_and_a_cut() {
        // gamma 0.9, lambda 0.5. Steps 0-1 one attempt ending at 1 (terminal), step 2
        // starts the next and is cut (rollout end), bootstrapping from V(s'_2) = 2.
        let r = [1.0, 10.0, -1.0];
        let v = [0.5, 4.0, 1.0];
        let nv = [4.0, 7.0, 2.0];
        let (adv, ret) = advantages(
            &r,
            &v,
            &nv,
            &[false, true, false],
            &[false, false, true],
            0.9,
            0.5,
        );
        // d2 = -1 + 0.9*2 - 1 = -0.2; A2 = -0.2.
        // d1 = 10 + 0 - 4 = 6 (terminal: no bootstrap); A1 = 6 (no carry past the end).
        // d0 = 1 + 0.9*4 - 0.5 = 4.1; A0 = 4.1 + 0.9*0.5*6 = 6.8.
        close(&adv, &[6.8, 6.0, -0.2]);
        close(&ret, &[7.3, 10.0, 0.8]);
    }

    #[test]
    fn lambda_one_gives_discounted_returns_and_zero_gives_td() {
        let r = [1.0, 2.0, 3.0];
        let v = [0.0, 0.0, 0.0];
        let nv = [0.0, 0.0, 5.0];
        let (_, ret) = advantages(&r, &v, &nv, &[false; 3], &[false, false, true], 0.5, 1.0);
        // G2 = 3 + 0.5*5 = 5.5, G1 = 2 + 0.5*5.5 = 4.75, G0 = 1 + 0.5*4.75 = 3.375.
        close(&ret, &[3.375, 4.75, 5.5]);
        let (adv, _) = advantages(&r, &[1.0; 3], &[2.0; 3], &[false; 3], &[false; 3], 0.5, 0.0);
        // delta = r + 0.5*2 - 1 = r.
        close(&adv, &r);
    }
}

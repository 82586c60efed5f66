//! Generalised advantage estimation and the explained variance of the value function.

/// Inputs of [`compute_gae`]; every per-step slice is `num_steps x num_envs`, step-major
/// (index `t * num_envs + env`), as cleanRL's buffers.
pub struct GaeInput<'a> {
    /// Rewards of each step.
    pub rewards: &'a [f32],
    /// Value estimates of each step's observation.
    pub values: &'a [f32],
    /// 1.0 where the observation of step `t` starts a new episode (the previous step
    /// ended one).
    pub dones: &'a [f32],
    /// Value of the observation after the last step, per environment.
    pub next_value: &'a [f32],
    /// 1.0 where the last step ended an episode, per environment.
    pub next_done: &'a [f32],
    /// Discount.
    pub gamma: f32,
    /// GAE lambda.
    pub gae_lambda: f32,
}

/// Generalised advantage estimation with cleanRL's `next_done` bootstrapping: no value
/// is bootstrapped across a step that ended an episode (terminated or truncated).
/// Writes `advantages` and `returns = advantages + values`.
pub fn compute_gae(input: &GaeInput<'_>, advantages: &mut [f32], returns: &mut [f32]) {
    let ne = input.next_value.len();
    if ne == 0 {
        return;
    }
    let num_steps = input.rewards.len() / ne;
    for e in 0..ne {
        let mut lastgaelam = 0.0f32;
        for t in (0..num_steps).rev() {
            let (nextnonterminal, nextvalue) = if t + 1 == num_steps {
                (1.0 - input.next_done[e], input.next_value[e])
            } else {
                (
                    1.0 - input.dones[(t + 1) * ne + e],
                    input.values[(t + 1) * ne + e],
                )
            };
            let i = t * ne + e;
            let delta =
                input.rewards[i] + input.gamma * nextvalue * nextnonterminal - input.values[i];
            lastgaelam = delta + input.gamma * input.gae_lambda * nextnonterminal * lastgaelam;
            advantages[i] = lastgaelam;
            returns[i] = lastgaelam + input.values[i];
        }
    }
}

/// `1 - Var(y_true - y_pred) / Var(y_true)` (population variances in f64); NaN when
/// `Var(y_true) == 0`, as cleanRL.
pub fn explained_variance(y_pred: &[f32], y_true: &[f32]) -> f64 {
    let n = y_true.len().min(y_pred.len());
    if n == 0 {
        return f64::NAN;
    }
    let var = |f: &dyn Fn(usize) -> f64| {
        let mean = (0..n).map(f).sum::<f64>() / n as f64;
        (0..n).map(|i| (f(i) - mean).powi(2)).sum::<f64>() / n as f64
    };
    let var_y = var(&|i| y_true[i] as f64);
    if var_y == 0.0 {
        return f64::NAN;
    }
    1.0 - var(&|i| y_true[i] as f64 - y_pred[i] as f64) / var_y
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gae_matches_hand_computation_with_a_done_in_the_middle() {
        // One env, 4 steps; the step at t=1 ended an episode, so dones[2] = 1.
        let rewards = [1.0, 2.0, 0.5, 1.0];
        let values = [0.5, 1.0, 0.2, 0.4];
        let dones = [0.0, 0.0, 1.0, 0.0];
        let (g, l) = (0.9f32, 0.8f32);
        let mut adv = [0.0; 4];
        let mut ret = [0.0; 4];
        compute_gae(
            &GaeInput {
                rewards: &rewards,
                values: &values,
                dones: &dones,
                next_value: &[2.0],
                next_done: &[0.0],
                gamma: g,
                gae_lambda: l,
            },
            &mut adv,
            &mut ret,
        );
        // t=3: delta = 1 + 0.9*2 - 0.4 = 2.4; A3 = 2.4
        // t=2: delta = 0.5 + 0.9*0.4 - 0.2 = 0.66; A2 = 0.66 + 0.72*2.4 = 2.388
        // t=1: next is a new episode: delta = 2 - 1 = 1; A1 = 1
        // t=0: delta = 1 + 0.9*1 - 0.5 = 1.4; A0 = 1.4 + 0.72*1 = 2.12
        let want = [2.12, 1.0, 2.388, 2.4];
        for i in 0..4 {
            assert!(
                (adv[i] - want[i]).abs() < 1e-5,
                "A{i} = {} vs {}",
                adv[i],
                want[i]
            );
            assert!((ret[i] - (want[i] + values[i])).abs() < 1e-5);
        }
        // A final step that ended an episode bootstraps nothing.
        compute_gae(
            &GaeInput {
                rewards: &rewards,
                values: &values,
                dones: &dones,
                next_value: &[2.0],
                next_done: &[1.0],
                gamma: g,
                gae_lambda: l,
            },
            &mut adv,
            &mut ret,
        );
        assert!((adv[3] - 0.6).abs() < 1e-6);
    }

    #[test]
    fn gae_keeps_envs_apart() {
        // Two envs interleaved step-major; env 1 gets rewards 10x env 0's.
        let rewards = [1.0, 10.0, 1.0, 10.0];
        let values = [0.0; 4];
        let dones = [0.0; 4];
        let mut adv = [0.0; 4];
        let mut ret = [0.0; 4];
        compute_gae(
            &GaeInput {
                rewards: &rewards,
                values: &values,
                dones: &dones,
                next_value: &[0.0, 0.0],
                next_done: &[0.0, 0.0],
                gamma: 0.5,
                gae_lambda: 1.0,
            },
            &mut adv,
            &mut ret,
        );
        assert_eq!(adv, [1.5, 15.0, 1.0, 10.0]);
    }

    #[test]
    fn explained_variance_cases() {
        assert_eq!(explained_variance(&[1.0, 2.0, 3.0], &[1.0, 2.0, 3.0]), 1.0);
        assert!(explained_variance(&[0.0, 0.0], &[1.0, 1.0]).is_nan());
        // Predicting the mean explains nothing.
        assert!(explained_variance(&[2.0, 2.0, 2.0], &[1.0, 2.0, 3.0]).abs() < 1e-12);
    }
}

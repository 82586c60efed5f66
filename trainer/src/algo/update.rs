//! The update: `update_epochs` epochs of shuffled minibatches, each a forward pass, the
//! clipped surrogate and clipped value losses with their hand-derived gradients, the
//! global gradient-norm clip and an Adam step.

use rand::seq::SliceRandom;
use rand::Rng;

use super::config::PpoConfig;
use super::error::TrainError;
use super::kernels;
use super::rollout::{gaussian_log_prob, LN_SQRT_2PI};
use super::trainer::{Buffers, RunState};

/// Losses and diagnostics of one minibatch.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct MinibatchStats {
    pub(super) loss: f32,
    pub(super) policy_loss: f32,
    pub(super) value_loss: f32,
    pub(super) entropy: f32,
    pub(super) old_approx_kl: f32,
    pub(super) approx_kl: f32,
    pub(super) clipfrac: f32,
}

/// `update_epochs` epochs over shuffled minibatches. Returns the last minibatch's
/// statistics and the mean clip fraction.
pub(super) fn update(
    st: &mut RunState,
    buf: &mut Buffers,
    ppo: &PpoConfig,
    rpo_alpha: Option<f32>,
    learning_rate: f64,
    iteration: u64,
) -> Result<(MinibatchStats, f32), TrainError> {
    let batch = ppo.batch_size();
    let mb_size = ppo.minibatch_size();
    let mut last = MinibatchStats::default();
    let mut clipfrac_sum = 0.0f64;
    let mut clipfrac_count = 0usize;
    buf.b_inds.clear();
    buf.b_inds.extend(0..batch);
    'epochs: for epoch in 0..ppo.update_epochs {
        buf.b_inds.shuffle(&mut st.rng);
        let mut start = 0;
        let mut minibatch = 0;
        while start < batch {
            let end = (start + mb_size).min(batch);
            let s = minibatch_step(st, buf, ppo, rpo_alpha, learning_rate, start, end).map_err(
                |what| TrainError::NonFinite {
                    what,
                    iteration,
                    epoch,
                    minibatch,
                },
            )?;
            clipfrac_sum += s.clipfrac as f64;
            clipfrac_count += 1;
            last = s;
            start = end;
            minibatch += 1;
        }
        if let Some(kl) = ppo.target_kl {
            if last.approx_kl > kl {
                break 'epochs;
            }
        }
    }
    for (what, ok) in [
        ("an actor weight", kernels::all_finite(st.actor.params())),
        ("a critic weight", kernels::all_finite(st.critic.params())),
        ("log_std", st.log_std.is_finite()),
    ] {
        if !ok {
            return Err(TrainError::NonFinite {
                what,
                iteration,
                epoch: ppo.update_epochs,
                minibatch: 0,
            });
        }
    }
    Ok((last, (clipfrac_sum / clipfrac_count.max(1) as f64) as f32))
}

/// One minibatch: gather, losses and gradients, global norm clip, Adam step. An `Err`
/// names what went non-finite (before anything was applied).
fn minibatch_step(
    st: &mut RunState,
    buf: &mut Buffers,
    ppo: &PpoConfig,
    rpo_alpha: Option<f32>,
    learning_rate: f64,
    start: usize,
    end: usize,
) -> Result<MinibatchStats, &'static str> {
    let n = end - start;
    gather_minibatch(buf, st.envs.obs_len(), start, end, ppo.norm_adv);
    // RPO: a fresh U(-alpha, alpha) for the mean of every sample of every minibatch.
    for z in &mut buf.mb.noise[..n] {
        *z = match rpo_alpha {
            Some(alpha) => st.rng.random::<f32>() * (2.0 * alpha) - alpha,
            None => 0.0,
        };
    }
    let (stats, mut d_log_std) = loss_and_gradients(st, buf, ppo, n)?;

    // Global gradient-norm clip over critic, actor and log_std together (clip_grad_norm_).
    let sq = kernels::sum_squares(&buf.grad_critic)
        + kernels::sum_squares(&buf.grad_actor)
        + (d_log_std as f64) * (d_log_std as f64);
    let total_norm = sq.sqrt() as f32;
    if !total_norm.is_finite() {
        return Err("the gradient");
    }
    let coef = ppo.max_grad_norm / (total_norm + 1e-6);
    if coef < 1.0 {
        kernels::scale_inplace(coef, &mut buf.grad_critic);
        kernels::scale_inplace(coef, &mut buf.grad_actor);
        d_log_std *= coef;
    }

    let mut log_std_slot = [st.log_std];
    st.adam.step(
        learning_rate,
        &mut [
            st.critic.params_mut(),
            st.actor.params_mut(),
            &mut log_std_slot,
        ],
        &[&buf.grad_critic[..], &buf.grad_actor[..], &[d_log_std][..]],
    );
    st.log_std = log_std_slot[0];
    Ok(stats)
}

/// Copies the samples `b_inds[start..end]` into the contiguous minibatch buffers and
/// normalises their advantages (mean and unbiased std of the minibatch, as torch.std).
pub(super) fn gather_minibatch(
    buf: &mut Buffers,
    n_obs: usize,
    start: usize,
    end: usize,
    norm_adv: bool,
) {
    let idx = &buf.b_inds[start..end];
    let n = idx.len();
    let mb = &mut buf.mb;
    for (k, &i) in idx.iter().enumerate() {
        mb.obs[k * n_obs..(k + 1) * n_obs].copy_from_slice(&buf.obs[i * n_obs..(i + 1) * n_obs]);
        mb.actions[k] = buf.actions[i];
        mb.logprobs[k] = buf.logprobs[i];
        mb.advantages[k] = buf.advantages[i];
        mb.returns[k] = buf.returns[i];
        mb.values[k] = buf.values[i];
    }
    if norm_adv {
        let adv = &mut mb.advantages[..n];
        let inv_n = 1.0 / n as f32;
        let mut mean = 0.0f32;
        for a in adv.iter() {
            mean += *a;
        }
        mean *= inv_n;
        let mut var = 0.0f32;
        for a in adv.iter() {
            var += (*a - mean) * (*a - mean);
        }
        let std = (var / (n as f32 - 1.0).max(1.0)).sqrt();
        for a in adv.iter_mut() {
            *a = (*a - mean) / (std + 1e-8);
        }
    }
}

/// Forward passes, losses, and the gradient of
/// `pg_loss - ent_coef * entropy + vf_coef * v_loss` into `buf.grad_actor`,
/// `buf.grad_critic` and the returned log_std gradient, for the `n` gathered samples
/// (with their RPO noise in `buf.mb.noise`).
pub(super) fn loss_and_gradients(
    st: &RunState,
    buf: &mut Buffers,
    ppo: &PpoConfig,
    n: usize,
) -> Result<(MinibatchStats, f32), &'static str> {
    let (stats, d_log_std) = losses(st, buf, ppo, n)?;
    let x = &buf.mb.obs[..n * st.envs.obs_len()];
    st.actor.backward(
        x,
        n,
        &mut buf.actor_ws,
        &buf.mb.d_mu[..n],
        &mut buf.grad_actor,
    );
    st.critic.backward(
        x,
        n,
        &mut buf.critic_ws,
        &buf.mb.d_v[..n],
        &mut buf.grad_critic,
    );
    Ok((stats, d_log_std))
}

/// The forward half of [`loss_and_gradients`]: losses, the loss gradient with respect to
/// the network outputs (`buf.mb.d_mu`, `buf.mb.d_v`) and to log_std.
#[allow(clippy::needless_range_loop)] // sample k of several parallel arrays
pub(super) fn losses(
    st: &RunState,
    buf: &mut Buffers,
    ppo: &PpoConfig,
    n: usize,
) -> Result<(MinibatchStats, f32), &'static str> {
    let n_obs = st.envs.obs_len();
    let mb = &mut buf.mb;
    let x = &mb.obs[..n * n_obs];
    st.actor.forward(x, n, &mut buf.actor_ws);
    st.critic.forward(x, n, &mut buf.critic_ws);

    let log_std = st.log_std;
    let std = libm::expf(log_std);
    let var = std * std;
    let inv_n = 1.0 / n as f32;

    // Policy loss and its gradient with respect to the action mean and log_std.
    let clip = ppo.clip_coef;
    let mu = buf.actor_ws.output(n);
    let mut stats = MinibatchStats::default();
    let mut pg_loss = 0.0f32;
    let mut d_log_std = 0.0f32;
    let mut clipped = 0usize;
    for k in 0..n {
        let mean = mu[k] + mb.noise[k];
        let a = mb.actions[k];
        let new_logp = gaussian_log_prob(a, mean, log_std, std);
        let logratio = new_logp - mb.logprobs[k];
        let ratio = libm::expf(logratio);
        stats.old_approx_kl += -logratio;
        stats.approx_kl += (ratio - 1.0) - logratio;
        if (ratio - 1.0).abs() > clip {
            clipped += 1;
        }
        let adv = mb.advantages[k];
        let loss1 = -adv * ratio;
        let loss2 = -adv * ratio.clamp(1.0 - clip, 1.0 + clip);
        pg_loss += loss1.max(loss2);
        // d max(loss1, loss2) / d ratio: through loss1 when it is larger, and when the two
        // are equal inside the clip range (torch splits ties evenly; both halves carry -adv).
        let inside = ratio >= 1.0 - clip && ratio <= 1.0 + clip;
        let d_ratio = if loss1 > loss2 || inside {
            -adv * inv_n
        } else {
            0.0
        };
        let d_logp = d_ratio * ratio;
        let z = (a - mean) / var;
        mb.d_mu[k] = d_logp * z;
        d_log_std += d_logp * ((a - mean) * z - 1.0);
    }
    stats.policy_loss = pg_loss * inv_n;
    stats.old_approx_kl *= inv_n;
    stats.approx_kl *= inv_n;
    stats.clipfrac = clipped as f32 * inv_n;
    // Entropy of a Gaussian does not depend on the mean: 0.5 + ln(sqrt(2 pi)) + log_std.
    stats.entropy = 0.5 + LN_SQRT_2PI + log_std;
    d_log_std -= ppo.ent_coef;

    // Value loss and its gradient with respect to the value.
    let v = buf.critic_ws.output(n);
    let mut v_loss = 0.0f32;
    let dv_scale = ppo.vf_coef * 0.5 * inv_n;
    for k in 0..n {
        let ret = mb.returns[k];
        let diff = v[k] - ret;
        let unclipped = diff * diff;
        if ppo.clip_vloss {
            let old = mb.values[k];
            let delta = v[k] - old;
            let inside = delta >= -clip && delta <= clip;
            let vc = old + delta.clamp(-clip, clip);
            let clipped_sq = (vc - ret) * (vc - ret);
            v_loss += unclipped.max(clipped_sq);
            let g_unclipped = 2.0 * diff;
            let g_clipped = if inside { 2.0 * (vc - ret) } else { 0.0 };
            // torch.max sends the gradient to the larger side, half to each on a tie.
            let g = if unclipped > clipped_sq {
                g_unclipped
            } else if unclipped < clipped_sq {
                g_clipped
            } else {
                0.5 * (g_unclipped + g_clipped)
            };
            mb.d_v[k] = dv_scale * g;
        } else {
            v_loss += unclipped;
            mb.d_v[k] = dv_scale * 2.0 * diff;
        }
    }
    stats.value_loss = 0.5 * v_loss * inv_n;
    stats.loss = stats.policy_loss - ppo.ent_coef * stats.entropy + ppo.vf_coef * stats.value_loss;
    if !stats.policy_loss.is_finite() {
        return Err("the policy loss");
    }
    if !stats.value_loss.is_finite() {
        return Err("the value loss");
    }
    if !stats.loss.is_finite() {
        return Err("the loss");
    }
    Ok((stats, d_log_std))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::config::{Algo, AlgoConfig, RpoConfig};
    use crate::algo::gae::{compute_gae, GaeInput};
    use crate::algo::nn::standard_normal;
    use crate::algo::trainer::{tests::small_config, Trainer};
    use rand::SeedableRng;
    use rand_pcg::Pcg64;

    /// A trainer with one rollout and its advantages in the buffers, and minibatch
    /// `0..n` gathered, with stored log-probabilities and values shifted so that every
    /// branch of both clipped losses is taken by some sample.
    fn gathered(algo: Algo, n: usize) -> Trainer {
        let mut cfg = small_config(5, 64, 1);
        cfg.algo.ppo_mut().num_minibatches = 2;
        if algo == Algo::Rpo {
            cfg.algo = AlgoConfig::Rpo(RpoConfig {
                ppo: cfg.algo.ppo().clone(),
                rpo_alpha: 0.5,
            });
        }
        let mut t = Trainer::new(cfg).unwrap();
        let ppo = t.config.algo.ppo().clone();
        t.ensure_buffers();
        crate::algo::rollout::collect(&mut t.state, &mut t.buf, &ppo, 1).unwrap();
        let nv = {
            t.state
                .critic
                .forward(&t.state.next_obs, 1, &mut t.buf.step_critic_ws);
            t.buf.step_critic_ws.output(1).to_vec()
        };
        compute_gae(
            &GaeInput {
                rewards: &t.buf.rewards,
                values: &t.buf.values,
                dones: &t.buf.dones,
                next_value: &nv,
                next_done: &t.state.next_done,
                gamma: 0.99,
                gae_lambda: 0.95,
            },
            &mut t.buf.advantages,
            &mut t.buf.returns,
        );
        // Random advantages and returns: the rollout's rewards are mostly 0.
        let mut r = Pcg64::seed_from_u64(9);
        for i in 0..64 {
            t.buf.advantages[i] = standard_normal(&mut r) as f32;
            t.buf.returns[i] = standard_normal(&mut r) as f32;
            let k = i % 4;
            t.buf.logprobs[i] += [0.0, 0.5, -0.5, 0.1][k];
            t.buf.values[i] += [0.0, 0.5, -0.5, 0.05][k];
        }
        t.state.log_std = -0.3;
        // Give the actor's output layer some weight so the mean varies.
        let out_w = t.state.actor.params().len() - 65;
        for p in &mut t.state.actor.params_mut()[out_w..] {
            *p *= 50.0;
        }
        let obs_len = t.state.envs.obs_len();
        gather_minibatch(&mut t.buf, obs_len, 0, n, true);
        for z in &mut t.buf.mb.noise[..n] {
            *z = if algo == Algo::Rpo {
                t.state.rng.random::<f32>() - 0.5
            } else {
                0.0
            };
        }
        t
    }

    fn check_loss_gradient(algo: Algo) {
        let n = 32;
        let mut t = gathered(algo, n);
        let ppo = PpoConfig {
            ent_coef: 0.01,
            ..t.config.algo.ppo().clone()
        };
        let (_, d_log_std) = loss_and_gradients(&t.state, &mut t.buf, &ppo, n).unwrap();
        let g_actor = t.buf.grad_actor.clone();
        let g_critic = t.buf.grad_critic.clone();
        let loss_at =
            |t: &mut Trainer, st: &RunState| losses(st, &mut t.buf, &ppo, n).unwrap().0.loss as f64;
        let here = t.state.clone();
        let base = loss_at(&mut t, &here);
        let h = 1e-3f32;
        let mut checked = 0;
        let mut kinks = 0;
        let mut worst = 0.0f64;
        for which in 0..2 {
            let len = if which == 0 {
                g_actor.len()
            } else {
                g_critic.len()
            };
            // A sparse sample of the hidden weights, some first-layer biases, and the
            // whole output layer (with the last biases of the second layer).
            let b1 = crate::algo::nn::HIDDEN * t.state.envs.obs_len();
            let picks = (0..len).step_by(97).chain(b1..b1 + 8).chain(len - 70..len);
            for i in picks {
                let mut plus = t.state.clone();
                let mut minus = t.state.clone();
                if which == 0 {
                    plus.actor.params_mut()[i] += h;
                    minus.actor.params_mut()[i] -= h;
                } else {
                    plus.critic.params_mut()[i] += h;
                    minus.critic.params_mut()[i] -= h;
                }
                let (lp, lm) = (loss_at(&mut t, &plus), loss_at(&mut t, &minus));
                let g = if which == 0 { g_actor[i] } else { g_critic[i] } as f64;
                // The clipped losses have kinks; where the one-sided slopes disagree, a
                // sample crossed one within +-h and central differences mean nothing.
                let (right, left) = ((lp - base) / h as f64, (base - lm) / h as f64);
                if (right - left).abs() > 0.05 * right.abs().max(left.abs()) + 2e-3 {
                    kinks += 1;
                    continue;
                }
                let fd = (lp - lm) / (2.0 * h as f64);
                // The floor absorbs f32 rounding of the loss (about 1e-7 / h).
                let err = (fd - g).abs() / (5e-3 + fd.abs().max(g.abs()));
                if err > 2e-2 {
                    eprintln!("{which}/{i}: fd {fd} vs analytic {g}");
                }
                worst = worst.max(err);
                checked += 1;
            }
        }
        let mut plus = t.state.clone();
        let mut minus = t.state.clone();
        plus.log_std += h;
        minus.log_std -= h;
        let fd = (loss_at(&mut t, &plus) - loss_at(&mut t, &minus)) / (2.0 * h as f64);
        assert!(
            (fd - d_log_std as f64).abs() < 2e-2 * fd.abs().max(1e-2),
            "log_std: fd {fd} vs {d_log_std}"
        );
        assert!(
            checked > 100 && kinks * 20 < checked,
            "{checked} parameters checked, {kinks} at kinks"
        );
        assert!(
            worst < 2e-2,
            "{algo:?}: worst relative gradient error {worst}"
        );
    }

    #[test]
    fn ppo_loss_gradient_matches_finite_differences() {
        check_loss_gradient(Algo::Ppo);
    }

    #[test]
    fn rpo_loss_gradient_matches_finite_differences() {
        check_loss_gradient(Algo::Rpo);
    }

    #[test]
    fn every_loss_branch_is_exercised() {
        let n = 32;
        let mut t = gathered(Algo::Ppo, n);
        let ppo = t.config.algo.ppo().clone();
        let (stats, _) = loss_and_gradients(&t.state, &mut t.buf, &ppo, n).unwrap();
        // Shifted log-probabilities put about half of the ratios outside the clip range.
        assert!(
            stats.clipfrac > 0.2 && stats.clipfrac < 0.8,
            "clipfrac {}",
            stats.clipfrac
        );
        assert!(stats.approx_kl > 0.0);
        assert!((stats.entropy - (0.5 + LN_SQRT_2PI - 0.3)).abs() < 1e-6);
    }
}

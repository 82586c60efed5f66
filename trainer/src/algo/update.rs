//! The update: `update_epochs` epochs of shuffled minibatches, each a forward pass, the
//! clipped surrogate and clipped value losses with their hand-derived gradients, the
//! global gradient-norm clip and an Adam step.
//!
//! The parallel phases of a minibatch (forward, backward through the samples, weight
//! gradients, clip and Adam) run on the pool in `buf.pool`, each split by outputs
//! ([`super::pool::part`]); gathering, the losses and the gradient norm run on the caller.

use rand::seq::SliceRandom;
use rand::Rng;

use super::config::PpoConfig;
use super::error::TrainError;
use super::kernels;
use super::pool::{part, SharedSlice};
use super::rollout::{gaussian_log_prob, LN_SQRT_2PI};
use super::state::{Buffers, RunState};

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
    freeze_actor: bool,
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
            let s = minibatch_step(
                st,
                buf,
                ppo,
                rpo_alpha,
                learning_rate,
                (start, end),
                freeze_actor,
            )
            .map_err(|what| TrainError::NonFinite {
                what,
                iteration,
                epoch,
                minibatch,
            })?;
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
/// names what went non-finite (before anything was applied). With `freeze_actor` the
/// actor's and log-std's gradients are zeroed before the clip: only the critic learns
/// (Adam's moments of a parameter that has only seen zero gradients stay 0, so the
/// actor does not move at all).
fn minibatch_step(
    st: &mut RunState,
    buf: &mut Buffers,
    ppo: &PpoConfig,
    rpo_alpha: Option<f32>,
    learning_rate: f64,
    (start, end): (usize, usize),
    freeze_actor: bool,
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
    if freeze_actor {
        buf.grad_actor.fill(0.0);
        d_log_std = 0.0;
    }

    // Global gradient-norm clip over critic, actor and log_std together (clip_grad_norm_).
    let sq = kernels::sum_squares(&buf.grad_critic)
        + kernels::sum_squares(&buf.grad_actor)
        + (d_log_std as f64) * (d_log_std as f64);
    let total_norm = sq.sqrt() as f32;
    if !total_norm.is_finite() {
        return Err("the gradient");
    }
    let coef = ppo.max_grad_norm / (total_norm + 1e-6);
    let scale = (coef < 1.0).then_some(coef);
    if let Some(coef) = scale {
        d_log_std *= coef;
    }

    // The clip's scaling and the Adam step, split over the threads by parameter ranges.
    let c = st.adam.begin_step(learning_rate);
    let mut log_std_slot = [st.log_std];
    let d_log_std_slot = [d_log_std];
    {
        let (m, v) = st.adam.moments();
        let params = [
            SharedSlice::new(st.critic.params_mut()),
            SharedSlice::new(st.actor.params_mut()),
            SharedSlice::new(&mut log_std_slot),
        ];
        let grads = [
            SharedSlice::new(&mut buf.grad_critic),
            SharedSlice::new(&mut buf.grad_actor[..]),
        ];
        let total = m.len();
        let nt = buf.pool.threads();
        buf.pool.run(|t| {
            let mine = part(total, nt, t);
            let mut off = 0;
            for (k, p) in params.iter().enumerate() {
                let seg = mine.start.max(off)..mine.end.min(off + p.len());
                if !seg.is_empty() {
                    let local = seg.start - off..seg.end - off;
                    // SAFETY: the parts of distinct threads are disjoint ranges of the
                    // parameters, of their gradients and of the moments.
                    let (p, m, v) = unsafe {
                        (
                            p.range_mut(local.clone()),
                            m.range_mut(seg.clone()),
                            v.range_mut(seg.clone()),
                        )
                    };
                    if let Some(g) = grads.get(k) {
                        let g = unsafe { g.range_mut(local) };
                        if let Some(coef) = scale {
                            kernels::scale_inplace(coef, g);
                        }
                        kernels::adam_update(p, g, m, v, c);
                    } else {
                        // log_std's gradient, already scaled.
                        kernels::adam_update(p, &d_log_std_slot, m, v, c);
                    }
                }
                off += p.len();
            }
        });
    }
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
    let Buffers {
        pool,
        mb,
        actor_ws,
        critic_ws,
        grad_actor,
        grad_critic,
        ..
    } = buf;
    let x = &mb.obs[..n * st.envs.obs_len()];
    let (aw, cw) = (actor_ws.share(&st.actor, n), critic_ws.share(&st.critic, n));
    let (ga, gc) = (SharedSlice::new(grad_actor), SharedSlice::new(grad_critic));
    let (d_mu, d_v) = (&mb.d_mu[..n], &mb.d_v[..n]);
    let nt = pool.threads();
    pool.run(|t| {
        st.actor.backward_samples_phase(n, &aw, d_mu, t, nt);
        st.critic.backward_samples_phase(n, &cw, d_v, t, nt);
    });
    pool.run(|t| {
        st.actor.weight_grad_phase(x, n, &aw, d_mu, &ga, t, nt);
        st.critic.weight_grad_phase(x, n, &cw, d_v, &gc, t, nt);
    });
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
    {
        let Buffers {
            pool,
            mb,
            actor_ws,
            critic_ws,
            ..
        } = &mut *buf;
        let x = &mb.obs[..n * n_obs];
        let (aw, cw) = (actor_ws.share(&st.actor, n), critic_ws.share(&st.critic, n));
        let nt = pool.threads();
        pool.run(|t| {
            st.actor.forward_phase(x, n, &aw, t, nt);
            st.critic.forward_phase(x, n, &cw, t, nt);
            st.actor.transpose_phase(&aw, t, nt);
            st.critic.transpose_phase(&cw, t, nt);
        });
    }
    let mb = &mut buf.mb;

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

"""PPO losses: generalised advantage estimation with termination / truncation, and the clipped loss.

Time-major arrays (T, B). Conventions for a step t (obs_t, action_t -> reward_t, obs_{t+1}):

- ``terminated_t``: the episode really ended (no future value): the bootstrap is cut.
- ``done_t``: the episode ended for any reason (terminated or truncated by the time limit); the
  advantage recursion never crosses it.
- ``next_values_t``: the value of the observation that *follows* step t in the same episode. For a
  truncated step this is V(final obs of the episode) (our trainer computes it before auto-reset), so
  a time-limit cut is bootstrapped rather than treated as a termination.

    delta_t = r_t + gamma * (1 - terminated_t) * next_values_t - values_t
    A_t     = delta_t + gamma * lambda * (1 - done_t) * A_{t+1},     A_T = 0
    target_t = A_t + values_t
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["gae", "next_values", "ppo_loss_terms", "value_moments_update", "popart_rescale", "obs_var_for_scaling",
           "OBS_VAR_MIN"]

OBS_VAR_MIN = 1e-6  # observation dims with a running variance below this are not rescaled (divided by 1)


def gae(rewards, values, next_values, terminated, done, gamma, gae_lambda):
    """Advantages and value targets (both (T, B) float32) from rewards, values, next_values,
    terminated and done flags (all (T, B), flags 0/1 float); `gamma` and `gae_lambda` scalars
    (may be traced). See the module docstring for the recursion."""
    rewards, values, next_values = (jnp.asarray(x, jnp.float32) for x in (rewards, values, next_values))
    terminated, done = (jnp.asarray(x, jnp.float32) for x in (terminated, done))
    deltas = rewards + gamma * (1.0 - terminated) * next_values - values
    decay = gamma * gae_lambda * (1.0 - done)

    def f(acc, x):
        d, k = x
        acc = d + k * acc
        return acc, acc

    _, adv = jax.lax.scan(f, jnp.zeros_like(deltas[0]), (deltas, decay), reverse=True)
    return adv, adv + values


def next_values(values, last_value, truncated, final_value):
    """next_values (T, B) for `gae`: values[t + 1] (last_value (B,) after the last step), replaced
    by final_value[t] (the value of the episode's final obs, before auto-reset) where truncated[t]."""
    nv = jnp.concatenate([values[1:], last_value[None]], 0)
    return jnp.where(truncated > 0, final_value, nv)


def ppo_loss_terms(logp, logp_old, advantages, values, values_old, targets, entropy, clip_eps, vf_coef,
                   ent_coef, clip_value: bool = False, normalize_advantage: bool = True, sb3: bool = False):
    """Clipped PPO loss of a minibatch (all inputs (N,) float; coefficients scalars, may be traced).

    ratio = exp(logp - logp_old); A normalised to zero mean / unit std over the minibatch if asked;
    policy_loss = -mean(min(ratio A, clip(ratio, 1 - eps, 1 + eps) A));
    value_loss = 0.5 mean((values - targets)^2), or with `clip_value` 0.5 mean(max of that and of
    (values_old + clip(values - values_old, -eps, eps) - targets)^2);
    with `sb3` Stable-Baselines3's conventions instead: value_loss is the plain mean squared error
    (no 1/2, torch's `F.mse_loss`), and the advantage std is the unbiased one (N - 1 in the
    denominator, torch's `Tensor.std`), with no normalisation of a minibatch of one sample;
    total = policy_loss + vf_coef value_loss - ent_coef mean(entropy).
    Returns (total, dict policy_loss, value_loss, entropy, approx_kl, clip_fraction); approx_kl is
    the estimator mean((ratio - 1) - log ratio) (Schulman's k3), always >= 0.
    """
    adv = advantages
    if normalize_advantage and not (sb3 and adv.shape[0] < 2):
        adv = (adv - jnp.mean(adv)) / (jnp.std(adv, ddof=1 if sb3 else 0) + 1e-8)
    log_ratio = logp - logp_old
    ratio = jnp.exp(log_ratio)
    pg = -jnp.minimum(ratio * adv, jnp.clip(ratio, 1.0 - clip_eps, 1.0 + clip_eps) * adv)
    policy_loss = jnp.mean(pg)
    v_err = jnp.square(values - targets)
    if clip_value:
        v_clip = values_old + jnp.clip(values - values_old, -clip_eps, clip_eps)
        v_err = jnp.maximum(v_err, jnp.square(v_clip - targets))
    value_loss = (1.0 if sb3 else 0.5) * jnp.mean(v_err)
    ent = jnp.mean(entropy)
    total = policy_loss + vf_coef * value_loss - ent_coef * ent
    aux = {"policy_loss": policy_loss, "value_loss": value_loss, "entropy": ent,
           "approx_kl": jnp.mean((ratio - 1.0) - log_ratio),
           "clip_fraction": jnp.mean((jnp.abs(ratio - 1.0) > clip_eps).astype(jnp.float32))}
    return total, aux


def value_moments_update(state, targets, decay: float = 0.0):
    """Moments of the value targets for `value_norm`: `state` a size-1 NormalizerState (mean (1,),
    var (1,), count ()), `targets` any shape (all samples). decay 0: the exact mean / population
    variance of every target seen (Chan's merge); decay in (0, 1]: exponential moving moments, mean
    <- (1 - d) mean + d m_b and second moment <- (1 - d) (var + mean^2) + d (v_b + m_b^2) with the
    batch's mean m_b and variance v_b (the first batch, count 0, is taken as it is). count adds the
    samples either way."""
    x = jnp.asarray(targets, jnp.float32).reshape(-1)
    n = jnp.float32(x.shape[0])
    bm, bv = jnp.mean(x), jnp.var(x)
    if decay == 0.0:
        tot = state.count + n
        delta = bm - state.mean
        mean = state.mean + delta * (n / tot)
        m2 = state.var * state.count + bv * n + jnp.square(delta) * (state.count * n / tot)
        return state.replace(mean=mean, var=m2 / tot, count=tot)
    d = jnp.where(state.count > 0, jnp.float32(decay), 1.0)
    mean = (1.0 - d) * state.mean + d * bm
    sq = (1.0 - d) * (state.var + jnp.square(state.mean)) + d * (bv + jnp.square(bm))
    return state.replace(mean=mean, var=jnp.maximum(sq - jnp.square(mean), 0.0), count=state.count + n)


def popart_rescale(kernel, bias, old_mean, old_std, new_mean, new_std):
    """PopArt (van Hasselt et al. 2016, "preserving outputs precisely"): the critic's linear output
    layer (kernel (H, 1), bias (1,)) whose output v stands for the return v * std + mean, rescaled so
    that its return-unit output is unchanged when the moments move from (old_mean, old_std) to
    (new_mean, new_std) (scalars, std > 0): kernel * old_std / new_std and
    (old_std * bias + old_mean - new_mean) / new_std. Returns (kernel, bias)."""
    return kernel * (old_std / new_std), (old_std * bias + old_mean - new_mean) / new_std


def obs_var_for_scaling(var):
    """The variances (D,) an observation normaliser divides by (their square roots): `var` where it
    is at least OBS_VAR_MIN, else 1, so that a dimension with no spread yet (e.g. a detector box that
    has been 0 in every observation so far) is not blown up to x / 1e-4 when it first moves."""
    return jnp.where(var >= OBS_VAR_MIN, var, 1.0)

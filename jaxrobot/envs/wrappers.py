"""Our wrappers: episode length, auto-reset to a *fresh* random world and start, and vmap.

They keep Brax's interface (each is a `Wrapper`, Brax's `brax.envs.base.Wrapper` interface) but write only our own `info`
keys (`truncated`, `t_start`), never Brax's (`steps`, `truncation`, `first_*`, `episode_*`), so Brax's own
training wrappers can still be stacked on top.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
from .base import check_params, raw_key
from .core import Env, State, Wrapper

_RESET_SALT = 0x5EED
_OUT_OF_STEP_SALT = 0x0FF5


def _reset(env: Env, rng, params):
    """`env.reset(rng)`, or `env.reset(rng, params)` for envs with dynamic parameters (a pytree kept
    in `pipeline_state.params`, e.g. reward weights that a sweep vmaps over)."""
    # Env.reset declares rng only; envs with dynamic params also take params
    return env.reset(rng) if params is None else env.reset(rng, params)  # type: ignore[call-arg]


def batch_params(env: Env, params, batch: int):
    """`params` for a batch of `batch` envs: every leaf (B,) + the shape of the env's default params
    leaf (`env.default_params()`), a shared leaf (the default's shape) broadcast to all B. A leaf of
    any other shape raises ValueError naming the field, the two accepted shapes and the given one.
    None stays None; params of an env without default params are broadcast leaf by leaf."""
    if params is None:
        return None
    check_params(env, params, batch)
    default = getattr(env, "default_params", None)
    default = default() if callable(default) else None
    if default is None:
        return jax.tree_util.tree_map(lambda v: jnp.broadcast_to(v, (batch,) + jnp.shape(v)), params)
    return jax.tree_util.tree_map(lambda v, d: jnp.broadcast_to(jnp.asarray(v), (batch,) + jnp.shape(d)),
                                  params, default)


def check_batched_action(env: Env, state: State, action) -> None:
    """Raise ValueError (at trace time) unless `action` has shape (B,) + the env's action shape, B the
    batch of `state` (its `done` (B,)); the message names the expected and the given shape."""
    b = tuple(jnp.shape(state.done))
    spec = getattr(env, "action_spec", None)
    one = tuple(spec.shape) if spec is not None else (int(env.action_size),)
    got = tuple(jnp.shape(action))
    if got != b + one:
        raise ValueError(f"{type(env.unwrapped).__name__} (batched, {b[0] if b else '?'} envs).step: action must "
                         f"have shape (B, ...) = {b + one}, one action {one} per env, got shape {got}")


def _batch(rng) -> int:
    return int(jnp.shape(rng)[0])


class EpisodeWrapper(Wrapper):
    """Ends an episode after `episode_length` steps (info['truncated'] = 1 when cut by time).

    Unbatched (apply before `VmapWrapper`). Uses the env's own step counter `info['t']` plus
    `info['t_start']` (int32, steps), the count the episode's step counter started from: an episode
    is cut when t + t_start >= episode_length. `reset` always starts at t_start = 0. With
    `out_of_step`, `first_reset` (the reset of a batch's first episodes; `VmapAutoResetWrapper.reset`
    and the PPO trainer's init use it) draws t_start uniformly from {0, ..., episode_length - 1}
    with a key folded from `rng`, so that a batch's time-outs spread evenly over the first
    `episode_length` steps instead of arriving together; every later (auto-)reset starts at 0. The
    env's own reset (its world and start) is the same with and without the option.
    """

    def __init__(self, env: Env, episode_length: int, out_of_step: bool = False):
        super().__init__(env)
        if isinstance(episode_length, bool) or int(episode_length) != episode_length or episode_length < 1:
            raise ValueError(f"episode_length must be an integer >= 1, got {episode_length!r}")
        self.episode_length = int(episode_length)
        self.out_of_step = bool(out_of_step)

    def reset(self, rng, params=None) -> State:
        s = _reset(self.env, rng, params)
        s.info["truncated"] = jnp.zeros((), jnp.float32)
        s.info["t_start"] = jnp.zeros((), jnp.int32)
        return s

    def first_reset(self, rng, params=None) -> State:
        """`reset`, and with `out_of_step` a step counter started at t_start ~ U{0, ...,
        episode_length - 1} (drawn from `fold_in(rng, salt)`; the env's reset itself uses `rng`)."""
        s = self.reset(rng, params)
        if self.out_of_step:
            k = jax.random.fold_in(raw_key(rng), _OUT_OF_STEP_SALT)
            s.info["t_start"] = jax.random.randint(k, (), 0, self.episode_length, jnp.int32)
        return s

    def step(self, state: State, action) -> State:
        s = self.env.step(state, action)
        out_of_time = s.info["t"] + state.info["t_start"] >= self.episode_length
        s.info["truncated"] = (out_of_time & (s.done == 0)).astype(jnp.float32)
        s.info["t_start"] = state.info["t_start"]
        return s.replace(done=jnp.maximum(s.done, out_of_time.astype(s.done.dtype)))


def first_reset(env: Env, rng, params=None) -> State:
    """The first reset of an unbatched env: `env.first_reset` where it has one (an `EpisodeWrapper`,
    see its `out_of_step`), else `env.reset`; `params` as for `reset`."""
    f = getattr(env, "first_reset", None)
    if f is None:
        return _reset(env, rng, params)
    return f(rng) if params is None else f(rng, params)


class AutoResetWrapper(Wrapper):
    """When a step ends an episode, replaces the state by `reset` with a fresh key: a new random
    world from the bank and a new start (not a cached first state). The returned `reward`, `done`
    and `metrics` are those of the finishing step; `obs` and `pipeline_state` are the new episode's.
    Unbatched (apply before `VmapWrapper`). The env's pipeline_state must have a `key` field; if it
    has a `params` field (dynamic env parameters), the fresh episode keeps them.
    """

    def reset(self, rng, params=None) -> State:
        return _reset(self.env, rng, params)

    def step(self, state: State, action) -> State:
        return self.restart(self.env.step(state, action))

    def restart(self, s: State) -> State:
        """The state after a step of the wrapped env `s` (unbatched), with the episode restarted
        (fresh reset, same dynamic params) when `s.done`; `step = restart(env.step(...))`."""
        new_key = jax.random.fold_in(raw_key(s.pipeline_state.key), _RESET_SALT)
        r = _reset(self.env, new_key, getattr(s.pipeline_state, "params", None))
        done = s.done > 0

        def pick(a, b):
            return jnp.where(done, a, b)

        info = dict(s.info)
        for k in r.info:
            if k not in ("truncated",):  # t_start comes from the fresh episode (0)
                info[k] = pick(r.info[k], s.info[k])
        return s.replace(pipeline_state=jax.tree_util.tree_map(pick, r.pipeline_state, s.pipeline_state),
                         obs=jax.tree_util.tree_map(pick, r.obs, s.obs), info=info)


class VmapWrapper(Wrapper):
    """Batches an env: `reset(keys)` with keys (B, 2) or a (B,) typed key array, or `reset(key)`
    with `batch_size` set; `step(states, actions (B, action_size))` (another action shape raises a
    ValueError naming the expected (B, action_size) and the given shape)."""

    def __init__(self, env: Env, batch_size: int | None = None):
        super().__init__(env)
        self.batch_size = batch_size

    def reset(self, rng, params=None) -> State:
        """`params`: the env's dynamic parameters, or None (the env's defaults). Each leaf has the
        shape of the env's `default_params()` leaf (shared by the batch) or a leading batch axis
        (B,) + that shape (one setting per env); other shapes raise ValueError (`batch_params`)."""
        if self.batch_size is not None:
            rng = jax.random.split(rng, self.batch_size)
        if params is None:
            return jax.vmap(self.env.reset)(rng)
        p = batch_params(self.env, params, _batch(rng))
        return jax.vmap(lambda k, q: self.env.reset(k, q))(rng, p)  # type: ignore[call-arg]  # envs with dynamic params

    def step(self, state: State, action) -> State:
        check_batched_action(self.env, state, action)
        return jax.vmap(self.env.step)(state, action)


def default_reset_slots(num_envs: int) -> int:
    """Fresh resets computed per batched step by default: num_envs / 16 (at least 1)."""
    return max(1, -(-int(num_envs) // 16))


def auto_reset_batch(env: Env, s: State, slots: int | None = None) -> State:
    """Batched auto-reset with `AutoResetWrapper`'s exact semantics, computing few resets.

    env: the unbatched env (e.g. an `EpisodeWrapper`); s: the batched State (B, ...) that a vmapped
    step returned. Every env with done > 0 is replaced by `env.reset(fold_in(its key, salt),
    its params)`, keeping that step's reward, done and metrics (as `AutoResetWrapper`). Resets are
    rare, so only `slots` of them are computed at a time (default `default_reset_slots(B)`): the done
    envs are gathered into `slots` rows, reset there and scattered back, in a `lax.while_loop` that
    repeats while done envs are left (none: no reset is computed; every env hitting the time limit
    together: B / slots passes). The reset is traced once, at `slots` rows, whatever the step.
    `slots >= B` always resets the whole batch (the plain vmapped `AutoResetWrapper`). Results are
    identical either way.
    """
    b = int(s.done.shape[0])
    slots = default_reset_slots(b) if slots is None else int(slots)
    if slots < 1:
        raise ValueError(f"auto_reset_batch: slots must be >= 1, got {slots}")
    done = s.done > 0
    keys = jax.vmap(lambda k: jax.random.fold_in(raw_key(k), _RESET_SALT))(s.pipeline_state.key)
    params = getattr(s.pipeline_state, "params", None)

    def merge(base: State, r: State, sel, at):
        """base with rows `at` (or all rows where `sel`) replaced by the reset states r."""
        def put(a, b):
            if at is None:
                return jnp.where(sel.reshape(sel.shape + (1,) * (a.ndim - 1)), b, a)
            return a.at[at].set(b, mode="drop")

        info = dict(base.info)
        for k in r.info:
            if k != "truncated":
                info[k] = put(base.info[k], r.info[k])
        return base.replace(pipeline_state=jax.tree_util.tree_map(put, base.pipeline_state, r.pipeline_state),
                            obs=jax.tree_util.tree_map(put, base.obs, r.obs), info=info)

    def reset_rows(k, p):
        return jax.vmap(lambda kk, pp: _reset(env, kk, pp))(k, p) if p is not None else jax.vmap(
            lambda kk: _reset(env, kk, None))(k)

    if slots >= b:
        return merge(s, reset_rows(keys, params), done, None)

    def one_pass(carry):
        cur, pending = carry
        at = jnp.nonzero(pending, size=slots, fill_value=b)[0]
        rows = jnp.minimum(at, b - 1)
        p = None if params is None else jax.tree_util.tree_map(lambda x: x[rows], params)
        return merge(cur, reset_rows(keys[rows], p), None, at), pending.at[at].set(False, mode="drop")

    return jax.lax.while_loop(lambda c: jnp.any(c[1]), one_pass, (s, done))[0]


class VmapAutoResetWrapper(Wrapper):
    """Batched env with fresh auto-reset computed for few envs per step (`auto_reset_batch`):
    `reset(keys (B, 2))`, `step(states, actions (B, action_size))` (checked as `VmapWrapper`'s). Same results as
    `VmapWrapper(AutoResetWrapper(env))`, cheaper when resets are rare."""

    def __init__(self, env: Env, batch_size: int | None = None, reset_slots: int | None = None):
        super().__init__(env)
        self.batch_size = batch_size
        self.reset_slots = reset_slots

    def reset(self, rng, params=None) -> State:
        """The batch's first episodes (`first_reset` of the wrapped env: out of step when it is an
        `EpisodeWrapper` with `out_of_step`); keys and `params` as `VmapWrapper.reset` (shared, or
        one setting per env: each env's fresh episodes keep its own)."""
        if self.batch_size is not None:
            rng = jax.random.split(rng, self.batch_size)
        if params is None:
            return jax.vmap(lambda k: first_reset(self.env, k))(rng)
        p = batch_params(self.env, params, _batch(rng))
        return jax.vmap(lambda k, q: first_reset(self.env, k, q))(rng, p)

    def step(self, state: State, action) -> State:
        check_batched_action(self.env, state, action)
        return auto_reset_batch(self.env, jax.vmap(self.env.step)(state, action), self.reset_slots)


def wrap(env: Env, episode_length: int | None = None, batch_size: int | None = None,
         reset_slots: int | None = None, out_of_step: bool = False) -> Env:
    """Episode length (default: the env config's `episode_length`), fresh auto-reset, then vmap.

    The auto-reset computes up to `reset_slots` fresh resets per step (default: batch / 16; see
    `auto_reset_batch`), with the results of `VmapWrapper(AutoResetWrapper(...))`. `out_of_step`:
    the first episodes' step counters start uniformly in [0, episode_length) (`EpisodeWrapper`), so
    time-outs do not come in waves; off by default (evaluation wants whole episodes)."""
    if episode_length is None:
        episode_length = env.config.episode_length  # type: ignore[attr-defined]  # jaxrobot envs carry a config
    return VmapAutoResetWrapper(EpisodeWrapper(env, episode_length, out_of_step), batch_size=batch_size,
                                reset_slots=reset_slots)

"""Batched rollout of a hand-designed behaviour: one jitted `lax.scan` over steps of a `vmap` over robots.

A behaviour is a `Behaviour` of pure functions over one (unbatched) env `State`:
  init(env_state, key) -> memory                     memory: any pytree of fixed shapes
  policy(env_state, memory, key) -> (action, memory)  cheap, every step
  plan(env_state, memory, key) -> memory              optional expensive part (maps, wavefronts, viewpoints)
`plan` runs for every robot at steps 0, plan_every, 2 plan_every, ... before `policy`; the runner
decides this from the scan's (unbatched) step index, so a `lax.cond` skips the work on the other
steps even under `vmap`. `policy_with_plan(b)` folds `plan` into one policy (it plans when
memory's own step counter says so; under vmap both branches then run) for users who want a single
function. Everything is vmappable and compiles once per (env, behaviour, steps, batch shape).

Stopping rule: `stop(env_state, memory) -> () bool` (optional, unbatched) is evaluated on every
robot's state and memory after each step; from then on that robot is frozen (env state and memory
unchanged, later records repeat), like an episode that is done under `freeze_done`. A frozen
robot's `metrics["t"]` is therefore the simulated time at which it stopped.
"""
from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

__all__ = ["Behaviour", "rollout", "make_rollout", "default_record", "policy_with_plan", "env_fns"]


class Behaviour(NamedTuple):
    """A hand-designed behaviour (see the module docstring)."""

    init: Callable[[Any, Any], Any]
    policy: Callable[[Any, Any, Any], tuple]
    plan: Callable[[Any, Any, Any], Any] | None = None
    plan_every: int = 1  # steps between plans (static)
    name: str = "behaviour"


def default_record(state, memory, action) -> dict:
    """Per-step record: every env metric (float32 ()), reward (), done (), pose (3,) and action (A,)."""
    rec = dict(state.metrics)
    rec["reward"] = state.reward
    rec["done"] = state.done
    rec["pose"] = state.pipeline_state.robot.pose
    rec["action"] = action
    return rec


def policy_with_plan(b: Behaviour, step_of: Callable[[Any], Any]):
    """A single `policy(env_state, memory, key)` that runs `b.plan` first when step_of(env_state) (an
    int32 step counter) is a multiple of b.plan_every."""
    if b.plan is None:
        return b.policy

    def pol(state, memory, key):
        kp, ka = jax.random.split(key)
        memory = lax.cond(step_of(state) % b.plan_every == 0, lambda m: b.plan(state, m, kp), lambda m: m, memory)
        return b.policy(state, memory, ka)

    return pol


def _freeze(mask, old, new):
    """Pytree `new` with the leading-axis entries where `mask` (B,) bool is True taken from `old`."""
    return jax.tree_util.tree_map(
        lambda o, n: jnp.where(mask.reshape(mask.shape + (1,) * (n.ndim - 1)), o, n), old, new)


def make_rollout(env, behaviour: Behaviour, steps: int, record: Callable = default_record,
                 freeze_done: bool = True, stop: Callable | None = None) -> Callable:
    """A jitted fn(keys (B, 2) uint32 / typed keys, reset_kwargs=None) -> (final State (B, ...), final
    memory (B, ...), records (steps, B, ...)) running `steps` env steps of `behaviour` on B robots (B
    fresh episodes from `env.reset(key, **reset_kwargs)`, each kwarg a (B, ...) array). Records are record(state after the step, memory, action). With
    `freeze_done`, a robot whose episode is done stops changing (its later records repeat); with `stop`
    (see the module docstring) a robot also stops changing once stop(state, memory) is True."""
    steps = int(steps)
    if steps < 1:
        raise ValueError(f"rollout: steps must be >= 1, got {steps}")
    every = int(behaviour.plan_every)
    if every < 1:
        raise ValueError(f"rollout: plan_every must be >= 1, got {behaviour.plan_every}")

    def run(keys, reset_kwargs=None):
        k_reset, k_init, k_run = jnp.moveaxis(jax.vmap(lambda k: jax.random.split(k, 3))(keys), 1, 0)
        states = jax.vmap(lambda k, kw: env.reset(k, **kw))(k_reset, reset_kwargs or {})
        memory = jax.vmap(behaviour.init)(states, k_init)
        stopped0 = jnp.zeros(keys.shape[:1], bool)

        def body(carry, i):
            st, mem, key, stopped = carry
            ks = jax.vmap(lambda k: jax.random.split(k, 4))(key)
            key, kp, ka = ks[:, 0], ks[:, 1], ks[:, 2]
            mem0 = mem
            if behaviour.plan is not None:
                mem = lax.cond(i % every == 0, lambda m: jax.vmap(behaviour.plan)(st, m, kp), lambda m: m, mem)
            action, mem = jax.vmap(behaviour.policy)(st, mem, ka)
            nxt = jax.vmap(env.step)(st, action)
            if freeze_done:
                nxt = _freeze(st.done > 0, st, nxt)
            if stop is not None:
                nxt, mem = _freeze(stopped, (st, mem0), (nxt, mem))
                stopped = stopped | jax.vmap(stop)(nxt, mem)
            return (nxt, mem, key, stopped), record(nxt, mem, action)

        (st, mem, _, _), recs = lax.scan(body, (states, memory, k_run, stopped0), jnp.arange(steps, dtype=jnp.int32))
        return st, mem, recs

    return jax.jit(run)


_CACHE: dict = {}


def env_fns(env, freeze_done: bool):
    """Jitted vmapped (reset, step) of `env`, cached per env: shared by every behaviour in "loop" mode;
    with `freeze_done`, step leaves an episode's state unchanged once it is done."""
    ck = ("env", id(env), bool(freeze_done))
    if ck not in _CACHE:
        def step(st, action):
            nxt = jax.vmap(env.step)(st, action)
            if not freeze_done:
                return nxt
            done = st.done > 0
            return jax.tree_util.tree_map(
                lambda old, new: jnp.where(done.reshape(done.shape + (1,) * (new.ndim - 1)), old, new), st, nxt)

        _CACHE[ck] = (env, jax.jit(jax.vmap(lambda k, kw: env.reset(k, **kw))), jax.jit(step))
    return _CACHE[ck][1:]


def _beh_fns(behaviour: Behaviour, record: Callable):
    ck = ("beh", behaviour, record)
    if ck not in _CACHE:
        def split(keys):
            ks = jax.vmap(lambda k: jax.random.split(k, 4))(keys)
            return ks[:, 0], ks[:, 1], ks[:, 2]

        def act(st, mem, keys):
            key, _, ka = split(keys)
            action, mem = jax.vmap(behaviour.policy)(st, mem, ka)
            return action, mem, key

        plan = None
        plan_fn = behaviour.plan  # a local, so that the `is not None` narrowing holds inside the lambda
        if plan_fn is not None:
            plan = jax.jit(lambda st, mem, keys: jax.vmap(plan_fn)(st, mem, split(keys)[1]))
        _CACHE[ck] = (jax.jit(jax.vmap(behaviour.init)), plan, jax.jit(act), jax.jit(record))
    return _CACHE[ck]


def _stop_fns(stop: Callable):
    ck = ("stop", stop)
    if ck not in _CACHE:
        def upd(stopped, st0, mem0, st, mem):
            st, mem = _freeze(stopped, (st0, mem0), (st, mem))
            return st, mem, stopped | jax.vmap(stop)(st, mem)

        _CACHE[ck] = jax.jit(upd)
    return _CACHE[ck]


def _loop(env, behaviour: Behaviour, keys, steps: int, record, freeze_done: bool, reset_kwargs,
          stop: Callable | None = None):
    """Host loop over steps of separately jitted env / behaviour functions (same results as the scan).
    With `stop`, the loop ends early once every robot is stopped (the remaining records repeat the
    last one, as in the scan)."""
    reset, step = env_fns(env, freeze_done)
    init, plan, act, rec = _beh_fns(behaviour, record)
    k_reset, k_init, k_run = jnp.moveaxis(jax.vmap(lambda k: jax.random.split(k, 3))(keys), 1, 0)
    st = reset(k_reset, reset_kwargs or {})
    mem = init(st, k_init)
    key = k_run
    recs = []
    upd = _stop_fns(stop) if stop is not None else None
    stopped = jnp.zeros(keys.shape[:1], bool)
    for i in range(int(steps)):
        st0, mem0 = st, mem
        if plan is not None and i % int(behaviour.plan_every) == 0:
            mem = plan(st, mem, key)
        action, mem, key = act(st, mem, key)
        st = step(st, action)
        if upd is not None:
            st, mem, stopped = upd(stopped, st0, mem0, st, mem)
        recs.append(rec(st, mem, action))
        if upd is not None and i % 8 == 7 and bool(jnp.all(stopped)):
            recs.extend([recs[-1]] * (int(steps) - 1 - i))
            break
    recs = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *recs)
    return st, mem, recs


def rollout(env, behaviour: Behaviour, keys, steps: int, record: Callable = default_record,
            freeze_done: bool = True, mode: str = "scan", reset_kwargs: dict | None = None,
            stop: Callable | None = None):
    """Run `behaviour` for `steps` steps on len(keys) fresh episodes of `env` (see `make_rollout`).

    keys: (B, 2) PRNG keys (one per robot). Returns (final states, final memory, per-step records
    with leading (steps, B) axes). mode "scan": one jitted `lax.scan` (cached per (env, behaviour,
    steps, record)); mode "loop": a host loop over steps calling a jitted vmapped env step that is
    compiled once per env and shared by all behaviours (less compile time when several behaviours
    run on one env, e.g. on a CPU; identical results). reset_kwargs: keyword arguments of env.reset,
    each a (B, ...) array (e.g. {"world_id": ids} for `ObjectSearch`). stop: optional stopping rule
    (see the module docstring; part of the cache key)."""
    keys = jnp.asarray(keys) if not isinstance(keys, jax.Array) else keys
    if jnp.issubdtype(keys.dtype, jax.dtypes.prng_key):
        keys = jax.random.key_data(keys)
    if keys.ndim != 2:
        raise ValueError(f"rollout: keys must be (B, 2) (one PRNG key per robot), got shape {keys.shape}")
    if int(steps) < 1:
        raise ValueError(f"rollout: steps must be >= 1, got {steps}")
    if mode == "loop":
        return _loop(env, behaviour, keys, steps, record, freeze_done, reset_kwargs, stop)
    if mode != "scan":
        raise ValueError(f"rollout: mode must be 'scan' or 'loop', got {mode!r}")
    ck = (id(env), behaviour, int(steps), record, bool(freeze_done), stop)
    fn = _CACHE.get(ck)
    if fn is None:
        fn = _CACHE[ck] = make_rollout(env, behaviour, steps, record, freeze_done, stop)
    return fn(keys, reset_kwargs)

"""Run Brax's own PPO trainer (`brax.training.agents.ppo.train`) on a jaxrobot env.

    from jaxrobot.agents import brax_ppo
    make_policy, params, metrics = brax_ppo.train(environment=jr.make("TMazeSearch"),
                                                  num_timesteps=..., episode_length=..., ...)
    policy = make_policy(params, deterministic=True)
    action, extras = policy(obs, key)

Compatibility: brax 0.14.2's trainer calls `jax.device_put_replicated`, which jax 0.10 removed.
`train` installs a replacement (`_device_put_replicated`: stack the value once per device and put it
on a one-axis `Mesh` with `NamedSharding(P("i"))`, so every shard is (1, ...) as Brax's `_unpmap` and
`jax.pmap` expect) only for the duration of the call, and restores jax exactly as it was in a
`finally` block, so it is gone again afterwards even if training raises. A re-entrant lock makes
concurrent `train` calls from several threads serialise around the patch (other threads' code that
does not go through `train` may see the shim while a call is running; jax itself has no such attribute
to lose). If jax still has `device_put_replicated`, nothing is patched.

Env: Brax's `EvalWrapper` adds a `reward` entry to `state.metrics` on reset and expects `step` to
keep every metric key it was given; every jaxrobot env's `step` keeps the metric keys of its input
state (the env contract), and `State.info` holds only our own keys (`t`, and `truncated` from our
wrappers), so Brax's training wrappers (`EpisodeWrapper` writes `steps` / `truncation`,
`AutoResetWrapper` `first_*`, `EvalWrapper` `eval_metrics`) stack on the unwrapped env as it is.
Pass the *unwrapped* env (`jr.make(...)`): Brax adds its own episode, auto-reset and vmap wrappers.
"""
from __future__ import annotations

import threading
from typing import Any

import jax
import numpy as np

__all__ = ["train"]

_LOCK = threading.RLock()
_MISSING = object()


def _device_put_replicated(x: Any, devices):
    """Replacement of the removed `jax.device_put_replicated(x, devices)`: every leaf a (len(devices),
    ...) array whose i-th (1, ...) shard lives on devices[i]."""
    devices = list(devices)
    if not devices:
        raise ValueError("device_put_replicated: devices is empty")
    mesh = jax.sharding.Mesh(np.asarray(devices), ("i",))
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("i"))

    def put(a):
        a = jax.numpy.asarray(a)
        shards = [jax.device_put(a[None], d) for d in devices]
        return jax.make_array_from_single_device_arrays((len(devices),) + a.shape, sharding, shards)

    return jax.tree_util.tree_map(put, x)


class _patched_jax:
    """Context manager: jax.device_put_replicated present inside, jax unchanged outside."""

    def __enter__(self):
        _LOCK.acquire()
        try:
            self._old = getattr(jax, "device_put_replicated", _MISSING)
            if self._old is _MISSING:
                jax.device_put_replicated = _device_put_replicated
        except BaseException:
            _LOCK.release()
            raise
        return self

    def __exit__(self, *exc):
        try:
            if self._old is _MISSING:
                try:
                    del jax.device_put_replicated
                except AttributeError:
                    pass
        finally:
            _LOCK.release()
        return False


def train(environment, **kwargs):
    """`brax.training.agents.ppo.train.train(environment=environment, **kwargs)` with the jax 0.10
    compatibility shim active only during the call. Returns what Brax returns:
    (make_policy, params, metrics); `make_policy(params, deterministic=...)` gives
    `policy(obs (..., D), key) -> (action (..., A) in [-1, 1], extras)`."""
    if environment is None:
        raise ValueError("brax_ppo.train: environment is required")
    from brax.training.agents.ppo import train as brax_train

    with _patched_jax():
        return brax_train.train(environment=environment, **kwargs)

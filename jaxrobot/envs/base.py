"""Base class of jaxrobot environments (Brax's `Env` interface plus the env contract: specs, dynamic
params, world and viewer hooks, action-shape checks), and config handling."""
from __future__ import annotations

import dataclasses
import functools
from typing import Any

import jax
import jax.numpy as jnp

from .. import config as _config
from . import specs
from .core import Env, State

__all__ = ["JaxRobotEnv", "State", "raw_key", "apply_overrides", "check_action", "check_params", "param_shapes",
           "check_physics_used"]


def raw_key(key) -> jax.Array:
    """A PRNG key as a raw uint32 array (typed keys are unwrapped), so state dtypes never change."""
    key = jnp.asarray(key) if not isinstance(key, jax.Array) else key
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        return jax.random.key_data(key)
    if key.dtype != jnp.uint32:
        raise TypeError(f"expected a PRNG key (jax.random.key or PRNGKey), got dtype {key.dtype}")
    return key


def apply_overrides(config, overrides: dict[str, Any], where: str):
    """`config` (a frozen dataclass) with `overrides` applied by the type rules of `jaxrobot.config`
    (numbers in any YAML spelling, lists to tuples, nested dataclass fields from mappings).
    Unknown keys raise `jaxrobot.config.UnknownKeyError` (a KeyError) listing the known ones; a
    value of the wrong type, or one the config's own checks reject, a ConfigError (a ValueError)
    naming `where` and the key."""
    return _config.replace(config, dict(overrides), where)


def check_action(env, action) -> None:
    """Raise ValueError (at trace time: shapes are static) unless `action` has the shape of
    `env.action_spec`; the message names the env, the expected and the given shape."""
    expected = tuple(env.action_spec.shape)
    got = tuple(action.shape if hasattr(action, "shape") else jnp.shape(jnp.asarray(action)))
    if got != expected:
        raise ValueError(f"{type(env).__name__}.step: action must have shape {expected} (action_spec: "
                         f"action_size {env.action_size}), got shape {got}")


def check_physics_used(where: str, backend: str, physics) -> None:
    """Raise ValueError naming `where` when `physics` (a dataclass of the mjx backend's parameters,
    e.g. `PhysicsConfig`) differs from its defaults while `backend` is not "mjx": the kinematic
    backend would ignore those settings. The message lists the fields set."""
    if backend == "mjx" or physics is None:
        return
    default = type(physics)()
    changed = {f.name: getattr(physics, f.name) for f in dataclasses.fields(physics)
               if getattr(physics, f.name) != getattr(default, f.name)}
    if changed:
        raise ValueError(f"{where}: physics options {changed} are used only by backend='mjx', got "
                         f"backend={backend!r} (set backend: mjx, or leave physics out)")


def _checked_reset(reset):
    """`reset` that first checks its params (`check_params`)."""
    @functools.wraps(reset)
    def checked_reset(self, rng, params=None, *args, **kw):
        check_params(self, params)
        return reset(self, rng, params, *args, **kw) if params is not None or args or kw else reset(self, rng)

    checked_reset.checks_params = True
    return checked_reset


def param_shapes(params) -> dict[str, tuple[int, ...]]:
    """{field path ("exp", "a.b"): shape} of every leaf of a dynamic params pytree (in tree order)."""
    flat, _ = jax.tree_util.tree_flatten_with_path(params)
    return {jax.tree_util.keystr(path).lstrip(".").replace("['", "").replace("']", ""): tuple(jnp.shape(v))
            for path, v in flat}


def check_params(env, params, batch: int | None = None) -> None:
    """Raise ValueError unless `params` fits the env's dynamic params `env.default_params()`: the same
    pytree structure, each leaf of the default's shape (unbatched: `batch` None), or of that shape or
    (batch,) + that shape (one setting per env of a batch of `batch`). The message names the env, the
    field, the expected and the given shape. Nothing is checked when `params` is None or the env
    declares no default params (None)."""
    default = getattr(env, "default_params", None)
    default = default() if callable(default) else None
    if params is None or default is None:
        return
    name = type(getattr(env, "unwrapped", env)).__name__
    want, got = param_shapes(default), param_shapes(params)
    want_tree: Any = jax.tree_util.tree_structure(default)
    if want_tree != jax.tree_util.tree_structure(params):
        raise ValueError(f"{name}.reset: params must be a {type(default).__name__} pytree with fields "
                         f"{sorted(want)}, got {type(params).__name__} with {sorted(got)}")
    for k, shape in want.items():
        g = got[k]
        if g == shape or (batch is not None and g == (batch,) + shape):
            continue
        if batch is None:
            raise ValueError(f"{name}.reset: params field {k!r} must have shape {shape} (one setting per env; "
                             f"vmap reset, or use a batched env, for a batch of settings), got shape {g}")
        raise ValueError(f"{name}.reset: params field {k!r} must have shape {shape} (shared by the batch) or "
                         f"{(batch,) + shape} (one setting per env, batch of {batch}), got shape {g}")


class JaxRobotEnv(Env):
    """A jaxrobot environment: Brax's `Env` interface (`reset(key) -> State`, `step(state, action)`)
    and the env contract every registered env fulfils:

    - `observation_spec` / `action_spec` (`jaxrobot.envs.specs`): shapes, dtypes and bounds of what
      `reset` / `step` return as `obs` and of the action `step` takes; `observation_size` and
      `action_size` (Brax's) derive from them. The default `action_spec` is (action_size,) float32
      in [-1, 1].
    - `step` rejects an action whose shape is not `action_spec.shape` with a ValueError naming the
      expected shape, at trace time (every subclass's `step` is wrapped by `check_action`).
    - `default_params()`: the dynamic params pytree `reset(key, params)` takes (None: none);
      `reset` rejects params of another structure or leaf shape (`check_params`), at trace time.
    - `world(pipeline_state)`: the World of an episode; `viewer_pose(pipeline_state)` (3,) (x, y
      metres, theta radians; default `pipeline_state.robot.pose`, the true pose) and
      `viewer_beams(pipeline_state)` -> (angles (N,) radians relative to the heading, ranges (N,)
      metres) for the viewer, with `viewer_radius` metres of robot body.
    - `state.metrics` has the same keys (float32 scalars) from `reset` on; all per-episode state
      lives in `state.pipeline_state`; `state.info` holds only our own keys (``t``: steps since
      reset, int32). `reset` and `step` return States of identical structure, shapes and dtypes.
    """

    def __init__(self, config):
        self.config = config

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        reset = cls.__dict__.get("reset")
        if reset is not None and not getattr(reset, "checks_params", False):
            cls.reset = _checked_reset(reset)
        step = cls.__dict__.get("step")
        if step is None or getattr(step, "checks_action", False):
            return

        @functools.wraps(step)
        def checked_step(self, state, action, *args, **kw):
            check_action(self, action)
            return step(self, state, action, *args, **kw)

        checked_step.checks_action = True
        cls.step = checked_step

    @property
    def backend(self) -> str:
        return "jaxrobot"

    @property
    def dt(self) -> float:
        """Control period in seconds."""
        return float(self.config.dt)

    # ------------------------------------------------------------------ specs and sizes
    @property
    def observation_spec(self) -> specs.Spec:
        """Spec of `state.obs` as returned by reset and step."""
        raise NotImplementedError(f"{type(self).__name__} declares no observation_spec")

    @property
    def action_spec(self) -> specs.BoundedArray:
        """Spec of the action `step` takes: (action_size,) float32 in [-1, 1] by default."""
        if type(self).action_size is JaxRobotEnv.action_size:
            raise NotImplementedError(f"{type(self).__name__} declares neither action_spec nor action_size")
        return specs.BoundedArray((self.action_size,), jnp.float32, -1.0, 1.0, name="action")

    @property
    def observation_size(self):
        """Brax's observation size, from `observation_spec` (`specs.brax_size`)."""
        return specs.brax_size(self.observation_spec)

    @property
    def action_size(self) -> int:
        """Length of the action vector, from `action_spec`."""
        return int(self.action_spec.shape[0])

    # ------------------------------------------------------------------ params, world, viewer
    def default_params(self):
        """The dynamic params pytree that `reset(key, params)` uses by default (None: the env has none)."""
        return None

    def world(self, pipeline_state):
        """The World of an episode (unbatched state)."""
        raise NotImplementedError(f"{type(self).__name__} declares no world(pipeline_state)")

    def viewer_pose(self, pipeline_state) -> jax.Array:
        """(3,) float32 pose to draw (x, y metres, theta radians): the true pose `pipeline_state.robot.pose`."""
        return pipeline_state.robot.pose

    def viewer_beams(self, pipeline_state) -> tuple[jax.Array, jax.Array]:
        """(angles (N,) radians relative to the heading, ranges (N,) metres) of the lidar beams to draw
        (N = 0 by default: none)."""
        return jnp.zeros((0,), jnp.float32), jnp.zeros((0,), jnp.float32)

    @property
    def viewer_radius(self) -> float:
        """Robot body radius to draw, metres (`config.robot_radius`, else 0.15)."""
        return float(getattr(self.config, "robot_radius", 0.15))

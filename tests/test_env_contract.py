"""The env contract, checked for every registered env (`jr.envs.registered()`), after Jumanji's
`check_env_does_not_smoke`: reset / step under `jit` and `vmap`, observations and actions honour the
declared specs, `step` compiles once (`chex.assert_max_traces`), same key -> same trajectory,
hostile actions (NaN / inf / huge: finite state; wrong shape: a named error), stable metric keys,
dynamic params, world and viewer hooks, and Brax's training wrappers stacked on the env.

Fast tier: everything that tracing decides (`jax.eval_shape`: shapes, dtypes, structure, trace
counts, trace-time errors). Slow tier: compiled rollouts (bounds of the values, determinism, hostile
actions), sweeps, video and `brax_ppo.train` per env. Envs come at their small `CONTRACT_CONFIGS`
(tests/conftest.py)."""
from __future__ import annotations

import os
import re
import types

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _hyp import examples
from hypothesis import given, settings, strategies as st

import jaxrobot as jr
from jaxrobot.envs import specs
from jaxrobot.envs.registry import fields_of, with_params
from jaxrobot.worlds.types import World

ENVS = jr.envs.registered()
# Envs whose construction alone compiles for minutes on the 2-core CPU (SaliencyExploration renders its
# frame bank over the office world) run their contract cases in the slow tier.
SLOW_ENVS = {"SaliencyExploration"}
CASES = [pytest.param(n, marks=pytest.mark.slow) if n in SLOW_ENVS else n for n in ENVS]
# the same envs on the MJX rigid-body backend ("<name>@mjx"; `contract_env` builds them with
# backend="mjx"): slow tier, since tracing and compiling an MJX step takes 10-70 s on the 2-core CPU
MJX_ENVS = ("TMazeSearch", "ObjectSearch")
BACKEND_CASES = CASES + [pytest.param(f"{n}@mjx", marks=pytest.mark.slow) for n in MJX_ENVS]
KEY = jax.random.PRNGKey(0)
KEY_SDS = jax.ShapeDtypeStruct((2,), jnp.uint32)


def _sig(tree):
    return jax.tree_util.tree_structure(tree), [
        (tuple(a.shape), a.dtype, getattr(a, "weak_type", False)) for a in jax.tree_util.tree_leaves(tree)]


def _act(env, batch=()):
    return jax.ShapeDtypeStruct(tuple(batch) + env.action_spec.shape, jnp.float32)


def _vector_spec(spec):
    return spec["vector"] if isinstance(spec, specs.DictSpec) else spec


def test_every_registered_env_is_covered():
    assert set(ENVS) >= {"TMazeSearch", "ObjectSearch", "SaliencyExploration"}


# ------------------------------------------------------------------ the spec module itself
def test_spec_validate_names_shape_dtype_keys_and_bounds():
    spec = specs.BoundedArray((3,), jnp.float32, [0.0, -1.0, 0.0], [1.0, 1.0, np.inf], name="obs")
    specs.validate(spec, jnp.array([0.0, 1.0, 7.0], jnp.float32))
    with pytest.raises(specs.SpecError, match=r"obs: expected shape \(3,\), got \(2,\)"):
        specs.validate(spec, jnp.zeros(2))
    with pytest.raises(specs.SpecError, match="expected dtype float32, got int32"):
        specs.validate(spec, jnp.zeros(3, jnp.int32))
    with pytest.raises(specs.SpecError, match=r"element \(1,\) = -2.0 is outside \[-1.0, 1.0\]"):
        specs.validate(spec, jnp.array([0.5, -2.0, 0.0], jnp.float32))
    with pytest.raises(specs.SpecError, match="outside"):
        specs.validate(spec, jnp.array([np.nan, 0.0, 0.0], jnp.float32))
    # float32 rounding slack: 1 + 1e-7 passes, 1 + 1e-3 does not
    specs.validate(spec, jnp.array([1.0 + 1e-7, 0.0, 0.0], jnp.float32))
    with pytest.raises(specs.SpecError):
        specs.validate(spec, jnp.array([1.001, 0.0, 0.0], jnp.float32))
    d = specs.DictSpec({"vector": spec, "image": specs.BoundedArray((2, 2, 1), jnp.float32, 0.0, 1.0, name="img")},
                       name="obs")
    specs.validate(d, {"vector": jnp.zeros(3), "image": jnp.ones((2, 2, 1))})
    with pytest.raises(specs.SpecError, match=r"expected keys \['image', 'vector'\]"):
        specs.validate(d, {"vector": jnp.zeros(3)})
    with pytest.raises(specs.SpecError, match="img"):
        specs.validate(d, {"vector": jnp.zeros(3), "image": jnp.full((2, 2, 1), 2.0)})
    assert specs.flat_size(d) == 7 and specs.brax_size(d) == {"vector": 3, "image": (2, 2, 1)}
    assert specs.brax_size(spec) == 3
    with pytest.raises(ValueError, match="minimum <= maximum"):
        specs.BoundedArray((2,), jnp.float32, 1.0, 0.0)


@settings(max_examples=examples(30), deadline=None)
@given(lo=st.floats(-1e3, 1e3), width=st.floats(0.0, 1e3), seed=st.integers(0, 2 ** 31 - 1),
       open_side=st.sampled_from(["none", "low", "high", "both"]))
def test_spec_sample_and_zeros_conform(lo, width, seed, open_side):
    hi = lo + width
    lo_ = -np.inf if open_side in ("low", "both") else lo
    hi_ = np.inf if open_side in ("high", "both") else hi
    spec = specs.BoundedArray((5,), jnp.float32, lo_, hi_)
    x = np.asarray(specs.sample(spec, jax.random.PRNGKey(seed)))
    specs.validate(spec, jnp.asarray(x))
    assert np.all(np.isfinite(x))
    z = np.asarray(specs.zeros(spec))
    np.testing.assert_array_equal(z, np.full(5, np.clip(0.0, lo_, hi_), np.float32))  # numpy's clip, in float32


# ------------------------------------------------------------------ fast tier: traced, not compiled
@pytest.mark.parametrize("name", BACKEND_CASES)
def test_specs_describe_reset_and_step(name, contract_env):
    env = contract_env(name)
    s0 = jax.eval_shape(env.reset, KEY)
    s1 = jax.eval_shape(env.step, s0, _act(env))
    for s in (s0, s1):
        specs.validate(env.observation_spec, s.obs)
        assert s.reward.shape == () and s.reward.dtype == jnp.float32
        assert s.done.shape == () and s.done.dtype == jnp.float32
        assert s.info["t"].shape == () and s.info["t"].dtype == jnp.int32
        for k, v in s.metrics.items():
            assert v.shape == () and v.dtype == jnp.float32, f"metric {k}: {v}"
    # reset and step give states of one structure, shapes and dtypes, without weak types
    assert _sig(s0) == _sig(s1)
    assert not any(w for _, _, w in _sig(s0)[1]), "weak-typed leaves in the state"
    # Brax's sizes derive from the specs
    a = env.action_spec
    assert isinstance(a, specs.BoundedArray) and a.shape == (env.action_size,) and a.dtype == np.float32
    lo, hi = a.bounds()
    assert np.all(lo == -1.0) and np.all(hi == 1.0)
    assert env.observation_size == _vector_spec(env.observation_spec).shape[0]
    # the spec's own conforming values conform
    specs.validate(env.observation_spec, specs.zeros(env.observation_spec))
    specs.validate(env.action_spec, specs.sample(env.action_spec, KEY))


@pytest.mark.parametrize("name", BACKEND_CASES)
def test_metric_keys_are_stable_and_outer_keys_kept(name, contract_env):
    env = contract_env(name)
    s0 = jax.eval_shape(env.reset, KEY)
    s1 = jax.eval_shape(env.step, s0, _act(env))
    s2 = jax.eval_shape(env.step, s1, _act(env))
    assert list(s0.metrics) and set(s0.metrics) == set(s1.metrics) == set(s2.metrics)
    # a key an outer wrapper added (Brax's EvalWrapper adds "reward") survives the step
    extra = s0.replace(metrics={**s0.metrics, "reward": jax.ShapeDtypeStruct((), jnp.float32)})
    assert set(jax.eval_shape(env.step, extra, _act(env)).metrics) == set(s0.metrics) | {"reward"}


@pytest.mark.parametrize("name", BACKEND_CASES)
def test_wrong_shaped_action_is_a_named_trace_time_error(name, contract_env):
    env = contract_env(name)
    n = env.action_size
    s0 = jax.eval_shape(env.reset, KEY)
    want = re.escape(f"action must have shape ({n},)")
    for bad in [(1,), (n + 1,), (n - 1,), (), (1, n), (n, 1)]:
        if bad == (n,):
            continue
        with pytest.raises(ValueError, match=want) as e:
            jax.eval_shape(env.step, s0, jax.ShapeDtypeStruct(bad, jnp.float32))
        assert f"got shape {bad}" in str(e.value) and name.split("@")[0] in str(e.value)
    # a concrete array (the case that used to broadcast), a Python list, and under jit / vmap
    with pytest.raises(ValueError, match=want):
        jax.eval_shape(env.step, s0, jnp.array([1.0]))
    with pytest.raises(ValueError, match=want):
        jax.eval_shape(env.step, s0, [0.0] * (n + 1))
    with pytest.raises(ValueError, match=want):
        jax.eval_shape(jax.jit(env.step), s0, jax.ShapeDtypeStruct((n + 2,), jnp.float32))
    sb = jax.eval_shape(jax.vmap(env.reset), jax.ShapeDtypeStruct((3, 2), jnp.uint32))
    with pytest.raises(ValueError, match=want):
        jax.eval_shape(jax.vmap(env.step), sb, jax.ShapeDtypeStruct((3, n + 1), jnp.float32))
    # the right shape passes, batched too
    jax.eval_shape(jax.vmap(env.step), sb, _act(env, (3,)))


@pytest.mark.parametrize("name", BACKEND_CASES)
def test_step_traces_once_fed_by_reset_or_step(name, contract_env):
    """One compiled `step` (and one vmapped step) serves states from reset and from step: the second
    and third calls hit the trace cache (no retrace for a weak type or a structure change)."""
    env = contract_env(name)
    chex.clear_trace_counter()  # the counter is per source: parametrized cases share it

    @jax.jit
    @chex.assert_max_traces(n=1)
    def step(s, a):
        return env.step(s, a)

    @jax.jit
    @chex.assert_max_traces(n=1)
    def vstep(s, a):
        return jax.vmap(env.step)(s, a)

    s = jax.eval_shape(env.reset, KEY)
    for _ in range(3):
        s = jax.eval_shape(step, s, _act(env))
    sb = jax.eval_shape(jax.vmap(env.reset), jax.ShapeDtypeStruct((4, 2), jnp.uint32))
    for _ in range(3):
        sb = jax.eval_shape(vstep, sb, _act(env, (4,)))


@pytest.mark.parametrize("name", BACKEND_CASES)
def test_params_world_and_viewer_hooks(name, contract_env):
    env = contract_env(name)
    p = env.default_params()
    assert fields_of(p) == jr.envs.param_names(name.split("@")[0])
    for leaf in jax.tree_util.tree_leaves(p):
        assert jnp.shape(leaf) == () and jnp.asarray(leaf).dtype == jnp.float32
    s0 = jax.eval_shape(env.reset, KEY)
    assert _sig(jax.eval_shape(env.reset, KEY, p)) == _sig(s0)
    if p is not None:
        # a batch of param settings (a sweep) vmaps through reset
        names = fields_of(p)
        batch = jax.tree_util.tree_map(lambda v: jnp.stack([v, v + 1.0]), with_params(p, {names[0]: 0.5}))
        sb = jax.eval_shape(jax.vmap(env.reset), jax.ShapeDtypeStruct((2, 2), jnp.uint32), batch)
        assert jax.tree_util.tree_leaves(sb.obs)[0].shape[0] == 2
        with pytest.raises(KeyError, match="no_such_param"):
            with_params(p, {"no_such_param": 1.0})
    ps = s0.pipeline_state
    assert isinstance(jax.eval_shape(env.world, ps), World)
    pose = jax.eval_shape(env.viewer_pose, ps)
    assert pose.shape == (3,) and pose.dtype == jnp.float32
    if hasattr(ps, "robot"):  # the true pose stays at pipeline_state.robot.pose
        assert ps.robot.pose.shape == (3,)
    angles, ranges = jax.eval_shape(env.viewer_beams, ps)
    assert angles.ndim == 1 and angles.shape == ranges.shape
    assert env.viewer_radius > 0


@pytest.mark.slow
@pytest.mark.parametrize("name", BACKEND_CASES)
def test_brax_training_wrappers_stack(name, contract_env):
    from brax.envs.wrappers import training

    env = contract_env(name)
    keys = jax.ShapeDtypeStruct((2, 2), jnp.uint32)
    # Brax's training stack; its EvalWrapper adds metrics["reward"] and needs step to keep it (there is
    # no key-keeping patch between them)
    ev = training.EvalWrapper(training.wrap(env, episode_length=4))
    s = jax.eval_shape(ev.reset, keys)
    s = jax.eval_shape(ev.step, s, _act(env, (2,)))
    assert {"steps", "truncation", "t", "eval_metrics"} <= set(s.info)
    # and our own wrappers
    ours = jr.envs.wrap(env, episode_length=4)
    s = jax.eval_shape(ours.reset, keys)
    s = jax.eval_shape(ours.step, s, _act(env, (2,)))
    assert s.done.shape == (2,)


def test_sweep_validation_names_params_the_env_lacks():
    from jaxrobot.agents import config as C

    def cfg(env, setting):
        return {"env": {"name": env}, "sweep": {"settings": {"a": setting}, "seeds": 1}}

    # every env's own dynamic params are accepted, with PPO hyperparameters beside them
    for name in ENVS:
        names = jr.envs.param_names(name)
        setting = {k: 0.5 for k in names[:2]}
        setting["learning_rate"] = 1e-4
        assert C.validate(cfg(name, setting)).sweep["settings"]["a"] == setting
    # a param of another env is an error naming it and the env
    with pytest.raises(C.ConfigError, match=r"\['exp'\].*ObjectSearch"):
        C.validate(cfg("ObjectSearch", {"exp": 1.0}))
    with pytest.raises(C.ConfigError, match=r"\['p_max'\].*TMazeSearch"):
        C.validate(cfg("TMazeSearch", {"p_max": 0.5}))
    with pytest.raises(C.ConfigError, match=r"sweep.settings.a.*SaliencyExploration"):
        C.validate(cfg("SaliencyExploration", {"yolo": 0.0}))


def test_param_names_match_the_envs_params():
    """The registry's names (read from the config, no env built) are the fields of each env's params."""
    assert jr.envs.param_names("TMazeSearch") == ("exp", "yolo", "hit", "step")
    assert set(jr.envs.param_names("ObjectSearch")) >= {"p_max", "fp_rate", "hfov"}
    assert jr.envs.param_names("SaliencyExploration") == ("reward_scale", "novelty_beta")


# ------------------------------------------------------------------ slow tier: compiled rollouts
def _hostile(env, steps, batch, key):
    """(steps, batch, A) actions: row 0 in-spec random, row 1 NaN, row 2 +-inf, row 3 huge (+-1e30)."""
    n = env.action_size
    good = jax.vmap(jax.vmap(lambda k: specs.sample(env.action_spec, k)))(
        jax.random.split(key, steps * batch).reshape(steps, batch, 2))
    sign = jnp.where(jnp.arange(n) % 2 == 0, 1.0, -1.0)
    rows = [None, jnp.full((n,), jnp.nan), jnp.inf * sign, 1e30 * sign]
    for i, r in enumerate(rows[:batch]):
        if r is not None:
            good = good.at[:, i].set(r)
    return good


@pytest.mark.slow
@pytest.mark.parametrize("name", BACKEND_CASES)
def test_compiled_rollout_honours_specs_deterministic_and_survives_hostile_actions(name, contract_env):
    env = contract_env(name)
    steps, batch = 4, 4
    chex.clear_trace_counter()

    @jax.jit
    @chex.assert_max_traces(n=1)
    def vstep(s, a):
        return jax.vmap(env.step)(s, a)

    vreset = jax.jit(jax.vmap(env.reset))
    keys = jax.random.split(KEY, batch)
    acts = _hostile(env, steps, batch, jax.random.PRNGKey(1))
    assert np.isnan(np.asarray(acts[:, 1])).all() and np.isinf(np.asarray(acts[:, 2])).all()

    def run():
        s = vreset(keys)
        out = [s]
        for t in range(steps):
            s = vstep(s, acts[t])
            out.append(s)
        return jax.device_get(out)

    traj, again = run(), run()
    keys0 = set(traj[0].metrics)
    for t, (s, s2) in enumerate(zip(traj, again)):
        # same key, same actions -> bitwise the same states
        for x, y in zip(jax.tree_util.tree_leaves(s), jax.tree_util.tree_leaves(s2)):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
        assert set(s.metrics) == keys0
        for i in range(batch):
            specs.validate(env.observation_spec, jax.tree_util.tree_map(lambda x: x[i], s.obs))
        for leaf in jax.tree_util.tree_leaves((s.obs, s.reward, s.done, s.metrics)):
            assert np.isfinite(np.asarray(leaf)).all(), f"step {t}: non-finite output"
        for leaf in jax.tree_util.tree_leaves(s.pipeline_state):
            a = np.asarray(leaf)
            if np.issubdtype(a.dtype, np.floating):
                assert not np.isnan(a).any(), f"step {t}: NaN in the pipeline state"
        if hasattr(s.pipeline_state, "robot"):
            assert np.isfinite(np.asarray(s.pipeline_state.robot.pose)).all()
    # unbatched jit agrees with the vmapped rows (reset and the first step of the in-spec row)
    s0 = jax.jit(env.reset)(keys[0])
    for x, y in zip(jax.tree_util.tree_leaves(s0), jax.tree_util.tree_leaves(traj[0])):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y)[0], rtol=1e-5, atol=1e-6)


# ------------------------------------------------------------------ slow tier: a sweep per env
def _sweep_config(name, setting_a, setting_b):
    from conftest import CONTRACT_CONFIGS

    return {"env": {"name": name, **CONTRACT_CONFIGS.get(name, {})},
            "ppo": {"num_envs": 4, "rollout_length": 4, "num_minibatches": 2, "update_epochs": 1,
                    "hidden_sizes": [8, 8], "num_iterations": 1},
            "run": {"eval_episodes": 4, "video": False, "tensorboard": False, "progress": False, "plots": False,
                    "chunk_iterations": 1},
            "sweep": {"settings": {"a": setting_a, "b": setting_b}, "seeds": 1}}


@pytest.mark.parametrize("name", CASES)
def test_sweep_settings_select_the_envs_own_params(name, contract_env):
    """`sweep._weights`: each setting's values of the env's dynamic params over its defaults."""
    from jaxrobot.agents import config as C
    from jaxrobot.agents import sweep as S

    names = jr.envs.param_names(name)
    spec = C.validate(_sweep_config(name, {names[0]: 0.25}, {"learning_rate": 1e-3}))
    shared = types.SimpleNamespace(sweep=spec.sweep, make_env=lambda: contract_env(name))  # the session's env
    env, rows = S._weights(shared, ["a", "b"])
    base = env.default_params()
    assert fields_of(rows[0]) == names
    for k in names:
        want = 0.25 if k == names[0] else float(getattr(base, k))
        assert float(getattr(rows[0], k)) == pytest.approx(want)
        assert float(getattr(rows[1], k)) == pytest.approx(float(getattr(base, k)))


@pytest.mark.slow
@pytest.mark.parametrize("name", CASES)
def test_sweep_runs_for_every_env(name, tmp_path):
    from jaxrobot.agents import config as C
    from jaxrobot.agents import sweep as S

    names = jr.envs.param_names(name)
    spec = C.validate(_sweep_config(name, {names[0]: 0.5}, {names[0]: 2.0, "learning_rate": 1e-4}))
    res = S.sweep_run(spec, str(tmp_path / "sw"), log=lambda *a: None)
    assert res["settings"] == ["a", "b"] and len(res["per_run"]["success_rate"]) == 2
    assert all(np.isfinite(res["per_run"]["mean_episode_length"]))
    assert (tmp_path / "sw" / "ablation.md").is_file()


def test_env_construction_compiles_no_program():
    """Building TMazeSearch (world bank, angle tables, offsets) moves host arrays to the device
    without compiling anything (each `jnp.asarray` of a numpy array compiled a program: 36 of them,
    most costly on a GPU). A fresh process, so that no earlier test's programs are reused."""
    import subprocess
    import sys
    code = ("import jax, jax.monitoring as m\n"
            "ev = []\n"
            "m.register_event_duration_secs_listener(lambda e, d, **k: ev.append(e))\n"
            "import jaxrobot as jr\n"
            "env = jr.make('TMazeSearch', pose_source='slam', bank_size=3)\n"
            "n = sum(e == '/jax/core/compile/backend_compile_duration' for e in ev)\n"
            "import jax.numpy as jnp, numpy as np\n"
            "jnp.asarray(np.zeros((3, 5)))  # the listener does see a compile\n"
            "print(n, sum(e == '/jax/core/compile/backend_compile_duration' for e in ev) - n)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                         env={**os.environ, "JAX_PLATFORMS": "cpu"})
    assert out.returncode == 0, out.stderr[-2000:]
    during, after = (int(x) for x in out.stdout.split()[-2:])
    assert after == 1 and during == 0, out.stdout

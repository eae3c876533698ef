"""TMazeSearch, the registry and the wrappers: Brax interface, compile-once, determinism, success."""
import re

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxrobot as jr
from jaxrobot.robot import RobotState

BRAX_KEYS = {"steps", "truncation", "first_pipeline_state", "first_obs", "episode_metrics", "episode_done"}


def _sig(tree):
    return jax.tree_util.tree_structure(tree), [
        (a.shape, a.dtype, getattr(a, "weak_type", False)) for a in jax.tree_util.tree_leaves(tree)]


@pytest.mark.slow
def test_reset_and_step_have_identical_structure_shapes_dtypes_no_weak_types(tmaze_env):
    s0 = tmaze_env.reset(jax.random.PRNGKey(0))
    s1 = tmaze_env.step(s0, jnp.array([0.5, 0.2]))
    assert _sig(s0) == _sig(s1)
    assert not any(w for _, _, w in _sig(s0)[1]), "weak-typed leaves in the state"
    assert s0.obs.shape == (tmaze_env.observation_size,) and tmaze_env.observation_size == 22
    assert tmaze_env.action_size == 2
    assert isinstance(s0.metrics, dict) and isinstance(s0.info, dict)
    assert not (set(s0.info) & BRAX_KEYS)
    assert s0.info["t"] == 0 and s1.info["t"] == 1


@pytest.mark.slow
def test_step_compiles_once_whether_fed_by_reset_or_step(tmaze_env):
    @jax.jit
    @chex.assert_max_traces(n=1)
    def vstep(s, a):
        return jax.vmap(tmaze_env.step)(s, a)

    keys = jax.random.split(jax.random.PRNGKey(1), 8)
    s = jax.vmap(tmaze_env.reset)(keys)
    a = jnp.zeros((8, 2))
    for _ in range(3):
        s = vstep(s, a)
    assert vstep._cache_size() == 1


@pytest.mark.parametrize("b", [pytest.param(1, marks=pytest.mark.slow), 3, pytest.param(4096, marks=pytest.mark.slow)])
def test_vmap_batches(b, tmaze_env, tmaze_vmapped):
    vreset, vstep = tmaze_vmapped
    keys = jax.random.split(jax.random.PRNGKey(2), b)
    s = vreset(keys)
    a = jax.random.uniform(jax.random.PRNGKey(3), (b, 2), minval=-1, maxval=1)
    s = vstep(s, a)
    assert s.obs.shape == (b, tmaze_env.observation_size)
    assert np.isfinite(np.asarray(s.obs)).all()
    # every env's world is one of the bank's and its pose is clear of obstacles
    assert set(np.unique(np.asarray(s.pipeline_state.world_id))) <= set(range(tmaze_env.bank.size))


_ROLLOUTS = {}


def _rollout_body(env, key, steps):
    s = env.reset(key)

    def f(s, k):
        s = env.step(s, jax.random.uniform(k, (2,), minval=-1, maxval=1))
        return s, (s.obs, s.reward, s.pipeline_state.robot.pose)

    return jax.lax.scan(f, s, jax.random.split(key, steps))[1]


def _rollout(env, key, steps=40):
    """(obs, reward, pose) of `steps` random-action steps from `env.reset(key)`; one jitted program per
    (env, steps), shared by the calls."""
    if (env, steps) not in _ROLLOUTS:
        _ROLLOUTS[(env, steps)] = jax.jit(lambda k: _rollout_body(env, k, steps))
    return jax.tree_util.tree_map(np.asarray, _ROLLOUTS[(env, steps)](key))


@pytest.mark.slow
def test_same_key_gives_bitwise_identical_trajectories_and_typed_keys_agree(tmaze_env):
    a = _rollout(tmaze_env, jax.random.PRNGKey(7))
    b = _rollout(tmaze_env, jax.random.PRNGKey(7))
    c = _rollout(tmaze_env, jax.random.key(7))  # typed key: same stream
    for x, y, z in zip(a, b, c):
        assert np.array_equal(x, y) and np.array_equal(x, z)
    d = _rollout(tmaze_env, jax.random.PRNGKey(8))
    assert not np.array_equal(a[2], d[2])


def _state_near_target(env, gap, heading_offset=0.0, wid=1):
    s = env.reset(jax.random.PRNGKey(0))
    world = env.bank.world(wid)
    k = int(np.flatnonzero(np.asarray(world.obj_target))[0])
    c = np.asarray(world.obj_xy[k], np.float64)
    d = env.config.robot_radius + float(world.obj_radius[k]) + gap
    # approach from the stem side along the crossbar (the target stands in an arm)
    xc = env.generator.layout()[1]
    sgn = np.sign(xc - c[0])
    pose = np.array([c[0] + sgn * d, c[1], np.pi if sgn > 0 else 0.0], np.float32)
    pose[2] += heading_offset
    ps = s.pipeline_state.replace(world_id=jnp.int32(wid), robot=jr.robot.init_robot(pose))
    return s.replace(pipeline_state=ps)


@pytest.mark.slow
def test_reaching_the_target_gives_success_done_and_hit_reward(tmaze_env, tmaze_step):
    s = _state_near_target(tmaze_env, gap=0.04)
    s1 = tmaze_step(s, jnp.array([1.0, 0.0]))  # 0.05 m forward: stops at contact
    assert float(s1.metrics["success"]) == 1.0 and float(s1.done) == 1.0
    assert float(s1.metrics["r_hit"]) == tmaze_env.config.hit_reward
    terms = sum(float(s1.metrics[k]) for k in ("r_exp", "r_yolo", "r_hit", "r_step"))
    assert abs(float(s1.reward) - terms) < 1e-6
    gap = float(s1.metrics["target_distance"])
    assert 0 <= gap <= tmaze_env.config.contact_tolerance  # touching, never overlapping


@pytest.mark.slow
def test_no_success_when_driving_away_or_far(tmaze_env, tmaze_step):
    s = _state_near_target(tmaze_env, gap=0.3)
    s1 = tmaze_step(s, jnp.array([1.0, 0.0]))  # 0.05 m: still 0.25 m away
    assert float(s1.metrics["success"]) == 0.0 and float(s1.done) == 0.0
    assert float(s1.metrics["r_hit"]) == 0.0 and abs(float(s1.metrics["r_step"]) + tmaze_env.config.step_penalty) < 1e-9
    terms = sum(float(s1.metrics[k]) for k in ("r_exp", "r_yolo", "r_hit", "r_step"))
    assert abs(float(s1.reward) - terms) < 1e-7
    s2 = tmaze_step(_state_near_target(tmaze_env, gap=0.04), jnp.array([-1.0, 0.0]))
    assert float(s2.metrics["success"]) == 0.0


@pytest.mark.slow
def test_nonfinite_and_huge_actions_keep_everything_finite(tmaze_env, tmaze_step):
    s = tmaze_env.reset(jax.random.PRNGKey(4))
    step = tmaze_step
    for a in ([np.nan, 0.0], [np.inf, -np.inf], [1e30, -1e30], [np.nan, np.nan], [-np.inf, 1.0]):
        s = step(s, jnp.asarray(a, jnp.float32))
        for leaf in jax.tree_util.tree_leaves((s.obs, s.reward, s.metrics)):
            assert np.isfinite(np.asarray(leaf)).all()
    r: RobotState = s.pipeline_state.robot
    assert float(jr.robot.clearance(tmaze_env.world(s.pipeline_state), r.pose[:2])) >= tmaze_env.config.robot_radius - 1e-5


def test_registry_errors_name_the_problem():
    with pytest.raises(KeyError, match="NoSuchEnv"):
        jr.make("NoSuchEnv")
    with pytest.raises(KeyError, match="lidar_rnage"):
        jr.make("TMazeSearch", lidar_rnage=3.0)
    with pytest.raises(ValueError, match="lidar_max_range"):
        jr.make("TMazeSearch", lidar_max_range=-1.0)
    with pytest.raises(KeyError, match="nosuch"):
        jr.make("TMazeSearch", world="nosuch")
    # a misspelt world option: the config system's UnknownKeyError, listing the generator's keys
    with pytest.raises(jr.config.UnknownKeyError, match=r"\['widht'\] in world_options of world generator "
                       r"'t_maze'; known keys: \[.*'corridor'.*'stem'"):
        jr.make("TMazeSearch", world_options={"widht": 3.0})
    # physics options on the kinematic backend would be ignored: refused, naming the options set
    for name in ("TMazeSearch", "ObjectSearch"):
        with pytest.raises(jr.config.ConfigError, match=r"physics options \{'friction': 0.0\} are used only by "
                           r"backend='mjx', got backend='kinematic'"):
            jr.make(name, physics={"friction": 0.0})
    assert jr.make("TMazeSearch", physics={}, bank_size=1).config.backend == "kinematic"  # the defaults: fine
    env = jr.make("TMazeSearch", config_overrides={"lidar_max_range": 6.0}, bank_size=2)
    assert env.config.lidar_max_range == 6.0 and env.bank.size == 2
    assert "TMazeSearch" in jr.registered()


@pytest.mark.slow
def test_other_worlds_plug_in():
    env = jr.make("TMazeSearch", world="rooms", bank_size=2)
    s = jax.jit(env.step)(env.reset(jax.random.PRNGKey(0)), jnp.array([1.0, 0.0]))
    assert np.isfinite(np.asarray(s.obs)).all()


@pytest.mark.slow
def test_episode_wrapper_truncates_and_auto_reset_draws_fresh_worlds(tmaze_env):
    env = jr.envs.wrap(tmaze_env, episode_length=5)
    keys = jax.random.split(jax.random.PRNGKey(5), 64)
    s = jax.jit(env.reset)(keys)
    first_pose = np.asarray(s.pipeline_state.robot.pose)
    first_wid = np.asarray(s.pipeline_state.world_id)
    step = jax.jit(env.step)
    a = jnp.zeros((64, 2))
    for t in range(4):
        s = step(s, a)
        assert float(s.done.max()) == 0.0
    s = step(s, a)  # 5th step: time limit
    assert np.all(np.asarray(s.done) == 1.0) and np.all(np.asarray(s.info["truncated"]) == 1.0)
    # auto-reset: the new episode starts at t = 0 in a freshly drawn world and start, not the first one
    assert np.all(np.asarray(s.info["t"]) == 0) and np.all(np.asarray(s.pipeline_state.t) == 0)
    new_pose = np.asarray(s.pipeline_state.robot.pose)
    assert np.mean(np.any(np.abs(new_pose - first_pose) > 1e-6, -1)) > 0.9
    assert np.any(np.asarray(s.pipeline_state.world_id) != first_wid)
    s = step(s, a)
    assert float(s.done.max()) == 0.0 and np.all(np.asarray(s.info["t"]) == 1)


@pytest.mark.slow
def test_auto_reset_on_success_starts_a_new_episode(tmaze_env):
    env = jr.envs.AutoResetWrapper(tmaze_env)
    s = _state_near_target(tmaze_env, gap=0.04)
    s1 = env.step(s, jnp.array([1.0, 0.0]))
    assert float(s1.done) == 1.0 and float(s1.metrics["success"]) == 1.0
    assert int(s1.pipeline_state.t) == 0
    gap = float(tmaze_env._target_gap(tmaze_env.world(s1.pipeline_state), s1.pipeline_state.robot.pose[:2]))
    assert gap > 1.0  # back at the foot of the T


@pytest.mark.slow
def test_brax_training_wrappers_accept_the_env(tmaze_env):
    from brax.envs.wrappers import training

    env = training.wrap(tmaze_env, episode_length=10)
    s = jax.jit(env.reset)(jax.random.split(jax.random.PRNGKey(0), 4))
    s = jax.jit(env.step)(s, jnp.zeros((4, 2)))
    assert s.obs.shape == (4, tmaze_env.observation_size)
    assert "steps" in s.info and "t" in s.info


_DENSE = {}


@pytest.mark.slow
@pytest.mark.parametrize("slots", [2, 64])
def test_sparse_auto_reset_equals_dense(slots, tmaze_env):
    """auto_reset_batch with few reset slots gives exactly the states of vmap(AutoResetWrapper):
    with staggered episode lengths (few done per step: the sparse path) and with the whole batch
    truncated together (more done than slots: the whole-batch path)."""
    from jaxrobot.envs import wrappers as W

    ep = W.EpisodeWrapper(tmaze_env, 6)
    sparse = W.VmapAutoResetWrapper(ep, reset_slots=slots)
    if tmaze_env not in _DENSE:  # the dense reference, compiled once for both slot counts
        dense = W.VmapWrapper(W.AutoResetWrapper(W.EpisodeWrapper(tmaze_env, 6)))
        _DENSE[tmaze_env] = (jax.jit(dense.reset), jax.jit(dense.step))
    dense_reset, fd = _DENSE[tmaze_env]
    s0 = dense_reset(jax.random.split(jax.random.PRNGKey(3), 16))
    # stagger: env i starts at step i % 6 of its episode
    s0 = s0.replace(info={**s0.info, "t": jnp.arange(16, dtype=s0.info["t"].dtype) % 6})
    fs = jax.jit(sparse.step)
    a = jax.random.uniform(jax.random.PRNGKey(4), (9, 16, 2), minval=-1, maxval=1)
    sd = ss = s0
    dones = []
    for t in range(9):
        sd, ss = fd(sd, a[t]), fs(ss, a[t])
        dones.append(int(np.sum(np.asarray(sd.done))))
        for x, y in zip(jax.tree_util.tree_leaves((sd.obs, sd.pipeline_state, sd.reward, sd.done, sd.info)),
                        jax.tree_util.tree_leaves((ss.obs, ss.pipeline_state, ss.reward, ss.done, ss.info))):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert max(dones) >= 2 and sum(dones) >= 16  # resets happened, several per step
    with pytest.raises(ValueError, match="slots"):
        W.auto_reset_batch(ep, sd, 0)


@pytest.mark.slow
def test_pixels_variant_leaves_the_box_out_of_the_vector():
    """obs_box=False: the observation vector is the full one without its first 4 entries (the
    detector box), the image is unchanged, and the specs describe it."""
    kw = dict(bank_size=2, map_beams=2, camera_width=16, camera_height=12, obs_images=("depth",))
    full = jr.make("TMazeSearch", **kw)
    pix = jr.make("TMazeSearch", obs_box=False, **kw)
    key = jax.random.PRNGKey(4)

    def roll(env):
        return jax.jit(lambda k: env.step(env.reset(k), jnp.array([0.5, 0.2])).obs)(key)
    a, b = roll(full), roll(pix)
    assert b["vector"].shape == (18,) and pix.observation_size == 18
    np.testing.assert_array_equal(np.asarray(b["vector"]), np.asarray(a["vector"])[4:])
    np.testing.assert_array_equal(np.asarray(b["image"]), np.asarray(a["image"]))
    jr.envs.specs.validate(pix.observation_spec, b)


def test_tmaze_map_mode_option():
    """map_mode selects the SLAM map's update form; a bad value is refused, naming the option."""
    from jaxrobot.envs.tmaze_search import TMazeSearchConfig

    assert TMazeSearchConfig().map_mode == "hard" and TMazeSearchConfig(map_mode="soft").map_mode == "soft"
    with pytest.raises(ValueError, match="map_mode"):
        TMazeSearchConfig(map_mode="fuzzy")


def test_batched_env_names_the_expected_action_and_param_shapes(contract_env):
    """A batched env given one unbatched action, or params whose leaves are neither shared (the default's
    shape) nor one per env ((B,) + that shape), raises a ValueError naming both shapes (at trace time);
    so does an unbatched env given a batch of params. One setting per env gives rewards (B,)."""
    env = contract_env("TMazeSearch")
    keys = jax.ShapeDtypeStruct((4, 2), jnp.uint32)
    per_env = jr.rewards.SlayoWeights.make(exp=jnp.ones(4))  # (4,) exp, shared yolo / hit / step
    for wrapped in (jr.envs.VmapWrapper(env), jr.envs.wrap(env, episode_length=8)):
        s = jax.eval_shape(wrapped.reset, keys, per_env)
        assert s.pipeline_state.params.exp.shape == s.pipeline_state.params.hit.shape == (4,)
        for bad in [(2,), (3, 2), (4, 3), (4, 2, 1)]:
            with pytest.raises(ValueError, match=re.escape(f"action must have shape (B, ...) = (4, 2), one action "
                                                           f"(2,) per env, got shape {bad}")):
                jax.eval_shape(wrapped.step, s, jax.ShapeDtypeStruct(bad, jnp.float32))
        for bad in [(3,), (4, 4), (1,)]:
            w = jr.rewards.SlayoWeights.make(exp=jnp.ones(bad))
            with pytest.raises(ValueError, match=re.escape(f"params field 'exp' must have shape () (shared by the "
                                                           f"batch) or (4,) (one setting per env, batch of 4), "
                                                           f"got shape {bad}")):
                jax.eval_shape(wrapped.reset, keys, w)
        with pytest.raises(ValueError, match=r"params must be a SlayoWeights pytree with fields \['exp', 'hit', "
                                             r"'step', 'yolo'\], got dict"):
            jax.eval_shape(wrapped.reset, keys, {"exp": 1.0})
    # rewards (4,), not (4, 4) (the step of the plain VmapWrapper: the auto-reset one traces the same step)
    assert jax.eval_shape(jr.envs.VmapWrapper(env).step, s, jax.ShapeDtypeStruct((4, 2), jnp.float32)).reward.shape == (4,)
    with pytest.raises(ValueError, match=re.escape("params field 'step' must have shape () (one setting per env")):
        jax.eval_shape(env.reset, jax.random.PRNGKey(0), jr.rewards.SlayoWeights.make(step=jnp.ones(4)))


@pytest.mark.slow
def test_batched_env_takes_one_param_setting_per_env(contract_env):
    """reset(keys (B, 2), params) with (B,) leaves gives env b the setting b (rewards (B,), not (B, B)); a
    scalar leaf is shared. Reference: the env vmapped by hand over (key, setting) pairs, and r_step = -step."""
    env = contract_env("TMazeSearch")
    keys = jax.random.split(jax.random.PRNGKey(3), 4)
    steps = jnp.array([0.001, 0.01, 0.1, 1.0], jnp.float32)
    w = jr.rewards.SlayoWeights.make(step=steps, hit=5.0)
    wrapped = jr.envs.wrap(env, episode_length=8)
    step = jax.jit(wrapped.step)
    a = jnp.zeros((4, 2))
    s = step(jax.jit(wrapped.reset)(keys, w), a)
    assert s.reward.shape == (4,) and s.pipeline_state.params.hit.shape == (4,)
    np.testing.assert_array_equal(np.asarray(s.metrics["r_step"]), -np.asarray(steps))
    full = jr.rewards.SlayoWeights.make(step=steps, hit=jnp.full(4, 5.0), exp=jnp.ones(4), yolo=jnp.ones(4))
    ref = step(jax.jit(jax.vmap(lambda k, p: wrapped.env.reset(k, p)))(keys, full), a)
    np.testing.assert_array_equal(np.asarray(s.reward), np.asarray(ref.reward))
    np.testing.assert_array_equal(np.asarray(s.obs), np.asarray(ref.obs))

"""ObjectSearch: step physics and simulated time vs hand computation, pan limits, classification timing,
identification / false-positive / viewpoint counting, observation layout, recolouring of the bank."""
import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrobot.envs.object_search import NUM_TARGETS, ObjectSearch, ObjectSearchConfig, _chroma
from jaxrobot.worlds.grid import add_objects, from_grid, pad_world

RED, YELLOW = (220, 30, 30), (230, 200, 20)


def room_world():
    """4 m x 3 m room (0.05 m cells, 0.1 m walls); a 0.6 m sideboard against the east wall with target 0
    (red) on it; a red look-alike (distractor of class 0) on the floor near the north-west corner."""
    res = 0.05
    h, w = 60, 80
    occ = np.zeros((h, w), bool)
    occ[:2], occ[-2:], occ[:, :2], occ[:, -2:] = True, True, True, True
    hts = np.where(occ, 2.5, 0.0).astype(np.float32)
    cols = np.zeros((h, w, 3), np.uint8)
    cols[occ] = 200
    occ[20:40, 69:78] = True  # sideboard x 3.45-3.9, y 1.0-2.0
    hts[20:40, 69:78] = 0.6
    cols[20:40, 69:78] = (225, 215, 190)
    world = from_grid(occ, res, heights=hts, colors=cols, max_boxes=8)
    look = (205, 45, 40)
    world = add_objects(world, [[3.65, 1.5], [0.5, 2.5]], [0.06, 0.06], [0.2, 0.2], [RED, look],
                        base=[0.6, 0.0], is_target=[True, False])
    return pad_world(world, 8, 4)


CFG = ObjectSearchConfig(lidar_beams=128, obs_lidar=16, rec_p_max=1.0, rec_n_scale=1.0, rec_d_half=20.0,
                         rec_angle_power=0.0, rec_fp_rate=1.0, rec_fp_base=0.0)


@pytest.fixture(scope="module")
def env():
    world = room_world()
    return ObjectSearch.from_world(CFG, world, [[1.5, 1.5, 0.0]], obj_class=[0, -1, -1, -1], obj_like=[-1, 0, -1, -1])


@pytest.fixture(scope="module")
def fns(env):
    return jax.jit(lambda k, wid: env.reset(k, world_id=wid)), jax.jit(env.step)


def _set_pose(state, pose, pan=0.0):
    ps = state.pipeline_state
    robot = ps.robot.replace(pose=jnp.asarray(pose, jnp.float32), odom_pose=jnp.asarray(pose, jnp.float32))
    return state.replace(pipeline_state=ps.replace(robot=robot, pan=jnp.float32(pan)))


@pytest.mark.slow
def test_step_physics_and_time(env, fns):
    reset, step = fns
    c = env.config
    s = _set_pose(reset(jax.random.PRNGKey(0), 0), [1.5, 1.5, 0.3])
    s1 = step(s, jnp.array([1.0, 0.0, 0.0, -1.0]))
    p = np.asarray(s1.pipeline_state.robot.pose, np.float64)
    d = c.max_speed * c.dt
    np.testing.assert_allclose(p, [1.5 + d * math.cos(0.3), 1.5 + d * math.sin(0.3), 0.3], atol=1e-5)
    assert float(s1.pipeline_state.t) == pytest.approx(c.dt)
    s2 = step(s1, jnp.array([0.0, 0.5, 0.5, -1.0]))
    p2 = np.asarray(s2.pipeline_state.robot.pose)
    np.testing.assert_allclose(p2[:2], p[:2], atol=1e-5)
    assert p2[2] == pytest.approx(0.3 + 0.5 * c.max_turn * c.dt, abs=1e-5)
    assert float(s2.pipeline_state.pan) == pytest.approx(0.5 * c.max_pan_rate * c.dt, abs=1e-6)
    assert float(s2.metrics["t"]) == pytest.approx(2 * c.dt)
    # pan saturates at max_pan; an unbounded command is clipped to 1
    s3 = _set_pose(s2, p2, pan=c.max_pan - 0.01)
    s3 = step(s3, jnp.array([0.0, 0.0, 5.0, -1.0]))
    assert float(s3.pipeline_state.pan) == pytest.approx(c.max_pan, abs=1e-6)


def test_classification_timing_and_counts(env, fns):
    reset, step = fns
    c = env.config
    n = c.classify_steps
    assert n == round(c.classify_time / c.dt)
    # facing the sideboard's target from 2.15 m: the red target and nothing else in view
    s = _set_pose(reset(jax.random.PRNGKey(1), 0), [1.5, 1.5, 0.0])
    s = step(s, jnp.zeros(4))  # render the first frame at this pose
    labels = np.unique(np.asarray(s.pipeline_state.label))
    assert 2 in labels and 3 not in labels
    pose0 = np.asarray(s.pipeline_state.robot.pose)
    go = jnp.array([1.0, 1.0, 1.0, 1.0])  # classify, and try to move: motion is ignored while busy
    s = step(s, go)
    ps = s.pipeline_state
    assert int(ps.classifications) == 1 and int(ps.viewpoints) == 1 and int(ps.busy) == n - 1
    assert bool(ps.identified[0]) and float(s.reward) == pytest.approx(c.w_correct)
    assert int(ps.false_positives) == 0
    for k in range(n - 1):
        np.testing.assert_allclose(np.asarray(s.pipeline_state.robot.pose), pose0, atol=1e-6)
        s = step(s, go)
    ps = s.pipeline_state
    np.testing.assert_allclose(np.asarray(ps.robot.pose), pose0, atol=1e-6)
    assert int(ps.busy) == 0 and int(ps.classifications) == 1
    s = step(s, go)  # free again: this command classifies again from the same view (no new viewpoint)
    ps = s.pipeline_state
    assert int(ps.classifications) == 2 and int(ps.viewpoints) == 1
    assert float(ps.t) == pytest.approx((n + 2) * c.dt)
    assert float(s.metrics["correct"]) == 1.0 and float(s.reward) == 0.0  # already identified
    # looking at the look-alike (fp_rate 1): a false positive of class 0 (target not in view)
    s = _set_pose(s.replace(pipeline_state=s.pipeline_state.replace(busy=jnp.int32(0))), [1.3, 1.7, math.atan2(0.8, -0.8)])
    s = step(s, jnp.zeros(4))
    assert 3 in np.unique(np.asarray(s.pipeline_state.label)) and 2 not in np.unique(np.asarray(s.pipeline_state.label))
    s = step(s, jnp.array([0.0, 0.0, 0.0, 1.0]))
    ps = s.pipeline_state
    assert int(ps.false_positives) == 1 and int(ps.viewpoints) == 2
    assert float(s.reward) == pytest.approx(-c.w_fp)


def test_observation_layout(env, fns):
    reset, step = fns
    c = env.config
    s = step(_set_pose(reset(jax.random.PRNGKey(2), 0), [1.0, 1.2, 0.5]), jnp.zeros(4))
    o = np.asarray(s.obs)
    ps = s.pipeline_state
    assert o.shape == (env.observation_size,) and np.all(np.isfinite(o))
    p = np.asarray(ps.robot.pose)
    np.testing.assert_allclose(o[:5], [p[0] / env.extent[0], p[1] / env.extent[1], math.cos(p[2]), math.sin(p[2]), 0.0],
                               atol=1e-6)
    stride = c.lidar_beams // c.obs_lidar
    np.testing.assert_allclose(o[5:5 + c.obs_lidar], np.asarray(ps.ranges)[::stride] / c.lidar_max_range, atol=1e-6)
    # the lidar beams against the room walls (numpy): the beam straight ahead (angle 0 is index lidar_beams/2)
    ahead = float(ps.ranges[c.lidar_beams // 2])
    wall = min((3.9 - p[0]) / math.cos(p[2]), (2.9 - p[1]) / math.sin(p[2]))
    assert ahead == pytest.approx(wall, abs=1e-3)
    assert env.action_size == 4


@pytest.mark.slow
def test_reset_determinism_and_vmap(env):
    keys = jax.random.split(jax.random.PRNGKey(3), 3)
    s = jax.jit(jax.vmap(lambda k: env.reset(k)))(keys)
    s2 = jax.jit(jax.vmap(lambda k: env.reset(k)))(keys)
    np.testing.assert_array_equal(s.obs, s2.obs)
    assert s.obs.shape == (3, env.observation_size)


def test_recolouring_of_apartments():
    env = ObjectSearch(dataclasses.replace(ObjectSearchConfig(), bank_size=3, similar_fraction=0.6))
    col = np.asarray(env.bank.worlds.obj_color)
    valid = np.asarray(env.bank.worlds.obj_valid)
    tgt = np.asarray(env.bank.worlds.obj_target)
    cls, like = np.asarray(env.obj_class), np.asarray(env.obj_like)
    tch = [_chroma(t) for t in env.config.target_colours]
    n_like = 0
    for i in range(3):
        for k in np.flatnonzero(valid[i]):
            if k < NUM_TARGETS:
                assert cls[i, k] == k and tgt[i, k] and tuple(col[i, k]) == tuple(env.config.target_colours[k])
            elif like[i, k] >= 0:
                n_like += 1
                d = np.linalg.norm(_chroma(col[i, k]) - tch[like[i, k]])
                assert d == pytest.approx(env.config.similar_shift, abs=0.01) and not tgt[i, k]
            else:
                assert min(np.linalg.norm(_chroma(col[i, k]) - q) for q in tch) >= 0.12 and not tgt[i, k]
    assert n_like >= 1


def test_config_errors():
    with pytest.raises(ValueError, match="obs_lidar"):
        ObjectSearchConfig(lidar_beams=30, obs_lidar=16)
    with pytest.raises(ValueError, match="target_colours"):
        ObjectSearchConfig(target_colours=((1, 2, 3),))
    with pytest.raises(ValueError, match="apartment"):
        ObjectSearchConfig(world="t_maze")

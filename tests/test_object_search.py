"""ObjectSearch: step physics and simulated time vs hand computation, pan limits, classification timing,
identification / false-positive / viewpoint counting, observation layout, recolouring of the bank."""
import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrobot.envs.object_search import NUM_TARGETS, ObjectSearch, ObjectSearchConfig, _chroma
from jaxrobot.sensors.camera import Camera, render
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


@pytest.mark.slow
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


@pytest.mark.slow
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


# ------------------------------------------------------------------ fusion, one target at a time, fovea
def _classify_twice(env, pose):
    reset, step = jax.jit(lambda k, wid: env.reset(k, world_id=wid)), jax.jit(env.step)
    a = env.config.action_size
    s = step(_set_pose(reset(jax.random.PRNGKey(1), 0), pose), jnp.zeros(a))
    out = []
    for _ in range(2):
        s = step(s.replace(pipeline_state=s.pipeline_state.replace(busy=jnp.int32(0))),
                 jnp.zeros(a).at[3].set(1.0))
        out.append(s)
    return out


@pytest.mark.slow
def test_fusion_needs_two_agreeing_reports_and_sequential_targets():
    """Fusion (p_d 0.5, p_f 0.1, confidence 0.95): one report adds log 5 = 1.609 < logit 0.95 = 2.944,
    two add 3.219 >= 2.944: the target is declared at the second classification (hand-computed). In
    "sequential" mode, identifying target 0 moves on to target 1 and clears the colour and
    object-on-plane layers; only the current class's detections are kept."""
    cfg = dataclasses.replace(CFG, fusion=True, search_mode="sequential")
    env = ObjectSearch.from_world(cfg, room_world(), [[1.5, 1.5, 0.0]], obj_class=[0, -1, -1, -1],
                                  obj_like=[-1, 0, -1, -1])
    s1, s2 = _classify_twice(env, [1.5, 1.5, 0.0])
    p1, p2 = s1.pipeline_state, s2.pipeline_state
    assert not bool(p1.identified[0]) and float(s1.reward) == 0.0
    assert float(p1.evidence[0, 0]) == pytest.approx(math.log(5.0), abs=1e-5)
    assert bool(p2.identified[0]) and float(s2.reward) == pytest.approx(cfg.w_correct)
    assert float(p2.evidence[0, 0]) == pytest.approx(2 * math.log(5.0), abs=1e-5)
    assert int(p1.current) == 0 and int(p2.current) == 1
    assert not np.any(np.asarray(p1.box_valid[1:]))  # classes 1, 2 are not searched yet
    assert np.asarray(p1.seam.colour).min() < 0.5  # target 0's cone
    # the new target's layers start afresh (then this step's frame votes: no class-1 detection, no cone)
    assert np.asarray(p2.seam.colour).min() >= 0.5 and np.asarray(p2.seam.on_plane).min() >= 0.5
    assert int(p2.false_positives) == 0
    # the look-alike in view (fp_rate 1, shared mode): reported twice -> one fused false positive
    env2 = ObjectSearch.from_world(dataclasses.replace(CFG, fusion=True), room_world(), [[1.5, 1.5, 0.0]],
                                   obj_class=[0, -1, -1, -1], obj_like=[-1, 0, -1, -1])
    f1, f2 = _classify_twice(env2, [1.3, 1.7, math.atan2(0.8, -0.8)])
    assert int(f1.pipeline_state.false_positives) == 0 and int(f2.pipeline_state.false_positives) == 1
    assert bool(f2.pipeline_state.declared[0, 1]) and float(f2.reward) == pytest.approx(-CFG.w_fp)


@pytest.mark.slow
def test_foveal_camera_classifies_the_aimed_zoomed_frame():
    """With a foveal camera the action is (7,) and a classification uses the foveal frame rendered at
    the commanded yaw, pitch and zoom: equal to an independent `render` with a Camera of those values;
    zooming in on the target gives it more pixels than the peripheral frame."""
    cfg = dataclasses.replace(CFG, fovea_hfovs=(0.6, 0.3, 0.15), fovea_width=32, fovea_height=24)
    env = ObjectSearch.from_world(cfg, room_world(), [[1.5, 1.5, 0.0]], obj_class=[0, -1, -1, -1])
    assert env.action_size == 7 and env.action_spec.shape == (7,)
    reset, step = jax.jit(lambda k, wid: env.reset(k, world_id=wid)), jax.jit(env.step)
    pose = [1.5, 1.5, 0.0]
    s = step(_set_pose(reset(jax.random.PRNGKey(1), 0), pose), jnp.zeros(7))
    # aim at the target (3.65, 1.5, top at 0.8 m) from (1.5, 1.5) at camera height 1.0: yaw 0, pitch atan(-0.3 / 2.15)
    pitch = math.atan2(0.7 - 1.0, 2.15)
    a = jnp.array([0.0, 0.0, 0.0, 1.0, 0.0, pitch / cfg.fovea_max_tilt, 1.0])  # zoom 1.0 -> 0.15 rad
    s2 = step(s, a)
    want = render(env.bank.world(0), jnp.asarray(pose, jnp.float32),
                  Camera(width=32, height=24, hfov=0.15, z=cfg.camera_z, pitch=pitch, max_depth=cfg.camera_max_depth))
    got = np.asarray(s2.pipeline_state.view_label)
    assert got.shape == (24, 32)
    assert (got != np.asarray(want.label)).mean() <= 0.01
    n_fovea, n_peri = (got == 2).sum(), (np.asarray(s.pipeline_state.label) == 2).sum()
    assert n_fovea > 10 * max(n_peri, 1) and bool(s2.pipeline_state.identified[0])
    with pytest.raises(ValueError, match="fovea_hfovs"):
        ObjectSearchConfig(fovea_hfovs=(4.0,))


def test_generated_bank_has_characteristic_views():
    env = ObjectSearch(dataclasses.replace(ObjectSearchConfig(), bank_size=2, rec_views=2))
    v = np.asarray(env.obj_views)
    assert v.shape[2] == 2 and np.asarray(env.obj_views_valid).all()
    np.testing.assert_allclose(np.mod(v[..., 1] - v[..., 0], 2 * math.pi), math.pi, atol=1e-5)  # two opposite sides
    assert ObjectSearch.from_world(CFG, room_world(), [[1.5, 1.5, 0.0]], obj_class=[0, -1, -1, -1]).obj_views.shape[2] == 0
    with pytest.raises(ValueError, match="search_mode"):
        ObjectSearchConfig(search_mode="both")


def test_map_mode_option():
    """map_mode selects the occupancy map's update form; a bad value is refused, naming the option."""
    assert ObjectSearchConfig().map_mode == "hard" and ObjectSearchConfig(map_mode="soft").map_mode == "soft"
    with pytest.raises(ValueError, match="map_mode"):
        ObjectSearchConfig(map_mode="fuzzy")

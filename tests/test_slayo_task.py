"""The SLAYO-RL task: reward terms against the paper's equations (independent numpy), the
observation layout, the incremental exploration map, dynamic reward weights, the SLAM pose, the
detector path and its noise model, and image observations."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from _hyp import examples

import jaxrobot as jr
from jaxrobot import rewards as rw



def _f_ref(box):
    """Eq. 3-4 in float64 numpy."""
    box = np.asarray(box, np.float64)
    if not np.any(box):
        return 0.0
    cx, cy = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
    d = math.hypot(cx - 0.5, cy - 1.0)
    return 1e-3 / (1 + 10 ** (4 * d - 2))


@settings(max_examples=examples(40), deadline=None)
@given(st.lists(st.floats(0, 1), min_size=4, max_size=4))
def test_r_yolo_matches_eq_3_4(v):
    box = np.array([min(v[0], v[2]), min(v[1], v[3]), max(v[0], v[2]), max(v[1], v[3])], np.float32)
    assert abs(float(rw.r_yolo(box)) - _f_ref(box)) < 1e-9
    assert float(rw.r_yolo(np.zeros(4))) == 0.0


def test_r_yolo_peaks_at_the_bottom_centre():
    near = rw.r_yolo(np.array([0.4, 0.8, 0.6, 1.0]))  # centre (0.5, 0.9): d = 0.1
    far = rw.r_yolo(np.array([0.0, 0.0, 0.2, 0.2]))
    assert abs(float(near) - 1e-3 / (1 + 10 ** (0.4 - 2))) < 1e-9  # d = 0.1
    assert float(far) < float(near) / 50


def test_map_exp_eq_1():
    c = np.random.default_rng(0).integers(0, 256, (7, 9)).astype(np.uint8)
    assert abs(float(rw.map_exp(c)) - c.astype(np.float64).sum() / 255 / c.size) < 1e-6


def _rollout(env, n, key=0, params=None, policy=None):
    s = env.reset(jax.random.PRNGKey(key), params) if params is not None else env.reset(jax.random.PRNGKey(key))
    out = [s]
    step = jax.jit(env.step)
    for t in range(n):
        a = jnp.array([1.0, 0.3 * math.sin(t / 7)]) if policy is None else policy(s, t)
        s = step(s, a)
        out.append(s)
    return out


@pytest.mark.slow
def test_observation_layout_and_incremental_exploration(tmaze_env):
    traj = _rollout(tmaze_env, 30)
    for s in traj:
        o = np.asarray(s.obs)
        ps = s.pipeline_state
        assert o.shape == (22,)
        np.testing.assert_array_equal(o[:4], np.asarray(ps.box))
        np.testing.assert_allclose(o[4:7], np.asarray(ps.robot.odom_pose), atol=1e-6)  # CPU default
        np.testing.assert_allclose(o[7:20], np.asarray(ps.ranges) / tmaze_env.config.lidar_max_range, atol=1e-6)
        assert np.all((o[7:20] >= 0) & (o[7:20] <= 1 + 1e-6))
    # R_exp (Eq. 2) summed over the episode equals Map_exp (Eq. 1) of the final map minus the first
    r = sum(float(s.metrics["r_exp"]) for s in traj[1:])
    m0 = float(rw.map_exp(traj[0].pipeline_state.explore.counts))
    m1 = float(rw.map_exp(traj[-1].pipeline_state.explore.counts))
    assert r > 0 and abs(r - (m1 - m0)) < 1e-5
    # each step's term is exactly the map difference (w_exp = 1)
    for a, b in zip(traj[:-1], traj[1:]):
        d = float(rw.map_exp(b.pipeline_state.explore.counts)) - float(rw.map_exp(a.pipeline_state.explore.counts))
        assert abs(float(b.metrics["r_exp"]) - d) < 1e-6
    # reward = sum of the logged terms
    for s in traj[1:]:
        terms = sum(float(s.metrics[k]) for k in ("r_exp", "r_yolo", "r_hit", "r_step"))
        assert abs(float(s.reward) - terms) < 1e-6
        assert abs(float(s.metrics["r_yolo"]) - _f_ref(np.asarray(s.pipeline_state.box))) < 1e-9


@pytest.mark.slow
def test_dynamic_weights_are_vmappable_and_kept_by_auto_reset(tmaze_env):
    w = jax.tree_util.tree_map(lambda *x: jnp.stack(x), rw.SlayoWeights.make(exp=0.0, yolo=0.0),
                               rw.SlayoWeights.make(exp=5.0, yolo=1.0))
    keys = jax.random.split(jax.random.PRNGKey(1), 2)
    s = jax.vmap(tmaze_env.reset)(keys, w)
    s = jax.vmap(tmaze_env.step)(s, jnp.ones((2, 2)) * jnp.array([1.0, 0.0]))
    assert float(s.metrics["r_exp"][0]) == 0.0 and float(s.metrics["r_exp"][1]) > 0.0
    env = jr.envs.wrap(tmaze_env, episode_length=2)
    s = env.reset(keys, rw.SlayoWeights.make(exp=7.0))
    for _ in range(3):
        s = env.step(s, jnp.zeros((2, 2)))
    np.testing.assert_allclose(np.asarray(s.pipeline_state.params.exp), 7.0)


@pytest.mark.slow
def test_slam_pose_beats_odometry_over_a_drive():
    env = jr.make("TMazeSearch", pose_source="slam", odom_noise_v=0.1, odom_noise_w=0.1, odom_noise_drift=0.1)
    traj = _rollout(env, 150, key=3)
    slam = np.array([float(s.metrics["pose_error"]) for s in traj])
    odo = np.array([np.linalg.norm(np.asarray(s.pipeline_state.robot.odom_pose[:2] - s.pipeline_state.robot.pose[:2]))
                    for s in traj])
    assert slam.max() < 0.3, slam.max()
    assert slam[-30:].mean() < odo[-30:].mean(), (slam[-30:].mean(), odo[-30:].mean())
    np.testing.assert_allclose(np.asarray(traj[-1].obs[4:7]), np.asarray(traj[-1].pipeline_state.slam.pose), atol=1e-6)
    true = jr.make("TMazeSearch", pose_source="true")
    s = _rollout(true, 5)[-1]
    np.testing.assert_allclose(np.asarray(s.obs[4:7]), np.asarray(s.pipeline_state.robot.pose), atol=1e-6)


def _facing_target_state(env, dist=1.0):
    s = env.reset(jax.random.PRNGKey(0))
    world = env.world(s.pipeline_state)
    k = int(np.argmax(np.asarray(world.obj_target)))
    tx, ty = np.asarray(world.obj_xy[k])
    xc = float(np.asarray(s.pipeline_state.robot.pose)[0])  # the stem's centre line
    sgn = np.sign(tx - xc)
    pose = np.array([tx - sgn * dist, ty, 0.0 if sgn > 0 else np.pi], np.float32)
    robot = jr.robot.init_robot(pose)
    return s.replace(pipeline_state=s.pipeline_state.replace(robot=robot)), k


@pytest.mark.slow
def test_detector_sees_the_target_and_render_path_agrees(tmaze_env):
    s, k = _facing_target_state(tmaze_env, 1.0)
    s1 = tmaze_env.step(s, jnp.zeros(2))
    box = np.asarray(s1.obs[:4])
    assert np.all(box[2:] > box[:2]) and 0.3 < (box[0] + box[2]) / 2 < 0.7
    assert float(s1.metrics["r_yolo"]) > 0
    env_r = jr.make("TMazeSearch", detector="render")
    s1r = env_r.step(s, jnp.zeros(2))
    world = tmaze_env.world(s1.pipeline_state)
    exact = jr.perception.detect(world, s1.pipeline_state.robot.pose, tmaze_env.camera, 2 + k)
    np.testing.assert_allclose(np.asarray(s1r.obs[:4]), np.asarray(exact), atol=1e-6)
    assert float(jr.perception.box_iou(s1r.obs[:4], s1.obs[:4])) > 0.7
    # looking away: nothing
    s_away = s.replace(pipeline_state=s.pipeline_state.replace(
        robot=jr.robot.init_robot(np.asarray(s.pipeline_state.robot.pose) + np.array([0, 0, np.pi], np.float32))))
    assert not np.any(np.asarray(tmaze_env.step(s_away, jnp.zeros(2)).obs[:4]))


@pytest.mark.slow
def test_detector_noise_model_miss_rate_and_jitter(tmaze_env):
    s, _ = _facing_target_state(tmaze_env, 1.0)
    env = jr.make("TMazeSearch", det_miss_rate=0.3, det_jitter=0.05)
    keys = jax.random.split(jax.random.PRNGKey(5), 400)
    states = jax.vmap(lambda k: s.replace(pipeline_state=s.pipeline_state.replace(key=k)))(keys)
    out = jax.vmap(env.step, in_axes=(0, None))(states, jnp.zeros(2))
    boxes = np.asarray(out.obs[:, :4])
    miss = np.mean(~np.any(boxes != 0, -1))
    assert abs(miss - 0.3) < 0.08
    clean = np.asarray(tmaze_env.step(s, jnp.zeros(2)).obs[:4])
    seen = boxes[np.any(boxes != 0, -1)]
    assert seen.std(0).max() > 1e-3 and np.abs(seen.mean(0) - clean).max() < 0.03
    with pytest.raises(ValueError, match="det_miss_rate"):
        jr.make("TMazeSearch", det_miss_rate=1.5)


@pytest.mark.slow
def test_image_observations_are_cnn_ready():
    env = jr.make("TMazeSearch", obs_images=("depth", "label"))
    s, k = _facing_target_state(env, 1.0)
    s1 = env.step(s, jnp.zeros(2))
    img = np.asarray(s1.obs["image"])
    assert img.shape == (48, 64, 2) and env.image_shape == (48, 64, 2)
    assert 0 <= img.min() and img.max() <= 1
    frame = jr.sensors.render(env.world(s1.pipeline_state), s1.pipeline_state.robot.pose, env.camera)
    np.testing.assert_allclose(img[..., 0], np.asarray(frame.depth) / env.config.camera_max_depth, atol=1e-6)
    np.testing.assert_array_equal(img[..., 1] > 0, np.asarray(frame.label) == 2 + k)
    assert s1.obs["vector"].shape == (22,)
    env_s = jr.make("TMazeSearch", obs_images=("rgb", "saliency"))
    s2 = env_s.step(s, jnp.zeros(2))
    img2 = np.asarray(s2.obs["image"])
    assert img2.shape == (48, 64, 4)
    np.testing.assert_allclose(img2[..., :3], np.asarray(frame.rgb) / 255.0, atol=1e-6)
    np.testing.assert_allclose(img2[..., 3], np.asarray(jr.perception.saliency(frame.rgb, width=64)), atol=1e-5)
    with pytest.raises(ValueError, match="obs_images"):
        jr.make("TMazeSearch", obs_images=("thermal",))


@pytest.mark.slow
def test_linear_action_modes_map_commands_to_speeds():
    """forward: speed (a+1)/2 * max_speed (a = -1 stops, 0 is half speed); signed: a * max_speed;
    a non-finite component commands no motion."""
    fwd = jr.make("TMazeSearch")
    sgn = jr.make("TMazeSearch", linear_action="signed")
    assert fwd.config.linear_action == "forward"
    for a, want_f, want_s in (([-1.0, 0.3], [0.0, 0.3], [-1.0, 0.3]), ([0.0, -1.0], [0.5, -1.0], [0.0, -1.0]),
                              ([1.0, 0.0], [1.0, 0.0], [1.0, 0.0]), ([np.nan, np.inf], [0.0, 0.0], [0.0, 0.0]),
                              ([7.0, -3.0], [1.0, -1.0], [1.0, -1.0])):
        np.testing.assert_allclose(np.asarray(fwd.drive_command(jnp.asarray(a))), want_f, atol=1e-7)
        np.testing.assert_allclose(np.asarray(sgn.drive_command(jnp.asarray(a))), want_s, atol=1e-7)
    s = fwd.reset(jax.random.PRNGKey(0))
    p0 = np.asarray(s.pipeline_state.robot.pose)
    stay = np.asarray(fwd.step(s, jnp.array([-1.0, 0.0])).pipeline_state.robot.pose)
    half = np.asarray(fwd.step(s, jnp.array([0.0, 0.0])).pipeline_state.robot.pose)
    back = np.asarray(sgn.step(s, jnp.array([-1.0, 0.0])).pipeline_state.robot.pose)
    step = fwd.config.max_speed * fwd.config.dt
    assert np.linalg.norm(stay[:2] - p0[:2]) < 1e-6
    assert np.linalg.norm(half[:2] - p0[:2]) == pytest.approx(0.5 * step, rel=1e-4)
    heading = np.array([np.cos(p0[2]), np.sin(p0[2])])
    assert float(np.dot(back[:2] - p0[:2], heading)) == pytest.approx(-step, rel=1e-4)
    with pytest.raises(ValueError, match="linear_action"):
        jr.make("TMazeSearch", linear_action="backward")

"""Differential-drive robot: collision safety (hypothesis, numpy reference), contact, kinematics,
odometry and jit behaviour."""
from __future__ import annotations

import math

import chex
import jax
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings, strategies as st
from _hyp import examples

import jaxrobot as jr
import reference as ref
from jaxrobot.robot import RobotParams, clearance, init_robot, step_robot

RES = 0.05
H = W = 40  # 2 m x 2 m
# Every test world is padded to RB boxes / RO objects and every rollout has T steps, so that the
# rollout compiles once (the compile time of step_robot grows with the number of world primitives).
RB, RO = 6, 2
T = 40
P0 = RobotParams()

PROP = settings(max_examples=examples(30), deadline=None, suppress_health_check=[HealthCheck.too_slow])


def make_world(occ, objects=None):
    w = jr.worlds.from_grid(occ, resolution=RES, max_boxes=RB)
    if objects is not None and len(objects["radius"]):
        w = jr.worlds.add_objects(w, objects["xy"], objects["radius"], objects["height"], objects["color"])
    return jr.worlds.pad_world(w, max_objects=RO)


def _rollout(world, state, actions, params, keys=None):
    def body(s, xs):
        a, k = xs
        s = step_robot(world, s, a, params, k)
        return s, (s.pose, s.odom_pose, s.collided, s.velocity)

    _, out = jax.lax.scan(body, state, (actions, keys))
    return out


rollout_j = jax.jit(_rollout)
clearance_j = jax.jit(clearance)


def step_j(world, state, action, params):
    """One step, through the (already compiled) T-step rollout: returns (pose, odom, collided, velocity)."""
    acts = np.zeros((T, 2), np.float32)
    acts[0] = action
    return tuple(np.asarray(o[0]) for o in rollout_j(world, state, acts, params))


def random_world(rng):
    """One or two one-cell walls with door gaps, maybe a one-cell pillar, and up to RO cylinders."""
    occ = np.zeros((H, W), bool)
    for n_wall in range(rng.integers(1, 3)):
        cand = occ.copy()
        k = rng.integers(4, 36)
        g = rng.integers(0, W - 10)
        line = np.ones(W, bool)
        line[g:g + rng.integers(6, 10)] = False
        if rng.random() < 0.5:
            cand[k, line] = True
        else:
            cand[line, k] = True
        if len(jr.worlds.merge_rectangles(cand)) <= RB:
            occ = cand
    if rng.random() < 0.7:
        cand = occ.copy()
        cand[rng.integers(0, H), rng.integers(0, W)] = True
        if len(jr.worlds.merge_rectangles(cand)) <= RB:
            occ = cand
    n = int(rng.integers(0, RO + 1))
    objs = dict(xy=rng.uniform(-0.1, 2.1, (n, 2)), radius=rng.uniform(0.03, 0.3, n), height=np.ones(n),
                color=rng.integers(0, 256, (n, 3)))
    return occ, objs


def free_start(rng, occ, objs, radius):
    for _ in range(2000):
        p = rng.uniform(0, W * RES, 2)
        if ref.disc_clearance(occ, RES, p, objs) >= radius + 1e-3:
            return np.array([p[0], p[1], rng.uniform(-np.pi, np.pi)], np.float32)
    return None


BAD = [math.nan, math.inf, -math.inf, 1e30, -1e30, 1e300, -5.0, 3.0, 1.0, 1.0, -1.0]
action_value = st.one_of(st.floats(-1.0, 1.0), st.sampled_from(BAD), st.floats(allow_nan=True, allow_infinity=True))
forward_value = st.one_of(st.just(1.0), action_value)  # biased to driving forward, into things


# ------------------------------------------------------------------------------------------------
# collision safety


@PROP
@given(seed=st.integers(0, 2**31 - 1), radius=st.floats(0.05, 0.25), speed=st.floats(0.1, 1.0), aim=st.booleans(),
       actions=st.lists(st.tuples(forward_value, action_value), min_size=T, max_size=T))
@pytest.mark.slow
def test_property_body_never_overlaps(seed, radius, speed, aim, actions):
    rng = np.random.default_rng(seed)
    occ, objs = random_world(rng)
    start = free_start(rng, occ, objs, radius)
    assume(start is not None)
    if aim:  # head for the nearest solid cell
        i, j = np.nonzero(occ)
        k = np.argmin(np.hypot((j + 0.5) * RES - start[0], (i + 0.5) * RES - start[1]))
        start[2] = math.atan2((i[k] + 0.5) * RES - start[1], (j[k] + 0.5) * RES - start[0])
    world = make_world(occ, objs)
    params = RobotParams(radius=radius, max_speed=speed)
    with np.errstate(over="ignore"):
        acts = np.array(actions, np.float64).astype(np.float32)  # huge values become +-inf
    poses, odom, collided, vel = map(np.asarray, rollout_j(world, init_robot(start), acts, params))
    assert np.all(np.isfinite(poses)) and np.all(np.isfinite(odom)) and np.all(np.isfinite(vel))
    assert np.all(poses[:, 2] >= -np.pi - 1e-6) and np.all(poses[:, 2] <= np.pi + 1e-6)
    prev = start
    for t, p in enumerate(poses):
        c = ref.disc_clearance(occ, RES, p[:2], objs)
        assert c >= radius - 1e-5, f"step {t}: body at {p.tolist()} overlaps (clearance {c:.6f} < r {radius:.6f})"
        assert radius - 1e-5 <= p[0] <= W * RES - radius + 1e-5 and radius - 1e-5 <= p[1] <= H * RES - radius + 1e-5
        # no move longer than the commanded speed allows
        assert np.hypot(*(p[:2] - prev[:2])) <= speed * P0.dt + 1e-5
        prev = p


@pytest.mark.parametrize("action", [[np.nan, np.nan], [np.inf, -np.inf], [1e30, 0.0], [-np.inf, np.nan]])
def test_non_finite_and_huge_actions(action):
    world = make_world(np.zeros((H, W), bool))
    s0 = init_robot(np.array([1.0, 1.0, 0.3], np.float32))
    pose = step_j(world, s0, np.array(action, np.float32), P0)[0]
    assert np.all(np.isfinite(pose))
    a = np.array(action, np.float64)
    expect = np.clip(np.where(np.isfinite(a), a, 0.0), -1, 1).astype(np.float32)
    np.testing.assert_allclose(pose, step_j(world, s0, expect, P0)[0], atol=1e-7)


# ------------------------------------------------------------------------------------------------
# contact


def _wall_world(kind):
    occ = np.zeros((H, W), bool)
    objs = None
    if kind == "east":
        occ[:, 30] = True  # x in [1.5, 1.55]
    elif kind == "west":
        occ[:, 9] = True  # x in [0.45, 0.5]
    elif kind == "north":
        occ[30, :] = True  # y in [1.5, 1.55]
    elif kind == "object":
        objs = dict(xy=np.array([[1.6, 1.0]]), radius=np.array([0.1]), height=np.ones(1), color=np.zeros((1, 3)))
    return occ, objs


# (wall, start pose, contact coordinate index, expected centre coordinate at contact)
CONTACT = [
    ("east", (0.5, 1.0, 0.0), 0, 1.5 - 0.15),
    ("west", (1.5, 1.2, np.pi), 0, 0.5 + 0.15),
    ("north", (1.0, 0.4, np.pi / 2), 1, 1.5 - 0.15),
    ("edge", (1.0, 1.0, -np.pi / 2), 1, 0.15),  # the grid's south edge
    ("object", (0.5, 1.0, 0.0), 0, 1.6 - 0.1 - 0.15),
]


@pytest.mark.parametrize("kind, start, axis, contact", CONTACT, ids=[c[0] for c in CONTACT])
def test_driving_straight_into_a_wall_stops_at_contact(kind, start, axis, contact):
    occ, objs = _wall_world(kind)
    world = make_world(occ, objs)
    start = np.array(start, np.float32)
    acts = np.tile(np.array([1.0, 0.0], np.float32), (T, 1))  # 40 steps: 2 m of commanded travel
    poses, odom, collided, vel = map(np.asarray, rollout_j(world, init_robot(start), acts, P0))
    final = poses[-1]
    assert abs(final[axis] - contact) <= 0.01, f"stopped at {final.tolist()}, contact at {contact}"
    assert ref.disc_clearance(occ, RES, final[:2], objs) >= 0.15 - 1e-5
    assert bool(collided[-1])
    assert not bool(collided[0])  # far from the wall at first
    other = 1 - axis
    assert abs(final[other] - start[other]) <= 1e-4  # a head-on hit does not slide
    assert abs(final[2] - start[2]) <= 1e-5 or abs(abs(final[2] - start[2]) - 2 * np.pi) <= 1e-5
    assert abs(vel[-1][0]) <= 0.05  # the last step hardly moved



def test_sliding_along_a_wall():
    occ = np.zeros((H, W), bool)
    occ[20, :] = True  # y in [1.0, 1.05]
    world = make_world(occ)
    start = np.array([0.5, 0.8, np.pi / 4], np.float32)
    poses, odom, collided, vel = map(np.asarray, rollout_j(world, init_robot(start), np.tile([1.0, 0.0], (T, 1)).astype(np.float32), P0))
    assert bool(collided[-1])
    assert abs(poses[-1][1] - (1.0 - 0.15)) <= 0.01  # against the wall
    assert poses[-1][0] > 0.5 + 0.3  # and slid along it (+x)
    for p in poses:
        assert ref.disc_clearance(occ, RES, p[:2]) >= 0.15 - 1e-5


# ------------------------------------------------------------------------------------------------
# kinematics


def exact_step(pose, v, w, dt):
    x, y, th = map(float, pose)
    if abs(w) < 1e-9:
        x1, y1 = x + v * dt * math.cos(th), y + v * dt * math.sin(th)
    else:
        x1 = x + v / w * (math.sin(th + w * dt) - math.sin(th))
        y1 = y - v / w * (math.cos(th + w * dt) - math.cos(th))
    th1 = (th + w * dt + math.pi) % (2 * math.pi) - math.pi
    return np.array([x1, y1, th1])


def _angle_diff(a, b):
    return abs((a - b + np.pi) % (2 * np.pi) - np.pi)


@pytest.mark.parametrize("params", [P0, RobotParams(max_speed=1.2, max_turn=3.0, dt=0.2)],
                         ids=["default", "fast"])
def test_free_motion_matches_exact_differential_drive(params):
    world = make_world(np.zeros((H, W), bool))
    rng = np.random.default_rng(0)
    acts = [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0), (1.0, 1.0), (1.0, -1.0), (-0.5, 0.7)]
    acts += [tuple(a) for a in rng.uniform(-1, 1, (20, 2))]
    for a0, a1 in acts:
        pose = np.array([1.0, 1.0, rng.uniform(-np.pi, np.pi)], np.float32)
        got, _, collided, vel = step_j(world, init_robot(pose), np.array([a0, a1], np.float32), params)
        v, w = a0 * params.max_speed, a1 * params.max_turn
        want = exact_step(pose, v, w, params.dt)
        got = got.astype(np.float64)
        # midpoint sub-steps: exact for straight lines and turns on the spot; on arcs the chord
        # error is ~ v dt (w dt)^2 / 24 (< 1e-4 m here)
        # midpoint sub-steps: exact for straight lines and turns on the spot; on an arc each sub-step's
        # chord is v h instead of (2 v / w) sin(w h / 2), an error of ~ v dt (w h)^2 / 24 in all
        # (1.2e-5 m at the default parameters)
        h = params.dt / params.substeps
        atol = 2e-6 + 1.5 * abs(v) * params.dt * (w * h) ** 2 / 24
        np.testing.assert_allclose(got[:2], want[:2], atol=atol, rtol=0, err_msg=f"action {(a0, a1)}")
        assert _angle_diff(got[2], want[2]) <= 1e-5
        assert not bool(collided)
        if a1 == 0.0:  # straight: travelled exactly v dt along the heading
            assert abs(np.hypot(*(got[:2] - pose[:2])) - abs(v) * params.dt) <= 1e-6
        vel = vel.astype(np.float64)
        # achieved forward speed = chord / dt: short of v by ~ (w h)^2 / 8 on arcs
        assert abs(vel[0] - v) <= 1e-4 + abs(v) * (w * h) ** 2 / 6 and abs(vel[1] - w) <= 1e-4


def test_action_clipping():
    world = make_world(np.zeros((H, W), bool))
    s0 = init_robot(np.array([1.0, 1.0, 0.5], np.float32))
    a = step_j(world, s0, np.array([5.0, -7.0], np.float32), P0)[0]
    b = step_j(world, s0, np.array([1.0, -1.0], np.float32), P0)[0]
    np.testing.assert_allclose(a, b, atol=1e-7)
    assert np.hypot(*(a[:2] - 1.0)) > 0.04


# ------------------------------------------------------------------------------------------------
# odometry


def test_odometry_equals_truth_without_noise_in_free_motion():
    world = make_world(np.zeros((H, W), bool))
    rng = np.random.default_rng(1)
    acts = rng.uniform(-1, 1, (T, 2)).astype(np.float32)
    acts[:, 0] *= 0.3  # stay well inside the 2 m x 2 m grid
    start = np.array([1.0, 1.0, 0.2], np.float32)
    poses, odom, collided, vel = map(np.asarray, rollout_j(world, init_robot(start), acts, P0))
    assert not collided.any()
    np.testing.assert_allclose(odom[:, :2], poses[:, :2], atol=1e-5)
    assert np.all(_angle_diff(odom[:, 2], poses[:, 2]) <= 1e-5)


def noise_world():
    """An empty world with the fewest primitives (1 padding box, no objects) for the keyed rollouts."""
    return jr.worlds.pad_world(jr.worlds.from_grid(np.zeros((H, W), bool), resolution=RES), max_objects=0)


def test_odometry_equals_truth_without_noise_when_sliding():
    """With zero noise the odometry must equal the true pose, also when a collision makes the body
    slide along a wall (the achieved motion is then not along the heading)."""
    occ = np.zeros((H, W), bool)
    occ[20, :] = True  # y in [1.0, 1.05]
    world = make_world(occ)
    start = np.array([0.5, 0.8, np.pi / 4], np.float32)
    acts = np.tile([1.0, 0.0], (T, 1)).astype(np.float32)
    poses, odom, collided, vel = map(np.asarray, rollout_j(world, init_robot(start), acts, P0))
    assert collided.any()
    np.testing.assert_allclose(odom[:, :2], poses[:, :2], atol=1e-4,
                               err_msg="odometry (zero noise) drifts from the true pose while sliding")


@pytest.mark.parametrize("make_keys", [lambda n: jax.random.split(jax.random.PRNGKey(3), n),
                                       lambda n: jax.random.split(jax.random.key(3), n)], ids=["PRNGKey", "typed-key"])
def test_odometry_differs_with_noise(make_keys):
    world = noise_world()
    params = RobotParams(odom_noise_v=0.1, odom_noise_w=0.1, odom_noise_drift=0.05)
    acts = np.tile([0.3, 0.3], (T, 1)).astype(np.float32)
    start = np.array([1.0, 0.6, 0.0], np.float32)
    poses, odom, collided, vel = map(np.asarray, rollout_j(world, init_robot(start), acts, params, make_keys(T)))
    assert not collided.any() and np.all(np.isfinite(odom))
    assert np.max(np.hypot(*(odom[:, :2] - poses[:, :2]).T)) > 1e-3
    # zero noise with keys: exact again, and the truth is unaffected by the odometry noise
    poses0, odom0, _, _ = map(np.asarray, rollout_j(world, init_robot(start), acts, P0, make_keys(T)))
    np.testing.assert_allclose(poses, poses0, atol=1e-6)
    np.testing.assert_allclose(odom0[:, :2], poses0[:, :2], atol=1e-5)
    assert np.all(_angle_diff(odom0[:, 2], poses0[:, 2]) <= 1e-5)


# ------------------------------------------------------------------------------------------------
# clearance


def test_clearance_matches_reference():
    rng = np.random.default_rng(5)
    occ, objs = random_world(rng)
    objs = dict(xy=np.array([[1.5, 1.2]]), radius=np.array([0.3]), height=np.ones(1), color=np.zeros((1, 3)))
    world = make_world(occ, objs)
    pts = np.concatenate([rng.uniform(-0.2, 2.2, (200, 2)), objs["xy"] + 0.01]).astype(np.float32)
    got = np.asarray(clearance_j(world, pts))
    want = np.array([ref.disc_clearance(occ, RES, p, objs) for p in pts.astype(np.float64)])
    np.testing.assert_allclose(got, want, atol=1e-5)


# ------------------------------------------------------------------------------------------------
# jit


def test_jit_step_compiles_once():
    """chex.assert_max_traces on a jitted step: repeated calls with new states, actions (NaN too) and
    parameter values never retrace; the module's jitted rollout is not retraced either."""
    world = noise_world()

    @jax.jit
    @chex.assert_max_traces(n=1)
    def step(w, s, a, p):
        return step_robot(w, s, a, p)

    s = init_robot(np.array([1.0, 1.0, 0.0], np.float32))
    rng = np.random.default_rng(0)
    for i in range(8):
        s = step(world, s, rng.uniform(-1, 1, 2).astype(np.float32), RobotParams(radius=0.1 + 0.01 * i))
    s = step(world, init_robot(np.array([0.5, 0.5, 1.0], np.float32)), np.array([np.nan, 1.0], np.float32), P0)
    jax.block_until_ready(s.pose)
    assert step._cache_size() == 1
    # counter on the module-level rollout: new worlds of the same shape, states and params reuse it
    occ, objs = random_world(np.random.default_rng(8))
    wa = make_world(occ, objs)
    rollout_j(wa, init_robot(np.array([1.0, 1.0, 0.0], np.float32)), np.zeros((T, 2), np.float32), P0)
    n = rollout_j._cache_size()
    for i in range(4):
        occ, objs = random_world(np.random.default_rng(20 + i))
        rollout_j(make_world(occ, objs), init_robot(np.array([0.3 * i, 1.0, 0.0], np.float32)),
                  rng.uniform(-1, 1, (T, 2)).astype(np.float32), RobotParams(radius=0.05 * (i + 1)))
    assert rollout_j._cache_size() == n

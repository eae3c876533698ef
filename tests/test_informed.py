"""Behaviours on ObjectSearch: the informed search's state machine on a hand-built room (explore ->
visual -> strong viewpoint -> approach -> align -> classify -> store) and the viewpoint it finds, the
reactive baseline turning to the nearest obstacle (float64 numpy reference), single compilation and
vmap; the runner (scan == loop, plan scheduling, freezing finished episodes) on a tiny env."""
import math
import os
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))
from _tiny_env import PointGoal, PointGoalConfig  # noqa: E402
from test_object_search import CFG, room_world  # noqa: E402

from jaxrobot.agents.baselines.runner import Behaviour, rollout
from jaxrobot.agents.baselines.informed import (ALIGN, APPROACH, CLASSIFY, EXPLORE, VISUAL, InformedConfig,
                                                make_informed)
from jaxrobot.agents.baselines.reactive import CLASSIFY as R_CLASSIFY, TURN, ReactiveConfig, make_reactive
from jaxrobot.envs.object_search import ObjectSearch

TARGET = np.array([3.65, 1.5])
TRACES = {"informed_policy": 0, "informed_plan": 0, "reactive_policy": 0}


def _counted(b: Behaviour, name: str) -> Behaviour:
    def policy(s, m, k):
        TRACES[name + "_policy"] += 1
        return b.policy(s, m, k)

    plan = None
    if b.plan is not None:
        def plan(s, m, k):
            TRACES[name + "_plan"] += 1
            return b.plan(s, m, k)

    return b._replace(policy=policy, plan=plan)


@pytest.fixture(scope="module")
def env():
    # start in the west half facing the west wall: the sideboard (east wall) is behind the robot
    return ObjectSearch.from_world(CFG, room_world(), [[1.0, 1.5, math.pi], [1.0, 1.3, math.pi]],
                                   obj_class=[0, -1, -1, -1], obj_like=[-1, 0, -1, -1])


@pytest.fixture(scope="module")
def informed(env):
    return _counted(make_informed(env, InformedConfig()), "informed")


def _rec_informed(state, mem, action):
    return {"mode": mem.mode, "strong": mem.goal_strong, "goal": mem.goal, "n_visited": mem.n_visited,
            "pose": state.pipeline_state.robot.pose, "identified": state.pipeline_state.identified,
            "classifications": state.pipeline_state.classifications, "n_frontier": mem.n_frontier}


@pytest.mark.slow
def test_informed_state_machine(env, informed):
    keys = jax.random.split(jax.random.PRNGKey(0), 2)
    st, mem, r = rollout(env, informed, keys, 160, record=_rec_informed, mode="loop",
                         reset_kwargs={"world_id": jnp.zeros(2, jnp.int32)})
    mode = np.asarray(r["mode"])
    for b in range(2):
        m = mode[:, b]
        first = {name: int(np.argmax(m == v)) if np.any(m == v) else None
                 for name, v in (("explore", EXPLORE), ("visual", VISUAL), ("approach", APPROACH),
                                 ("classify", CLASSIFY))}
        assert m[0] == EXPLORE or first["visual"] == 0
        assert None not in first.values(), first
        assert first["visual"] < first["approach"] < first["classify"], first
        # the classification follows the approach directly (already facing) or an ALIGN turn
        assert m[first["classify"] - 1] in (APPROACH, ALIGN)
        ka = first["approach"]
        assert bool(r["strong"][ka, b])  # a strong (object-on-plane) suggestion started the approach
        goal = np.asarray(r["goal"][ka, b])
        # the viewpoint cluster: on the ring ~1 m around the object-on-plane region, in front of the sideboard
        assert 0.5 <= np.linalg.norm(goal - TARGET) <= 1.6 and goal[0] < 3.45 - 0.25
        # classified at the viewpoint, facing the sideboard; the viewpoint is stored, the target identified
        kc = first["classify"]
        pose = np.asarray(r["pose"][kc, b])
        assert np.linalg.norm(pose[:2] - goal) <= 0.25
        bearing = math.atan2(TARGET[1] - pose[1], TARGET[0] - pose[0])
        assert abs((pose[2] - bearing + math.pi) % (2 * math.pi) - math.pi) < 0.5
        assert int(r["n_visited"][kc, b]) >= 1 and int(r["classifications"][-1, b]) >= 1
        assert bool(np.asarray(r["identified"])[-1, b, 0])
        np.testing.assert_allclose(np.asarray(mem.visited[b, 0]), goal, atol=1e-6)
    # compiled once: a second rollout with other keys does not trace again
    n = dict(TRACES)
    rollout(env, informed, jax.random.split(jax.random.PRNGKey(5), 2), 160, record=_rec_informed, mode="loop",
            reset_kwargs={"world_id": jnp.zeros(2, jnp.int32)})
    assert TRACES == n and n["informed_policy"] == 1 and n["informed_plan"] == 1


def _nearest_obstacle_bearing_np(world, xy):
    """float64: bearing from xy to the nearest point of any solid cell square or object disc."""
    occ = np.asarray(world.occupancy)
    res = world.resolution
    ii, jj = np.nonzero(occ)
    x0, y0 = jj * res, ii * res
    px = np.clip(xy[0], x0, x0 + res)
    py = np.clip(xy[1], y0, y0 + res)
    d = np.hypot(px - xy[0], py - xy[1])
    k = np.argmin(d)
    best, bx, by = d[k], px[k], py[k]
    for c, rad, v in zip(np.asarray(world.obj_xy, np.float64), np.asarray(world.obj_radius), np.asarray(world.obj_valid)):
        if v:
            dc = np.hypot(*(c - xy)) - rad
            if dc < best:
                u = (c - xy) / np.hypot(*(c - xy))
                best, bx, by = dc, xy[0] + u[0] * dc, xy[1] + u[1] * dc
    return math.atan2(by - xy[1], bx - xy[0])


@pytest.mark.slow
def test_reactive_turns_to_nearest_obstacle(env):
    beh = _counted(make_reactive(env, ReactiveConfig(period=2.0)), "reactive")
    keys = jax.random.split(jax.random.PRNGKey(1), 2)
    rec = lambda s, m, a: {"mode": m.mode, "pose": s.pipeline_state.robot.pose, "turns": m.turns,
                           "cls": s.pipeline_state.classifications}
    _, mem, r = rollout(env, beh, keys, 60, record=rec, mode="loop", reset_kwargs={"world_id": jnp.zeros(2, jnp.int32)})
    mode, pose = np.asarray(r["mode"]), np.asarray(r["pose"], np.float64)
    world = env.bank.world(0)
    spacing = 2 * math.pi / env.config.lidar_beams
    checked = 0
    for b in range(2):
        m = mode[:, b]
        starts = [k for k in range(1, len(m)) if m[k] == TURN and m[k - 1] != TURN]
        assert starts, "no turn started"
        for k0 in starts:
            ends = [k for k in range(k0, len(m)) if m[k] == R_CLASSIFY]
            if not ends:
                continue
            k1 = ends[0]
            # the TURN decision was taken on the scan at the pose before step k0
            bearing = _nearest_obstacle_bearing_np(world, pose[k0 - 1, b, :2])
            err = (pose[k1, b, 2] - bearing + math.pi) % (2 * math.pi) - math.pi
            assert abs(err) <= spacing / 2 + ReactiveConfig().turn_tol + 0.02, (b, k0, k1, err)
            checked += 1
            # the classification was triggered at that heading
            assert int(r["cls"][k1, b]) == int(r["cls"][k1 - 1, b]) + 1
    assert checked >= 2
    # wander periods: about one turn per (period + turn + classify) seconds
    assert int(np.asarray(mem.turns).min()) >= 2
    n = dict(TRACES)
    rollout(env, beh, jax.random.split(jax.random.PRNGKey(2), 2), 60, record=rec, mode="loop",
            reset_kwargs={"world_id": jnp.zeros(2, jnp.int32)})
    assert TRACES["reactive_policy"] == n["reactive_policy"] == 1


@pytest.mark.slow
def test_runner_scan_equals_loop_and_plan_schedule():
    env = PointGoal(PointGoalConfig(goal_radius=0.05))
    calls = {"plan": 0}

    def init(s, k):
        return {"plans": jnp.zeros((), jnp.int32), "target": jnp.zeros(2), "noise": jnp.zeros(2)}

    def plan(s, m, k):
        calls["plan"] += 1
        return {**m, "plans": m["plans"] + 1, "target": s.pipeline_state.goal}

    def policy(s, m, k):
        e = 0.1 * jax.random.normal(k, (2,))
        a = jnp.clip(5.0 * (m["target"] - s.pipeline_state.pos), -1, 1) + e
        return a, {**m, "noise": e}

    b = Behaviour(init, policy, plan, plan_every=3, name="toy")
    rec = lambda s, m, a: {"pos": s.pipeline_state.pos, "plans": m["plans"], "done": s.done, "a": a}
    keys = jax.random.split(jax.random.PRNGKey(0), 5)
    s1, m1, r1 = rollout(env, b, keys, 20, record=rec, mode="scan")
    s2, m2, r2 = rollout(env, b, keys, 20, record=rec, mode="loop")
    for k in r1:
        np.testing.assert_allclose(np.asarray(r1[k]), np.asarray(r2[k]), rtol=1e-6, atol=1e-6)
    # plans at steps 0, 3, ..., 18: 7 of them
    assert np.all(np.asarray(m1["plans"]) == 7)
    np.testing.assert_array_equal(np.asarray(r1["plans"])[:, 0], [1 + i // 3 for i in range(20)])
    # a finished episode is frozen: its position stops changing after done
    done = np.asarray(r1["done"])
    pos = np.asarray(r1["pos"])
    for j in range(5):
        if done[:, j].any():
            k = int(np.argmax(done[:, j]))
            assert np.all(pos[k:, j] == pos[k, j])
    assert done.any()
    with pytest.raises(ValueError, match="keys"):
        rollout(env, b, jnp.zeros((3,), jnp.uint32), 5)
    with pytest.raises(ValueError, match="mode"):
        rollout(env, b, keys, 5, mode="fast")

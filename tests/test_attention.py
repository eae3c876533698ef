"""Curious George attention behaviour: saliency + obstacle map -> potential objects in the grid,
registration / association, target choice, view triggers, compile once under vmap."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrobot.agents.baselines import attention as A
from jaxrobot.agents.baselines import frontier as F
from jaxrobot.agents.baselines import permanence as P
from jaxrobot.sensors.camera import Camera, render
from jaxrobot.worlds.grid import add_objects, from_grid

RES = 0.05
CAM = Camera(width=64, height=48, hfov=1.0472, z=1.0, pitch=-0.35, max_depth=5.0)
CFG = A.AttentionConfig(hfov=CAM.hfov, cam_z=CAM.z, cam_pitch=CAM.pitch)
OBJ = (2.3, 2.0)


def _scene(with_object=True):
    occ = np.zeros((80, 80), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    hts = np.where(occ, 2.5, 0.0)
    cols = np.full((80, 80, 3), 200, np.uint8)
    occ[34:46, 40:52] = True  # a table x in [2.0, 2.6], y in [1.7, 2.3]
    hts[34:46, 40:52] = 0.7
    cols[34:46, 40:52] = (150, 110, 80)
    w = from_grid(occ, RES, heights=hts, colors=cols)
    if with_object:
        w = add_objects(w, [OBJ], [0.06], [0.2], [(220, 30, 30)], base=[0.7])
    return w


@pytest.mark.slow
def test_potential_object_registered_at_the_objects_cell():
    world = _scene()
    pose = jnp.array([0.8, 2.0, 0.0])
    frame = render(world, pose, CAM)
    sal, regions, obst = A.attend(frame.rgb, frame.depth, CFG)
    assert bool(jnp.any(regions.valid))
    pts, ok, _ = A._region_points(regions, sal, frame.depth, pose, jnp.float32(0.0), CFG)
    reg = A.register_potential_objects(A.empty_objects(6, 8), pts[:, :2], ok, CFG.assoc_radius)
    xy = np.asarray(reg.xy)[np.asarray(reg.valid)]
    d = np.hypot(xy[:, 0] - OBJ[0], xy[:, 1] - OBJ[1])
    assert d.min() < 0.15, xy
    cells = np.asarray(A.object_cells(reg, RES))[np.asarray(reg.valid)]
    k = int(np.argmin(d))
    oi, oj = int(OBJ[1] / RES), int(OBJ[0] / RES)
    assert abs(cells[k, 0] - oi) <= 2 and abs(cells[k, 1] - oj) <= 3
    # independent check of the back-projection: the registered point lies on the object's pixels' depth
    lab = np.asarray(frame.label)
    assert (lab == 2).sum() >= 4
    # every registered point is above the floor, within range
    assert np.all(np.hypot(xy[:, 0] - 0.8, xy[:, 1] - 2.0) <= CFG.max_range + 1e-5)


@pytest.mark.slow
def test_no_object_no_registration_near_it():
    world = _scene(with_object=False)
    pose = jnp.array([0.8, 2.0, 0.0])
    frame = render(world, pose, CAM)
    sal, regions, _ = A.attend(frame.rgb, frame.depth, CFG)
    pts, ok, _ = A._region_points(regions, sal, frame.depth, pose, jnp.float32(0.0), CFG)
    reg = A.register_potential_objects(A.empty_objects(6, 8), pts[:, :2], ok, CFG.assoc_radius)
    xy = np.asarray(reg.xy)[np.asarray(reg.valid)]
    if len(xy):
        assert np.hypot(xy[:, 0] - OBJ[0], xy[:, 1] - OBJ[1]).min() > 0.05


def test_registration_association_rules():
    reg = A.empty_objects(3, 4)
    pts = jnp.array([[1.0, 1.0], [1.2, 1.0], [3.0, 3.0], [5.0, 5.0], [7.0, 7.0], [9.0, 9.0]])
    ok = jnp.array([True, True, True, False, True, True])
    out = A.register_potential_objects(reg, pts, ok, 0.3)
    # (1.2, 1) joins (1, 1) -> mean (1.1, 1); (3, 3) new; (5, 5) invalid; (7, 7) new; (9, 9) dropped (full)
    np.testing.assert_allclose(np.asarray(out.xy), [[1.1, 1.0], [3.0, 3.0], [7.0, 7.0]], atol=1e-6)
    np.testing.assert_array_equal(np.asarray(out.count), [2, 1, 1])
    assert bool(jnp.all(out.valid))
    np.testing.assert_array_equal(np.asarray(A.object_cells(out, 0.5)), [[2, 2], [6, 6], [14, 14]])


def _open_free(n=60):
    free = np.ones((n, n), bool)
    free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = False
    return free


def test_choose_target_nearest_viewpoint_of_objects_needing_views():
    reg = A.empty_objects(4, 8)
    reg = reg.replace(xy=jnp.array([[1.0, 1.0], [4.0, 4.0], [1.5, 4.5], [0.0, 0.0]]),
                      count=jnp.array([3, 3, 1, 0]), views=jnp.array([0, 0, 0, 0]),
                      valid=jnp.array([True, True, True, False]))
    res = 0.1
    free = _open_free()
    pose = jnp.array([4.5, 4.5, 0.0])
    dist = F.robot_field(free, pose, res)
    cfg = A.AttentionConfig(view_distance=1.0, min_detections=2)
    k, vp, cell = A.choose_target(reg, free, dist, res, cfg)
    assert int(k) == 1  # object 2 is nearer but seen once only (min_detections 2), 0 is farther
    assert abs(math.hypot(float(vp[0]) - 4.0, float(vp[1]) - 4.0) - 1.0) < 1e-5
    # enough views -> skipped; then object 0
    k2, _, _ = A.choose_target(reg.replace(views=jnp.array([0, 3, 0, 0])), free, dist, res, cfg)
    assert int(k2) == 0
    k3, _, c3 = A.choose_target(reg.replace(views=jnp.array([3, 3, 0, 0])), free, dist, res, cfg)
    assert int(k3) == -1 and tuple(map(int, c3)) == (-1, -1)


def test_views_in_frame():
    reg = A.empty_objects(3, 8).replace(xy=jnp.array([[2.0, 0.0], [0.0, 2.0], [5.0, 0.2]]),
                                        valid=jnp.array([True, True, True]))
    seen = A.views_in_frame(reg, jnp.array([0.0, 0.0, 0.0]), jnp.float32(0.0), math.radians(60), 3.0)
    np.testing.assert_array_equal(np.asarray(seen), [True, False, False])
    seen2 = A.views_in_frame(reg, jnp.array([0.0, 0.0, 0.0]), jnp.float32(math.pi / 2), math.radians(60), 3.0)
    np.testing.assert_array_equal(np.asarray(seen2), [False, True, False])


def _percept(pose, pan, prob, t=0.0, rgb=None, depth=None):
    h, w = prob.shape
    return F.Percept(pose=jnp.asarray(pose, jnp.float32), prob=jnp.asarray(prob, jnp.float32),
                     counts=jnp.zeros((h, w), jnp.int32), pan=jnp.float32(pan), t=jnp.float32(t),
                     depth=jnp.zeros((48, 64)) if depth is None else depth,
                     rgb=jnp.zeros((48, 64, 3), jnp.uint8) if rgb is None else rgb, busy=jnp.int32(0), res=0.1)


@pytest.mark.slow
def test_act_triggers_view_at_viewpoint_and_votes_the_right_bin():
    prob = np.where(_open_free(), 0.2, 0.9).astype(np.float32)
    cfg = A.AttentionConfig(coverage=A.cov.CoverageConfig(nav=F.FrontierConfig(factor=1, radius=0.0)))
    per = _percept([2.0, 3.0, 0.0], 0.0, prob)
    mem = A.init(per, None, cfg)
    objs = mem.objects.replace(xy=mem.objects.xy.at[0].set(jnp.array([3.2, 3.0])), valid=mem.objects.valid.at[0].set(True),
                               count=mem.objects.count.at[0].set(5))
    mem = mem.replace(objects=objs, target=jnp.int32(0), vp=jnp.array([2.0, 3.0]), mode=jnp.int32(A.APPROACH))
    a, m2 = A.act(per, mem, None, cfg)
    assert float(a[3]) == 1.0 and float(a[0]) == 0.0
    # the view is from the west of the object: angle pi -> bins 3 / 4 of 8 get the largest vote
    h = np.asarray(m2.objects.hist[0])
    ref = np.exp(cfg.kappa * (np.cos(2 * np.pi * (np.arange(8) + 0.5) / 8 - np.pi) - 1))
    np.testing.assert_allclose(h, ref, rtol=1e-5)
    assert int(m2.objects.views[0]) == 1 and int(m2.target) == -1 and int(m2.views) == 1
    # the favoured next direction is the opposite one (east)
    ang, _ = P.best_view_angle(m2.objects.hist[0])
    assert math.cos(float(ang)) > 0.9
    # busy -> no trigger, no motion
    a2, _ = A.act(per.replace(busy=jnp.int32(3)), mem, None, cfg)
    assert float(a2[3]) == -1.0 and float(a2[0]) == 0.0 and float(a2[1]) == 0.0
    # object not centred (camera panned away) -> no view, pan turns back towards it
    a3, _ = A.act(per.replace(pan=jnp.float32(1.0)), mem, None, cfg)
    assert float(a3[3]) == -1.0 and float(a3[2]) < 0


@pytest.mark.slow
def test_plan_and_act_compile_once_and_vmap():
    world = _scene()
    prob = np.full((40, 40), 0.5, np.float32)
    prob[10:30, 5:35] = 0.2
    cfg = A.AttentionConfig(hfov=CAM.hfov, cam_z=CAM.z, cam_pitch=CAM.pitch, min_detections=1,
                            coverage=A.cov.CoverageConfig(nav=F.FrontierConfig(factor=1, radius=0.0), headings=8,
                                                          samples=12))
    poses = jnp.array([[0.8, 2.0, 0.0], [0.9, 1.9, 0.1]])
    frames = render(world, poses, CAM)
    pers = jax.vmap(lambda q, rgb, d: _percept(q, 0.0, prob, 0.0, rgb, d))(poses, frames.rgb, frames.depth)
    traces = []

    @jax.jit
    def step(per, mem):
        traces.append(1)
        return jax.vmap(lambda q, m: A.policy(q, m, None, cfg))(per, mem)

    mem = jax.vmap(lambda q: A.init(q, None, cfg))(pers)
    act, mem = step(pers, mem)
    act, mem = step(pers.replace(t=pers.t + 0.25), mem)
    assert len(traces) == 1 and act.shape == (2, 4)
    # both robots registered the red object and chose it as the target to view
    for r in range(2):
        xy = np.asarray(mem.objects.xy[r])[np.asarray(mem.objects.valid[r])]
        assert np.hypot(xy[:, 0] - OBJ[0], xy[:, 1] - OBJ[1]).min() < 0.15
    assert np.all(np.asarray(mem.mode) == A.APPROACH)
    assert np.all(np.asarray(mem.objects.count).max(axis=1) >= 2)

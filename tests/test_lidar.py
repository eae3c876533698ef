"""jr.sensors.lidar against the independent numpy reference (tests/reference.py), plus jit / vmap /
gradient / noise / error behaviour and hypothesis properties."""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings, strategies as st
from hypothesis.extra import numpy as hnp
from _hyp import examples

import jaxrobot as jr
import reference as ref

RES = 0.05
H = W = 40
EXTENT = (W * RES, H * RES)
RMAX = 3.0
TOL = 1e-3  # metres
MAXB = 24  # fixed box count so that one compilation serves every random plan
MAXO = 8
NPOSE = 6
# 64 beams over 360 deg; 0, +-pi/2 and -pi are among them (axis-aligned beams), 0 exactly
ANG64 = ((np.arange(64) - 32) * (2 * np.pi / 64)).astype(np.float32)
assert ANG64[32] == 0.0 and ANG64[48] == np.float32(np.pi / 2) and ANG64[16] == np.float32(-np.pi / 2)

lidar_j = jax.jit(jr.sensors.lidar, static_argnames=("noise_std", "dropout"))

PROP = settings(max_examples=examples(30), deadline=None, suppress_health_check=[HealthCheck.too_slow])


def make_world(occ, heights=None, colors=None, objects=None, res=RES, max_boxes=MAXB, max_objects=MAXO):
    w = jr.worlds.from_grid(occ, resolution=res, heights=heights, colors=colors, max_boxes=max_boxes)
    if objects is not None:
        w = jr.worlds.add_objects(w, objects["xy"], objects["radius"], objects["height"], objects["color"],
                                  base=objects.get("base"), is_target=objects.get("is_target"))
    if max_objects is not None:
        w = jr.worlds.pad_world(w, max_objects=max_objects)
    return w


def ref_scan(occ, pose, angles, max_range, res=RES, **kw):
    return ref.lidar_ref(occ, res, pose, angles, max_range, **kw)


def plan_world(seed, n_obj=5):
    rng = np.random.default_rng(seed)
    occ, hts, cols = ref.random_plan(rng, H, W)
    objs = ref.random_objects(rng, EXTENT, n_obj)
    return rng, occ, hts, cols, objs


# ------------------------------------------------------------------------------------------------
# agreement with the reference


@pytest.mark.parametrize("seed", range(20))
def test_random_plans_match_reference(seed):
    rng, occ, hts, cols, objs = plan_world(seed)
    world = make_world(occ, hts, cols, objs)
    free = ref.random_free_points(rng, occ, RES, NPOSE - 2)
    si, sj = np.nonzero(occ)
    pick = rng.choice(len(si), 2, replace=False)
    in_cell = np.stack([(sj[pick] + rng.uniform(0.05, 0.95, 2)) * RES, (si[pick] + rng.uniform(0.05, 0.95, 2)) * RES], -1)
    xy = np.concatenate([free, in_cell])
    poses = np.concatenate([xy, rng.uniform(-np.pi, np.pi, (NPOSE, 1))], -1).astype(np.float32)
    got = np.asarray(lidar_j(world, poses, ANG64, RMAX))
    assert got.shape == (NPOSE, 64) and got.dtype == np.float32
    for p, g in zip(poses, got):
        want = ref_scan(occ, p, ANG64, RMAX, objects=objs)
        np.testing.assert_allclose(g, want, atol=TOL, rtol=0, err_msg=f"pose {p.tolist()}")
    np.testing.assert_array_equal(got[-2:], 0.0)  # poses inside solid cells


def test_pose_outside_grid_gives_zero():
    rng, occ, hts, cols, objs = plan_world(0)
    world = make_world(occ, hts, cols, objs)
    poses = np.array([[-0.01, 1.0, 0.0], [EXTENT[0] + 0.2, 1.0, 1.0], [1.0, -0.3, 2.0], [1.0, EXTENT[1] + 1e-3, -1.0],
                      [-5.0, -5.0, 0.5], [1e4, 1.0, 0.0]], np.float32)
    got = np.asarray(lidar_j(world, poses, ANG64, RMAX))
    np.testing.assert_array_equal(got, 0.0)


def test_pose_inside_object_is_not_blocked_by_it():
    occ = np.zeros((H, W), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[10:12, 25:30] = True
    objs = dict(xy=np.array([[1.0, 1.0], [1.6, 1.0], [0.5, 1.5], [1.8, 1.8]]), radius=np.array([0.3, 0.1, 0.2, 0.4]),
                height=np.ones(4), color=np.full((4, 3), 90))
    world = make_world(occ, objects=objs)
    rng = np.random.default_rng(1)
    # poses inside the first object (clear of the others and of the cells), and one inside two objects
    d = rng.uniform(0, 0.25, NPOSE - 1)
    a = rng.uniform(-np.pi, np.pi, NPOSE - 1)
    xy = np.concatenate([np.stack([1.0 + d * np.cos(a), 1.0 + d * np.sin(a)], -1), [[1.75, 1.75]]])
    poses = np.concatenate([xy, rng.uniform(-np.pi, np.pi, (NPOSE, 1))], -1).astype(np.float32)
    got = np.asarray(lidar_j(world, poses, ANG64, RMAX))
    for p, g in zip(poses, got):
        want = ref_scan(occ, p, ANG64, RMAX, objects=objs)
        np.testing.assert_allclose(g, want, atol=TOL, rtol=0)
    # every beam from inside the 0.3 m disc gets out of it (the disc itself does not block)
    dist_out = 0.3 - np.hypot(poses[:-1, 0] - 1.0, poses[:-1, 1] - 1.0)
    assert np.all(got[:-1] >= dist_out[:, None] - TOL)
    assert np.all(got[:-1] > 0)


def test_objects_partly_outside_grid_and_overlapping_cells():
    occ = np.zeros((H, W), bool)
    occ[18:22, 18:22] = True
    objs = dict(xy=np.array([[-0.1, 1.0], [1.0, 1.0], [2.05, 2.05]]), radius=np.array([0.3, 0.25, 0.2]),
                height=np.ones(3), color=np.zeros((3, 3), np.uint8))
    world = make_world(occ, objects=objs)
    rng = np.random.default_rng(2)
    xy = ref.random_free_points(rng, occ, RES, NPOSE)
    poses = np.concatenate([xy, rng.uniform(-np.pi, np.pi, (NPOSE, 1))], -1).astype(np.float32)
    got = np.asarray(lidar_j(world, poses, ANG64, RMAX))
    for p, g in zip(poses, got):
        np.testing.assert_allclose(g, ref_scan(occ, p, ANG64, RMAX, objects=objs), atol=TOL, rtol=0)


def test_empty_world_gives_grid_exit_or_max_range():
    world = make_world(np.zeros((H, W), bool))
    pose = np.array([0.5, 1.5, 0.3], np.float32)
    got = np.asarray(lidar_j(world, pose, ANG64, 10.0))
    np.testing.assert_allclose(got, ref_scan(np.zeros((H, W), bool), pose, ANG64, 10.0), atol=TOL, rtol=0)
    got = np.asarray(lidar_j(world, pose, ANG64, 0.2))
    np.testing.assert_allclose(got, 0.2, atol=1e-6)


# ------------------------------------------------------------------------------------------------
# axis-aligned and grazing beams

AXES = np.array([0.0, np.pi / 2, np.pi, -np.pi / 2], np.float32)


@pytest.mark.parametrize("seed", range(3))
def test_axis_aligned_beams_from_cell_centres(seed):
    rng, occ, hts, cols, objs = plan_world(seed + 100, n_obj=0)
    world = make_world(occ, hts, cols)
    fi, fj = np.nonzero(~occ)
    pick = rng.choice(len(fi), NPOSE, replace=False)
    for theta in (0.0, np.pi / 2):
        poses = np.stack([(fj[pick] + 0.5) * RES, (fi[pick] + 0.5) * RES, np.full(NPOSE, theta)], -1).astype(np.float32)
        got = np.asarray(lidar_j(world, poses, AXES, RMAX))
        assert np.all(np.isfinite(got))
        for p, g in zip(poses, got):
            np.testing.assert_allclose(g, ref_scan(occ, p, AXES, RMAX), atol=TOL, rtol=0)


def test_axis_aligned_beam_distances_exact():
    occ = np.zeros((H, W), bool)
    occ[:, 30] = True  # wall x in [1.5, 1.55]
    occ[30, :] = True  # wall y in [1.5, 1.55]
    world = make_world(occ)
    pose = np.array([0.525, 0.725, 0.0], np.float32)
    got = np.asarray(lidar_j(world, pose, AXES, 5.0))
    np.testing.assert_allclose(got, [1.5 - 0.525, 1.5 - 0.725, 0.525, 0.725], atol=1e-5)


# Exactly representable resolution 1/16 m so that the pose can lie exactly on a cell's edge, and 0.05.
@pytest.mark.parametrize("res", [0.0625, 0.05])
@pytest.mark.parametrize("edge", ["bottom", "top"])
def test_beam_at_angle_zero_along_a_cell_edge_hits_the_closed_cell(res, edge):
    """A beam along +x (sin = cos - 1 = 0 exactly) lying on the bottom or top edge of an isolated solid
    cell touches the closed cell at its corner (x0, y): range = x0 - x."""
    occ = np.zeros((H, W), bool)
    occ[10, 20] = True  # x in [20 res, 21 res], y in [10 res, 11 res]
    world = make_world(occ, res=res)
    y = np.float32((10 if edge == "bottom" else 11) * res)
    x = np.float32(5 * res + 0.01)
    got = float(lidar_j(world, np.array([x, y, 0.0], np.float32), np.zeros(1, np.float32), 10.0)[0])
    expected = 20 * res - float(x)
    if res == 0.0625:  # edges exactly representable: the float64 reference must agree too
        np.testing.assert_allclose(ref_scan(occ, [x, y, 0.0], [0.0], 10.0, res=res)[0], expected, atol=1e-6)
    assert abs(got - expected) <= TOL, f"{edge} edge: expected {expected:.4f} m (corner of the closed cell), got {got:.4f}"


@pytest.mark.parametrize("face", ["left", "right"])
@pytest.mark.parametrize("offset", [-1e-4, 1e-4])
def test_beam_along_y_next_to_a_face(face, offset):
    """Beams along +y just inside (hit) / just outside (miss) the left or right face of a cell."""
    res = 0.0625
    occ = np.zeros((H, W), bool)
    occ[20, 10] = True  # x in [0.625, 0.6875], y in [1.25, 1.3125]
    world = make_world(occ, res=res)
    xf = 10 * res if face == "left" else 11 * res
    inward = 1.0 if face == "left" else -1.0
    pose = np.array([xf + inward * offset, 0.3, np.pi / 2], np.float32)
    got = float(lidar_j(world, pose, np.zeros(1, np.float32), 5.0)[0])
    want = ref_scan(occ, pose, [0.0], 5.0, res=res)[0]
    assert abs(got - want) <= TOL
    if offset > 0:
        assert abs(got - (20 * res - 0.3)) <= TOL
    else:
        assert got > 2.0  # passes the cell, reaches the grid's top edge


@pytest.mark.parametrize("delta", [-1e-4, 0.0, 1e-4])
def test_beam_grazing_a_cell_corner(delta):
    """A diagonal beam (direction (1, 1)) through the top-left corner of an isolated cell only touches
    the cell there. Shifted towards the cell it clips the corner (range ~ corner distance), shifted away
    it misses the cell; exactly on the corner either answer is allowed (float32 direction)."""
    res = 0.0625
    occ = np.zeros((H, W), bool)
    occ[10, 20] = True  # x in [1.25, 1.3125], y in [0.625, 0.6875]
    world = make_world(occ, res=res)
    cx, cy = 20 * res, 11 * res  # top-left corner
    s = 0.5
    n = np.array([1.0, -1.0]) / math.sqrt(2)  # normal of the beam pointing into the cell
    p = np.array([cx - s, cy - s]) + delta * n
    pose = np.array([p[0], p[1], np.pi / 4], np.float32)
    got = float(lidar_j(world, pose, np.zeros(1, np.float32), 5.0)[0])
    want = ref_scan(occ, pose, [0.0], 5.0, res=res)[0]
    corner = s * math.sqrt(2)
    if delta > 0:
        assert abs(got - corner) <= TOL and abs(want - corner) <= TOL
    elif delta < 0:
        assert abs(got - want) <= TOL and got > corner + 0.5
    else:
        miss = ref_scan(occ, pose + np.array([-1e-5, 1e-5, 0.0], np.float32), [0.0], 5.0, res=res)[0]
        assert miss > corner + 0.5
        assert abs(got - corner) <= TOL or abs(got - miss) <= TOL


@pytest.mark.parametrize("delta", [-1e-4, -1e-6, 0.0, 1e-6, 1e-4])
def test_diagonal_pinch_between_two_cells_never_leaks(delta):
    """Cells (i+1, j) and (i, j+1) touch only at a corner P; a beam along (1, 1) through (or near) P
    must stop at P (within tolerance), never pass through the pinch."""
    occ = np.zeros((H, W), bool)
    occ[21, 20] = True
    occ[20, 21] = True
    world = make_world(occ)
    px, py = 21 * RES, 21 * RES
    s = 0.6
    p = np.array([px - s, py - s]) + delta * np.array([-1.0, 1.0]) / math.sqrt(2)
    pose = np.array([p[0], p[1], np.pi / 4], np.float32)
    got = float(lidar_j(world, pose, np.zeros(1, np.float32), 5.0)[0])
    assert abs(got - s * math.sqrt(2)) <= TOL


# ------------------------------------------------------------------------------------------------
# height option


def test_height_option_matches_reference():
    occ = np.zeros((H, W), bool)
    hts = np.zeros((H, W), np.float32)
    occ[5:35, 10] = True
    hts[5:35, 10] = 2.5  # tall wall
    occ[20, 15:35] = True
    hts[20, 15:35] = 0.3  # low wall
    occ[28:32, 25:29] = True
    hts[28:32, 25:29] = 0.75  # table-height block
    objs = dict(xy=np.array([[0.8, 0.5], [1.2, 1.7], [0.3, 1.3]]), radius=np.array([0.1, 0.15, 0.2]),
                height=np.array([0.2, 0.5, 2.0]), base=np.array([0.0, 0.5, 0.0]), color=np.full((3, 3), 50))
    world = make_world(occ, hts, objects=objs)
    rng = np.random.default_rng(3)
    xy = ref.random_free_points(rng, occ, RES, NPOSE)
    poses = np.concatenate([xy, rng.uniform(-np.pi, np.pi, (NPOSE, 1))], -1).astype(np.float32)
    for height in (None, 0.1, 0.3, 0.4, 0.75, 1.5, 3.0):
        got = np.asarray(lidar_j(world, poses, ANG64, RMAX, height=height))
        for p, g in zip(poses, got):
            want = ref_scan(occ, p, ANG64, RMAX, heights=hts, objects=objs, height=height)
            np.testing.assert_allclose(g, want, atol=TOL, rtol=0, err_msg=f"height={height} pose={p.tolist()}")


def test_height_above_everything_sees_only_grid_edge():
    rng, occ, hts, cols, objs = plan_world(5)
    world = make_world(occ, hts, cols, objs)
    pose = np.array([1.0, 1.0, 0.0], np.float32)
    got = np.asarray(lidar_j(world, pose, ANG64, 10.0, height=100.0))
    np.testing.assert_allclose(got, ref.ray_grid_exit(pose[:2].astype(np.float64), ref.beam_dirs(pose, ANG64), EXTENT),
                               atol=TOL)


# ------------------------------------------------------------------------------------------------
# jit / vmap


def _poses(rng, occ, n):
    xy = ref.random_free_points(rng, occ, RES, n)
    return np.concatenate([xy, rng.uniform(-np.pi, np.pi, (n, 1))], -1).astype(np.float32)


def test_jit_matches_eager():
    rng, occ, hts, cols, objs = plan_world(7)
    world = make_world(occ, hts, cols, objs)
    poses = _poses(rng, occ, NPOSE)
    eager = np.asarray(jr.sensors.lidar(world, poses, ANG64, RMAX))
    np.testing.assert_allclose(np.asarray(lidar_j(world, poses, ANG64, RMAX)), eager, atol=1e-6)
    # max_range traced under jit
    np.testing.assert_allclose(np.asarray(lidar_j(world, poses, ANG64, jnp.float32(RMAX))), eager, atol=1e-6)


def test_vmap_over_poses_equals_loop():
    rng, occ, hts, cols, objs = plan_world(8)
    world = make_world(occ, hts, cols, objs)
    poses = _poses(rng, occ, 8)
    f = jax.jit(jax.vmap(lambda p: jr.sensors.lidar(world, p, ANG64, RMAX)))
    got = np.asarray(f(poses))
    loop = np.stack([np.asarray(lidar_j(world, p, ANG64, RMAX)) for p in poses])
    np.testing.assert_allclose(got, loop, atol=1e-6)
    for p, g in zip(poses, got):
        np.testing.assert_allclose(g, ref_scan(occ, p, ANG64, RMAX, objects=objs), atol=TOL, rtol=0)


def test_vmap_over_stacked_worlds_equals_loop():
    worlds, plans, poses = [], [], []
    for seed in range(4):
        rng, occ, hts, cols, objs = plan_world(200 + seed, n_obj=1 + seed)  # different object counts, padded
        worlds.append(make_world(occ, hts, cols, objs))
        plans.append((occ, objs))
        poses.append(_poses(rng, occ, 1)[0])
    poses = np.stack(poses)
    batch = jr.worlds.stack_worlds(worlds)
    f = jax.jit(jax.vmap(lambda w, p: jr.sensors.lidar(w, p, ANG64, RMAX)))
    got = np.asarray(f(batch, poses))
    loop = np.stack([np.asarray(lidar_j(w, p, ANG64, RMAX)) for w, p in zip(worlds, poses)])
    np.testing.assert_allclose(got, loop, atol=1e-6)
    for (occ, objs), p, g in zip(plans, poses, got):
        np.testing.assert_allclose(g, ref_scan(occ, p, ANG64, RMAX, objects=objs), atol=TOL, rtol=0)
    # one pose in every world
    g2 = np.asarray(jax.jit(jax.vmap(lambda w: jr.sensors.lidar(w, poses[0], ANG64, RMAX)))(batch))
    for (occ, objs), g in zip(plans, g2):
        np.testing.assert_allclose(g, ref_scan(occ, poses[0], ANG64, RMAX, objects=objs), atol=TOL, rtol=0)


# ------------------------------------------------------------------------------------------------
# gradients
#
# Every gradient test uses worlds padded to GB boxes / GO objects and 64 beams so that the gradient
# compiles once (on CPU the compile time of the lidar's gradient grows ~1 s per primitive).

GB, GO = 4, 2
GRMAX = 5.0
_grad = jax.jit(jax.grad(lambda w, p, ang: jr.sensors.lidar(w, p, ang, GRMAX).sum(), argnums=1))
_scan = jax.jit(lambda w, p, ang: jr.sensors.lidar(w, p, ang, GRMAX))


def grad_world(occ, objects=None):
    return make_world(occ, objects=objects, max_boxes=GB, max_objects=GO)


def test_gradients_finite_at_random_and_axis_aligned_poses():
    occ = np.zeros((H, W), bool)
    occ[20, 5:30] = True  # one-cell walls
    occ[5:15, 30] = True
    occ[30:33, 10:14] = True  # a block
    objs = dict(xy=np.array([[0.5, 0.5], [1.6, 1.5]]), radius=np.array([0.1, 0.2]), height=np.ones(2),
                color=np.zeros((2, 3), np.uint8))
    world = grad_world(occ, objs)
    rng = np.random.default_rng(9)
    xy = ref.random_free_points(rng, occ, RES, 6)
    poses = [np.array([x, y, th], np.float32) for (x, y) in xy for th in (0.0, np.pi / 2, rng.uniform(-np.pi, np.pi))]
    fi, fj = np.nonzero(~occ)
    poses += [np.array([(fj[k] + 0.5) * RES, (fi[k] + 0.5) * RES, 0.0], np.float32) for k in range(0, len(fi), 211)]
    poses += [np.array([(5 + 0.5) * RES, (20 + 0.5) * RES, 0.3], np.float32)]  # inside a cell
    poses += [np.array([0.5, 0.5, 0.0], np.float32), np.array([0.52, 0.5, np.pi / 2], np.float32)]  # inside an object
    poses += [np.array([0.3, 20 * RES, 0.0], np.float32)]  # beam 0 along the bottom face of a wall
    for p in poses:
        g = np.asarray(_grad(world, p, ANG64))
        assert np.all(np.isfinite(g)), f"non-finite gradient {g} at pose {p.tolist()}"
        r = np.asarray(_scan(world, p, ANG64))
        np.testing.assert_allclose(r, ref_scan(occ, p, ANG64, GRMAX, objects=objs), atol=TOL, rtol=0)


FAN = np.linspace(-0.3, 0.3, 64).astype(np.float32)


def _fd(world, pose, ang, eps=1e-3):
    f = lambda q: float(np.asarray(_scan(world, q, ang), np.float64).sum())
    return np.array([(f(pose + eps * e) - f(pose - eps * e)) / (2 * eps) for e in np.eye(3, dtype=np.float32)])


@pytest.mark.parametrize("pose", [(0.7, 1.0, 0.3), (1.2, 0.8, -0.5), (0.31, 1.2, 0.0)])
def test_gradient_matches_finite_differences_on_a_wall_face(pose):
    """A fan of beams hitting the face x = 1.5 of a wall: range = (1.5 - x) / cos(theta + a)."""
    occ = np.zeros((H, W), bool)
    occ[:, 30] = True
    world = grad_world(occ)
    pose = np.array(pose, np.float32)
    x, th = float(pose[0]), float(pose[2])
    a = th + FAN.astype(np.float64)
    r = np.asarray(_scan(world, pose, FAN))
    np.testing.assert_allclose(r, (1.5 - x) / np.cos(a), atol=1e-4)
    g = np.asarray(_grad(world, pose, FAN))
    analytic = np.array([np.sum(-1 / np.cos(a)), 0.0, np.sum((1.5 - x) * np.sin(a) / np.cos(a) ** 2)])
    np.testing.assert_allclose(g, analytic, atol=2e-3, rtol=1e-3)
    np.testing.assert_allclose(g, _fd(world, pose, FAN), atol=5e-2, rtol=1e-2)


def test_gradient_matches_finite_differences_on_a_cylinder():
    occ = np.zeros((H, W), bool)
    objs = dict(xy=np.array([[1.5, 1.0]]), radius=np.array([0.3]), height=np.ones(1), color=np.zeros((1, 3)))
    world = grad_world(occ, objs)
    pose = np.array([0.6, 0.95, 0.05], np.float32)
    fan = np.linspace(-0.15, 0.15, 64).astype(np.float32)  # all beams hit the front of the cylinder
    r = np.asarray(_scan(world, pose, fan))
    assert np.all(r < 1.0)
    g = np.asarray(_grad(world, pose, fan))
    assert np.all(np.isfinite(g))
    np.testing.assert_allclose(g, _fd(world, pose, fan), atol=5e-2, rtol=2e-2)


# ------------------------------------------------------------------------------------------------
# noise and errors

def noise_world():
    """A small world (few primitives, cheap to compile for each static noise setting)."""
    occ = np.zeros((H, W), bool)
    occ[10:30, 20] = True
    occ[25:28, 5:9] = True
    objs = dict(xy=np.array([[1.5, 1.5]]), radius=np.array([0.2]), height=np.ones(1), color=np.zeros((1, 3)))
    return occ, make_world(occ, objects=objs, max_boxes=GB, max_objects=GO)


KEYS = [pytest.param(lambda: jax.random.PRNGKey(0), id="PRNGKey"), pytest.param(lambda: jax.random.key(0), id="typed-key")]


@pytest.mark.parametrize("make_key", KEYS)
def test_noise_std_changes_values_within_bounds(make_key):
    occ, world = noise_world()
    rng = np.random.default_rng(11)
    poses = _poses(rng, occ, NPOSE)
    clean = np.asarray(lidar_j(world, poses, ANG64, RMAX))
    noisy = np.asarray(lidar_j(world, poses, ANG64, RMAX, noise_std=0.05, key=make_key()))
    assert noisy.shape == clean.shape and np.all(np.isfinite(noisy))
    assert np.mean(noisy != clean) > 0.5
    assert np.all(noisy >= 0) and np.all(noisy <= RMAX)
    assert 0.01 < np.std((noisy - clean)[clean < RMAX - 0.2]) < 0.1
    # deterministic for a key, different for another
    again = np.asarray(lidar_j(world, poses, ANG64, RMAX, noise_std=0.05, key=make_key()))
    np.testing.assert_array_equal(noisy, again)
    other = np.asarray(lidar_j(world, poses, ANG64, RMAX, noise_std=0.05, key=jax.random.split(make_key())[0]))
    assert np.any(other != noisy)
    # eager (no jit) as well
    eager = np.asarray(jr.sensors.lidar(world, poses, ANG64, RMAX, noise_std=0.05, key=make_key()))
    assert np.all(eager >= 0) and np.all(eager <= RMAX)


@pytest.mark.parametrize("make_key", KEYS)
def test_dropout_one_gives_max_range(make_key):
    occ, world = noise_world()
    rng = np.random.default_rng(11)
    poses = _poses(rng, occ, NPOSE)
    out = np.asarray(lidar_j(world, poses, ANG64, RMAX, dropout=1.0, key=make_key()))
    np.testing.assert_array_equal(out, np.float32(RMAX))
    half = np.asarray(lidar_j(world, poses, ANG64, RMAX, dropout=0.5, key=make_key()))
    clean = np.asarray(lidar_j(world, poses, ANG64, RMAX))
    dropped = half == np.float32(RMAX)
    assert 0.3 < np.mean(dropped & (clean < RMAX)) / np.mean(clean < RMAX) < 0.7
    np.testing.assert_array_equal(half[~dropped], clean[~dropped])


@pytest.mark.parametrize("max_range", [0, 0.0, -1.0, -5])
def test_max_range_must_be_positive(max_range):
    world = make_world(np.zeros((8, 8), bool))
    with pytest.raises(ValueError, match="max_range"):
        jr.sensors.lidar(world, np.array([0.2, 0.2, 0.0]), ANG64, max_range)


@pytest.mark.parametrize("max_range", [np.float32(-1.0), np.int32(0), np.array(-2.0)],
                         ids=["np.float32(-1)", "np.int32(0)", "0d-array(-2)"])
def test_max_range_must_be_positive_for_numpy_scalars(max_range):
    """Concrete numpy scalars / 0-d arrays are as concrete as Python floats: <= 0 must raise too."""
    world = make_world(np.zeros((8, 8), bool))
    with pytest.raises(ValueError, match="max_range"):
        jr.sensors.lidar(world, np.array([0.2, 0.2, 0.0]), np.zeros(1), max_range)


@pytest.mark.parametrize("kw", [dict(noise_std=0.1), dict(dropout=0.2), dict(noise_std=0.1, dropout=0.2)])
def test_noise_without_key_raises(kw):
    world = make_world(np.zeros((8, 8), bool))
    with pytest.raises(ValueError, match="key"):
        jr.sensors.lidar(world, np.array([0.2, 0.2, 0.0]), ANG64, 1.0, **kw)


# ------------------------------------------------------------------------------------------------
# hypothesis properties

PH = PW = 16
PRES = 0.05
PMAXB = PH * PW  # enough boxes for any 16x16 grid
PANG = np.linspace(-np.pi, np.pi, 32, endpoint=False).astype(np.float32)
PRMAX = 1.5


def _interior_hit(occ, res, pts, margin=1e-6):
    """Whether points lie inside a solid cell shrunk by `margin` (tolerates float32 edge rounding)."""
    boxes = ref.cell_boxes(occ, res)
    if boxes.shape[0] == 0:
        return np.zeros(pts.shape[0], bool)
    x, y = pts[:, 0:1], pts[:, 1:2]
    return ((x > boxes[:, 0] + margin) & (x < boxes[:, 2] - margin)
            & (y > boxes[:, 1] + margin) & (y < boxes[:, 3] - margin)).any(-1)


@PROP
@given(occ=hnp.arrays(bool, (PH, PW), elements=st.booleans()),
       x=st.floats(0.0, PW * PRES), y=st.floats(0.0, PH * PRES), th=st.floats(-4.0, 4.0),
       rmax=st.sampled_from([0.05, 0.4, PRMAX]))
def test_property_range_bounds_and_never_through_solid(occ, x, y, th, rmax):
    world = make_world(occ, res=PRES, max_boxes=PMAXB, max_objects=None)
    pose = np.array([x, y, th], np.float32)
    r = np.asarray(lidar_j(world, pose, PANG, rmax)).astype(np.float64)
    assert r.shape == (32,) and np.all(np.isfinite(r))
    assert np.all(r >= 0) and np.all(r <= np.float32(rmax))
    o = pose[:2].astype(np.float64)
    if _interior_hit(occ, PRES, o[None])[0]:
        np.testing.assert_array_equal(r, 0.0)
        return
    # a range never passes through (the interior of) a solid cell
    d = ref.beam_dirs(pose, PANG)
    back = np.maximum(r - 1e-4, 0.0)
    pts = o[None] + back[:, None] * d
    bad = _interior_hit(occ, PRES, pts)
    assert not bad.any(), f"beams {np.nonzero(bad)[0].tolist()} pass through a solid cell: ranges {r[bad].tolist()}"
    # and equals the exact reference. A pose within 1e-6 m of a grid line is ambiguous (the library's
    # float32 cell edges vs the reference's exact ones: on an edge or not, beams along the edge or not):
    # there any reference for the pose moved by up to 2e-6 m is accepted, beam by beam.
    want = ref.lidar_ref(occ, PRES, pose, PANG, rmax)
    off = np.abs(o / PRES - np.round(o / PRES)) * PRES
    if np.all(off > 1e-6):
        np.testing.assert_allclose(r, want, atol=TOL, rtol=0)
    else:
        alts = [ref.lidar_ref(occ, PRES, [o[0] + ex, o[1] + ey, pose[2]], PANG, rmax)
                for ex in (-2e-6, 0.0, 2e-6) for ey in (-2e-6, 0.0, 2e-6)]
        ok = np.any(np.abs(np.stack(alts) - r[None]) <= TOL, axis=0)
        assert ok.all(), f"beams {np.nonzero(~ok)[0].tolist()}: {r[~ok].tolist()} vs reference {want[~ok].tolist()}"


@PROP
@given(vertical=st.booleans(), k=st.integers(5, 34), a=st.integers(0, 15), length=st.integers(1, 25),
       side=st.sampled_from([-1.0, 1.0]), dist=st.floats(0.005, 1.2), u=st.floats(0.0, 1.0),
       along=st.floats(-1.0, 1.0), th=st.floats(-np.pi, np.pi), extra=st.integers(0, 2**31 - 1))
def test_property_one_cell_walls_are_never_missed(vertical, k, a, length, side, dist, u, along, th, extra):
    """A one-cell wall crossing the beam between the pose and max range: range <= distance to the wall."""
    occ = np.zeros((H, W), bool)
    b = min(a + length, W)
    if vertical:
        occ[a:b, k] = True  # x in [k res, (k+1) res], y in [a res, b res]
    else:
        occ[k, a:b] = True
    # some random clutter elsewhere (may only shorten ranges)
    rng = np.random.default_rng(extra)
    clutter = rng.random((H, W)) < 0.02
    occ |= clutter
    world = make_world(occ, max_boxes=256, max_objects=None)
    # the target: a point on the wall's face towards `side`, u along the wall's extent
    lo, hi = a * RES, b * RES
    face = (k + (1 if side > 0 else 0)) * RES
    s = lo + 1e-4 + u * (hi - lo - 2e-4)
    # the pose: `dist` metres off the face, shifted along the wall by up to 1 m (oblique beams)
    q_perp = face + side * dist
    q_along = s + along
    if vertical:
        target, pos = np.array([face, s]), np.array([q_perp, q_along])
    else:
        target, pos = np.array([s, face]), np.array([q_along, q_perp])
    assume(0.0 < pos[0] < W * RES and 0.0 < pos[1] < H * RES and not ref.point_in_solid(occ, RES, pos[None])[0])
    pose = np.array([pos[0], pos[1], th], np.float32)
    twall = float(np.hypot(*(target - pose[:2].astype(np.float64))))
    beam = np.float32(math.atan2(target[1] - pose[1], target[0] - pose[0]) - float(pose[2]))
    r = float(lidar_j(world, pose, np.array([beam], np.float32), 5.0)[0])
    assert r <= twall + TOL, f"wall at {twall:.4f} m missed: range {r:.4f}"


@pytest.mark.parametrize("max_range", [np.array([2.0, -1.0]), np.array([0.0, 3.0]), jnp.array([-1.0]),
                                       np.array([np.nan])], ids=["np(2,-1)", "np(0,3)", "jnp(-1)", "np(nan)"])
def test_array_max_range_must_be_positive(max_range):
    """A concrete array max_range with any element <= 0 (or NaN) is a ValueError naming max_range."""
    world = make_world(np.zeros((8, 8), bool))
    with pytest.raises(ValueError, match=r"max_range must be > 0"):
        jr.sensors.lidar(world, np.array([0.2, 0.2, 0.0]), ANG64[:1], max_range)


def test_traced_bad_max_range_gives_nan_not_zeros():
    """Under jit max_range is unknown when tracing: a traced value <= 0 gives NaN beams, a good one
    the same ranges as the concrete call."""
    world = make_world(np.zeros((8, 8), bool))
    pose = np.array([0.2, 0.2, 0.0])
    f = jax.jit(lambda m: jr.sensors.lidar(world, pose, ANG64, m))
    assert np.all(np.isnan(np.asarray(f(-1.0)))) and np.all(np.isnan(np.asarray(f(0.0))))
    np.testing.assert_array_equal(np.asarray(f(0.5)), np.asarray(jr.sensors.lidar(world, pose, ANG64, 0.5)))


@pytest.mark.parametrize("kw,match", [(dict(dropout=1.5), "dropout must be a probability in \\[0, 1\\], got 1.5"),
                                      (dict(dropout=-0.1), "dropout must be a probability"),
                                      (dict(noise_std=-0.01), "noise_std must be >= 0 metres, got -0.01"),
                                      (dict(noise_std=float("nan")), "noise_std must be >= 0")])
def test_bad_noise_parameters_are_named(kw, match):
    world = make_world(np.zeros((8, 8), bool))
    with pytest.raises(ValueError, match=match):
        jr.sensors.lidar(world, np.array([0.2, 0.2, 0.0]), ANG64, 1.0, key=jax.random.PRNGKey(0), **kw)

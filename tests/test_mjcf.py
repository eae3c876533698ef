"""`jaxrobot.worlds.mjcf.to_mjcf`: the XML loads in MuJoCo, has one geom per box / object / wall, and
CPU MuJoCo's `mj_ray` at lidar height agrees with `jaxrobot.sensors.lidar`."""
import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

import jaxrobot as jr  # noqa: E402
from jaxrobot.worlds.mjcf import (GROUP_DUMMY, GROUP_FLOOR, GROUP_OBJECTS, GROUP_STATIC,  # noqa: E402
                                  LIDAR_GEOMGROUP, num_geoms, to_mjcf)

RES = 0.05
Z = 0.25  # lidar height, metres
RMAX = 12.0


def _grid():
    """A 6 m x 4 m room: border walls, an L-shaped interior wall, a pillar, and a low (0.2 m) block."""
    h, w = 80, 120
    occ = np.zeros((h, w), bool)
    occ[:2], occ[-2:], occ[:, :2], occ[:, -2:] = True, True, True, True
    occ[10:50, 40:43] = True  # interior wall x 2.0-2.15, y 0.5-2.5
    occ[47:50, 43:70] = True  # its foot, y 2.35-2.5
    occ[60:66, 90:96] = True  # pillar x 4.5-4.8, y 3.0-3.3
    occ[20:24, 80:100] = True  # low block (0.2 m tall): below lidar height
    heights = np.where(occ, 2.5, 0.0)
    heights[20:24, 80:100] = 0.2
    return occ, heights


def _world(objects: bool):
    occ, heights = _grid()
    world = jr.worlds.from_grid(occ, RES, heights=heights)
    if objects:
        world = jr.worlds.add_objects(
            world, xy=[[1.0, 3.0], [3.3, 1.2], [5.0, 1.0], [1.2, 1.2]], radius=[0.15, 0.3, 0.1, 0.2],
            height=[0.6, 1.0, 0.5, 0.2], color=[[255, 0, 0], [0, 255, 0], [0, 0, 255], [9, 9, 9]],
            base=[0.0, 0.0, 0.0, 0.5])  # the last one floats above the lidar plane
    return world


POSES = np.array([[1.0, 1.0, 0.0], [3.0, 2.0, 0.7], [5.5, 3.7, -2.0], [0.4, 3.5, 1.57], [4.2, 0.6, 3.0],
                  [2.6, 3.0, -0.3]], np.float32)


def _model(world, floor=True):
    m = mujoco.MjModel.from_xml_string(to_mjcf(world, floor=floor))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    return m, d


def _mj_scan(m, d, pose, angles, z=Z, rmax=RMAX):
    gid = np.zeros(1, np.int32)
    out = []
    for a in angles:
        th = float(pose[2]) + float(a)
        r = mujoco.mj_ray(m, d, np.array([pose[0], pose[1], z], np.float64),
                          np.array([np.cos(th), np.sin(th), 0.0]), np.array(LIDAR_GEOMGROUP, np.uint8), 1, -1, gid)
        out.append(rmax if r < 0 else min(r, rmax))
    return np.array(out)


def _type_counts(m):
    t = np.asarray(m.geom_type)
    return {"box": int((t == mujoco.mjtGeom.mjGEOM_BOX).sum()),
            "cylinder": int((t == mujoco.mjtGeom.mjGEOM_CYLINDER).sum()),
            "plane": int((t == mujoco.mjtGeom.mjGEOM_PLANE).sum()),
            "sphere": int((t == mujoco.mjtGeom.mjGEOM_SPHERE).sum())}


@pytest.mark.parametrize("objects", [False, True])
def test_loads_with_right_geom_counts_and_groups(objects):
    world = _world(objects)
    nb = int(np.asarray(world.box_valid).sum())
    no = int(np.asarray(world.obj_valid).sum())
    assert no == (4 if objects else 0)
    m, _ = _model(world)
    assert _type_counts(m) == {"box": nb + 4, "cylinder": no, "plane": 1, "sphere": 1}
    c = num_geoms(world)
    assert c["box"] + c["wall"] == nb + 4 and c["cylinder"] == no
    assert m.nv == 6  # the dummy free body: mjx needs >= 1 dof
    groups = np.asarray(m.geom_group)
    t = np.asarray(m.geom_type)
    assert set(groups[t == mujoco.mjtGeom.mjGEOM_BOX]) == {GROUP_STATIC}
    assert set(groups[t == mujoco.mjtGeom.mjGEOM_PLANE]) == {GROUP_FLOOR}
    assert set(groups[t == mujoco.mjtGeom.mjGEOM_SPHERE]) == {GROUP_DUMMY}
    if objects:
        assert set(groups[t == mujoco.mjtGeom.mjGEOM_CYLINDER]) == {GROUP_OBJECTS}
    assert LIDAR_GEOMGROUP[GROUP_FLOOR] == 0 and LIDAR_GEOMGROUP[GROUP_DUMMY] == 0
    assert LIDAR_GEOMGROUP[GROUP_STATIC] == 1 and LIDAR_GEOMGROUP[GROUP_OBJECTS] == 1


def test_box_and_cylinder_placement():
    world = _world(True)
    m, d = _model(world)
    boxes = np.asarray(world.boxes)
    for k in np.flatnonzero(np.asarray(world.box_valid)):
        g = m.geom(f"box{k}")
        x0, y0, x1, y1 = boxes[k]
        np.testing.assert_allclose(g.size, [(x1 - x0) / 2, (y1 - y0) / 2, float(world.box_height[k]) / 2], atol=1e-6)
        np.testing.assert_allclose(d.geom(f"box{k}").xpos, [(x0 + x1) / 2, (y0 + y1) / 2, float(world.box_height[k]) / 2],
                                   atol=1e-6)
    g = m.geom("obj3")
    np.testing.assert_allclose(g.size[:2], [0.2, 0.1], atol=1e-6)
    np.testing.assert_allclose(d.geom("obj3").xpos, [1.2, 1.2, 0.6], atol=1e-6)
    np.testing.assert_allclose(m.geom("obj0").rgba, [1, 0, 0, 1], atol=1e-6)


def test_padding_skipped_floor_optional_and_batched_rejected():
    world = jr.worlds.pad_world(_world(True), max_boxes=64, max_objects=10)
    m, _ = _model(world, floor=False)
    nb = int(np.asarray(world.box_valid).sum())
    assert _type_counts(m) == {"box": nb + 4, "cylinder": 4, "plane": 0, "sphere": 1}
    batched = jr.worlds.stack_worlds([world, world])
    with pytest.raises(ValueError):
        to_mjcf(batched)


@pytest.mark.parametrize("objects", [False, True])
def test_mj_ray_matches_lidar(objects):
    world = _world(objects)
    m, d = _model(world)
    angles = np.asarray(jr.sensors.uniform_angles(64))
    ours_h = np.asarray(jr.sensors.lidar(world, POSES, angles, RMAX, height=Z))
    for i, p in enumerate(POSES):
        ref = _mj_scan(m, d, p, angles)
        np.testing.assert_allclose(ours_h[i], ref, atol=1e-3, err_msg=f"pose {p}")
    if objects:
        # the low block and the floating cylinder do matter: without `height` the lidar sees them
        ours_all = np.asarray(jr.sensors.lidar(world, POSES, angles, RMAX))
        assert np.any(np.abs(ours_all - ours_h) > 0.05)


def test_mj_ray_sees_full_height_scene_like_default_lidar():
    """At a height every primitive spans, mj_ray equals the lidar's default (height=None) scan."""
    occ, _ = _grid()
    world = jr.worlds.add_objects(jr.worlds.from_grid(occ, RES), xy=[[1.0, 3.0], [3.3, 1.2]], radius=[0.15, 0.3],
                                  height=[0.6, 1.0], color=[[255, 0, 0], [0, 255, 0]])
    m, d = _model(world)
    angles = np.asarray(jr.sensors.uniform_angles(64))
    ours = np.asarray(jr.sensors.lidar(world, POSES, angles, 8.0))
    for i, p in enumerate(POSES):
        np.testing.assert_allclose(ours[i], _mj_scan(m, d, p, angles, rmax=8.0), atol=1e-3)


def test_boundary_walls_stand_for_the_grids_outside():
    """A grid without border cells: the lidar's beams leave the grid and stop at its edge; so do mj_ray's
    at the four boundary walls."""
    occ = np.zeros((40, 60), bool)
    occ[10:20, 30:33] = True
    world = jr.worlds.from_grid(occ, RES)
    m, d = _model(world)
    angles = np.asarray(jr.sensors.uniform_angles(64))
    gid = np.zeros(1, np.int32)
    hit = set()
    for p in np.array([[0.5, 0.5, 0.3], [2.9, 1.9, -1.0], [1.0, 1.5, 2.0]], np.float32):
        ours = np.asarray(jr.sensors.lidar(world, p, angles, 8.0))
        np.testing.assert_allclose(ours, _mj_scan(m, d, p, angles, rmax=8.0), atol=1e-3)
        for a in angles:
            th = float(p[2] + a)
            mujoco.mj_ray(m, d, np.array([p[0], p[1], Z], np.float64), np.array([np.cos(th), np.sin(th), 0.0]),
                          np.array(LIDAR_GEOMGROUP, np.uint8), 1, -1, gid)
            hit.add(m.geom(int(gid[0])).name)
    assert {"wall_west", "wall_east", "wall_south", "wall_north"} <= hit


def test_mjx_ray_runs_on_the_export_and_matches_lidar_without_objects():
    """mjx.ray (which ignores cylinders) on the export of an object-free world equals our lidar."""
    jax = pytest.importorskip("jax")
    mjx = pytest.importorskip("mujoco.mjx")
    import jax.numpy as jnp

    world = _world(False)
    m, dc = _model(world)
    mx = mjx.put_model(m)
    d = mjx.put_data(m, dc)  # CPU mj_forward's geom poses (mjx.forward would take long to compile)
    angles = np.asarray(jr.sensors.uniform_angles(16))
    p = POSES[1]
    vecs = jnp.asarray(np.stack([np.cos(p[2] + angles), np.sin(p[2] + angles), np.zeros_like(angles)], -1), jnp.float32)
    pnt = jnp.asarray([p[0], p[1], Z], jnp.float32)
    dist, _ = jax.vmap(lambda v: mjx.ray(mx, d, pnt, v, geomgroup=LIDAR_GEOMGROUP))(vecs)
    ours = np.asarray(jr.sensors.lidar(world, p, angles, RMAX, height=Z))
    np.testing.assert_allclose(np.minimum(np.asarray(dist), RMAX), ours, atol=1e-3)

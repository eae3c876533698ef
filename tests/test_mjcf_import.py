"""`jaxrobot.worlds.from_mjcf`, the `mjcf` generator and `jaxrobot.sensors.mjx_ray.lidar_mjx`.

References: the World a scene was exported from (`to_mjcf` round trip: exact boxes / objects / extent,
lidar scans within 1 mm over random worlds), CPU MuJoCo's `mj_ray` on the same scene (hand-written
scenes, the MJX back end, both back ends combined)."""
import os

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

mujoco = pytest.importorskip("mujoco")

import jaxrobot as jr  # noqa: E402
from _hyp import examples  # noqa: E402
from jaxrobot.worlds.clearance import clearance  # noqa: E402
from jaxrobot.worlds.mjcf import from_mjcf, to_mjcf  # noqa: E402

RES = 0.05
ARRAYS = ("boxes", "box_height", "box_color", "box_valid", "obj_xy", "obj_radius", "obj_height", "obj_base",
          "obj_color", "obj_target", "obj_valid", "occupancy", "heights")


def _same_world(a, b):
    assert a.resolution == b.resolution and a.extent == b.extent
    for f in ARRAYS:
        x, y = np.asarray(getattr(a, f)), np.asarray(getattr(b, f))
        assert x.shape == y.shape, f
        np.testing.assert_array_equal(x, y, err_msg=f)
    # colours of solid cells (free cells carry no colour in MJCF)
    occ = np.asarray(a.occupancy)
    np.testing.assert_array_equal(np.asarray(a.colors)[occ], np.asarray(b.colors)[occ])


def _mj_scan(m, d, pnt_xy, theta, angles, z, rmax, group=None):
    gid = np.zeros(1, np.int32)
    g = None if group is None else np.array(group, np.uint8)
    out = []
    for a in np.asarray(angles, np.float64):
        th = float(theta) + a
        r = mujoco.mj_ray(m, d, np.array([pnt_xy[0], pnt_xy[1], z], np.float64),
                          np.array([np.cos(th), np.sin(th), 0.0]), g, 1, -1, gid)
        out.append(rmax if r < 0 else min(r, rmax))
    return np.array(out)


def test_round_trip_is_exact_and_errors_name_the_problem(tmp_path):
    """to_mjcf -> from_mjcf gives the same World (boxes, objects, targets, slots, extent); bad input raises."""
    world, _ = jr.worlds.make_generator("t_maze").make(1)
    world = jr.worlds.add_objects(world, xy=[[0.7, 0.4], [9.5, 9.5]], radius=[0.1, 0.2], height=[0.3, 0.4],
                                  color=[[1, 2, 3], [250, 128, 7]], base=[0.5, 0.0])
    world = jr.worlds.pad_world(world, max_boxes=12, max_objects=5)
    xml = to_mjcf(world)
    _same_world(world, from_mjcf(xml))
    path = tmp_path / "scene.xml"
    path.write_text(xml)
    _same_world(world, from_mjcf(path))
    _same_world(world, from_mjcf(str(path), others="return")[0])

    with pytest.raises(FileNotFoundError, match="nowhere.xml"):
        from_mjcf(tmp_path / "nowhere.xml")
    bad = tmp_path / "broken.xml"
    bad.write_text("<mujoco><worldbody><geom type='box'")
    with pytest.raises(ValueError, match="broken.xml"):
        from_mjcf(bad)
    with pytest.raises(ValueError, match="others"):
        from_mjcf(xml, others="keep")
    with pytest.raises(ValueError, match="max_boxes"):
        from_mjcf(xml, max_boxes=1)
    with pytest.raises(ValueError, match="nosuch"):
        from_mjcf(xml, targets=["nosuch"])
    scene = ("<mujoco><worldbody><geom type='plane' size='5 5 .1'/><geom name='ball' type='sphere' pos='1 1 .3' "
             "size='.2'/><body pos='2 0 0' euler='0 0 0.3'><geom type='box' pos='0 0 .5' size='.2 .2 .5'/></body>"
             "</worldbody></mujoco>")
    with pytest.raises(ValueError, match=r"'ball' \(sphere.*geom 2 \(box.*others='return'"):
        from_mjcf(scene)


HAND = """<mujoco model="hand">
  <compiler angle="degree"/>
  <default><geom rgba="0.2 0.4 0.6 1"/><default class="tall"><geom type="box" size="0.1 1 1.25"/></default></default>
  <asset><material name="red" rgba="1 0 0 1"/></asset>
  <worldbody>
    <geom name="floor" type="plane" size="10 10 0.1"/>
    <include file="walls.xml"/>
    <body name="shelf" pos="1 1 0">
      <body pos="0.5 0 0" euler="0 0 90">
        <geom name="shelf_box" type="box" pos="0 0 0.4" size="0.5 0.1 0.4"/>
      </body>
    </body>
    <geom name="low" type="box" pos="-1 -1 0.1" size="0.3 0.2 0.1" rgba="0.5 0.5 0.5 1" material="red"/>
    <geom name="post" type="cylinder" pos="-1.5 1.5 0.5" size="0.15 0.5" rgba="0 1 0 1"/>
    <geom name="lamp" type="cylinder" pos="1.2 -1.2 1.0" size="0.1 0.2" euler="180 0 0"/>
  </worldbody>
</mujoco>
"""
WALLS = """<mujoco>
  <geom name="w_w" class="tall" pos="-2.9 0 1.25" size="0.1 3 1.25"/>
  <geom name="w_e" class="tall" pos="2.9 0 1.25" size="0.1 3 1.25"/>
  <geom name="w_s" class="tall" pos="0 -2.9 1.25" size="2.8 0.1 1.25"/>
  <geom name="w_n" class="tall" pos="0 2.9 1.25" size="2.8 0.1 1.25"/>
</mujoco>
"""


def _hand_scene(tmp_path, extra=""):
    (tmp_path / "walls.xml").write_text(WALLS)
    p = tmp_path / "hand.xml"
    p.write_text(HAND.replace("  </worldbody>", extra + "  </worldbody>"))
    return p


@pytest.mark.slow
def test_hand_written_scene_loads_and_matches_mj_ray(tmp_path):
    """Includes, defaults, nested rotated bodies, materials: the World's lidar equals mj_ray on the scene."""
    p = _hand_scene(tmp_path)
    world, others = from_mjcf(p, others="return")
    assert len(others) == 0
    np.testing.assert_allclose(others.origin, [-3.0, -3.0])  # the walls' bounding box
    assert world.extent == pytest.approx((6.0, 6.0)) and world.resolution == 0.05
    assert int(np.asarray(world.obj_valid).sum()) == 2  # post, then the upside-down lamp (still upright)
    np.testing.assert_allclose(np.asarray(world.obj_xy), [[1.5, 4.5], [4.2, 1.8]], atol=1e-6)
    np.testing.assert_allclose(np.asarray(world.obj_base), [0.0, 0.8], atol=1e-6)
    np.testing.assert_array_equal(np.asarray(world.obj_color), [[0, 255, 0], [51, 102, 153]])
    occ = np.asarray(world.occupancy)
    hts = np.asarray(world.heights)
    i, j = int((1.0 + 3) / RES), int((1.5 + 3) / RES)  # the shelf turned by 90 deg: x 1.4-1.6, y 0.5-1.5
    assert occ[i, j] and hts[i, j] == pytest.approx(0.8)
    assert not occ[int((1.0 + 3) / RES), int((1.8 + 3) / RES)]
    i, j = int((-1.0 + 3) / RES), int((-1.0 + 3) / RES)
    np.testing.assert_array_equal(np.asarray(world.colors)[i, j], [255, 0, 0])  # material colour
    np.testing.assert_array_equal(np.asarray(world.colors)[0, 0], [51, 102, 153])  # default class colour
    m = mujoco.MjModel.from_xml_path(str(p))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    angles = np.asarray(jr.sensors.uniform_angles(90))
    for x, y, th in [(0.0, 0.0, 0.3), (-2.0, 2.0, -1.0), (2.2, -2.2, 2.0), (-0.5, -1.8, 0.0)]:
        for z, hgt in ((0.15, 0.15), (0.9, 0.9), (1.1, 1.1)):
            ours = np.asarray(jr.sensors.lidar(world, np.array([x + 3, y + 3, th], np.float32), angles, 8.0,
                                               height=hgt))
            ref = _mj_scan(m, d, (x, y), th, angles, z, 8.0)
            np.testing.assert_allclose(ours, ref, atol=1e-3, err_msg=f"pose {(x, y, th)} z {z}")


@pytest.mark.slow
def test_others_reject_return_ignore(tmp_path):
    extra = ("    <geom name='ball' type='sphere' pos='0 1 0.3' size='0.2'/>\n"
             "    <geom name='pipe' type='capsule' pos='-1 0 0.3' size='0.1 0.4' euler='90 0 0'/>\n"
             "    <geom name='tilted' type='box' pos='0 -1 0.3' size='0.2 0.2 0.3' euler='0 0 30'/>\n"
             "    <geom name='log' type='cylinder' pos='1 -2 0.2' size='0.1 0.5' euler='90 0 0'/>\n"
             "    <geom name='table_top' type='box' pos='-2 -2 0.7' size='0.3 0.3 0.02'/>\n"
             "    <geom type='ellipsoid' pos='2 2 0.5' size='0.1 0.2 0.3'/>\n")
    p = _hand_scene(tmp_path, extra)
    with pytest.raises(ValueError) as e:
        from_mjcf(p)
    msg = str(e.value)
    for part in ("hand.xml", "'ball' (sphere", "'pipe' (capsule", "'tilted' (box", "'log' (cylinder",
                 "'table_top' (box: a box floating", "ellipsoid", "others='return'"):
        assert part in msg, part
    world, others = from_mjcf(p, others="return")
    assert others.names[:5] == ("ball", "pipe", "tilted", "log", "table_top")
    assert others.types == ("sphere", "capsule", "box", "cylinder", "box", "ellipsoid")
    assert others.names[5].startswith("geom ")
    np.testing.assert_array_equal(others.geom_ids, [mujoco.mj_name2id(others.model, mujoco.mjtObj.mjOBJ_GEOM, n)
                                                    for n in others.names[:5]] + [others.geom_ids[5]])
    assert others.geomgroup == (1, 0, 0, 0, 0, 0)
    ignored = from_mjcf(p, others="ignore")
    _same_world(world, ignored)
    (tmp_path / "plain").mkdir()
    plain = from_mjcf(_hand_scene(tmp_path / "plain"))  # the others widen no bounding box here
    _same_world(plain, ignored)


@pytest.mark.slow
def test_padding_and_stacking(tmp_path):
    p = _hand_scene(tmp_path)
    w0 = from_mjcf(p)
    nb = int(np.asarray(w0.box_valid).sum())
    assert w0.num_boxes == nb and w0.num_objects == 2  # exactly what the scene needs
    a = from_mjcf(p, max_boxes=nb + 5, max_objects=4)
    b = from_mjcf(to_mjcf(w0), max_boxes=nb + 5, max_objects=4)
    stacked = jr.worlds.stack_worlds([a, b])
    assert stacked.boxes.shape == (2, nb + 5, 4) and stacked.obj_xy.shape == (2, 4, 2)
    with pytest.raises(ValueError, match="max_objects"):
        from_mjcf(p, max_objects=1)
    # a coarser grid from the same file
    c = from_mjcf(p, resolution=0.1)
    assert c.shape == (60, 60) and c.extent == pytest.approx((6.0, 6.0))


def _random_world(draw_seed: int, kind: str):
    rng = np.random.default_rng(draw_seed)
    if kind in ("t_maze", "rooms"):
        world, _ = jr.worlds.make_generator(kind).make(draw_seed)
        return world
    h, w = int(rng.integers(3, 40)), int(rng.integers(3, 40))
    occ = rng.random((h, w)) < rng.uniform(0.05, 0.5)
    hts = np.where(occ, rng.choice([0.2, 0.5, 1.0, 2.5], size=(h, w)), 0.0)
    cols = rng.choice(np.array([[200, 200, 200], [10, 20, 30], [255, 0, 128]]), size=(h, w))
    res = float(rng.choice([0.05, 0.1, 0.25]))
    world = jr.worlds.from_grid(occ, res, heights=hts, colors=cols)
    k = int(rng.integers(0, 5))
    if k:
        wx, wy = world.extent
        world = jr.worlds.add_objects(
            world, xy=rng.uniform(-0.2, 1.1, (k, 2)) * [wx, wy], radius=rng.uniform(0.02, 0.4, k),
            height=rng.uniform(0.05, 1.5, k), color=rng.integers(0, 256, (k, 3)), base=rng.choice([0.0, 0.3], k),
            is_target=rng.random(k) < 0.5)
    return jr.worlds.pad_world(world, max_boxes=world.num_boxes + int(rng.integers(0, 3)),
                               max_objects=world.num_objects + int(rng.integers(0, 2)))


@pytest.mark.slow
@settings(max_examples=examples(24), deadline=None)
@given(seed=st.integers(0, 10_000), kind=st.sampled_from(["grid", "grid", "t_maze", "rooms"]),
       z=st.sampled_from([None, 0.1, 0.4, 2.0]))
def test_round_trip_gives_the_same_scans(seed, kind, z):
    """For random worlds (random grids with objects, generator worlds) from_mjcf(to_mjcf(world)) scans
    within 1 mm of the world at random poses (and is in fact the same World)."""
    world = _random_world(seed, kind)
    back = from_mjcf(to_mjcf(world))
    _same_world(world, back)
    rng = np.random.default_rng(seed + 1)
    wx, wy = world.extent
    poses = np.stack([rng.uniform(0, wx, 16), rng.uniform(0, wy, 16), rng.uniform(-np.pi, np.pi, 16)], -1)
    angles = jr.sensors.uniform_angles(48)
    a = np.asarray(jr.sensors.lidar(world, poses.astype(np.float32), angles, 10.0, height=z))
    b = np.asarray(jr.sensors.lidar(back, poses.astype(np.float32), angles, 10.0, height=z))
    np.testing.assert_allclose(a, b, atol=1e-3)


MJX_SCENE = """<mujoco>
  <asset><mesh name="tet" vertex="0 0 0  0.6 0 0  0 0.6 0  0 0 0.8"/></asset>
  <worldbody>
    <geom name="floor" type="plane" size="6 6 0.1"/>
    <geom name="ball" type="sphere" pos="2 0.25 0.3" size="0.3"/>
    <geom name="pipe" type="capsule" pos="-2 0 0.3" size="0.2 0.6" euler="0 1.57 0.4"/>
    <geom name="egg" type="ellipsoid" pos="0.2 -2 0.3" size="0.2 0.5 0.4" euler="0 0 0.5"/>
    <geom name="crate" type="box" pos="1.6 1.6 0.3" size="0.2 0.5 0.4" euler="0.2 0.1 0.5"/>
    <geom name="tet" type="mesh" mesh="tet" pos="-1.5 1.8 0"/>
    <geom name="post" type="cylinder" pos="0 2 0.3" size="0.3 0.3" group="3"/>
    <body name="bot" pos="0 0 0.3"><freejoint/><geom name="bot" type="sphere" size="0.1" rgba="1 1 1 1"/></body>
  </worldbody>
</mujoco>"""


@pytest.mark.slow
def test_lidar_mjx_matches_mj_ray_jit_and_vmap():
    """lidar_mjx (mjx.ray) against CPU mj_ray: spheres, capsules, ellipsoids, a tilted box and a mesh;
    jitted, over a batch of poses and under vmap; the robot's own body excluded; cylinders refused."""
    import jax
    from mujoco import mjx

    from jaxrobot.sensors.mjx_ray import lidar_mjx

    m = mujoco.MjModel.from_xml_string(MJX_SCENE)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    mx, dx = mjx.put_model(m), mjx.put_data(m, d)
    group = (1, 0, 0, 0, 0, 0)  # everything but the cylinder
    bot = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "bot")
    angles = np.asarray(jr.sensors.uniform_angles(64))
    poses = np.array([[0.0, 0.0, 0.0], [0.5, 0.4, 1.0], [-0.8, -0.6, -2.0], [1.0, -1.0, 2.5]], np.float32)
    f = jax.jit(lambda p: lidar_mjx(mx, dx, p, angles, 5.0, z=0.3, geomgroup=group, bodyexclude=bot))
    ours = np.asarray(f(poses))
    assert ours.shape == (4, 64)
    hits = 0
    for i, p in enumerate(poses):
        gid = np.zeros(1, np.int32)
        ref = []
        for a in angles:
            th = float(p[2] + a)
            r = mujoco.mj_ray(m, d, np.array([p[0], p[1], 0.3]), np.array([np.cos(th), np.sin(th), 0.0]),
                              np.array(group, np.uint8), 1, bot, gid)
            ref.append(5.0 if r < 0 else min(r, 5.0))
        ref = np.array(ref)
        hits += int((ref < 5.0).sum())
        np.testing.assert_allclose(ours[i], ref, atol=1e-3, err_msg=f"pose {p}")
    assert hits > 20
    vm = np.asarray(jax.jit(jax.vmap(lambda p: lidar_mjx(mx, dx, p, angles, 5.0, z=0.3, geomgroup=group,
                                                         bodyexclude=bot)))(poses))
    np.testing.assert_allclose(vm, ours, atol=1e-6)
    with pytest.raises(ValueError, match=r"'post' \(geom 6\): cylinder"):
        lidar_mjx(mx, dx, poses, angles, 5.0, z=0.3)
    with pytest.raises(ValueError, match="geomgroup"):
        lidar_mjx(mx, dx, poses, angles, 5.0, geomgroup=(1, 0))


@pytest.mark.slow
def test_world_lidar_and_mjx_ray_together_equal_mj_ray(tmp_path):
    """from_mjcf(others="return"): min(lidar(world), lidar_mjx(others)) equals mj_ray on the whole scene."""
    from mujoco import mjx

    from jaxrobot.sensors.mjx_ray import lidar_mjx

    extra = ("    <geom name='ball' type='sphere' pos='0 1 0.3' size='0.2'/>\n"
             "    <geom name='pipe' type='capsule' pos='-1 0 0.3' size='0.1 0.4' euler='90 0 0'/>\n"
             "    <geom name='tilted' type='box' pos='0 -1 0.3' size='0.2 0.2 0.3' euler='0 0 30'/>\n")
    p = _hand_scene(tmp_path, extra)
    world, others = from_mjcf(p, others="return")
    mx, dx = mjx.put_model(others.model), mjx.put_data(others.model, others.data)
    angles = np.asarray(jr.sensors.uniform_angles(72))
    poses = np.array([[3.0, 3.0, 0.0], [2.2, 4.6, -1.0], [1.2, 2.0, 0.5]], np.float32)  # World frame
    z = 0.3
    ours = np.minimum(np.asarray(jr.sensors.lidar(world, poses, angles, 8.0, height=z)),
                      np.asarray(lidar_mjx(mx, dx, poses, angles, 8.0, z=z, origin=others.origin,
                                           unsupported="ignore")))
    for i, q in enumerate(poses):
        ref = _mj_scan(others.model, others.data, q[:2] + others.origin, q[2], angles, z, 8.0)
        np.testing.assert_allclose(ours[i], ref, atol=1e-3, err_msg=f"pose {q}")


@pytest.mark.slow
def test_mjcf_generator_and_tmaze_search_on_a_scene(tmp_path):
    """make_generator("mjcf", path=...) draws start poses with the robot's clearance; TMazeSearch takes
    `world: mjcf` with `world_options: {path: ...}` (a target named by `targets`) and runs a step."""
    import jax
    import jax.numpy as jnp

    p = _hand_scene(tmp_path)
    gen = jr.worlds.make_generator("mjcf", path=str(p), targets=("post",), robot_radius=0.2)
    bank = gen.bank(3, seed=5)
    assert bank.starts.shape == (3, 32, 3)
    for k in range(3):
        world = bank.world(k)
        assert bool(world.obj_target[0]) and not bool(world.obj_target[1])
        c = np.asarray(clearance(world, bank.starts[k, :, :2]))
        assert np.all(c >= 0.2)
    assert not np.array_equal(np.asarray(bank.starts[0]), np.asarray(bank.starts[1]))
    with pytest.raises(FileNotFoundError, match="missing.xml"):
        jr.worlds.make_generator("mjcf", path=str(tmp_path / "missing.xml")).bank(1)
    with pytest.raises(ValueError, match="path"):
        jr.worlds.make_generator("mjcf").bank(1)
    with pytest.raises(ValueError, match="no free start pose"):
        jr.worlds.make_generator("mjcf", path=str(p), robot_radius=3.0).bank(1)
    # an exported world is a scene too: the target flags travel in the file
    src, _ = jr.worlds.make_generator("t_maze").make(0)
    q = tmp_path / "tmaze.xml"
    q.write_text(to_mjcf(src))
    env = jr.envs.make("TMazeSearch", world="mjcf", world_options={"path": str(q)}, bank_size=2)
    assert env.bank.worlds.obj_target.shape == (2, 1) and bool(env.bank.worlds.obj_target[0, 0])
    state = env.reset(jax.random.PRNGKey(0))
    state = env.step(state, jnp.zeros(2))
    assert state.obs.shape == (22,) and np.all(np.isfinite(np.asarray(state.obs)))
    assert os.path.exists(q)


# a room whose box faces are all off the 0.05 m grid (faces at x = 0.123 m, ...): table legs 4 cm wide,
# a shelf turned by 90 deg, a crate, a low slab, a cylinder; the floor in group 1
OFF_GRID = """<mujoco>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1" group="1"/>
    <geom name="w_w" type="box" pos="-2.037 0.011 1.2" size="0.1 2.2 1.2"/>
    <geom name="w_e" type="box" pos="2.013 0.011 1.2" size="0.1 2.2 1.2"/>
    <geom name="w_s" type="box" pos="-0.012 -2.089 1.2" size="2.125 0.1 1.2"/>
    <geom name="w_n" type="box" pos="-0.012 2.111 1.2" size="2.125 0.1 1.2"/>
    <geom name="leg0" type="box" pos="0.143 0.517 0.36" size="0.02 0.02 0.36" rgba="0.6 0.3 0.1 1"/>
    <geom name="leg1" type="box" pos="0.943 0.517 0.36" size="0.02 0.02 0.36" rgba="0.6 0.3 0.1 1"/>
    <geom name="leg2" type="box" pos="0.143 1.137 0.36" size="0.02 0.02 0.36" rgba="0.6 0.3 0.1 1"/>
    <geom name="shelf" type="box" pos="-1.2345 1.0021 0.61" size="0.3137 0.1211 0.61" euler="0 0 90"/>
    <geom name="crate" type="box" pos="-0.777 -1.013 0.2" size="0.2017 0.1733 0.2" rgba="0.2 0.7 0.2 1"/>
    <geom name="slab" type="box" pos="1.311 -0.903 0.05" size="0.4 0.233 0.05"/>
    <geom name="bin" type="cylinder" pos="-0.4 0.3 0.3" size="0.127 0.3"/>
  </worldbody>
</mujoco>"""
OFF_GRID_POSES = [(0.0, 0.0, 0.3), (0.55, 0.83, 1.9), (-0.5, -0.4, -2.2), (1.5, 1.5, -2.5), (-1.6, -1.5, 0.7),
                  (0.5, -1.6, 1.2)]  # MuJoCo frame, free space


def _posed(xml):
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    return m, d


def test_off_grid_boxes_stay_exact_and_the_lidar_matches_mj_ray():
    """Boxes whose faces lie off the grid are World boxes with the scene's faces (not cells), the grid
    marks exactly the cells they overlap, and the lidar equals mj_ray within 1 mm on every beam
    (6 poses x 90 beams x 3 heights; rasterised at 0.05 m the same scene was off by up to 3 m)."""
    world, others = from_mjcf(OFF_GRID, others="return")
    m, d = _posed(OFF_GRID)
    org = others.origin
    np.testing.assert_allclose(org, [-2.137, -2.189], atol=1e-9)
    nb = int(np.asarray(world.box_valid).sum())
    assert nb == world.num_boxes == 10
    box_ids = [g for g in range(m.ngeom) if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX]
    for k, g in enumerate(box_ids):  # scene order; faces from MuJoCo's posed geom (the shelf turned)
        half = np.abs(d.geom_xmat[g].reshape(3, 3)) @ m.geom_size[g]
        lo, hi = d.geom_xpos[g] - half, d.geom_xpos[g] + half
        want = np.array([lo[0] - org[0], lo[1] - org[1], hi[0] - org[0], hi[1] - org[1]])
        np.testing.assert_allclose(np.asarray(world.boxes[k]), want, atol=2e-6, err_msg=m.geom(g).name)
        assert float(world.box_height[k]) == pytest.approx(hi[2], abs=1e-6)
    leg = np.asarray(world.boxes[4])
    assert leg[2] - leg[0] == pytest.approx(0.04, abs=1e-6)  # a 4 cm leg stays 4 cm
    # occupancy: a cell is solid exactly when it overlaps a box (with positive area)
    h, w = world.shape
    jj, ii = np.meshgrid(np.arange(w), np.arange(h))
    cover = np.zeros((h, w), bool)
    for x0, y0, x1, y1 in np.asarray(world.boxes, np.float64):
        cover |= (jj * RES < x1 - 1e-6) & ((jj + 1) * RES > x0 + 1e-6) & (ii * RES < y1 - 1e-6) & ((ii + 1) * RES > y0 + 1e-6)
    np.testing.assert_array_equal(np.asarray(world.occupancy), cover)
    angles = np.asarray(jr.sensors.uniform_angles(90))
    errs = []
    for z in (0.07, 0.3, 0.9):
        for x, y, th in OFF_GRID_POSES:
            ours = np.asarray(jr.sensors.lidar(world, np.array([x - org[0], y - org[1], th], np.float32), angles, 8.0,
                                               height=z))
            ref = _mj_scan(m, d, (x, y), th, angles, z, 8.0, group=(1, 0, 0, 0, 0, 0))
            errs.append(np.abs(ours - ref))
    errs = np.concatenate(errs)
    assert errs.max() < 1e-3, f"max error {errs.max() * 1e3:.3f} mm"
    assert np.mean(errs < 8.0) > 0.5  # most beams hit something


def _mj_depth(m, d, cam, xyz, theta):
    """(H, W) z-depth of a `Camera` at MuJoCo point xyz, heading theta, by mj_ray (the camera's
    documented pixel rays: d = fwd + a left + b up, so the ray parameter is the z-depth); 0 for none."""
    p, c, s = cam.pitch, np.cos(theta), np.sin(theta)
    fwd = np.array([np.cos(p) * c, np.cos(p) * s, np.sin(p)])
    left = np.array([-s, c, 0.0])
    up = np.array([-np.sin(p) * c, -np.sin(p) * s, np.cos(p)])
    f = cam.width / 2 / np.tan(cam.hfov / 2)
    out = np.zeros((cam.height, cam.width))
    gid = np.zeros(1, np.int32)
    for r in range(cam.height):
        for col in range(cam.width):
            v = fwd - (col + 0.5 - cam.width / 2) / f * left - (r + 0.5 - cam.height / 2) / f * up
            n = np.linalg.norm(v)
            t = mujoco.mj_ray(m, d, np.asarray(xyz, np.float64), v / n, None, 1, -1, gid)
            out[r, col] = 0.0 if t < 0 or t / n > cam.max_depth else t / n
    return out


def test_off_grid_boxes_camera_depth_matches_mj_ray():
    """The camera's z-depth of the off-grid scene equals mj_ray's per pixel within 1 mm (16 x 12, 3 poses)."""
    import jax

    world, others = from_mjcf(OFF_GRID, others="return")
    m, d = _posed(OFF_GRID)
    cam = jr.sensors.Camera(width=16, height=12, hfov=1.2, z=0.3, pitch=-0.25, max_depth=8.0)
    render = jax.jit(lambda p: jr.sensors.render(world, p, cam).depth)
    for x, y, th in OFF_GRID_POSES[:3]:
        ours = np.asarray(render(np.array([x - others.origin[0], y - others.origin[1], th], np.float32)))
        ref = _mj_depth(m, d, cam, (x, y, cam.z), th)
        np.testing.assert_allclose(ours, ref, atol=1e-3, err_msg=f"pose {(x, y, th)}")


def test_more_boxes_than_slots_are_rasterised_with_a_warning():
    """Two boxes into one slot: rasterised (faces rounded to the grid) and merged, with a RasterWarning
    giving the area added / removed and the largest face shift, numbers worked out by hand below."""
    xml = ("<mujoco><worldbody>"
           "<geom type='box' pos='0.256 0.255 0.5' size='0.244 0.235 0.5'/>"  # x 0.012-0.5, y 0.02-0.49
           "<geom type='box' pos='0.7565 0.255 0.5' size='0.2565 0.235 0.5'/>"  # x 0.5-1.013
           "</worldbody></mujoco>")
    exact = from_mjcf(xml)
    assert exact.num_boxes == 2 and int(np.asarray(exact.box_valid).sum()) == 2
    with pytest.warns(jr.worlds.RasterWarning) as rec:
        world = from_mjcf(xml, max_boxes=1)
    # World frame (origin 0.012, 0.02): the union is [0, 1.001] x [0, 0.47]; rounded to the grid it is
    # [0, 1.0] x [0, 0.45] (0.47 / 0.05 = 9.4 -> 9 cells): nothing added, 1.001 * 0.47 - 0.45 m^2
    # removed; the largest shift is the north face, 0.02 m (the shared face moves 0.012 m)
    msg = str(rec[0].message)
    assert "2 boxes but max_boxes=1" in msg and "merged into 1 boxes" in msg
    assert "adds 0 m^2" in msg and f"removes {1.001 * 0.47 - 0.45:.4g} m^2" in msg and "up to 0.02 m" in msg
    np.testing.assert_allclose(np.asarray(world.boxes), [[0.0, 0.0, 1.0, 0.45]], atol=1e-6)
    with pytest.raises(ValueError, match="has 2 boxes, 2 when merged on the 0.05 m grid, but max_boxes=1"):
        from_mjcf(xml.replace("pos='0.7565 0.255 0.5' size='0.2565 0.235 0.5'",
                              "pos='0.7565 0.255 0.4' size='0.2565 0.235 0.4'"), max_boxes=1)


def test_render_mjx_matches_mj_ray_per_pixel():
    """render_mjx (mjx.ray through the Camera's pixel rays) against CPU mj_ray per pixel on a 16 x 12
    image: z-depth within 1 mm and the same geom id, over the floor, a sphere, a capsule, an ellipsoid,
    a tilted box and a mesh; a batch of poses (one jitted call) with the robot's body excluded; cylinders
    and noisy cameras refused."""
    import jax
    from mujoco import mjx

    m, d = _posed(MJX_SCENE)
    mx, dx = mjx.put_model(m), mjx.put_data(m, d)
    group = (1, 0, 0, 0, 0, 0)
    bot = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "bot")
    cam = jr.sensors.Camera(width=16, height=12, hfov=1.4, z=0.35, pitch=-0.2, yaw=0.1, max_depth=5.0)
    poses = np.array([[0.0, 0.0, 0.0], [0.3, 0.2, 2.3], [-0.5, -0.4, -1.9], [-0.8, 0.0, 3.0]], np.float32)
    f = jax.jit(lambda p: jr.sensors.render_mjx(mx, dx, p, cam, geomgroup=group, bodyexclude=bot))
    out = f(poses)
    assert out.depth.shape == (4, 12, 16) and out.geom.shape == (4, 12, 16) and out.geom.dtype == np.int32
    fl = cam.width / 2 / np.tan(cam.hfov / 2)
    seen = set()
    for i, (x, y, th) in enumerate(poses.astype(np.float64)):
        phi, p = th + cam.yaw, cam.pitch
        f_ = np.array([np.cos(p) * np.cos(phi), np.cos(p) * np.sin(phi), np.sin(p)])
        left = np.array([-np.sin(phi), np.cos(phi), 0.0])
        up = np.array([-np.sin(p) * np.cos(phi), -np.sin(p) * np.sin(phi), np.cos(p)])
        gid = np.zeros(1, np.int32)
        for r in range(cam.height):
            for c in range(cam.width):
                v = f_ - (c + 0.5 - cam.width / 2) / fl * left - (r + 0.5 - cam.height / 2) / fl * up
                n = np.linalg.norm(v)
                t = mujoco.mj_ray(m, d, np.array([x, y, cam.z]), v / n, np.array(group, np.uint8), 1, bot, gid)
                hit = t >= 0 and t / n <= cam.max_depth
                want_d, want_g = (t / n, int(gid[0])) if hit else (0.0, -1)
                assert abs(float(out.depth[i, r, c]) - want_d) < 1e-3, (i, r, c, float(out.depth[i, r, c]), want_d)
                assert int(out.geom[i, r, c]) == want_g, (i, r, c)
                seen.add(want_g)
    names = {m.geom(g).name for g in seen if g >= 0}
    assert {"floor", "ball", "pipe", "egg", "crate", "tet"} <= names, names
    with pytest.raises(ValueError, match=r"render_mjx: mjx.ray cannot intersect 'post' \(geom 6\): cylinder"):
        jr.sensors.render_mjx(mx, dx, poses, cam)
    with pytest.raises(ValueError, match="noise options"):
        jr.sensors.render_mjx(mx, dx, poses, jr.sensors.Camera(16, 12, 1.0, 0.3, 0.0, depth_noise_std=0.01))


def test_mjcf_generator_returns_the_others_for_the_mjx_sensors(tmp_path):
    """The `mjcf` world generator takes others="return" (as the reject message of from_mjcf advises):
    the bank holds the World part, `scene_others()` gives the MjcfOthers, and start poses keep the
    robot's clearance from the others' bounding discs; TMazeSearch builds on such a scene."""
    extra = ("    <geom name='ball' type='sphere' pos='0 0 0.3' size='0.4'/>\n"
             "    <geom name='tilted' type='box' pos='-1 -1.5 0.3' size='0.3 0.3 0.3' euler='0 0 30'/>\n")
    p = _hand_scene(tmp_path, extra)
    with pytest.raises(ValueError, match="others='return'"):
        jr.worlds.make_generator("mjcf", path=str(p)).bank(1)
    gen = jr.worlds.make_generator("mjcf", path=str(p), others="return", robot_radius=0.2)
    bank = gen.bank(2, seed=3)
    oth = gen.scene_others()
    assert oth.names == ("ball", "tilted") and np.allclose(oth.origin, [-3.0, -3.0])
    world = bank.world(0)
    ref = from_mjcf(p, others="ignore")  # the World part: others='return' keeps the same World here
    np.testing.assert_array_equal(np.asarray(world.boxes), np.asarray(ref.boxes))
    for k, g in enumerate(oth.geom_ids):  # every start clear of each other's disc (centre, bounding radius)
        c = np.asarray(oth.data.geom_xpos[g, :2]) - oth.origin
        dist = np.hypot(*(np.asarray(bank.starts[:, :, :2]) - c).reshape(-1, 2).T)
        assert np.all(dist >= oth.model.geom_rbound[g] + 0.25 - 1e-6), oth.names[k]
    with pytest.raises(ValueError, match=r"scene_others\(\) needs the world option others='return'"):
        jr.worlds.make_generator("mjcf", path=str(p), others="ignore").scene_others()
    env = jr.envs.make("TMazeSearch", world="mjcf", world_options={"path": str(p), "others": "return",
                                                                   "targets": ["post"]}, bank_size=1)
    assert env.generator.scene_others().names == ("ball", "tilted")


@pytest.mark.slow
def test_tmaze_search_camera_mjx_images_match_mj_ray(tmp_path):
    """TMazeSearch with camera_mjx on an MJCF scene with others: the depth image (World boxes and
    cylinders by `render`, the sphere and tilted box by `render_mjx`) equals mj_ray's z-depth per pixel
    on the whole scene within 1 mm, at the reset pose; without others='return' the option is refused."""
    import jax

    extra = ("    <geom name='ball' type='sphere' pos='0 0 0.3' size='0.4'/>\n"
             "    <geom name='tilted' type='box' pos='-1 -1.5 0.3' size='0.3 0.3 0.3' euler='0 0 30'/>\n")
    p = _hand_scene(tmp_path, extra)
    opts = {"path": str(p), "others": "return", "targets": ["post"]}
    with pytest.raises(ValueError, match="camera_mjx needs world='mjcf' with world_options others='return'"):
        jr.envs.make("TMazeSearch", world="mjcf", world_options={**opts, "others": "ignore"}, camera_mjx=True,
                     bank_size=1)
    env = jr.envs.make("TMazeSearch", world="mjcf", world_options=opts, camera_mjx=True, obs_images=("depth",),
                       camera_width=16, camera_height=12, bank_size=1)
    m = mujoco.MjModel.from_xml_path(str(p))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    org = env.generator.scene_others().origin
    cam = env.camera
    seen = set()
    for seed in (0, 1, 2):
        s = jax.jit(env.reset)(jax.random.PRNGKey(seed))
        x, y, th = np.asarray(s.pipeline_state.robot.pose, np.float64)
        depth = np.asarray(s.obs["image"][..., 0]) * env.config.camera_max_depth
        ref = _mj_depth(m, d, cam, (x + org[0], y + org[1], cam.z), th)
        np.testing.assert_allclose(depth, ref, atol=1e-3, err_msg=f"seed {seed}")
        fl = cam.width / 2 / np.tan(cam.hfov / 2)
        gid = np.zeros(1, np.int32)
        for r in range(cam.height):
            for c in range(cam.width):  # which geoms the reference saw
                pc, ph = cam.pitch, th + cam.yaw
                fwd = np.array([np.cos(pc) * np.cos(ph), np.cos(pc) * np.sin(ph), np.sin(pc)])
                left = np.array([-np.sin(ph), np.cos(ph), 0.0])
                up = np.array([-np.sin(pc) * np.cos(ph), -np.sin(pc) * np.sin(ph), np.cos(pc)])
                v = fwd - (c + 0.5 - cam.width / 2) / fl * left - (r + 0.5 - cam.height / 2) / fl * up
                t = mujoco.mj_ray(m, d, np.array([x + org[0], y + org[1], cam.z]), v, None, 1, -1, gid)
                if 0 <= t <= cam.max_depth:  # v . fwd = 1: t is the z-depth
                    seen.add(m.geom(int(gid[0])).name)
    assert seen & {"ball", "tilted"}, seen  # the others are in view at some reset

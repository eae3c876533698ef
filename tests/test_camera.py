"""jaxrobot.sensors.camera against an independent float64 numpy ray caster (per solid cell, per
cylinder surface), plus conventions, culling, vmap, gaze yaw, noise, errors and properties."""
from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from _hyp import examples

import jaxrobot as jr
import reference as ref
from jaxrobot.sensors.camera import FLOOR_COLOR, Camera, render, visible_counts

RES = 0.05
H = W = 40
EXTENT = (W * RES, H * RES)
MAXB = 24
MAXO = 6
TOL = 2e-3  # metres
CW, CH = 32, 24  # small images keep the reference cheap
BAD_FRAC = 0.004  # pixels allowed to disagree (rays grazing an edge within float32 rounding)

render_j = jax.jit(render, static_argnames=("cam",))
PROP = settings(max_examples=examples(12), deadline=None, suppress_health_check=[HealthCheck.too_slow])


def cam_(**kw):
    base = dict(width=CW, height=CH, hfov=math.radians(70), z=0.7, pitch=math.radians(-15), max_depth=4.0)
    base.update(kw)
    return Camera(**base)


# looking down / up (with a static yaw) / steeply down with a short range (out-of-range pixels)
CAMS = [cam_(), cam_(pitch=math.radians(12), yaw=0.6, z=0.35), cam_(pitch=math.radians(-50), yaw=-1.1, z=1.2, max_depth=1.2)]
NP = 4  # every render in this file takes (NP, 3) poses: one compilation per camera


def make_world(occ, heights=None, colors=None, objects=None):
    w = jr.worlds.from_grid(occ, resolution=RES, heights=heights, colors=colors, max_boxes=MAXB)
    if objects is not None:
        w = jr.worlds.add_objects(w, objects["xy"], objects["radius"], objects["height"], objects["color"],
                                  base=objects.get("base"))
    return jr.worlds.pad_world(w, max_objects=MAXO)


# ------------------------------------------------------------------------------------------------
# the independent reference (float64 numpy)

def ref_rays(cam, pose):
    """Unit ray directions (P, 3) and the optical axis (3,) from a rotation matrix Rz(phi) Ry(-pitch)."""
    f = (cam.width / 2) / math.tan(cam.hfov / 2)
    c, r = np.meshgrid(np.arange(cam.width) + 0.5 - cam.width / 2, np.arange(cam.height) + 0.5 - cam.height / 2)
    v = np.stack([np.full(c.shape, f), -c, -r], -1).reshape(-1, 3)  # camera frame: x fwd, y left, z up
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    phi = float(np.float32(pose[2])) + cam.yaw
    p = cam.pitch
    ry = np.array([[math.cos(p), 0, -math.sin(p)], [0, 1, 0], [math.sin(p), 0, math.cos(p)]])
    rz = np.array([[math.cos(phi), -math.sin(phi), 0], [math.sin(phi), math.cos(phi), 0], [0, 0, 1]])
    rot = rz @ ry
    return v @ rot.T, rot[:, 0]


def ref_slab3(o, d, boxes):
    """(P,) nearest t >= 0 of rays o + t d into closed 3D boxes (M, 6) [x0, y0, z0, x1, y1, z1]."""
    tn = np.full((d.shape[0], len(boxes)), -np.inf)
    tf = np.full((d.shape[0], len(boxes)), np.inf)
    for ax in range(3):
        lo, hi = boxes[:, ax][None], boxes[:, ax + 3][None]
        da = d[:, ax:ax + 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (lo - o[ax]) / da, (hi - o[ax]) / da
        par = da == 0
        inside = (o[ax] >= lo) & (o[ax] <= hi)
        tn = np.maximum(tn, np.where(par, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2)))
        tf = np.minimum(tf, np.where(par, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2)))
    hit = (tn <= tf) & (tf >= 0)
    return np.where(hit, np.maximum(tn, 0), np.inf).min(1) if len(boxes) else np.full(d.shape[0], np.inf)


def ref_cylinder(o, d, cx, cy, r, base, top):
    """(P,) t of rays into the solid cylinder: side wall (quadratic), top and bottom caps; 0 inside."""
    if (o[0] - cx) ** 2 + (o[1] - cy) ** 2 <= r * r and base <= o[2] <= top:
        return np.zeros(d.shape[0])
    t = np.full(d.shape[0], np.inf)
    ex, ey = o[0] - cx, o[1] - cy
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    b = 2 * (ex * d[:, 0] + ey * d[:, 1])
    c = ex * ex + ey * ey - r * r
    disc = b * b - 4 * a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        for sgn in (-1.0, 1.0):
            ts = (-b + sgn * np.sqrt(disc)) / (2 * a)
            zs = o[2] + ts * d[:, 2]
            ok = (disc >= 0) & (a > 0) & (ts >= 0) & (zs >= base) & (zs <= top)
            t = np.minimum(t, np.where(ok, ts, np.inf))
        for zc in (base, top):
            tc = (zc - o[2]) / d[:, 2]
            px, py = o[0] + tc * d[:, 0] - cx, o[1] + tc * d[:, 1] - cy
            ok = (tc >= 0) & (px * px + py * py <= r * r)
            t = np.minimum(t, np.where(ok, tc, np.inf))
    return t


def ref_render(occ, hts, objs, cam, pose):
    """Reference (depth (H, W), label (H, W), per-class t (C, P) z-depths, t_min ray parameter)."""
    o = np.array([np.float32(pose[0]), np.float32(pose[1]), cam.z], np.float64)
    d, axis = ref_rays(cam, pose)
    wx, wy = occ.shape[1] * RES, occ.shape[0] * RES
    cls = []
    with np.errstate(divide="ignore", invalid="ignore"):
        cls.append(np.where(d[:, 2] < 0, -o[2] / d[:, 2], np.inf))  # floor
    cb = ref.cell_boxes(occ, RES)
    i, j = np.nonzero(occ)
    boxes = np.concatenate([cb[:, :2], np.zeros((len(cb), 1)), cb[:, 2:], np.asarray(hts, np.float64)[i, j][:, None]], 1)
    t_cells = ref_slab3(o, d, boxes)
    t_out = ref.ray_grid_exit(o[:2], d[:, :2], (wx, wy))  # the infinitely tall outside
    cls.append(np.minimum(t_cells, t_out))
    if objs is not None:
        for k in range(len(objs["radius"])):
            base = float(objs.get("base", np.zeros(len(objs["radius"])))[k])
            cls.append(ref_cylinder(o, d, *objs["xy"][k], objs["radius"][k], base, base + objs["height"][k]))
    tcls = np.stack(cls)  # (C, P) ray lengths
    zcls = tcls * (d @ axis)[None]  # z-depth = length * cos(angle to the optical axis)
    zmin = zcls.min(0)
    lab = zcls.argmin(0)
    ok = np.isfinite(zmin) & (zmin <= cam.max_depth)
    depth = np.where(ok, zmin, 0.0)
    label = np.where(ok, lab, -1)
    return depth.reshape(cam.height, cam.width), label.reshape(cam.height, cam.width), zcls


def check_against_ref(frame, occ, hts, objs, cam, pose, bad_frac=BAD_FRAC):
    depth, label, zcls = ref_render(occ, hts, objs, cam, pose)
    gd = np.asarray(frame.depth).ravel()
    gl = np.asarray(frame.label).ravel()
    zmin = zcls.min(0)
    near_limit = np.abs(zmin - cam.max_depth) < TOL
    dok = (np.abs(gd - depth.ravel()) <= TOL) | near_limit
    # our label must be a class whose reference depth is (within TOL) the nearest
    gz = np.where(gl >= 0, zcls[np.clip(gl, 0, None), np.arange(gl.size)], np.inf)
    lok = np.where(gl >= 0, gz <= zmin + TOL, (zmin > cam.max_depth - TOL)) | near_limit
    bad = ~(dok & lok)
    assert bad.mean() <= bad_frac, (f"{bad.sum()} of {bad.size} pixels disagree at pose {pose}: "
                                    f"ours {gd[bad][:5]} {gl[bad][:5]} ref {depth.ravel()[bad][:5]} {label.ravel()[bad][:5]}")
    return bad.mean()


def scene(seed, n_obj=5):
    rng = np.random.default_rng(seed)
    occ, hts, cols = ref.random_plan(rng, H, W)
    occ[0, :] = occ[:, 0] = False  # leave the grid edge open at two sides: the outside solid shows
    objs = ref.random_objects(rng, EXTENT, n_obj)
    # a few objects stand on furniture (base > 0), as generators place them
    objs["base"] = rng.choice([0.0, 0.3, 0.6], n_obj)
    return rng, occ, hts, cols, objs


def pad4(p):
    """(NP, 3) poses: p (k, 3) or (3,) repeated to NP rows (keeps one compiled shape)."""
    p = np.asarray(p, np.float32).reshape(-1, 3)
    return np.concatenate([p, np.repeat(p[-1:], NP - len(p), 0)]) if len(p) < NP else p


def row(fr, i):
    return jax.tree_util.tree_map(lambda a: a[i], fr)


def free_poses(rng, occ, objs, n):
    xy = ref.random_free_points(rng, occ, RES, n, margin=0.03, objects=objs)
    return np.concatenate([xy, rng.uniform(-np.pi, np.pi, (n, 1))], -1).astype(np.float32)


# ------------------------------------------------------------------------------------------------
# agreement with the reference

@pytest.mark.slow
@pytest.mark.parametrize("seed", range(3))
def test_random_scenes_match_reference(seed):
    rng, occ, hts, cols, objs = scene(seed)
    world = make_world(occ, hts, cols, objs)
    poses = free_poses(rng, occ, objs, 4)
    for cam in CAMS:
        fr = render_j(world, poses, cam)
        assert fr.depth.shape == (NP, CH, CW) and fr.depth.dtype == jnp.float32
        assert fr.label.dtype == jnp.int32 and fr.rgb.shape == (NP, CH, CW, 3) and fr.rgb.dtype == jnp.uint8
        for i, p in enumerate(poses):
            check_against_ref(row(fr, i), occ, hts, objs, cam, p)
        labs = np.asarray(fr.label)
        assert (labs == 0).any() or cam.pitch > 0  # floor seen when looking down
        if cam.max_depth < 2:
            assert (labs == -1).any()  # out-of-range pixels exist and match the reference


@pytest.mark.slow
def test_labels_cover_floor_cells_objects_and_nothing():
    rng, occ, hts, cols, objs = scene(11, n_obj=6)
    objs["xy"][:] = [[0.6, 1.0], [1.0, 1.0], [1.4, 1.0], [0.8, 1.4], [1.2, 1.4], [1.0, 0.6]]
    objs["radius"][:] = 0.08
    objs["height"][:] = 0.5
    objs["base"][:] = [0.0, 0.0, 0.3, 0.0, 0.0, 0.0]
    occ[5:30, 10:30] = False
    world = make_world(occ, hts, cols, objs)
    cam = CAMS[0]
    pose = np.array([1.0, 0.25, np.pi / 2], np.float32)
    fr = row(render_j(world, pad4(pose), cam), 0)
    check_against_ref(fr, occ, hts, objs, cam, pose)
    seen = set(np.unique(np.asarray(fr.label)).tolist())
    assert seen == {0, 1, 2, 3, 4, 5, 6, 7}, seen


def test_objects_on_furniture_bottom_cap_seen_from_below():
    """An object on a 0.6 m base looked at from a 0.35 m camera pitched up: the bottom cap is hit."""
    occ = np.zeros((H, W), bool)
    objs = dict(xy=np.array([[1.0, 1.0]]), radius=np.array([0.4]), height=np.array([0.3]), base=np.array([0.6]),
                color=np.array([[250, 20, 20]]))
    world = make_world(occ, objects=objs)
    cam = CAMS[1]  # z 0.35 m, pitched up 12 deg, yaw 0.6
    pose = np.array([0.5, 1.0, -0.6], np.float32)
    fr = row(render_j(world, pad4(pose), cam), 0)
    check_against_ref(fr, occ, np.zeros((H, W)), objs, cam, pose, bad_frac=0.0)
    lab = np.asarray(fr.label)
    d, axis = ref_rays(cam, pose)
    # pixels labelled 2 whose hit point lies on the bottom cap plane z = 0.6
    ray_len = np.asarray(fr.depth).ravel() / (d @ axis)
    zhit = cam.z + ray_len * d[:, 2]
    on_cap = (lab.ravel() == 2) & (np.abs(zhit - 0.6) < 1e-3)
    assert on_cap.sum() > 10


@pytest.mark.slow
def test_culled_render_equals_full_render():
    rng, occ, hts, cols, objs = scene(5, n_obj=6)
    world = make_world(occ, hts, cols, objs)
    cam = CAMS[0]
    culled = dataclasses.replace(cam, max_primitives=4, max_objects=2)
    nvalid = int(np.asarray(world.box_valid).sum())
    n_over = n_exact = 0
    for _ in range(3):
        poses = free_poses(rng, occ, objs, NP)
        full = render_j(world, poses, cam)
        nb, no = (np.asarray(a) for a in visible_counts(world, poses, cam))
        assert nb.max() < nvalid  # culling removes something
        small = render_j(world, poses, culled)
        over = np.asarray(small.overflow)
        np.testing.assert_array_equal(over, (nb > 4) | (no > 2))
        for i in range(NP):
            if not over[i]:  # no overflow: bit-identical to the unculled render
                np.testing.assert_array_equal(np.asarray(small.depth[i]), np.asarray(full.depth[i]))
                np.testing.assert_array_equal(np.asarray(small.label[i]), np.asarray(full.label[i]))
                np.testing.assert_array_equal(np.asarray(small.rgb[i]), np.asarray(full.rgb[i]))
        n_over += int(over.sum())
        n_exact += int((~over).sum())
    assert n_exact >= 2 and n_over >= 1


def test_hand_built_wall_and_floor_are_analytic():
    """Heading +x, pitch p: the ray of row r is (cos p - b sin p, a, sin p + b cos p) with
    b = -(r + 0.5 - H/2) / f, so a wall x = 1.5 m has z-depth 1.1 / (cos p - b sin p) along the whole
    row and the floor z-depth z / -(sin p + b cos p)."""
    occ = np.zeros((H, W), bool)
    occ[:, 30:] = True  # solid from x = 1.5 m on
    world = make_world(occ)
    cam = CAMS[0]
    fr = row(render_j(world, pad4([0.4, 1.0, 0.0]), cam), 0)
    depth, label = np.asarray(fr.depth), np.asarray(fr.label)
    cp, sp = math.cos(cam.pitch), math.sin(cam.pitch)
    b = -(np.arange(CH) + 0.5 - CH / 2) / cam.focal
    zw = 1.1 / (cp - b * sp)
    zf = np.where(sp + b * cp < 0, cam.z / -(sp + b * cp), np.inf)
    want = np.minimum(zw, zf)
    np.testing.assert_allclose(depth, np.broadcast_to(want[:, None], depth.shape), rtol=2e-6, atol=1e-6)
    np.testing.assert_array_equal(label, np.broadcast_to(np.where(zf < zw, 0, 1)[:, None], label.shape))
    assert (label == 0).any() and (label == 1).any()


def test_z_depth_vs_ray_length_and_max_depth():
    rng, occ, hts, cols, objs = scene(2)
    world = make_world(occ, hts, cols, objs)
    pose = free_poses(rng, occ, objs, 1)[0]
    cam = CAMS[0]
    fr = row(render_j(world, pad4(pose), cam), 0)
    _, _, zcls = ref_render(occ, hts, objs, cam, pose)
    d, axis = ref_rays(cam, pose)
    cosang = d @ axis
    # ray length = z-depth / cos(angle to the axis) for every hit pixel
    got = np.asarray(fr.depth).ravel()
    hit = got > 0
    tref = (zcls / cosang[None]).min(0)
    assert np.mean(np.abs(got[hit] / cosang[hit] - tref[hit]) < TOL) > 1 - BAD_FRAC
    # out of range: a shorter max_depth zeroes exactly the pixels beyond it
    short = CAMS[2]  # max_depth 1.2 m
    fs = row(render_j(world, pad4(pose), short), 0)
    _, _, zs = ref_render(occ, hts, objs, short, pose)
    beyond = zs.min(0) > short.max_depth + TOL
    assert beyond.any()
    np.testing.assert_array_equal(np.asarray(fs.depth).ravel()[beyond], 0.0)
    np.testing.assert_array_equal(np.asarray(fs.label).ravel()[beyond], -1)
    assert np.all(np.asarray(fs.depth) <= short.max_depth)


def test_pose_outside_grid_or_inside_a_cell_reads_zero_solid():
    occ = np.zeros((H, W), bool)
    occ[10:20, 10:20] = True
    world = make_world(occ)
    cam = CAMS[0]
    poses = pad4([[-0.2, 1.0, 0.0], [1.0, 5.0, 1.0], [0.75, 0.75, 0.3]])  # last: in a 2.5 m cell
    fr = render_j(world, poses, cam)
    np.testing.assert_array_equal(np.asarray(fr.depth), 0.0)
    np.testing.assert_array_equal(np.asarray(fr.label), 1)


@pytest.mark.slow
def test_vmap_over_robots_and_worlds():
    rng0, occ0, hts0, cols0, objs0 = scene(7)
    rng1, occ1, hts1, cols1, objs1 = scene(8)
    w0, w1 = make_world(occ0, hts0, cols0, objs0), make_world(occ1, hts1, cols1, objs1)
    worlds = jr.worlds.stack_worlds([w0, w1])
    p0, p1 = free_poses(rng0, occ0, objs0, NP), free_poses(rng1, occ1, objs1, NP)
    poses = np.stack([p0, p1])  # (2 worlds, NP robots, 3)
    cam = CAMS[0]
    per_robot = jax.vmap(lambda w, p: render(w, p, cam), in_axes=(None, 0))
    fr = jax.jit(jax.vmap(per_robot))(worlds, jnp.asarray(poses))
    assert fr.depth.shape == (2, NP, CH, CW)
    for wi, (w, occ, hts, objs, ps) in enumerate([(w0, occ0, hts0, objs0, p0), (w1, occ1, hts1, objs1, p1)]):
        one = render_j(w, ps, cam)
        np.testing.assert_allclose(np.asarray(fr.depth[wi]), np.asarray(one.depth), atol=1e-6)
        np.testing.assert_array_equal(np.asarray(fr.label[wi]), np.asarray(one.label))
        for ri in range(NP):
            check_against_ref(row(fr, (wi, ri)), occ, hts, objs, cam, ps[ri])


@pytest.mark.slow
def test_runtime_yaw_matches_static_yaw_and_heading():
    rng, occ, hts, cols, objs = scene(3)
    world = make_world(occ, hts, cols, objs)
    poses = free_poses(rng, occ, objs, NP)
    cam = CAMS[0]
    yaws = np.array([0.0, 0.7, -1.3, 2.0], np.float32)
    dyn = _PROP_FN(world, poses, yaws)  # yaw traced at run time
    for i in range(NP):
        check_against_ref(row(dyn, i), occ, hts, objs, dataclasses.replace(cam, yaw=float(yaws[i])), poses[i])
    # the same as turning the robot
    turned = render_j(world, poses + np.stack([0 * yaws, 0 * yaws, yaws], -1), cam)
    np.testing.assert_allclose(np.asarray(dyn.depth), np.asarray(turned.depth), atol=2e-4)


_ZOOM_FN = jax.jit(lambda w, p, y, pt, hf, cam: render(w, p, cam, yaw=y, pitch=pt, hfov=hf), static_argnames=("cam",))


@pytest.mark.slow
def test_runtime_pitch_and_zoom_match_reference_and_culling():
    """A foveal camera: yaw, pitch and hfov traced per robot equal a `Camera` of those values (the
    float64 reference), and the culled render of the same aim equals the unculled one."""
    rng, occ, hts, cols, objs = scene(7, n_obj=6)
    world = make_world(occ, hts, cols, objs)
    poses = free_poses(rng, occ, objs, NP)
    cam = CAMS[0]
    yaws = np.array([0.0, 0.9, -1.2, 0.3], np.float32)
    pitches = np.array([-0.6, 0.2, -0.1, -1.2], np.float32)
    hfovs = np.array([0.2, 0.5, 1.0, 1.6], np.float32)
    fr = _ZOOM_FN(world, poses, yaws, pitches, hfovs, cam)
    for i in range(NP):
        want = dataclasses.replace(cam, yaw=float(yaws[i]), pitch=float(pitches[i]), hfov=float(hfovs[i]))
        check_against_ref(row(fr, i), occ, hts, objs, want, poses[i])
    culled = dataclasses.replace(cam, max_primitives=MAXB, max_objects=MAXO)
    fc = _ZOOM_FN(world, poses, yaws, pitches, hfovs, culled)
    assert not np.any(np.asarray(fc.overflow))
    np.testing.assert_array_equal(np.asarray(fc.label), np.asarray(fr.label))
    np.testing.assert_allclose(np.asarray(fc.depth), np.asarray(fr.depth), atol=1e-6)
    # narrower hfov = zoom: an object's pixel count grows as (tan(h0 / 2) / tan(h1 / 2))^2 for a centred view
    x, y = 1.0, 1.0
    w2 = make_world(np.zeros((H, W), bool), objects={"xy": np.array([[x + 1.0, y]]), "radius": np.array([0.05]),
                                                    "height": np.array([1.2]), "color": np.array([[200, 0, 0]])})
    p0 = np.tile(np.array([[x, y, 0.0]], np.float32), (NP, 1))
    fz = _ZOOM_FN(w2, p0, np.zeros(NP, np.float32), np.full(NP, -0.1, np.float32),
                  np.array([1.2, 0.6, 0.3, 0.15], np.float32), cam)
    cols_hit = [(np.asarray(fz.label[i]) == 2).any(0).sum() for i in range(NP)]
    for i in range(1, NP):  # the object's width in columns: 2 r f / d with f = (W / 2) / tan(hfov / 2)
        f_i = (CW / 2) / math.tan(float([1.2, 0.6, 0.3, 0.15][i]) / 2)
        assert abs(cols_hit[i] - min(CW, 2 * 0.05 * f_i / 1.0)) <= 2, (i, cols_hit)


def test_rgb_colours_and_shading():
    occ = np.zeros((H, W), bool)
    occ[15:25, 25:30] = True
    cols = np.zeros((H, W, 3), np.uint8)
    cols[occ] = (30, 200, 60)
    objs = dict(xy=np.array([[0.9, 0.6]]), radius=np.array([0.15]), height=np.array([0.5]), color=np.array([[220, 40, 40]]))
    world = make_world(occ, np.where(occ, 1.0, 0.0), cols, objs)
    cam = CAMS[0]
    fr = row(render_j(world, pad4([0.3, 1.0, 0.0]), cam), 0)
    lab, rgb = np.asarray(fr.label), np.asarray(fr.rgb).astype(float)
    # hue follows the primitive's colour: channel ratios of the base colour (shading scales all three)
    for mask, col in ((lab == 2, (220, 40, 40)), (lab == 0, FLOOR_COLOR)):
        assert mask.sum() > 5
        ratio = rgb[mask] / np.maximum(rgb[mask].max(-1, keepdims=True), 1)
        np.testing.assert_allclose(ratio, np.broadcast_to(np.array(col) / max(col), ratio.shape), atol=0.04)
    green = (lab == 1) & (rgb[..., 1] > rgb[..., 0] + 50)
    assert green.sum() > 20  # the green furniture block
    np.testing.assert_array_equal(rgb[lab == -1], 0)
    # distance shading: nearer floor (lower rows) is brighter on average than farther floor
    fl = lab == 0
    rows = np.nonzero(fl.any(1))[0]
    near, far = rgb[rows[-1]][fl[rows[-1]]].mean(), rgb[rows[0]][fl[rows[0]]].mean()
    assert near > far


@pytest.mark.slow
def test_noise_options():
    rng, occ, hts, cols, objs = scene(4)
    world = make_world(occ, hts, cols, objs)
    pose = free_poses(rng, occ, objs, NP)
    clean = render_j(world, pose, CAMS[0])
    cam = dataclasses.replace(CAMS[0], depth_noise_std=0.02, depth_dropout=0.25, rgb_noise_std=5.0)
    with pytest.raises(ValueError, match="key"):
        render(world, pose, cam)
    a = render_j(world, pose, cam, key=jax.random.PRNGKey(0))
    b = render_j(world, pose, cam, key=jax.random.PRNGKey(0))
    np.testing.assert_array_equal(np.asarray(a.depth), np.asarray(b.depth))
    np.testing.assert_array_equal(np.asarray(a.label), np.asarray(clean.label))  # labels stay exact
    cd, nd = np.asarray(clean.depth), np.asarray(a.depth)
    valid = cd > 0
    dropped = valid & (nd == 0)
    assert abs(dropped.sum() / valid.sum() - 0.25) < 0.06
    kept = valid & (nd > 0)
    err = nd[kept] - cd[kept]
    assert abs(err.std() - 0.02) < 0.005 and abs(err.mean()) < 0.005
    dr = np.asarray(a.rgb).astype(float) - np.asarray(clean.rgb).astype(float)
    assert 3.5 < dr[(np.asarray(clean.rgb) > 20) & (np.asarray(clean.rgb) < 235)].std() < 6.5


@pytest.mark.parametrize("kw, msg", [
    (dict(width=0), "width"), (dict(height=-3), "height"), (dict(width=3.5), "width"), (dict(hfov=0.0), "hfov"),
    (dict(hfov=4.0), "hfov"), (dict(z=0.0), "z"), (dict(pitch=2.0), "pitch"), (dict(max_depth=-1.0), "max_depth"),
    (dict(depth_dropout=1.0), "depth_dropout"), (dict(depth_noise_std=-0.1), "noise"), (dict(max_primitives=0), "max_primitives"), (dict(max_objects=-1), "max_objects"),
    (dict(z=float("nan")), "finite"),
])
def test_camera_validation(kw, msg):
    with pytest.raises(ValueError, match=msg):
        cam_(**kw)


def test_camera_is_hashable_static_and_render_checks_inputs():
    assert hash(cam_()) == hash(cam_()) and cam_() == cam_()
    world = make_world(np.zeros((H, W), bool))
    with pytest.raises(ValueError, match="pose"):
        render(world, np.zeros(2), cam_())
    with pytest.raises(ValueError, match="Camera"):
        render(world, np.zeros(3), "cam")


@PROP
@given(x=st.floats(0.1, 1.9), y=st.floats(0.1, 1.9), th=st.floats(-math.pi, math.pi), yaw=st.floats(-1.0, 1.0))
def test_property_yaw_equals_heading_and_label_depth_consistency(x, y, th, yaw):
    world = _PROP_WORLD
    f = _PROP_FN
    p = jnp.array([[x, y, th], [x, y, th + yaw], [x, y, th + yaw + 2 * math.pi], [x, y, th]], jnp.float32)
    a = f(world, p, jnp.array([yaw, 0.0, 0.0, yaw], jnp.float32))
    np.testing.assert_allclose(np.asarray(a.depth[0]), np.asarray(a.depth[1]), atol=2e-4)
    np.testing.assert_allclose(np.asarray(a.depth[0]), np.asarray(a.depth[2]), atol=2e-3)
    d, lab = np.asarray(a.depth), np.asarray(a.label)
    assert np.all(d[lab == -1] == 0)  # nothing in range reads 0
    for di, li in zip(d, lab):  # 0 otherwise only inside / touching a solid cell, or inside an object
        z = di == 0
        assert np.all(li[z] <= 1) or (z.all() and np.all(li == li.flat[0]))
    assert np.all(d >= 0) and np.all(d <= CAMS[0].max_depth)


_rng, _occ, _hts, _cols, _objs = scene(9)
_PROP_WORLD = make_world(_occ, _hts, _cols, _objs)
_PROP_FN = jax.jit(lambda w, p, y: render(w, p, CAMS[0], yaw=y))

"""Saliency, bright regions, obstacle map (`perception.saliency`) and horizontal surfaces
(`perception.surfaces`) against independent float64 numpy / scipy / OpenCV references."""
import math
from types import SimpleNamespace

import cv2
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import assume, example, given, settings, strategies as st
from _hyp import examples
from scipy import ndimage

from jaxrobot.perception.saliency import (bright_regions, closing, dilate, erode, mean_intensity,
                                          obstacle_map, opening, opponent_channels, saliency,
                                          salient_regions)
from jaxrobot.perception.surfaces import backproject, horizontal_surfaces

H, W = 48, 64
CAM = SimpleNamespace(hfov=math.radians(60), z=1.0, pitch=math.radians(-20), yaw=0.0)


# ---------------------------------------------------------------- references (float64 numpy)
def ref_saliency(rgb, width=64, sigma=2.5):
    """Hou & Zhang's spectral residual on Walther's opponent channels, numpy.fft + scipy.ndimage."""
    x = rgb.astype(np.float64) / 255.0
    r, g, b = x[..., 0], x[..., 1], x[..., 2]
    mx = np.max(x, -1)
    lit = mx >= 0.1
    with np.errstate(invalid="ignore", divide="ignore"):
        chans = [(r + g + b) / 3, np.where(lit, (r - g) / mx, 0), np.where(lit, (b - np.minimum(r, g)) / mx, 0)]
    k = max(1, x.shape[1] // width)
    total = 0
    for c in chans:
        if k > 1:
            hh, ww = c.shape[0] // k, c.shape[1] // k
            c = cv2.resize(c[: hh * k, : ww * k], (ww, hh), interpolation=cv2.INTER_AREA)
        F = np.fft.fft2(c)
        a = np.maximum(np.abs(F), 1e-6 * np.abs(F).max() + 1e-30)
        L = np.log(a)
        R = L - ndimage.uniform_filter(L, 3, mode="wrap")
        s = np.abs(np.fft.ifft2(np.exp(R) * F / a)) ** 2
        total = total + ndimage.gaussian_filter(s, sigma, mode="reflect", truncate=4.0)
    return total / total.max()


def cam_axes(pitch, heading):
    fwd = np.array([math.cos(pitch) * math.cos(heading), math.cos(pitch) * math.sin(heading), math.sin(pitch)])
    right = np.array([math.sin(heading), -math.cos(heading), 0.0])
    down = np.cross(fwd, right)
    return fwd, right, down


def ray_dirs(h, w, hfov, pitch, heading):
    """(h, w, 3) world ray directions scaled so that the optical-axis component is 1 (z-depth units)."""
    f = (w / 2) / math.tan(hfov / 2)
    xr = (np.arange(w) + 0.5 - w / 2) / f
    yd = (np.arange(h) + 0.5 - h / 2) / f
    fwd, right, down = cam_axes(pitch, heading)
    return fwd + xr[None, :, None] * right + yd[:, None, None] * down


def plane_scene(pose, cam, h_top, rect, h=H, w=W):
    """Depth of the floor plus a floating horizontal rectangle (table top) at height h_top."""
    d = ray_dirs(h, w, cam.hfov, cam.pitch, pose[2] + cam.yaw)
    o = np.array([pose[0], pose[1], cam.z])
    with np.errstate(divide="ignore"):
        t_floor = np.where(d[..., 2] < 0, -cam.z / d[..., 2], 0.0)
        t_top = np.where(d[..., 2] * (h_top - cam.z) > 0, (h_top - cam.z) / d[..., 2], np.inf)
    p = o + t_top[..., None] * np.where(np.isfinite(t_top)[..., None], d, 0)
    on_top = np.isfinite(t_top) & (p[..., 0] >= rect[0]) & (p[..., 0] <= rect[2]) & (p[..., 1] >= rect[1]) & (p[..., 1] <= rect[3])
    depth = np.where(on_top, t_top, t_floor)
    return depth.astype(np.float32), on_top, o + depth[..., None] * d


def blob_image(seed=0, blobs=((12, 14, (220, 40, 40)), (30, 44, (40, 200, 60)), (36, 12, (230, 220, 40)))):
    rng = np.random.default_rng(seed)
    img = (110 + rng.integers(-6, 7, (H, W, 3))).clip(0, 255).astype(np.uint8)
    for r, c, col in blobs:
        cv2.circle(img, (c, r), 4, col, -1)
    return img


# ---------------------------------------------------------------- saliency
_sal = jax.jit(saliency, static_argnames=("width",))


@settings(max_examples=examples(6), deadline=None)
@given(seed=st.integers(0, 1000))
def test_saliency_matches_numpy_reference(seed):
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.integers(0, 256, (H, W, 3)).astype(np.uint8), (5, 5), 1.5)
    img[5:15, 20:30] = rng.integers(0, 256, 3)
    got = np.asarray(_sal(jnp.asarray(img)))
    np.testing.assert_allclose(got, ref_saliency(img), atol=2e-4, rtol=2e-3)


def test_opponent_channels_and_uniform_image():
    ch = np.asarray(opponent_channels(np.array([[[255, 0, 0], [0, 0, 255], [10, 10, 10]]], np.uint8)))
    np.testing.assert_allclose(ch[:, 0, 0], [1 / 3, 1, 0], atol=1e-6)  # red: RG = +1
    np.testing.assert_allclose(ch[:, 0, 1], [1 / 3, 0, 1], atol=1e-6)  # blue: BY = +1
    np.testing.assert_allclose(ch[1:, 0, 2], [0, 0])  # too dark for hue
    # a uniform grey image has zero colour saliency and a flat intensity residual
    assert np.ptp(np.asarray(_sal(jnp.full((H, W, 3), 90, jnp.uint8)))) < 1e-5


def test_raw_scale_is_parseval_mean_of_exp_2r():
    """Before the blur, the raw map's pixel mean is the frequency mean of exp(2 R) (numpy float64)."""
    from jaxrobot.perception.saliency import spectral_residual
    rng = np.random.default_rng(3)
    x = cv2.GaussianBlur(rng.random((48, 64)), (5, 5), 1.0)
    F = np.fft.fft2(x)
    a = np.maximum(np.abs(F), 1e-6 * np.abs(F).max() + 1e-30)
    R = np.log(a) - ndimage.uniform_filter(np.log(a), 3, mode="wrap")
    raw = np.asarray(spectral_residual(jnp.asarray(x, jnp.float32), sigma=0.0))
    np.testing.assert_allclose(raw.mean(), np.mean(np.exp(2 * R)), rtol=1e-4)
    np.testing.assert_allclose(raw, np.abs(np.fft.ifft2(np.exp(R) * F / a)) ** 2 * x.size, rtol=2e-3, atol=1e-4)


def _texture(seed=0, blob=False):
    """High-contrast grey random texture (every pixel 20 or 220): structure everywhere, nothing stands
    out; optionally one saturated red disc of radius 5 px at (row 20, col 20)."""
    rng = np.random.default_rng(seed)
    img = ((rng.random((H, W)) < 0.5).astype(np.uint8) * 200 + 20)[..., None].repeat(3, -1).copy()
    if blob:
        cv2.circle(img, (20, 20), 5, (220, 30, 30), -1)
    return img


def test_paper_threshold_order_gives_zero_regions():
    """The paper's zero-region case (Meger et al. III-B, advantage 3): with the threshold k x mean
    intensity on the raw map, an image with nothing salient has no region, while the threshold on the
    max-normalised map (Walther's normalisation) always passes some region; a salient disc gives
    regions at the disc."""
    f = jax.jit(lambda x, n: salient_regions(x, None, k=20.0, normalise=n), static_argnums=1)
    img = _texture()
    mi = float(mean_intensity(img))
    assert abs(mi - np.mean(img / 255.0)) < 1e-6
    sal, reg = f(jnp.asarray(img), False)
    thr = 20.0 * mi  # hand-computed threshold ~9.6; the texture's raw map peaks near 3
    assert float(sal.max()) < thr
    assert not np.any(np.asarray(reg.valid))
    s_ref = ref_saliency(img)  # the same map's shape, normalised (numpy reference)
    np.testing.assert_allclose(np.asarray(sal) / float(sal.max()), s_ref, atol=2e-4, rtol=2e-3)
    _, reg_w = jax.jit(lambda x: salient_regions(x, None, k=0.5, normalise=True))(jnp.asarray(img))
    assert np.any(np.asarray(reg_w.valid))  # Walther-like: some region on a scene with nothing in it
    # the same texture with a red disc: regions, one of them on the disc
    sal_b, reg_b = f(jnp.asarray(_texture(blob=True)), False)
    v = np.asarray(reg_b.valid)
    assert v.any() and np.all(np.asarray(reg_b.min_saliency)[v] >= 20.0 * float(mean_intensity(_texture(blob=True))))
    c = [((b[0] + b[2]) / 2, (b[1] + b[3]) / 2) for b in np.asarray(reg_b.boxes)[v]]
    assert any(abs(r - 20) < 5 and abs(cc - 20) < 5 for r, cc in c)


def test_threshold_is_k_times_mean_intensity():
    """Halving k lowers the threshold to half: the level-0 region of a salient disc grows, and a k
    above max(raw map) / mean intensity leaves no region (hand-computed from the raw map)."""
    img = _texture(blob=True)
    sal = np.asarray(saliency(jnp.asarray(img), normalise=False))
    mi = float(mean_intensity(img))
    k_max = sal.max() / mi
    f = jax.jit(lambda x, k: salient_regions(x, None, k=k, min_size=1)[1])
    for k, want in ((0.99 * k_max, True), (1.01 * k_max, False)):
        reg = f(jnp.asarray(img), k)
        assert bool(np.any(np.asarray(reg.valid))) is want, k
    with pytest.raises(ValueError, match="k"):
        salient_regions(jnp.asarray(img), None, k=-1.0)


# ---------------------------------------------------------------- bright regions
def ref_regions(sal, thr, obstacle, levels=4, nest_ratio=0.8, min_overlap=0.2, min_size=4):
    """The rules of `bright_regions` with scipy.ndimage.label: a set of (level, box, size)."""
    out = set()
    smax = sal.max()
    prev = None
    for l in range(levels):
        t = np.float32(thr) + (np.float32(smax) - np.float32(thr)) * np.float32(l / levels)
        lab, n = ndimage.label(sal >= t)
        for k, sl in enumerate(ndimage.find_objects(lab), start=1):
            m = lab == k
            size = m.sum()
            ok = size >= min_size and (obstacle[m].mean() if obstacle is not None else 1) >= min_overlap
            if prev is not None:
                plab = prev[np.argwhere(m)[0][0], np.argwhere(m)[0][1]]
                ok = ok and size < nest_ratio * (prev == plab).sum()
            if ok:
                out.add((l, (sl[0].start, sl[1].start, sl[0].stop, sl[1].stop), int(size)))
        prev = lab
    return out


def _iou(a, b):
    r0, c0 = max(a[0], b[0]), max(a[1], b[1])
    r1, c1 = min(a[2], b[2]), min(a[3], b[3])
    inter = max(0, r1 - r0) * max(0, c1 - c0)
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)


_regions = jax.jit(lambda s, t, o: bright_regions(s, t, o, max_regions=16))


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_bright_regions_match_rules_and_mser(seed):
    img = blob_image(seed)
    s = np.asarray(_sal(jnp.asarray(img)))
    thr = 0.5 * float(mean_intensity(img))
    ob = np.zeros((H, W), bool)
    ob[4:24, 4:26] = True  # obstacle only under the first (red) blob
    ob[22:40, 34:56] = True  # and the second (green) one
    reg = _regions(jnp.asarray(s), thr, jnp.asarray(ob))
    got = {(int(l), tuple(int(v) for v in b), int(n)) for l, b, n, v in
           zip(reg.level, reg.boxes, reg.sizes, reg.valid) if v}
    assert got == ref_regions(s, thr, ob)
    assert np.all(np.asarray(reg.min_saliency)[np.asarray(reg.valid)] >= thr)
    # the yellow blob at (36, 12) is off the obstacle map: no region there
    centres = [((b[0] + b[2]) / 2, (b[1] + b[3]) / 2) for b, v in zip(np.asarray(reg.boxes), reg.valid) if v]
    assert not any(abs(r - 36) < 6 and abs(c - 12) < 6 for r, c in centres)
    assert any(abs(r - 12) < 3 and abs(c - 14) < 3 for r, c in centres)
    assert any(abs(r - 30) < 3 and abs(c - 44) < 3 for r, c in centres)
    # OpenCV's MSER on the saliency image as uint8: every region of ours is one of its stable regions
    u8 = np.round(s / s.max() * 255).astype(np.uint8)
    _, bbs = cv2.MSER_create(delta=5, min_area=10, max_area=2000).detectRegions(u8)
    mser = [(y, x, y + h, x + w) for x, y, w, h in bbs]
    for _, box, _ in got:
        assert max(_iou(box, m) for m in mser) > 0.5, box


@pytest.mark.slow
def test_salient_regions_downsampled_batch_shrink():
    """vmap over 2 images of 96 x 128: saliency (downsampled x2) against the reference, regions equal
    to `bright_regions` on that map with the block-downsampled obstacle map, boxes shrunk and x2."""
    imgs = np.stack([np.repeat(np.repeat(blob_image(s), 2, 0), 2, 1) for s in range(2)])
    obs = np.zeros(imgs.shape[:3], bool)
    obs[:, 8:90, 8:110] = True
    f = jax.jit(jax.vmap(lambda x, o: salient_regions(x, o, box_shrink=0.2, max_regions=16)))
    sal, reg = f(jnp.asarray(imgs), jnp.asarray(obs))
    assert sal.shape == (2, 48, 64)
    for i in range(2):
        np.testing.assert_allclose(np.asarray(sal[i] / sal[i].max()), ref_saliency(imgs[i]), atol=2e-4, rtol=2e-3)
        ob = obs[i].reshape(48, 2, 64, 2).mean((1, 3)) >= 0.5
        reg1 = _regions(sal[i], 20.0 * float(mean_intensity(imgs[i])), jnp.asarray(ob))
        v = np.asarray(reg.valid[i])
        assert v.sum() >= 2 and np.array_equal(v, np.asarray(reg1.valid))
        b1 = np.asarray(reg1.boxes)[v]
        c, half = (b1[:, :2] + b1[:, 2:]) / 2, (b1[:, 2:] - b1[:, :2]) / 2 * 0.8
        np.testing.assert_allclose(np.asarray(reg.boxes[i])[v], 2 * np.concatenate([c - half, c + half], 1),
                                   atol=1e-4)
    with pytest.raises(ValueError, match="obstacle"):
        bright_regions(sal[0], 0.1, np.ones((3, 3), bool))


# ---------------------------------------------------------------- obstacle map, morphology
@settings(max_examples=examples(10), deadline=None)
@given(seed=st.integers(0, 1000), size=st.sampled_from([3, 5]))
def test_morphology_matches_opencv(seed, size):
    m = np.random.default_rng(seed).random((H, W)) < 0.5
    k = np.ones((size, size), np.uint8)
    u = m.astype(np.uint8)
    for fn, op in [(erode, cv2.MORPH_ERODE), (dilate, cv2.MORPH_DILATE), (opening, cv2.MORPH_OPEN),
                   (closing, cv2.MORPH_CLOSE)]:
        np.testing.assert_array_equal(np.asarray(fn(jnp.asarray(m), size)), cv2.morphologyEx(u, op, k) > 0)


def test_backprojection_and_obstacle_map():
    pose = np.array([1.0, 2.0, 0.3])
    rect = (1.0 + 1.6 * math.cos(0.3) - 0.5, 2.0 + 1.6 * math.sin(0.3) - 0.4,
            1.0 + 1.6 * math.cos(0.3) + 0.5, 2.0 + 1.6 * math.sin(0.3) + 0.4)
    depth, on_top, pts = plane_scene(pose, CAM, 0.6, rect)
    depth[0, :5] = 0.0  # some invalid pixels
    xyz, valid = backproject(jnp.asarray(depth), CAM, jnp.asarray(pose, jnp.float32))
    v = depth > 0
    np.testing.assert_array_equal(np.asarray(valid), v)
    np.testing.assert_allclose(np.asarray(xyz)[v], pts[v], atol=2e-5 * max(1, depth.max()))
    # keyword intrinsics give the same; robot frame = world frame at the origin pose
    xyz0, _ = backproject(jnp.asarray(depth), hfov=CAM.hfov, z=CAM.z, pitch=CAM.pitch)
    _, _, pts0 = plane_scene((0.0, 0.0, 0.0), CAM, 0.6, (-1e9, -1e9, -1e9, -1e9))
    np.testing.assert_allclose(np.asarray(xyz0)[v & ~on_top], pts0[v & ~on_top], atol=2e-5 * depth.max())
    ob = np.asarray(obstacle_map(jnp.asarray(depth), CAM, open_size=1, close_size=1))
    np.testing.assert_array_equal(ob, v & on_top)  # table top at 0.6 m; floor at 0 m
    ref = cv2.morphologyEx(cv2.morphologyEx((v & on_top).astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8)),
                           cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8)) > 0
    np.testing.assert_array_equal(np.asarray(obstacle_map(jnp.asarray(depth), CAM, close_size=5)), ref)
    assert ob.sum() > 100


# ---------------------------------------------------------------- horizontal surfaces
_surf = jax.jit(lambda d, p, pitch, z: horizontal_surfaces(d, None, p, hfov=CAM.hfov, z=z, pitch=pitch))


@settings(max_examples=examples(8), deadline=None)
@given(pitch=st.floats(-0.6, -0.15), z=st.floats(0.8, 1.6), h_top=st.floats(0.3, 0.7),
       th=st.floats(-3.0, 3.0), dist=st.floats(1.2, 2.0))
@example(pitch=-0.4, z=1.2, h_top=0.5, th=0.3, dist=1.6)  # a plainly visible table top: always run
@example(pitch=-0.5, z=0.8046875, h_top=0.625, th=0.0, dist=2.0)  # no top pixel in view: skipped by assume
def test_horizontal_surfaces_on_table_scene(pitch, z, h_top, th, dist):
    cam = SimpleNamespace(hfov=CAM.hfov, z=z, pitch=pitch, yaw=0.0)
    pose = np.array([0.5, -1.0, th])
    cx, cy = 0.5 + dist * math.cos(th), -1.0 + dist * math.sin(th)
    rect = (cx - 0.6, cy - 0.6, cx + 0.6, cy + 0.6)
    depth, on_top, pts = plane_scene(pose, cam, h_top, rect)
    s = _surf(jnp.asarray(depth), jnp.asarray(pose, jnp.float32), pitch, z)
    mask = np.asarray(s.mask)
    interior = ndimage.binary_erosion(on_top, np.ones((3, 3)), border_value=0)
    # the scene must show the table top (a steep pitch from a low camera can look under a far
    # table's top: hypothesis found pitch -0.5, z 0.80, top 0.625 m at 2 m, with no top pixel)
    assume(interior.sum() > 20)
    np.testing.assert_array_equal(mask[interior], True)  # every interior table-top pixel
    assert not mask[~on_top].any()  # floor (height 0) and nothing else
    np.testing.assert_allclose(np.asarray(s.height)[on_top], h_top, atol=1e-4)
    np.testing.assert_allclose(np.asarray(s.xyz)[on_top], pts[on_top], atol=1e-4)
    nrm = np.asarray(s.normal)
    np.testing.assert_allclose(nrm[interior], np.broadcast_to([0, 0, 1], nrm[interior].shape), atol=1e-3)
    floor_int = ndimage.binary_erosion(~on_top & (depth > 0), np.ones((3, 3)), border_value=0)
    assert np.all(nrm[floor_int][:, 2] > math.cos(math.radians(2)))  # the floor is horizontal too


def test_sloped_plane_and_band_rejected():
    cam = SimpleNamespace(hfov=CAM.hfov, z=1.0, pitch=-0.4)
    d = ray_dirs(H, W, cam.hfov, cam.pitch, 0.0)
    # ramp z = 0.5 + 0.5 (x - 1.5): 26.6 deg slope; ray o + t d: t = (0.5 - 0.75 - 1 + ...) solved exactly
    a = 0.5
    t = (0.5 - a * 1.5 - 1.0) / (d[..., 2] - a * d[..., 0])
    depth = np.where(t > 0, t, 0).astype(np.float32)
    s = horizontal_surfaces(jnp.asarray(depth), cam, min_height=-10, max_height=10)
    assert not np.asarray(s.mask).any()
    assert np.asarray(s.mask).shape == (H, W)
    s2 = horizontal_surfaces(jnp.asarray(depth), cam, max_tilt=math.radians(30), min_height=-10, max_height=10)
    assert np.asarray(s2.mask)[2:-2, 2:-2][depth[2:-2, 2:-2] > 0].all()
    with pytest.raises(ValueError, match="min_height"):
        horizontal_surfaces(jnp.asarray(depth), cam, min_height=2.0, max_height=1.0)
    with pytest.raises(ValueError, match="pitch"):
        backproject(jnp.asarray(depth), hfov=1.0, z=1.0)
    with pytest.raises(ValueError, match="depth must be"):
        obstacle_map(jnp.zeros((2, 3, 4)), CAM)

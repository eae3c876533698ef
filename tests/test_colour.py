"""Colour-distribution detector (`perception.colour`) against OpenCV (calcHist, calcBackProject,
boxFilter, connectedComponentsWithStats) and an exact Gaussian-integral colour model."""

import cv2
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from _hyp import examples
from scipy.stats import norm

from jaxrobot.perception.colour import (back_project, colour_histogram, colour_model, detect_colour)

H, W = 48, 64
B = 16


def ref_rg(img):
    x = img.astype(np.float32)
    s = x.sum(-1)
    ok = s >= 30
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.where(ok, x[..., 0] / s, 0).astype(np.float32)
        g = np.where(ok, x[..., 1] / s, 0).astype(np.float32)
    return r, g, ok


def random_image(seed):
    rng = np.random.default_rng(seed)
    img = rng.integers(1, 256, (H, W, 3)).astype(np.uint8)  # all channels >= 1: r, g < 1 strictly
    img[rng.random((H, W)) < 0.1] = rng.integers(1, 8, 3)  # some dark pixels
    return img


_hist = jax.jit(lambda im, m: colour_histogram(im, m, bins=B))
_bp = jax.jit(back_project)


@settings(max_examples=examples(10), deadline=None)
@given(seed=st.integers(0, 10_000))
def test_histogram_and_backprojection_match_opencv(seed):
    img = random_image(seed)
    r, g, ok = ref_rg(img)
    sel = np.zeros((H, W), bool)
    sel[10:30, 5:40] = True
    hist = np.asarray(_hist(jnp.asarray(img), jnp.asarray(sel)))
    ref = cv2.calcHist([r, g], [0, 1], (sel & ok).astype(np.uint8), [B, B], [0, 1, 0, 1])
    np.testing.assert_allclose(hist, ref / ref.sum(), rtol=1e-6, atol=1e-9)
    like = np.asarray(_bp(jnp.asarray(img), jnp.asarray(hist)))
    bp = cv2.calcBackProject([r, g], [0, 1], (hist / hist.max()).astype(np.float32), [0, 1, 0, 1], 1)
    np.testing.assert_allclose(like, np.where(ok, bp, 0), rtol=1e-6, atol=1e-7)


def test_colour_model_matches_gaussian_integral_and_pixel_list():
    col = np.array([200.0, 40.0, 30.0])
    h = np.asarray(colour_model(col, 0.03, bins=B))
    r0, g0 = col[0] / col.sum(), col[1] / col.sum()
    e = np.arange(B + 1) / B
    ref = np.outer(np.diff(norm.cdf(e, r0, 0.03)), np.diff(norm.cdf(e, g0, 0.03)))
    np.testing.assert_allclose(h, ref / ref.sum(), atol=1e-2 * ref.max() / ref.sum())
    assert np.unravel_index(h.argmax(), h.shape) == (int(r0 * B), int(g0 * B))
    # an (N, 3) pixel list gives the same histogram as the image it came from
    img = random_image(1)
    np.testing.assert_allclose(np.asarray(colour_histogram(img.reshape(-1, 3), bins=B)),
                               np.asarray(colour_histogram(img, bins=B)), atol=1e-7)
    with pytest.raises(ValueError, match="spread"):
        colour_model(col, 0.0)
    with pytest.raises(ValueError, match="hist must be"):
        back_project(img, np.ones((4, 5)))


def scene(seed=0):
    rng = np.random.default_rng(seed)
    img = (np.array([120, 120, 110]) + rng.integers(-10, 11, (H, W, 3))).clip(0, 255).astype(np.uint8)
    red = np.array([200, 40, 30])
    img[5:17, 6:22] = red + rng.integers(-8, 9, (12, 16, 3))  # large red box
    img[30:38, 40:46] = (red * 0.5).astype(np.uint8)  # same chromaticity, half the light
    img[36:44, 8:18] = (40, 190, 50)  # green distractor
    img[24:26, 30:32] = red  # 4-pixel red speck
    return img


def ref_detect(img, hist, threshold, smooth, k=4, min_size=4):
    r, g, ok = ref_rg(img)
    like = np.where(ok, cv2.calcBackProject([r, g], [0, 1], (hist / hist.max()).astype(np.float32), [0, 1, 0, 1], 1), 0)
    if smooth > 1:
        like = cv2.boxFilter(like.astype(np.float32), -1, (smooth, smooth), normalize=True, borderType=cv2.BORDER_CONSTANT)
    n, lab, stats, _ = cv2.connectedComponentsWithStats((like >= threshold).astype(np.uint8), connectivity=8)
    dets = []
    for i in range(1, n):
        x, y, w, h, a = stats[i]
        if a >= min_size:
            dets.append((float(like[lab == i].sum()), (y, x, y + h, x + w), a))
    return sorted(dets, reverse=True)[:k], like


_det = jax.jit(detect_colour, static_argnames=("smooth", "max_detections"))


@pytest.mark.parametrize("smooth", [1, 3])
def test_detect_colour_matches_opencv_pipeline(smooth):
    img = scene()
    ex = np.zeros((H, W), bool)
    ex[5:17, 6:22] = True
    hist = colour_histogram(img, ex, bins=B)  # model from the example pixels of the red box
    d = _det(jnp.asarray(img), hist, threshold=0.3, smooth=smooth, max_detections=4)
    ref, like = ref_detect(img, np.asarray(hist), 0.3, smooth)
    np.testing.assert_allclose(np.asarray(d.likelihood), like, atol=1e-6)
    assert int(d.valid.sum()) == len(ref)
    for i, (score, box, area) in enumerate(ref):
        assert tuple(int(v) for v in d.boxes[i]) == box
        assert int(d.sizes[i]) == area
        np.testing.assert_allclose(float(d.scores[i]), score, rtol=1e-5)
    boxes = [tuple(int(v) for v in b) for b, v in zip(d.boxes, d.valid) if v]
    if smooth == 1:  # the red box and its dim copy, exactly; no detection on the green patch
        assert boxes[0] == (5, 6, 17, 22) and (30, 40, 38, 46) in boxes
    assert not any(b[0] >= 34 and b[1] < 20 for b in boxes)


def test_detect_colour_vmap_model_from_colour():
    imgs = np.stack([scene(0), scene(1)[:, ::-1]])
    hist = colour_model(np.array([200.0, 40.0, 30.0]), 0.04, bins=B)
    d = jax.jit(jax.vmap(lambda im: detect_colour(im, hist, threshold=0.3, smooth=1)))(jnp.asarray(imgs))
    assert tuple(int(v) for v in d.boxes[0, 0]) == (5, 6, 17, 22)
    assert tuple(int(v) for v in d.boxes[1, 0]) == (5, W - 22, 17, W - 6)  # mirrored image
    for i in range(2):
        ref, _ = ref_detect(imgs[i], np.asarray(hist), 0.3, 1)
        assert [tuple(int(v) for v in b) for b, v in zip(d.boxes[i], d.valid[i]) if v] == [b for _, b, _ in ref]

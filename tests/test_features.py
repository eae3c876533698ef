"""Per-pixel RGB features against OpenCV references (cvtColor, blur, copyMakeBorder shifts as in the
authors' code) plus properties."""
from __future__ import annotations

import cv2
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from _hyp import examples

from jaxrobot.perception.features import NUM_FEATURES, box_mean, feature_params, rgb_features, rgb_to_lab

PROP = settings(max_examples=examples(10), deadline=None, suppress_health_check=[HealthCheck.too_slow])
H, W = 24, 40
feat_j = jax.jit(rgb_features, static_argnames=("radius", "shift", "space"))


def reference(rgb, radius, shift, space):
    """39 features the way the original builds them: mean map, then padded copies shifted by
    d = shift * 2**k (left, right, up, down), via OpenCV."""
    x = lab64(rgb).astype(np.float32) if space == "lab" else rgb.astype(np.float32) / 255.0
    k = 2 * radius + 1
    m = cv2.blur(x, (k, k), borderType=cv2.BORDER_REPLICATE)
    h, w = m.shape[:2]
    out = [m]
    for s in range(3):
        d = shift * 2 ** s
        p = cv2.copyMakeBorder(m, d, d, d, d, cv2.BORDER_REPLICATE)
        for (x0, y0) in ((0, d), (2 * d, d), (d, 0), (d, 2 * d)):  # left, right, up, down
            out.append(p[y0:y0 + h, x0:x0 + w])
    return np.concatenate(out, -1)


def lab64(rgb):
    """Exact float64 CIE L*a*b* (D65, sRGB companding, CIE 1976 constants)."""
    x = rgb.astype(np.float64) / 255.0
    lin = np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)
    m = np.array([[0.4124564, 0.3575761, 0.1804375], [0.2126729, 0.7151522, 0.0721750],
                  [0.0193339, 0.1191920, 0.9503041]])
    xyz = lin @ m.T / np.array([0.95047, 1.0, 1.08883])
    e = (6 / 29) ** 3
    f = np.where(xyz > e, np.cbrt(xyz), xyz / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.stack([116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]), 200 * (f[..., 1] - f[..., 2])], -1)


def test_lab_matches_cie_and_opencv():
    rng = np.random.default_rng(0)
    cols = np.concatenate([rng.integers(0, 256, (2000, 3)),
                           [[0, 0, 0], [255, 255, 255], [255, 0, 0], [0, 255, 0], [0, 0, 255], [1, 1, 1], [10, 3, 7]]])
    cols = cols.astype(np.uint8)[None]
    got = np.asarray(rgb_to_lab(jnp.asarray(cols)))
    np.testing.assert_allclose(got, lab64(cols), atol=2e-2)
    np.testing.assert_allclose(np.asarray(rgb_to_lab(jnp.asarray(cols.astype(np.float32) / 255.0))), got, atol=2e-4)
    # OpenCV's float conversion interpolates tables (errors up to ~0.3)
    ref = cv2.cvtColor(cols.astype(np.float32) / 255.0, cv2.COLOR_RGB2Lab)
    np.testing.assert_allclose(got, ref, atol=0.5)


@pytest.mark.parametrize("radius", [0, 1, 3])
def test_box_mean_matches_cv2_blur(radius):
    rng = np.random.default_rng(radius)
    img = rng.random((H, W, 3)).astype(np.float32) * 100
    k = 2 * radius + 1
    ref = cv2.blur(img, (k, k), borderType=cv2.BORDER_REPLICATE)
    np.testing.assert_allclose(np.asarray(box_mean(jnp.asarray(img), radius)), ref, atol=1e-3)


@pytest.mark.parametrize("space,radius,shift", [("lab", 2, 3), ("rgb", 1, 5), ("rgb", 0, 30)])
def test_features_match_reference(space, radius, shift):
    rng = np.random.default_rng(7)
    rgb = rng.integers(0, 256, (H, W, 3)).astype(np.uint8)
    rgb[5:15, 10:25] = (200, 30, 40)  # some structure
    got = np.asarray(feat_j(jnp.asarray(rgb), radius=radius, shift=shift, space=space))
    assert got.shape == (H, W, NUM_FEATURES) and got.dtype == np.float32
    np.testing.assert_allclose(got, reference(rgb, radius, shift, space), atol=3e-3)


def test_batch_and_defaults():
    rng = np.random.default_rng(3)
    rgb = rng.integers(0, 256, (2, H, W, 3)).astype(np.uint8)
    got = np.asarray(feat_j(jnp.asarray(rgb)))
    r, s = feature_params(W)
    assert (r, s) == (1, 1)
    assert feature_params(320) == (7, 10)
    assert got.shape == (2, H, W, 39)
    for i in range(2):
        np.testing.assert_allclose(got[i], reference(rgb[i], r, s, "lab"), atol=3e-3)
    v = np.asarray(jax.jit(jax.vmap(lambda x: rgb_features(x, radius=r, shift=s)))(jnp.asarray(rgb)))
    np.testing.assert_allclose(v, got, atol=2e-4)


def test_bad_input():
    with pytest.raises(ValueError, match="uint8"):
        rgb_features(jnp.zeros((4, 4, 3), jnp.float32))
    with pytest.raises(ValueError, match=r"\(\.\.\., H, W, 3\)"):
        rgb_features(jnp.zeros((4, 4), jnp.uint8))
    with pytest.raises(ValueError, match="space"):
        rgb_features(jnp.zeros((4, 4, 3), jnp.uint8), space="hsv")
    with pytest.raises(ValueError, match="shift"):
        rgb_features(jnp.zeros((4, 4, 3), jnp.uint8), shift=0)
    with pytest.raises(ValueError, match="radius"):
        box_mean(jnp.zeros((4, 4, 3)), -1)


@PROP
@given(st.tuples(st.integers(0, 255), st.integers(0, 255), st.integers(0, 255)))
def test_property_constant_image(c):
    """A constant image gives every neighbourhood the pixel's own colour."""
    rgb = np.broadcast_to(np.array(c, np.uint8), (H, W, 3))
    f = np.asarray(feat_j(jnp.asarray(rgb), radius=2, shift=3, space="rgb"))
    np.testing.assert_allclose(f, np.broadcast_to(np.tile(np.array(c, np.float32) / 255.0, 13), f.shape), atol=1e-5)


@PROP
@given(st.integers(0, 2**31 - 1))
def test_property_shift_structure(seed):
    """Neighbour channels are the centre channels of the clamped neighbour pixel."""
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, (H, W, 3)).astype(np.uint8)
    f = np.asarray(feat_j(jnp.asarray(rgb), radius=1, shift=2, space="rgb"))
    m = f[..., :3]
    for k in range(3):
        d = 2 * 2 ** k
        base = 3 + 12 * k
        cols = np.clip(np.arange(W) - d, 0, W - 1)
        np.testing.assert_array_equal(f[..., base:base + 3], m[:, cols])
        rows = np.clip(np.arange(H) + d, 0, H - 1)
        np.testing.assert_array_equal(f[..., base + 9:base + 12], m[rows])

"""Per-pixel RGB features for saliency learning (RL-IAC, Craye et al. 2016, Sec. II-A.1).

The paper encodes "the colour of each pixel and its neighbourhood at different scales" in a
39-dimensional vector per pixel (details in Craye et al., ICDL-EpiRob 2015, "Make3D-inspired"
features; the authors' code builds it the same way): a smoothed colour map M (3 channels), sampled
at the pixel itself and at its 4 neighbours (left, right, up, down) at distances s, 2s and 4s:

    3 (the pixel) + 3 scales x 4 neighbours x 3 channels = 39.

Channel order: [M(r, c), then for each scale k = 0, 1, 2 (distance s * 2**k): M(r, c - d),
M(r, c + d), M(r - d, c), M(r + d, c)], each 3 channels; positions outside the image are clamped
to the nearest edge pixel (replicate border).

One deliberate difference: the original averages the colour over SEEDS superpixels, a sequential
data-dependent hill-climbing segmentation with no static-shape form; here M is a box mean over a
(2 radius + 1)^2 window (separable, via cumulative sums), which plays the same role (colour of a
local patch) and runs under jit / vmap. The colour space is CIE L*a*b* by default (as OpenCV's
float conversion: L in [0, 100], a and b roughly in [-127, 127]) or RGB in [0, 1].
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["NUM_FEATURES", "rgb_to_lab", "box_mean", "rgb_features", "feature_params"]

NUM_FEATURES = 39
_SCALES = 3

# sRGB (D65) -> XYZ, as OpenCV
_M = np.array([[0.412453, 0.357580, 0.180423],
               [0.212671, 0.715160, 0.072169],
               [0.019334, 0.119193, 0.950227]], np.float32)  # numpy: no device program at import
_WHITE = np.array([0.950456, 1.0, 1.088754], np.float32)


def rgb_to_lab(rgb) -> jax.Array:
    """CIE L*a*b* (D65) of sRGB colours, as OpenCV's cvtColor(float RGB in [0, 1], COLOR_RGB2Lab).

    rgb: (..., 3) uint8 (0-255) or float in [0, 1]. Returns (..., 3) float32: L in [0, 100], a, b.
    """
    rgb = jnp.asarray(rgb)
    if rgb.shape[-1:] != (3,):
        raise ValueError(f"rgb_to_lab: last axis must be 3 (RGB), got shape {rgb.shape}")
    x = rgb.astype(jnp.float32) / 255.0 if rgb.dtype == jnp.uint8 else rgb.astype(jnp.float32)
    lin = jnp.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)
    xyz = (lin @ _M.T) / _WHITE
    t = 0.008856
    fx = jnp.where(xyz > t, jnp.cbrt(xyz), 7.787 * xyz + 16.0 / 116.0)
    y = xyz[..., 1]
    L = jnp.where(y > t, 116.0 * fx[..., 1] - 16.0, 903.3 * y)
    a = 500.0 * (fx[..., 0] - fx[..., 1])
    b = 200.0 * (fx[..., 1] - fx[..., 2])
    return jnp.stack([L, a, b], -1)


def _box1d(x, radius: int, axis: int):
    """Mean over a window of 2 radius + 1 along `axis`, replicate border, via a cumulative sum."""
    n = x.shape[axis]
    k = 2 * radius + 1
    xp = jnp.pad(x, [(radius, radius) if i == axis else (0, 0) for i in range(x.ndim)], mode="edge")
    cs = jnp.cumsum(xp, axis=axis, dtype=jnp.float32)
    zero = jnp.zeros_like(jax.lax.slice_in_dim(cs, 0, 1, axis=axis))
    cs = jnp.concatenate([zero, cs], axis)
    hi = jax.lax.slice_in_dim(cs, k, k + n, axis=axis)
    lo = jax.lax.slice_in_dim(cs, 0, n, axis=axis)
    return (hi - lo) / k


def box_mean(img, radius: int) -> jax.Array:
    """Box mean of an (..., H, W, C) float image over (2 radius + 1)^2 windows, replicate border
    (as cv2.blur(img, (k, k), borderType=cv2.BORDER_REPLICATE)). Separable; returns float32."""
    radius = int(radius)
    if radius < 0:
        raise ValueError(f"box_mean: radius must be >= 0 pixels, got {radius}")
    img = jnp.asarray(img, jnp.float32)
    if img.ndim < 3:
        raise ValueError(f"box_mean: image must be (..., H, W, C), got shape {img.shape}")
    if radius == 0:
        return img
    return _box1d(_box1d(img, radius, img.ndim - 3), radius, img.ndim - 2)


def feature_params(width: int, radius: int | None = None, shift: int | None = None) -> tuple[int, int]:
    """(radius, shift) in pixels used by `rgb_features` for an image `width` pixels wide.

    Defaults scale with the image like the original (about 350 superpixels and a base distance of
    10 px at 320 px): radius = max(1, round(width / 45)), shift = max(1, round(width / 32))."""
    r = max(1, round(width / 45)) if radius is None else int(radius)
    s = max(1, round(width / 32)) if shift is None else int(shift)
    if r < 0:
        raise ValueError(f"rgb_features: radius must be >= 0 pixels, got {r}")
    if s < 1:
        raise ValueError(f"rgb_features: shift must be >= 1 pixel, got {s}")
    return r, s


def _shift(m, dr: int, dc: int):
    """m[clip(r + dr), clip(c + dc)] for an (H, W, C) map (replicate border), by static slicing."""
    h, w = m.shape[:2]
    ar, ac = min(abs(dr), h), min(abs(dc), w)
    p = jnp.pad(m, ((ar, ar), (ac, ac), (0, 0)), mode="edge")
    r0 = ar + max(min(dr, h), -h)
    c0 = ac + max(min(dc, w), -w)
    return jax.lax.slice(p, (r0, c0, 0), (r0 + h, c0 + w, m.shape[2]))


def rgb_features(rgb, radius: int | None = None, shift: int | None = None, space: str = "lab") -> jax.Array:
    """The 39-dimensional per-pixel colour features of RL-IAC.

    rgb: (..., H, W, 3) uint8 RGB image(s) (leading batch dims allowed; vmap works too).
    radius: box-mean radius in pixels (window 2 radius + 1); shift: base neighbour distance s in
    pixels (neighbours at s, 2s, 4s); defaults from `feature_params(W)`. space: 'lab' (CIE L*a*b*,
    as OpenCV) or 'rgb' (in [0, 1]).
    Returns (..., H, W, 39) float32; channel layout in the module docstring.
    """
    rgb = jnp.asarray(rgb)
    if rgb.ndim < 3 or rgb.shape[-1] != 3:
        raise ValueError(f"rgb_features: image must be (..., H, W, 3), got shape {rgb.shape}")
    if rgb.dtype != jnp.uint8:
        raise ValueError(f"rgb_features: image must be uint8 RGB, got dtype {rgb.dtype}")
    if space not in ("lab", "rgb"):
        raise ValueError(f"rgb_features: space must be 'lab' or 'rgb', got {space!r}")
    h, w = rgb.shape[-3:-1]
    r, s = feature_params(w, radius, shift)
    x = rgb_to_lab(rgb) if space == "lab" else rgb.astype(jnp.float32) / 255.0
    m = box_mean(x, r)

    def one(m):
        feats = [m]
        for k in range(_SCALES):
            d = s * 2 ** k
            feats += [_shift(m, 0, -d), _shift(m, 0, d), _shift(m, -d, 0), _shift(m, d, 0)]
        return jnp.concatenate(feats, -1)

    fn = one
    for _ in range(m.ndim - 3):
        fn = jax.vmap(fn)
    return fn(m)

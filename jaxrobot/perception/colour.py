"""Colour-distribution detector (Ziegler et al. 2010, "informed search"): top-down saliency by
back-projecting a target's colour histogram, and boxes of the strongest blobs.

Colours are normalised rg chromaticity, r = R / (R + G + B), g = G / (R + G + B), which is invariant
to the brightness of the light; the histogram has `bins` x `bins` static bins over [0, 1]^2 (bin
floor(v * bins), the value 1 going to the last bin). Pixels darker than `min_sum` (R + G + B, in
0..765) carry no reliable chromaticity and are ignored (likelihood 0).
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from .components import component_boxes, component_reduce, label_components

__all__ = ["chromaticity", "colour_histogram", "colour_model", "back_project", "detect_colour",
           "ColourDetections"]


def _rgb255(rgb, who):
    rgb = jnp.asarray(rgb)
    if rgb.ndim == 2 and rgb.shape[-1] == 3:  # (N, 3) pixel list
        rgb = rgb[:, None, :]
    if rgb.ndim != 3 or rgb.shape[-1] != 3:
        raise ValueError(f"{who}: rgb must be (H, W, 3) or (N, 3), got shape {rgb.shape}")
    if rgb.dtype == jnp.uint8:
        return rgb.astype(jnp.float32)
    return rgb.astype(jnp.float32) * 255.0  # floats are taken to be in [0, 1]


def _check_bins(bins):
    if int(bins) < 1:
        raise ValueError(f"colour: bins must be >= 1, got {bins}")
    return int(bins)


def chromaticity(rgb, min_sum: float = 30.0):
    """Normalised rg chromaticity. rgb: (H, W, 3) uint8 (or float in [0, 1]) or (N, 3).
    Returns (r (H, W), g (H, W), ok (H, W) bool = R + G + B >= min_sum); r = g = 0 where not ok."""
    x = _rgb255(rgb, "chromaticity")
    s = x.sum(-1)
    ok = s >= jnp.maximum(min_sum, 1e-6)
    d = jnp.where(ok, s, 1.0)
    return jnp.where(ok, x[..., 0] / d, 0.0), jnp.where(ok, x[..., 1] / d, 0.0), ok


def _bin(v, bins: int):
    return jnp.clip(jnp.floor(v * bins).astype(jnp.int32), 0, bins - 1)


def colour_histogram(rgb, mask=None, *, bins: int = 16, min_sum: float = 30.0) -> jax.Array:
    """Colour model from example pixels: the normalised rg histogram.

    rgb: (H, W, 3) image or (N, 3) pixels (uint8, or float in [0, 1]); mask: (H, W) / (N,) bool of the
    pixels to use (None = all). Returns (bins, bins) float32 indexed [r_bin, g_bin], summing to 1
    (all zeros if no usable pixel).
    """
    bins = _check_bins(bins)
    r, g, ok = chromaticity(rgb, min_sum)
    if mask is not None:
        mask = jnp.asarray(mask, bool).reshape(ok.shape)
        ok = ok & mask
    idx = _bin(r, bins) * bins + _bin(g, bins)
    h = jax.ops.segment_sum(ok.astype(jnp.float32).reshape(-1), idx.reshape(-1), num_segments=bins * bins)
    return (h / jnp.maximum(h.sum(), 1.0)).reshape(bins, bins)


def colour_model(colour, spread: float = 0.03, *, bins: int = 16) -> jax.Array:
    """Colour model from an RGB colour and a spread: an isotropic Gaussian in rg chromaticity.

    colour: (3,) RGB (0..255); spread: standard deviation in chromaticity units (> 0). The Gaussian
    is averaged over each bin (8 x 8 sub-samples). Returns (bins, bins) float32 summing to 1.
    """
    bins = _check_bins(bins)
    if not spread > 0:
        raise ValueError(f"colour_model: spread must be > 0, got {spread}")
    c = jnp.asarray(colour, jnp.float32)
    if c.shape != (3,):
        raise ValueError(f"colour_model: colour must be (3,) RGB, got shape {c.shape}")
    s = jnp.maximum(c.sum(), 1e-6)
    r0, g0 = c[0] / s, c[1] / s
    sub = 8
    t = (jnp.arange(bins * sub, dtype=jnp.float32) + 0.5) / (bins * sub)
    gr = jnp.exp(-0.5 * ((t - r0) / spread) ** 2).reshape(bins, sub).sum(-1)
    gg = jnp.exp(-0.5 * ((t - g0) / spread) ** 2).reshape(bins, sub).sum(-1)
    h = gr[:, None] * gg[None, :]
    return h / jnp.maximum(h.sum(), 1e-30)


def back_project(rgb, hist, *, min_sum: float = 30.0, normalise: bool = True) -> jax.Array:
    """Per-pixel likelihood of the target colour (histogram back-projection, as cv2.calcBackProject).

    rgb: (H, W, 3) uint8 or float in [0, 1]; hist: (B, B) rg histogram (`colour_histogram`,
    `colour_model`). Returns (H, W) float32 = hist[r_bin, g_bin], divided by max(hist) when
    `normalise` (so in [0, 1]); 0 for pixels darker than `min_sum`.
    """
    hist = jnp.asarray(hist, jnp.float32)
    if hist.ndim != 2 or hist.shape[0] != hist.shape[1]:
        raise ValueError(f"back_project: hist must be (B, B), got shape {hist.shape}")
    bins = hist.shape[0]
    r, g, ok = chromaticity(rgb, min_sum)
    if normalise:
        hist = hist / jnp.maximum(hist.max(), 1e-30)
    return jnp.where(ok, hist[_bin(r, bins), _bin(g, bins)], 0.0)


class ColourDetections(NamedTuple):
    """Blobs of the target colour, padded to a static count K, strongest first."""
    boxes: jax.Array  # (K, 4) int32 [r0, c0, r1, c1] image pixels, half-open
    scores: jax.Array  # (K,) float32 sum of the likelihood over the blob's pixels
    mean_likelihood: jax.Array  # (K,) float32
    sizes: jax.Array  # (K,) int32 pixel counts
    valid: jax.Array  # (K,) bool
    likelihood: jax.Array  # (H, W) float32 the (smoothed) likelihood map


def detect_colour(rgb, hist, *, threshold: float = 0.3, smooth: int = 3, max_detections: int = 4,
                  min_size: int = 4, max_candidates: int = 16, min_sum: float = 30.0,
                  connectivity: int = 8) -> ColourDetections:
    """Colour-distribution detector: boxes of the strongest blobs of the back-projected likelihood.

    rgb: (H, W, 3) uint8 or float in [0, 1]; hist: (B, B) rg colour model. The normalised likelihood
    (`back_project`) is smoothed with a `smooth` x `smooth` box mean (1 = none, zero padding),
    thresholded at `threshold` (in [0, 1]) and labelled (`connectivity` 4 or 8); of the
    `max_candidates` largest components those with >= `min_size` pixels are ranked by their summed
    likelihood. Returns `ColourDetections` with `max_detections` slots. vmap over a batch of images.
    """
    if max_detections < 1 or max_candidates < 1:
        raise ValueError("detect_colour: max_detections and max_candidates must be >= 1")
    if smooth < 1 or smooth % 2 == 0:
        raise ValueError(f"detect_colour: smooth must be an odd size >= 1, got {smooth}")
    like = back_project(rgb, hist, min_sum=min_sum)
    if smooth > 1:
        like = lax.reduce_window(like, 0.0, lax.add, (smooth, smooth), (1, 1), "SAME") / (smooth * smooth)
    lab = label_components(like >= threshold, connectivity=connectivity)
    boxes, sizes, valid, ids = component_boxes(lab, max(max_candidates, max_detections), return_ids=True)
    score = component_reduce(lab, like, ids, "sum")
    keep = valid & (sizes >= min_size)
    _, idx = lax.top_k(jnp.where(keep, score, -jnp.inf), max_detections)
    keep = keep[idx]
    boxes, sizes, score = boxes[idx], sizes[idx], score[idx]
    mean = score / jnp.maximum(sizes, 1)
    z = lambda a: jnp.where(keep.reshape((-1,) + (1,) * (a.ndim - 1)), a, 0).astype(a.dtype)
    return ColourDetections(z(boxes), z(score), z(mean), z(sizes), keep, like)

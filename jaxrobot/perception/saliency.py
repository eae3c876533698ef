"""Bottom-up attention as in Curious George (Meger et al. 2008, section III): spectral-residual
saliency on opponent-colour channels, bright salient regions, and the obstacle map from depth.

- `saliency`: the spectral residual of Hou & Zhang (2007) per channel (intensity, red-green,
  yellow-blue; the channels of Walther & Koch's toolbox, which the paper follows), summed.
- `bright_regions`: a jit-able stand-in for the paper's bright MSERs: the saliency map is thresholded
  at `levels` static levels from the paper's threshold (proportional to the image's mean intensity,
  so each region's smallest saliency is above it) up to the map's maximum; when the map's maximum
  is below the threshold there is no region at all (the paper's "zero or many salient regions");
  components at each level
  are nested in those of the level below. The paper's rules: a region must be more than 20 % smaller
  than the next larger nested region (`nest_ratio`) and overlap the obstacle map by >= 20 %
  (`min_overlap`). Optionally each box is shrunk about its centre (`box_shrink`).
- `obstacle_map`: pixels whose back-projected point is more than 10 cm above the floor, cleaned by a
  morphological opening then closing (square kernels, OpenCV's border convention).
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from .components import component_boxes, component_reduce, label_components
from .surfaces import backproject

__all__ = ["opponent_channels", "downsample", "spectral_residual", "saliency", "bright_regions",
           "BrightRegions", "salient_regions", "obstacle_map", "erode", "dilate", "opening", "closing", "mean_intensity"]


def _rgb01(rgb, who):
    rgb = jnp.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[-1] != 3:
        raise ValueError(f"{who}: rgb must be (H, W, 3), got shape {rgb.shape}")
    if rgb.dtype == jnp.uint8:
        return rgb.astype(jnp.float32) / 255.0
    return rgb.astype(jnp.float32)


def opponent_channels(rgb, min_luminance: float = 0.1) -> jax.Array:
    """Intensity, red-green and yellow-blue channels (Walther & Koch 2006).

    rgb: (H, W, 3) uint8 (0..255) or float in [0, 1]. Returns (3, H, W) float32:
    I = (r + g + b) / 3, RG = (r - g) / max(r, g, b), BY = (b - min(r, g)) / max(r, g, b);
    RG and BY are 0 where max(r, g, b) < `min_luminance` (hue is meaningless in the dark).
    """
    x = _rgb01(rgb, "opponent_channels")
    r, g, b = x[..., 0], x[..., 1], x[..., 2]
    i = (r + g + b) / 3.0
    mx = jnp.maximum(jnp.maximum(r, g), b)
    lit = mx >= min_luminance
    den = jnp.where(lit, mx, 1.0)
    rg = jnp.where(lit, (r - g) / den, 0.0)
    by = jnp.where(lit, (b - jnp.minimum(r, g)) / den, 0.0)
    return jnp.stack([i, rg, by]).astype(jnp.float32)


def mean_intensity(rgb) -> jax.Array:
    """Mean of (r + g + b) / 3 over the image, in [0, 1]. rgb: (H, W, 3) uint8 or float in [0, 1]."""
    x = _rgb01(rgb, "mean_intensity")
    return jnp.mean(x)


def downsample(x, width: int = 64) -> jax.Array:
    """Downsample (..., H, W) maps to about `width` columns by block averaging.

    The factor is k = max(1, W // width); H and W are cropped to multiples of k (the last rows and
    columns are dropped), then each k x k block is averaged (cv2.INTER_AREA for integer factors).
    Returns (..., H // k, W // k) float32.
    """
    x = jnp.asarray(x, jnp.float32)
    if width < 1:
        raise ValueError(f"downsample: width must be >= 1, got {width}")
    h, w = x.shape[-2:]
    k = max(1, w // width)
    if k == 1:
        return x
    hh, ww = h // k, w // k
    x = x[..., : hh * k, : ww * k]
    x = x.reshape(x.shape[:-2] + (hh, k, ww, k))
    return x.mean(axis=(-3, -1))


def _blur_matrix(n: int, sigma: float):
    """(n, n) float32 matrix M with (M @ x) = scipy.ndimage.gaussian_filter1d(x, sigma, mode='reflect',
    truncate=4) along the first axis (symmetric borders folded into the matrix)."""
    rad = int(4.0 * sigma + 0.5)
    t = np.arange(-rad, rad + 1, dtype=np.float64)
    k = np.exp(-0.5 * (t / sigma) ** 2)
    k /= k.sum()
    m = np.zeros((n, n))
    for i in range(n):
        for j, wgt in zip(range(i - rad, i + rad + 1), k):
            jj = j % (2 * n)  # symmetric extension: ... c b a | a b c ... period 2n
            jj = jj if jj < n else 2 * n - 1 - jj
            m[i, jj] += wgt
    return jnp.asarray(m, jnp.float32)


def _gaussian_blur(x, sigma: float):
    """Separable Gaussian blur of (..., h, w) maps as two small matrix products."""
    if sigma <= 0:
        return x
    h, w = x.shape[-2:]
    mr, mc = _blur_matrix(h, sigma), _blur_matrix(w, sigma)
    hp = lax.Precision.HIGHEST
    return jnp.matmul(jnp.matmul(mr, x, precision=hp), mc.T, precision=hp)


def spectral_residual(x, sigma: float = 2.5, box: int = 3) -> jax.Array:
    """Spectral-residual saliency of one channel (Hou & Zhang 2007).

    x: (..., h, w) float. With F = FFT2(x), L = log|F|, R = L - box_filter(L) (a `box` x `box` mean,
    periodic borders since the spectrum is periodic), the map is Gaussian_sigma(|IFFT2(exp(R) F/|F|)|^2)
    (sigma in map pixels, symmetric borders, truncated at 4 sigma). |F| is floored at 1e-6 max|F| so
    that empty bins carry no phase. The map is scaled by the pixel count h w (numpy's ifft2 divides by
    it), so that before the blur its mean over the pixels is the mean of exp(2 R) over the
    frequencies (Parseval): about 1 for a flat residual spectrum, whatever the map size.
    Returns (..., h, w) float32 (not normalised).
    """
    x = jnp.asarray(x, jnp.float32)
    if box < 1 or box % 2 == 0:
        raise ValueError(f"spectral_residual: box must be an odd size >= 1, got {box}")
    F = jnp.fft.fft2(x)
    amp = jnp.abs(F)
    floor = 1e-6 * jnp.max(amp, axis=(-2, -1), keepdims=True) + 1e-30
    a = jnp.maximum(amp, floor)
    L = jnp.log(a)
    r = box // 2
    pad = [(0, 0)] * (L.ndim - 2) + [(r, r), (r, r)]
    Lp = jnp.pad(L, pad, mode="wrap")
    h, w = L.shape[-2:]
    m: jax.Array | float = 0.0
    for i in range(box):
        for j in range(box):
            m = m + Lp[..., i:i + h, j:j + w]
    R = L - m / (box * box)
    spec = jnp.exp(R) * (F / a)
    s = jnp.abs(jnp.fft.ifft2(spec)) ** 2 * (h * w)
    return _gaussian_blur(s.astype(jnp.float32), sigma)


def saliency(rgb, width: int = 64, sigma: float = 2.5, normalise: bool = True) -> jax.Array:
    """Colour spectral-residual saliency map (Curious George, section III-B).

    rgb: (H, W, 3) uint8 or float in [0, 1]. The opponent channels (`opponent_channels`) are
    downsampled to about `width` columns (`downsample`), each channel's `spectral_residual` (blur
    `sigma` in map pixels) is computed and the three maps are summed. normalise: divide by the map's
    maximum (so the map is in [0, 1]; an all-zero map stays 0); without it the map keeps the
    spectral residual's scale (see `spectral_residual`), the scale the paper's threshold applies to.
    Returns (h, w) float32 with (h, w) = downsample's output shape. vmap over a batch of images.
    """
    ch = downsample(opponent_channels(rgb), width)
    s = spectral_residual(ch, sigma).sum(0)
    if normalise:
        s = s / jnp.maximum(jnp.max(s), 1e-30)
    return s


class BrightRegions(NamedTuple):
    """Salient regions, padded to a static count R (sorted by mean saliency, best first)."""
    boxes: jax.Array  # (R, 4) float32 [r0, c0, r1, c1] in map pixels, half-open, after box_shrink
    sizes: jax.Array  # (R,) int32 pixel counts of the regions
    min_saliency: jax.Array  # (R,) float32 smallest saliency inside each region
    mean_saliency: jax.Array  # (R,) float32
    overlap: jax.Array  # (R,) float32 fraction of the region's pixels on the obstacle map
    level: jax.Array  # (R,) int32 threshold level the region was found at (0 = lowest)
    valid: jax.Array  # (R,) bool


def bright_regions(sal, threshold, obstacle=None, *, levels: int = 4, max_per_level: int = 8,
                   max_regions: int = 8, nest_ratio: float = 0.8, min_overlap: float = 0.2,
                   min_size: int = 4, box_shrink: float = 0.0, connectivity: int = 4) -> BrightRegions:
    """Bright salient regions of a saliency map under jit (the paper's bright-MSER rules).

    sal: (h, w) float saliency map. threshold: scalar; regions are components of sal >= t_l with
    t_l = threshold + (max(sal) - threshold) * l / levels, l = 0 .. levels-1 (so every region's
    smallest saliency is >= threshold; the paper uses threshold = k * mean image intensity, see
    `mean_intensity`). obstacle: (h, w) bool obstacle map at the map's resolution or None (no
    overlap rule). Rules: size >= `min_size` pixels; a region at level l > 0 must have
    size < nest_ratio * size of the level-(l-1) region containing it ("more than 20 % smaller than
    the next larger nested region"); the fraction of its pixels on the obstacle map must be
    >= min_overlap. box_shrink in [0, 1): boxes shrink about their centre by that fraction of their
    side (0.2 = 20 % smaller). At most `max_per_level` components per level (the largest) are
    considered. Returns `BrightRegions` padded to `max_regions`. vmap over a batch of maps.
    """
    sal = jnp.asarray(sal, jnp.float32)
    if sal.ndim != 2:
        raise ValueError(f"bright_regions: sal must be (h, w), got shape {sal.shape}")
    if levels < 1 or max_per_level < 1 or max_regions < 1:
        raise ValueError("bright_regions: levels, max_per_level and max_regions must be >= 1")
    if not 0.0 <= box_shrink < 1.0:
        raise ValueError(f"bright_regions: box_shrink must be in [0, 1), got {box_shrink}")
    if obstacle is not None:
        obstacle = jnp.asarray(obstacle)
        if obstacle.shape != sal.shape:
            raise ValueError(f"bright_regions: obstacle {obstacle.shape} must match the saliency map {sal.shape}"
                             " (use `downsample(obstacle, width) >= 0.5`)")
    thr = jnp.asarray(threshold, jnp.float32)
    smax = jnp.max(sal)
    prev_lab = None
    prev_sizes = None
    out = []
    for l in range(levels):
        t = thr + (smax - thr) * (l / levels)
        mask = (sal >= t) & (smax >= thr)
        lab = label_components(mask, connectivity=connectivity)
        boxes, sizes, valid, ids = component_boxes(lab, max_per_level, return_ids=True)
        smin = component_reduce(lab, sal, ids, "min")
        smean = component_reduce(lab, sal, ids, "mean")
        if obstacle is not None:
            ov = component_reduce(lab, obstacle.astype(jnp.float32), ids, "mean")
        else:
            ov = jnp.ones_like(smean)
        keep = valid & (sizes >= min_size) & (ov >= min_overlap)
        if prev_lab is not None:
            seed = jnp.maximum(ids - 1, 0)  # the component's min-index pixel lies in its parent
            parent = prev_lab.reshape(-1)[seed]
            assert prev_sizes is not None  # set together with prev_lab
            psize = prev_sizes[parent]
            keep = keep & (sizes.astype(jnp.float32) < nest_ratio * psize.astype(jnp.float32))
        n = lab.size
        prev_sizes = jax.ops.segment_sum(jnp.ones(n, jnp.int32), lab.reshape(-1), num_segments=n + 1)
        prev_lab = lab
        out.append((boxes, sizes, smin, smean, ov, jnp.full(sizes.shape, l, jnp.int32), keep))
    boxes, sizes, smin, smean, ov, lev, keep = (jnp.concatenate(z) for z in zip(*out))
    score = jnp.where(keep, smean, -jnp.inf)
    r = min(max_regions, score.shape[0])
    _, idx = lax.top_k(score, r)
    sel = lambda a: a[idx]
    boxes, sizes, smin, smean, ov, lev, keep = map(sel, (boxes, sizes, smin, smean, ov, lev, keep))
    b = boxes.astype(jnp.float32)
    if box_shrink:
        cr, cc = (b[:, 0] + b[:, 2]) / 2, (b[:, 1] + b[:, 3]) / 2
        hr, hc = (b[:, 2] - b[:, 0]) * (1 - box_shrink) / 2, (b[:, 3] - b[:, 1]) * (1 - box_shrink) / 2
        b = jnp.stack([cr - hr, cc - hc, cr + hr, cc + hc], -1)
    if r < max_regions:
        p = max_regions - r
        padf = lambda a: jnp.concatenate([a, jnp.zeros((p,) + a.shape[1:], a.dtype)])
        b, sizes, smin, smean, ov, lev, keep = map(padf, (b, sizes, smin, smean, ov, lev, keep))
    z = lambda a: jnp.where(keep.reshape((-1,) + (1,) * (a.ndim - 1)), a, 0).astype(a.dtype)
    return BrightRegions(z(b), z(sizes), z(smin), z(smean), z(ov), z(lev), keep)


def _shift_reduce(mask, size: int, op, fill):
    if size < 1 or size % 2 == 0:
        raise ValueError(f"morphology: kernel size must be odd and >= 1, got {size}")
    r = size // 2
    h, w = mask.shape[-2:]
    pad = [(0, 0)] * (mask.ndim - 2) + [(r, r), (r, r)]
    mp = jnp.pad(mask, pad, constant_values=fill)
    out = None
    for i in range(size):  # separable would also do; size is small and static
        for j in range(size):
            s = mp[..., i:i + h, j:j + w]
            out = s if out is None else op(out, s)
    return out


def erode(mask, size: int = 3) -> jax.Array:
    """Binary erosion by a size x size square, pixels outside the image count as set (as OpenCV).
    mask: (..., H, W) bool. Returns (..., H, W) bool."""
    return _shift_reduce(jnp.asarray(mask, bool), size, jnp.logical_and, True)


def dilate(mask, size: int = 3) -> jax.Array:
    """Binary dilation by a size x size square, pixels outside the image count as unset (as OpenCV).
    mask: (..., H, W) bool. Returns (..., H, W) bool."""
    return _shift_reduce(jnp.asarray(mask, bool), size, jnp.logical_or, False)


def opening(mask, size: int = 3) -> jax.Array:
    """Erosion then dilation (removes specks smaller than the kernel), as cv2.MORPH_OPEN."""
    return dilate(erode(mask, size), size)


def closing(mask, size: int = 3) -> jax.Array:
    """Dilation then erosion (fills gaps smaller than the kernel), as cv2.MORPH_CLOSE."""
    return erode(dilate(mask, size), size)


def obstacle_map(depth, cam=None, *, min_elevation: float = 0.10, open_size: int = 3, close_size: int = 3,
                 hfov=None, z=None, pitch=None) -> jax.Array:
    """Obstacle map from a depth image (Curious George, section III-A).

    depth: (H, W) z-depth in metres (0 = invalid); cam (hfov, z, pitch) or keyword intrinsics, see
    `jaxrobot.perception.surfaces.backproject`. A valid pixel is an obstacle when its back-projected
    point is more than `min_elevation` metres above the floor; the mask is then cleaned by an opening
    (`open_size`) and a closing (`close_size`) with square kernels (1 = skip). Returns (H, W) bool.
    """
    xyz, valid = backproject(depth, cam, None, hfov=hfov, z=z, pitch=pitch, yaw=0.0)
    m = valid & (xyz[..., 2] > min_elevation)
    if open_size > 1:
        m = opening(m, open_size)
    if close_size > 1:
        m = closing(m, close_size)
    return m


def salient_regions(rgb, obstacle=None, *, k: float = 20.0, width: int = 64, sigma: float = 2.5,
                    normalise: bool = False, **region_kw) -> tuple[jax.Array, BrightRegions]:
    """Saliency map and bright regions of an image, boxes in image pixels.

    rgb: (H, W, 3) uint8 or float in [0, 1]; obstacle: (H, W) bool (e.g. `obstacle_map`) or None.
    The threshold is k * mean_intensity(rgb), applied as the paper orders it: to the raw summed
    saliency map (`saliency(..., normalise=False)`, the spectral residual's scale), so an image whose
    saliency nowhere reaches the threshold has no region at all. normalise=True applies the same
    threshold to the max-normalised map instead (the map's maximum is 1, so unless k * mean
    intensity > 1 some region always passes: it can order regions but never say "nothing here").
    The obstacle map is downsampled with the saliency map (a map pixel is an obstacle when >= half
    its block is). region_kw go to `bright_regions`. Returns (saliency (h, w) float32, raw or
    normalised as asked, BrightRegions with boxes (R, 4) [r0, c0, r1, c1] in image pixels, i.e. map
    boxes times the downsampling factor).
    """
    if isinstance(k, (int, float)) and not k >= 0:
        raise ValueError(f"salient_regions: k (threshold per unit mean intensity) must be >= 0, got {k}")
    s = saliency(rgb, width=width, sigma=sigma, normalise=normalise)
    ob = None
    if obstacle is not None:
        obstacle = jnp.asarray(obstacle)
        if obstacle.shape != jnp.shape(rgb)[:2]:
            raise ValueError(f"salient_regions: obstacle {obstacle.shape} must be (H, W) of the image")
        ob = downsample(obstacle.astype(jnp.float32), width) >= 0.5
    reg = bright_regions(s, k * mean_intensity(rgb), ob, **region_kw)
    f = max(1, jnp.shape(rgb)[1] // width)
    return s, reg._replace(boxes=reg.boxes * f)

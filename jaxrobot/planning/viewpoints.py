"""Viewpoints on attention regions of a SeAM layer (Ziegler et al. 2010, Sec. 3, "Viewpoint Computation").

The layer is binarised (attention: value < 0.5), split into connected regions, each region dilated by
about a metre (a disc), and the dilation reduced to its edge cells (cells of the dilation with a
4-neighbour outside it: the cells a Sobel filter marks). Edge cells that are unreachable (the
`wavefront` field from the robot is inf), too close to obstacles or not known free are dropped; the rest
are clustered by k-means (fixed iterations, static k, farthest-point initialisation); every cluster is
a viewpoint: its centroid, the member cell nearest the centroid (a valid navigation goal), and a
heading toward the centroid of the attention region nearest to it.

Grid convention as `World`: cell (i, j) covers x in [j*res, (j+1)*res], y in [i*res, (i+1)*res]
metres; centres ((j + 0.5) res, (i + 0.5) res). All functions are jit / vmap friendly.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any
import math

import jax
import jax.numpy as jnp
from flax import struct
from jax import lax

from ..perception.components import component_boxes, component_reduce, label_components
from .wavefront import inflate

__all__ = ["Viewpoints", "kmeans", "farthest_point_init", "ring_cells", "viewpoint_candidates",
           "viewpoints"]


@struct.dataclass
class Viewpoints:
    """k viewpoints (static k; `valid` marks the real ones)."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> Viewpoints: ...

    xy: jax.Array  # (k, 2) float32 metres: member cell centre nearest the cluster centroid
    centroid: jax.Array  # (k, 2) float32 metres: k-means centroid of the cluster
    heading: jax.Array  # (k,) float32 radians: from xy toward the nearest attention region's centroid
    count: jax.Array  # (k,) int32 member cells of each cluster
    valid: jax.Array  # (k,) bool


def _cell_centres(shape, res):
    h, w = shape
    ii, jj = jnp.meshgrid(jnp.arange(h, dtype=jnp.float32), jnp.arange(w, dtype=jnp.float32), indexing="ij")
    return jnp.stack([(jj + 0.5) * res, (ii + 0.5) * res], -1).reshape(h * w, 2)


def farthest_point_init(points, valid, k: int) -> jax.Array:
    """(k, 2) initial centroids by farthest-point sampling: the first valid point, then repeatedly the
    valid point farthest from those chosen (ties: lowest index). points: (N, 2); valid: (N,) bool.
    With fewer than k distinct valid points some picks repeat (their clusters end up empty)."""
    points = jnp.asarray(points, jnp.float32)
    valid = jnp.asarray(valid, bool)
    first = jnp.argmax(valid)
    d0 = jnp.sum((points - points[first]) ** 2, -1)
    init = jnp.zeros((k, points.shape[1]), jnp.float32).at[0].set(points[first])

    def body(m, c):
        cent, dmin = c
        nxt = jnp.argmax(jnp.where(valid, dmin, -1.0))
        p = points[nxt]
        return cent.at[m].set(p), jnp.minimum(dmin, jnp.sum((points - p) ** 2, -1))

    init, _ = lax.fori_loop(1, k, body, (init, d0))
    return init


def kmeans(points, valid, init, iters: int = 10):
    """Lloyd's k-means with a fixed number of iterations.

    points: (N, D) float; valid: (N,) bool (invalid points are ignored); init: (k, D) initial centroids;
    iters: static number of (assign, update) rounds. A point goes to its nearest centroid (ties: lowest
    index); an empty cluster keeps its centroid. Returns centroids (k, D) float32, counts (k,) int32 of
    valid members under the final centroids, assign (N,) int32 (-1 for invalid points).
    """
    points = jnp.asarray(points, jnp.float32)
    valid = jnp.asarray(valid, bool)
    init = jnp.asarray(init, jnp.float32)
    if points.ndim != 2 or init.ndim != 2 or init.shape[1] != points.shape[1]:
        raise ValueError(f"kmeans: points (N, D) and init (k, D) expected, got {points.shape} and {init.shape}")
    if valid.shape != points.shape[:1]:
        raise ValueError(f"kmeans: valid must be ({points.shape[0]},), got {valid.shape}")
    if int(iters) < 0:
        raise ValueError(f"kmeans: iters must be >= 0, got {iters}")
    k = init.shape[0]
    wgt = valid.astype(jnp.float32)

    def assign_to(c):
        d2 = jnp.sum((points[:, None, :] - c[None, :, :]) ** 2, -1)  # (N, k)
        return jnp.argmin(d2, axis=1).astype(jnp.int32)

    def body(_, c):
        a = assign_to(c)
        s = jax.ops.segment_sum(points * wgt[:, None], a, num_segments=k)
        n = jax.ops.segment_sum(wgt, a, num_segments=k)
        return jnp.where(n[:, None] > 0, s / jnp.maximum(n, 1.0)[:, None], c)

    cent = lax.fori_loop(0, int(iters), body, init)
    a = assign_to(cent)
    counts = jax.ops.segment_sum(valid.astype(jnp.int32), a, num_segments=k)
    return cent, counts, jnp.where(valid, a, -1)


def _disc(res: float, radius: float):
    """(2p+1, 2p+1) float32 disc: offsets whose centre distance is <= radius metres."""
    p = int(math.floor(radius / res + 1e-6))
    o = jnp.arange(-p, p + 1, dtype=jnp.float32) * res
    return (jnp.hypot(o[:, None], o[None, :]) <= radius + 1e-6 * res).astype(jnp.float32), p


def _dilate_fft(masks, kernel, p: int):
    """Binary dilation of (R, H, W) bool masks by a symmetric (2p+1)^2 0/1 kernel (outside the grid
    is empty), as an FFT convolution: O(H W log) per mask whatever the kernel size. The convolved
    values are integer counts, so the rounding error (<< 0.5) cannot flip the threshold."""
    _, h, w = masks.shape
    s = (h + 2 * p, w + 2 * p)  # full linear-convolution size: no circular wrap-around
    fm = jnp.fft.rfft2(masks.astype(jnp.float32), s=s)
    fk = jnp.fft.rfft2(kernel, s=s)
    full = jnp.fft.irfft2(fm * fk[None], s=s)
    return full[:, p:p + h, p:p + w] > 0.5


def ring_cells(attention, res: float, dilate_m: float = 1.0, max_regions: int = 8):
    """Edge cells of each attention region's dilation.

    attention: (H, W) bool. The `max_regions` largest 8-connected regions are each dilated by a disc of
    radius `dilate_m` metres (cells whose centres lie within dilate_m of a region cell's centre); a
    dilation's edge cells are its cells with a 4-neighbour outside it (outside the grid counts as
    outside). Returns edge (H, W) bool (union over regions), labels (H, W) int32 (region labels of
    `label_components`), ids (R,) int32 labels of the regions used and their valid (R,) bool.
    """
    attention = jnp.asarray(attention, bool)
    if attention.ndim != 2:
        raise ValueError(f"ring_cells: attention must be (H, W), got shape {attention.shape}")
    if not float(dilate_m) > 0:
        raise ValueError(f"ring_cells: dilate_m must be > 0 metres, got {dilate_m}")
    if int(max_regions) < 1:
        raise ValueError(f"ring_cells: max_regions must be >= 1, got {max_regions}")
    labels = label_components(attention, connectivity=8)
    _, _, rvalid, ids = component_boxes(labels, int(max_regions), return_ids=True)
    masks = (labels[None] == ids[:, None, None]) & rvalid[:, None, None]  # (R, H, W)
    dil = _dilate_fft(masks, *_disc(float(res), float(dilate_m)))  # (R, H, W)
    pad = jnp.pad(dil, ((0, 0), (1, 1), (1, 1)))
    inner = pad[:, :-2, 1:-1] & pad[:, 2:, 1:-1] & pad[:, 1:-1, :-2] & pad[:, 1:-1, 2:]
    edge = jnp.any(dil & ~inner, axis=0)
    return edge, labels, ids, rvalid


def viewpoint_candidates(edge, occupancy, dist, res: float, *, min_clearance: float = 0.3,
                         occ_threshold: float = 0.65, free_threshold: float = 0.4) -> jax.Array:
    """(H, W) bool: edge cells fit as navigation goals: reachable (dist finite), known free
    (occupancy < free_threshold) and at least `min_clearance` metres from obstacle cells
    (occupancy > occ_threshold) and the grid's edge (see `inflate`).

    edge: (H, W) bool; occupancy: (H, W) probability (0.5 unknown); dist: (H, W) metres (`wavefront`
    from the robot; inf = unreachable)."""
    occ = jnp.asarray(occupancy, jnp.float32)
    dist = jnp.asarray(dist, jnp.float32)
    if occ.shape != edge.shape or dist.shape != edge.shape:
        raise ValueError(f"viewpoint_candidates: edge {edge.shape}, occupancy {occ.shape} and dist "
                         f"{dist.shape} must have one (H, W) shape")
    clear = ~inflate(occ > occ_threshold, res, float(min_clearance))
    return edge & jnp.isfinite(dist) & (occ < free_threshold) & clear


def viewpoints(layer, occupancy, dist, res: float, k: int = 4, *, threshold: float = 0.5,
               dilate_m: float = 1.0, min_clearance: float = 0.3, occ_threshold: float = 0.65,
               free_threshold: float = 0.4, max_regions: int = 8, iters: int = 10) -> Viewpoints:
    """Viewpoints on the attention regions of a SeAM layer.

    layer: (H, W) SeAM layer (attention where < threshold). occupancy: (H, W) occupancy probability
    (0.5 unknown). dist: (H, W) metres, `wavefront` field from the robot's cell (inf = unreachable).
    res: metres per cell. k: static number of viewpoints (clusters). See `ring_cells` (dilate_m,
    max_regions), `viewpoint_candidates` (min_clearance, occ_threshold, free_threshold) and `kmeans`
    (iters). Returns `Viewpoints` with (k, ...) arrays; clusters without members are invalid.
    """
    layer = jnp.asarray(layer, jnp.float32)
    if layer.ndim != 2:
        raise ValueError(f"viewpoints: layer must be (H, W), got shape {layer.shape}")
    if int(k) < 1:
        raise ValueError(f"viewpoints: k must be >= 1, got {k}")
    h, w = layer.shape
    attention = layer < threshold
    edge, labels, _, _ = ring_cells(attention, res, dilate_m, max_regions)
    cand = viewpoint_candidates(edge, occupancy, dist, res, min_clearance=min_clearance,
                                occ_threshold=occ_threshold, free_threshold=free_threshold)
    pts = _cell_centres((h, w), res)
    cv = cand.reshape(-1)
    cent, counts, assign = kmeans(pts, cv, farthest_point_init(pts, cv, int(k)), iters)
    valid = counts > 0
    # member cell nearest each centroid
    d2 = jnp.sum((pts[:, None, :] - cent[None]) ** 2, -1)  # (N, k)
    member = (assign[:, None] == jnp.arange(int(k))[None]) & cv[:, None]
    xy = pts[jnp.argmin(jnp.where(member, d2, jnp.inf), axis=0)]
    # heading toward the centroid of the attention region nearest to the viewpoint
    av = attention.reshape(-1)
    da = jnp.sum((pts[:, None, :] - xy[None]) ** 2, -1)
    near = jnp.argmin(jnp.where(av[:, None], da, jnp.inf), axis=0)  # (k,)
    lab = labels.reshape(-1)[near]
    gx = component_reduce(labels, pts[:, 0].reshape(h, w), lab, "mean")
    gy = component_reduce(labels, pts[:, 1].reshape(h, w), lab, "mean")
    heading = jnp.arctan2(gy - xy[:, 1], gx - xy[:, 0])
    z2 = jnp.zeros_like(xy)
    return Viewpoints(xy=jnp.where(valid[:, None], xy, z2), centroid=jnp.where(valid[:, None], cent, z2),
                      heading=jnp.where(valid, heading, 0.0), count=counts.astype(jnp.int32), valid=valid)

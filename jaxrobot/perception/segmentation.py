"""Depth-based object segmentation and SegBoxes (RL-IAC, Craye et al. 2016, Sec. II-A.2 and II-B).

From a z-depth image alone every pixel gets one of four classes:

* `INVALID`: no depth (0, negative or non-finite);
* `NOT_SALIENT`: the floor, walls and (with `remove_supports`, the default) large horizontal
  supporting surfaces (table tops, shelves);
* `SALIENT`: a 3D cluster whose metric extent is within [min_size, max_size] (10 to 150 cm);
* `UNDETERMINED`: a cluster that is too small, too large, or touches the image border.

Method (all static shapes, jit / vmap):
 1. back-project to 3D with the pinhole intrinsics into a gravity-aligned frame at the camera's foot
    (x forward, y left, z up from the floor; the camera's yaw plays no role);
 2. neighbouring pixels are "close" when their 3D distance is below
    max(connect_dist, connect_px * depth / f) (the second term follows the pixel footprint);
 3. floor: points within `floor_tol` of z = 0;
 4. normals from one-sided depth finite differences (each of the 4 forward/backward combinations
    that stays on a surface, so creases do not blur them); pixels with a near-horizontal normal are
    wall candidates, pixels with a near-vertical normal above the floor are support candidates;
    connected components of candidates (close neighbours, agreeing normals) that are planar and big
    become walls (bounding-box diagonal >= wall_min_diag) or, with `remove_supports`, supports
    (horizontal extent >= support_min_extent; without it a table top stays part of the table's
    cluster: the paper's rule of Sec. II-A.2 removes the floor and the walls only); pixels within `plane_tol` of a neighbouring wall / support pixel's plane
    are absorbed for `absorb_iters` steps (the rims of thin slabs, corner pixels), and pixels within
    `plane_tol` of the plane of one of the `max_planes` largest walls / supports and inside its
    bounding box join it (slivers of wall seen between objects);
 5. the remaining valid pixels are clustered by 3D connectivity; the extent of a cluster is
    max(hypot(dx, dy), dz) of its gravity-aligned bounding box.
Connected components use `jaxrobot.perception.components.label_components` on a (2H-1, 2W-1) grid whose odd
cells are the edges between pixels, so that connectivity is decided per pixel pair.

SegBoxes are the pixel bounding boxes of the clusters (salient or undetermined), the `max_boxes`
largest ones, with the class of each.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any
import math

import jax
import jax.numpy as jnp
from flax import struct

from .components import component_boxes, label_components

__all__ = ["INVALID", "NOT_SALIENT", "SALIENT", "UNDETERMINED", "SegConfig", "Segmentation",
           "backproject", "segment_depth"]

INVALID = 0
NOT_SALIENT = 1
SALIENT = 2
UNDETERMINED = 3


@struct.dataclass
class SegConfig:
    """Parameters of `segment_depth` (metres, radians, pixels).

    A pytree: the float fields are dynamic (they may be traced, vmapped for sweeps, and changing them
    does not recompile); the int fields are static. Defaults follow the paper (objects of 10-150 cm)
    and the authors' code (floor / plane tolerance 5 cm, clustering distance 10 cm, walls >= 1.5 m).
    """
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> SegConfig: ...

    floor_tol: float = 0.05  # |z| below this is floor
    connect_dist: float = 0.10  # neighbour 3D distance threshold, metres ...
    connect_px: float = 4.0  # ... or this many pixel footprints (depth / f), whichever is larger
    normal_tol: float = math.radians(15.0)  # normal within this of horizontal / vertical
    plane_tol: float = 0.05  # planarity of a wall / support and absorption distance, metres
    wall_min_diag: float = 1.5  # a vertical plane this big (bounding-box diagonal) is a wall
    support_min_extent: float = 0.6  # a horizontal plane this wide (max(dx, dy)) is a support
    min_size: float = 0.10  # cluster extent range for SALIENT, metres
    max_size: float = 1.50
    border_px: int = struct.field(pytree_node=False, default=1)  # cluster pixel this close to the edge: border
    absorb_iters: int = struct.field(pytree_node=False, default=3)  # pixel steps of absorption into planes
    max_boxes: int = struct.field(pytree_node=False, default=16)  # static number of SegBox slots
    min_box_pixels: int = struct.field(pytree_node=False, default=1)  # smaller clusters get no SegBox
    max_planes: int = struct.field(pytree_node=False, default=8)  # largest walls / supports extended
    remove_supports: bool = struct.field(pytree_node=False, default=True)  # False: floor and walls only
    cc_iters: int | None = struct.field(pytree_node=False, default=None)  # None: components to convergence

    def __post_init__(self):
        def num(name):
            v = getattr(self, name)
            return v if isinstance(v, (int, float)) and not isinstance(v, bool) else None

        for name in ("floor_tol", "connect_dist", "plane_tol", "wall_min_diag", "support_min_extent",
                     "max_size"):
            v = num(name)
            if v is not None and not v > 0:
                raise ValueError(f"SegConfig: {name} must be > 0, got {v}")
        v = num("normal_tol")
        if v is not None and not 0 < v < math.pi / 2:
            raise ValueError(f"SegConfig: normal_tol must be in (0, pi/2) radians, got {v}")
        lo, hi = num("min_size"), num("max_size")
        if lo is not None and hi is not None and not 0 <= lo <= hi:
            raise ValueError(f"SegConfig: need 0 <= min_size <= max_size, got {lo}, {hi}")
        v = num("connect_px")
        if v is not None and v < 0:
            raise ValueError(f"SegConfig: connect_px must be >= 0, got {v}")
        if self.border_px < 0 or self.absorb_iters < 0 or self.min_box_pixels < 0:
            raise ValueError("SegConfig: border_px, absorb_iters and min_box_pixels must be >= 0")
        if self.max_planes < 1:
            raise ValueError(f"SegConfig: max_planes must be >= 1, got {self.max_planes}")
        if self.max_boxes < 1:
            raise ValueError(f"SegConfig: max_boxes must be >= 1, got {self.max_boxes}")
        if self.cc_iters is not None and self.cc_iters < 0:
            raise ValueError(f"SegConfig: cc_iters must be None or >= 0, got {self.cc_iters}")


@struct.dataclass
class Segmentation:
    """Result of `segment_depth` (leading batch dims as the input depth)."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> Segmentation: ...

    classes: jax.Array  # (H, W) int32 in {INVALID, NOT_SALIENT, SALIENT, UNDETERMINED}
    clusters: jax.Array  # (H, W) int32 cluster id (1 + row-major index of its first pixel), 0 = none
    points: jax.Array  # (H, W, 3) float32 gravity-aligned points, metres (x fwd, y left, z up)
    boxes: jax.Array  # (K, 4) int32 SegBoxes [r0, c0, r1, c1] pixels, half-open; 0 where invalid
    box_class: jax.Array  # (K,) int32 SALIENT or UNDETERMINED (INVALID for empty slots)
    box_extent: jax.Array  # (K,) float32 metric extent of each box's cluster, metres
    box_pixels: jax.Array  # (K,) int32 pixel count of each box's cluster
    box_ids: jax.Array  # (K,) int32 cluster id of each box (its mask: clusters == box_ids[k]); 0 if invalid
    box_valid: jax.Array  # (K,) bool


def _cam(cam, h: int, w: int):
    for a in ("width", "height", "hfov", "z", "pitch"):
        if not hasattr(cam, a):
            raise ValueError(f"segment_depth: cam needs attribute {a!r}")
    if int(cam.width) != w or int(cam.height) != h:
        raise ValueError(f"segment_depth: depth is {h}x{w} (H x W) but cam is {int(cam.height)}x{int(cam.width)}")
    if not isinstance(cam.hfov, jax.core.Tracer) and not 0 < float(cam.hfov) < math.pi:
        raise ValueError(f"segment_depth: cam.hfov must be in (0, pi) radians, got {cam.hfov}")
    return jnp.asarray(cam.hfov, jnp.float32), jnp.asarray(cam.z, jnp.float32), jnp.asarray(cam.pitch, jnp.float32)


def _focal(w: int, hfov):
    return (w / 2) / jnp.tan(hfov / 2)


def backproject(depth, cam) -> jax.Array:
    """3D points of a z-depth image.

    depth: (..., H, W) float metres along the optical axis (0 = invalid). cam: any object with
    width, height (pixels), hfov (radians), z (camera height, metres), pitch (radians, negative =
    down). Pixel (r, c) looks along (c + 0.5 - W/2, r + 0.5 - H/2, f), f = (W/2) / tan(hfov/2).
    Returns (..., H, W, 3) float32 points in metres in a gravity-aligned frame at the camera's foot:
    x forward (horizontal, along the camera's heading), y left, z up from the floor.
    Invalid pixels get the camera position (0, 0, z).
    """
    depth = jnp.asarray(depth, jnp.float32)
    if depth.ndim < 2:
        raise ValueError(f"backproject: depth must be (..., H, W), got shape {depth.shape}")
    h, w = depth.shape[-2:]
    hfov, z0, pitch = _cam(cam, h, w)
    f = _focal(w, hfov)
    u = (jnp.arange(w, dtype=jnp.float32) + 0.5 - w / 2) / f  # right
    v = (jnp.arange(h, dtype=jnp.float32) + 0.5 - h / 2) / f  # down
    d = jnp.where(_valid(depth), depth, 0.0)
    sp, cp = jnp.sin(pitch), jnp.cos(pitch)
    x = d * (cp + v[:, None] * sp)
    y = -u[None, :] * d
    z = z0 + d * (sp - v[:, None] * cp)
    return jnp.stack([x, y, z], -1)


def _valid(depth):
    return jnp.isfinite(depth) & (depth > 0)


def _interleave(a, b, axis):
    """Interleave a (n along axis) and b (n - 1 along axis): a0 b0 a1 b1 ... a_{n-1}."""
    n = a.shape[axis]
    if n == 1:
        return a
    a0 = jax.lax.slice_in_dim(a, 0, n - 1, axis=axis)
    last = jax.lax.slice_in_dim(a, n - 1, n, axis=axis)
    ab = jnp.stack([a0, b], axis + 1)
    shape = list(a.shape)
    shape[axis] = 2 * (n - 1)
    return jnp.concatenate([ab.reshape(shape), last], axis)


def _edge_labels(node, right, down, iters):
    """Connected components of pixels `node` (H, W) joined by edges right (H, W-1) / down (H-1, W)
    (each already requiring both end pixels). Returns (H, W) int32: 1 + row-major index of the
    component's first pixel, 0 off `node`."""
    h, w = node.shape
    even = _interleave(node, right, 1)  # (H, 2W-1)
    odd = _interleave(down, jnp.zeros((h - 1, max(w - 1, 0)), bool), 1)  # (H-1, 2W-1)
    g = _interleave(even, odd, 0)
    lab = label_components(g, num_iters=iters, connectivity=4)[0::2, 0::2]
    k = lab - 1  # the root is a pixel cell (2r, 2c): edge cells always come after their first pixel
    r = (k // (2 * w - 1)) // 2
    c = (k % (2 * w - 1)) // 2
    return jnp.where(node, 1 + r * w + c, 0).astype(jnp.int32)


def _seg(labels, values, op):
    """Per-pixel value of a per-component reduction: labels (H, W) in [0, H*W], values (H, W, k)."""
    n = labels.size
    flat = labels.reshape(n)
    fn = {"max": jax.ops.segment_max, "sum": jax.ops.segment_sum}[op]
    return fn(values.reshape(n, -1), flat, num_segments=n + 1)[labels]


def _pairs(a):
    """(right, down) neighbour pairs of an (H, W, ...) array: (a[:, :-1], a[:, 1:]), (a[:-1], a[1:])."""
    return (a[:, :-1], a[:, 1:]), (a[:-1], a[1:])


def _minmax(labels, p, extra=None):
    """Per-pixel gravity-aligned bounding box (lo (H, W, 3), hi (H, W, 3)) of each pixel's component
    and the component max of `extra` (H, W, k), in one reduction."""
    on = (labels > 0)[..., None]
    big = jnp.float32(1e9)
    vals = [jnp.where(on, p, -big), jnp.where(on, -p, -big)]
    if extra is not None:
        vals.append(jnp.where(on, extra, -big))
    m = _seg(labels, jnp.concatenate(vals, -1), "max")
    return -m[..., 3:6], m[..., 0:3], (m[..., 6:] if extra is not None else None)


def _normals(p, right, down):
    """Per-pixel min and max of |n_z| over the one-sided finite-difference normals that stay on a
    surface, and the unit horizontal direction of the most horizontal one. p: (H, W, 3)."""
    h, w = p.shape[:2]
    zc = jnp.zeros((h, 1, 3), p.dtype)
    zr = jnp.zeros((1, w, 3), p.dtype)
    fc = jnp.zeros((h, 1), bool)
    fr = jnp.zeros((1, w), bool)
    dc = p[:, 1:] - p[:, :-1]  # (H, W-1)
    dr = p[1:] - p[:-1]  # (H-1, W)
    tcs = [(jnp.concatenate([dc, zc], 1), jnp.concatenate([right, fc], 1)),  # forward along columns
           (jnp.concatenate([zc, dc], 1), jnp.concatenate([fc, right], 1))]  # backward
    trs = [(jnp.concatenate([dr, zr], 0), jnp.concatenate([down, fr], 0)),
           (jnp.concatenate([zr, dr], 0), jnp.concatenate([fr, down], 0))]
    nz_min = jnp.full((h, w), jnp.inf, jnp.float32)
    nz_max = jnp.full((h, w), -jnp.inf, jnp.float32)
    nh = jnp.zeros((h, w, 2), jnp.float32)
    for tc, vc in tcs:
        for tr, vr in trs:
            n = jnp.cross(tc, tr)
            nn = jnp.linalg.norm(n, axis=-1)
            ok = vc & vr & (nn > 0)
            az = jnp.abs(n[..., 2]) / jnp.where(ok, nn, 1.0)
            hz = jnp.linalg.norm(n[..., :2], axis=-1)
            better = ok & (az < nz_min)
            nh = jnp.where(better[..., None], n[..., :2] / jnp.where(hz > 0, hz, 1.0)[..., None], nh)
            nz_min = jnp.where(better, az, nz_min)
            nz_max = jnp.where(ok, jnp.maximum(nz_max, az), nz_max)
    return nz_min, nz_max, nh


def _segment_one(depth, cam, cfg: SegConfig) -> Segmentation:
    h, w = depth.shape
    hfov, _, _ = _cam(cam, h, w)
    f = _focal(w, hfov)
    valid = _valid(depth)
    d = jnp.where(valid, depth, 0.0)
    p = backproject(depth, cam)
    z = p[..., 2]

    # close neighbour pairs
    thr = jnp.maximum(cfg.connect_dist, cfg.connect_px * d / f)
    (pa, pb), (qa, qb) = _pairs(p)
    (va, vb), (ua, ub) = _pairs(valid)
    (ta, tb), (sa, sb) = _pairs(thr)
    right = va & vb & (jnp.linalg.norm(pb - pa, axis=-1) < 0.5 * (ta + tb))
    down = ua & ub & (jnp.linalg.norm(qb - qa, axis=-1) < 0.5 * (sa + sb))

    floor = valid & (jnp.abs(z) <= cfg.floor_tol)
    nz_min, nz_max, nh = _normals(p, right, down)
    sin_t, cos_t = jnp.sin(cfg.normal_tol), jnp.cos(cfg.normal_tol)

    # walls: near-vertical planes (horizontal normals) that are planar and big
    wc = valid & ~floor & (nz_min < sin_t)
    (na, nb), (ma, mb) = _pairs(nh)
    (wa, wb), (xa, xb) = _pairs(wc)
    w_right = right & wa & wb & (jnp.abs(jnp.sum(na * nb, -1)) > cos_t)
    w_down = down & xa & xb & (jnp.abs(jnp.sum(ma * mb, -1)) > cos_t)
    wl = _edge_labels(wc, w_right, w_down, cfg.cc_iters)
    s1 = _seg(wl, jnp.where(wc[..., None], jnp.concatenate([nh, jnp.ones((h, w, 1))], -1), 0.0), "sum")
    nsum, cnt = s1[..., :2], s1[..., 2]
    nrm = jnp.linalg.norm(nsum, axis=-1)
    wn = nsum / jnp.where(nrm > 0, nrm, 1.0)[..., None]  # mean horizontal normal of the component
    proj = jnp.sum(wn * p[..., :2], -1)
    off = _seg(wl, jnp.where(wc, proj, 0.0)[..., None], "sum")[..., 0] / jnp.maximum(cnt, 1.0)
    lo_w, hi_w, resid = _minmax(wl, p, jnp.abs(proj - off)[..., None])
    diag = jnp.linalg.norm(hi_w - lo_w, axis=-1)
    wall = wc & (nrm > 0) & (diag >= cfg.wall_min_diag) & (resid[..., 0] <= cfg.plane_tol)

    # supports: horizontal planes above the floor that are flat and wide (with remove_supports)
    if cfg.remove_supports:
        sc = valid & ~floor & ~wall & (nz_max > cos_t) & (z > cfg.floor_tol)
        (za, zb), (yza, yzb) = _pairs(z)
        (ca, cb), (ea, eb) = _pairs(sc)
        s_right = right & ca & cb & (jnp.abs(zb - za) < cfg.plane_tol)
        s_down = down & ea & eb & (jnp.abs(yzb - yza) < cfg.plane_tol)
        sl = _edge_labels(sc, s_right, s_down, cfg.cc_iters)
        lo, hi, _ = _minmax(sl, p)
        ext_h = jnp.maximum(hi[..., 0] - lo[..., 0], hi[..., 1] - lo[..., 1])
        sz = hi[..., 2]  # the top of the plane
        support = sc & (ext_h >= cfg.support_min_extent) & (hi[..., 2] - lo[..., 2] <= cfg.plane_tol)
    else:
        sl, sz, support = None, jnp.zeros((h, w), jnp.float32), jnp.zeros((h, w), bool)

    # pixels on the plane of one of the largest walls / supports and inside its bounding box (grown
    # by plane_tol) join it: slivers of wall seen between objects, parts of a table top cut off
    free = valid & ~floor
    planar = wall | support
    k_pl = cfg.max_planes
    on_plane = jnp.zeros((h, w), bool)
    planes = ((wl, wall), (sl, support)) if cfg.remove_supports else ((wl, wall),)
    for lab_pl, is_pl in planes:  # (no support planes: nothing to extend, and no constant to fold)
        _, _, pv, pid = component_boxes(jnp.where(is_pl, lab_pl, 0), k_pl, return_ids=True)
        root = jnp.maximum(pid - 1, 0)
        if lab_pl is wl:
            pn = wn.reshape(-1, 2)[root]  # (K, 2)
            po = off.reshape(-1)[root]
            d_k = jnp.abs(jnp.einsum("hwi,ki->hwk", p[..., :2], pn) - po)
            lo_k, hi_k = lo_w.reshape(-1, 3)[root], hi_w.reshape(-1, 3)[root]
        else:
            d_k = jnp.abs(z[..., None] - sz.reshape(-1)[root])
            lo_k, hi_k = lo.reshape(-1, 3)[root], hi.reshape(-1, 3)[root]
        inside = jnp.all((p[..., None, :] >= lo_k - cfg.plane_tol) & (p[..., None, :] <= hi_k + cfg.plane_tol), -1)
        on_plane = on_plane | jnp.any(pv & inside & (d_k <= cfg.plane_tol), -1)

    # absorb pixels within plane_tol of an adjacent wall / support plane (rims of slabs, corners);
    # the plane of a pixel is n . (x, y, z) = o
    pl_n = jnp.where(wall[..., None], jnp.concatenate([wn, jnp.zeros((h, w, 1))], -1),
                     jnp.where(support[..., None], jnp.array([0.0, 0.0, 1.0]), 0.0))
    pl_o = jnp.where(wall, off, jnp.where(support, sz, 0.0))
    edges = (jnp.concatenate([right, jnp.zeros((h, 1), bool)], 1),  # edge to (r, c+1)
             jnp.concatenate([jnp.zeros((h, 1), bool), right], 1),  # edge to (r, c-1)
             jnp.concatenate([down, jnp.zeros((1, w), bool)], 0),  # edge to (r+1, c)
             jnp.concatenate([jnp.zeros((1, w), bool), down], 0))  # edge to (r-1, c)
    shifts = ((-1, 1), (1, 1), (-1, 0), (1, 0))  # jnp.roll (shift, axis) bringing that neighbour here

    def absorb(_, c):
        planar, pl_n, pl_o = c
        new_planar, new_n, new_o = planar, pl_n, pl_o
        for edge, (sh, ax) in zip(edges, shifts):
            qn = jnp.roll(pl_n, sh, ax)
            qo = jnp.roll(pl_o, sh, ax)
            near = jnp.abs(jnp.sum(qn * p, -1) - qo) <= cfg.plane_tol
            take = edge & jnp.roll(planar, sh, ax) & ~new_planar & free & near
            new_planar = new_planar | take
            new_n = jnp.where(take[..., None], qn, new_n)
            new_o = jnp.where(take, qo, new_o)
        return new_planar, new_n, new_o

    if cfg.absorb_iters:
        planar, _, _ = jax.lax.fori_loop(0, cfg.absorb_iters, absorb, (planar, pl_n, pl_o))
    planar = planar | (free & on_plane)

    # clusters of the rest
    rest = free & ~planar
    (ra, rb), (rc, rd) = _pairs(rest)
    cl = _edge_labels(rest, right & ra & rb, down & rc & rd, cfg.cc_iters)
    rr = jnp.arange(h)[:, None]
    cc = jnp.arange(w)[None, :]
    bp = cfg.border_px
    at_edge = (rr < bp) | (rr >= h - bp) | (cc < bp) | (cc >= w - bp)
    lo, hi, touch = _minmax(cl, p, jnp.where(at_edge, 1.0, 0.0)[..., None])
    ext = jnp.maximum(jnp.hypot(hi[..., 0] - lo[..., 0], hi[..., 1] - lo[..., 1]), hi[..., 2] - lo[..., 2])
    good = (ext >= cfg.min_size) & (ext <= cfg.max_size) & (touch[..., 0] <= 0)
    classes = jnp.where(~valid, INVALID,
                        jnp.where(~rest, NOT_SALIENT, jnp.where(good, SALIENT, UNDETERMINED))).astype(jnp.int32)

    # SegBoxes
    boxes, sizes, bvalid, ids = component_boxes(cl, cfg.max_boxes, return_ids=True)
    bvalid = bvalid & (sizes >= max(cfg.min_box_pixels, 1))
    root = jnp.maximum(ids - 1, 0)
    bclass = jnp.where(bvalid, classes.reshape(-1)[root], INVALID).astype(jnp.int32)
    bext = jnp.where(bvalid, ext.reshape(-1)[root], 0.0)
    boxes = jnp.where(bvalid[:, None], boxes, 0)
    return Segmentation(classes=classes, clusters=cl, points=p, boxes=boxes, box_class=bclass,
                        box_extent=bext.astype(jnp.float32), box_pixels=jnp.where(bvalid, sizes, 0),
                        box_ids=jnp.where(bvalid, ids, 0).astype(jnp.int32), box_valid=bvalid)


def segment_depth(depth, cam, config: SegConfig | None = None) -> Segmentation:
    """Depth segmentation into INVALID / NOT_SALIENT / SALIENT / UNDETERMINED and SegBoxes.

    depth: (..., H, W) float z-depth in metres (0 = invalid), any leading batch dims.
    cam: object with width, height (pixels), hfov (radians), z (metres), pitch (radians, negative =
    down), as `jaxrobot.sensors.camera.Camera`; scalar fields (one camera for the whole batch).
    config: `SegConfig` (a pytree; its floats may be traced). Returns a `Segmentation` with the same leading dims: classes
    (..., H, W) int32, clusters (..., H, W) int32, points (..., H, W, 3) metres, and boxes
    (..., K, 4) int32 [r0, c0, r1, c1] half-open pixels with box_class / box_extent (metres) /
    box_pixels / box_ids / box_valid (..., K), K = config.max_boxes, largest clusters first.
    Works under jit and vmap.
    """
    cfg = SegConfig() if config is None else config
    if not isinstance(cfg, SegConfig):
        raise ValueError(f"segment_depth: config must be a SegConfig, got {type(cfg).__name__}")
    depth = jnp.asarray(depth, jnp.float32)
    if depth.ndim < 2:
        raise ValueError(f"segment_depth: depth must be (..., H, W), got shape {depth.shape}")
    h, w = depth.shape[-2:]
    if h < 1 or w < 1:
        raise ValueError(f"segment_depth: depth must be non-empty, got shape {depth.shape}")
    _cam(cam, h, w)
    fn = lambda d: _segment_one(d, cam, cfg)  # noqa: E731
    for _ in range(depth.ndim - 2):
        fn = jax.vmap(fn)
    return fn(depth)

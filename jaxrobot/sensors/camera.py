"""Exact batched depth camera: z-depth, label and shaded RGB images of a 2.5D world.

Every pixel's ray is intersected exactly with the floor plane z = 0, every merged box as a 3D slab
(x0, y0, 0)-(x1, y1, h), every object cylinder (disc x z-slab: side, top cap, bottom cap) and the
infinitely tall solid outside the grid rectangle. As in the lidar, the primitives are folded into
one fused elementwise running minimum (unrolled, or chunks inside a `fori_loop` for big worlds) that
carries the nearest parameter and the id of the primitive hit: no (batch, pixels, primitives) array.

Conventions (the contract): f = (width / 2) / tan(hfov / 2) pixels; pixel (r, c) is the ray through
the image-plane point (c + 0.5 - width / 2, r + 0.5 - height / 2), row 0 at the top, column 0 at
the left. The camera sits at (x, y, cam.z), looks along theta + yaw, pitched by `pitch` (negative
looks down). The ray of a pixel is d = fwd + a * left + b * up with a = -(c + 0.5 - W/2) / f and
b = -(r + 0.5 - H/2) / f, so d . fwd = 1 and the ray parameter t *is* the z-depth.

View culling (optional, `Camera.max_primitives`): per robot, boxes and objects that no pixel ray
can reach within `max_depth` (outside the camera's horizontal wedge or beyond the horizontal range
max_depth * |d_xy|max) are dropped and the rest are compacted, nearest first, into `max_primitives`
slots; `Frame.overflow` flags a frame in which some reachable primitive did not fit. A frame without
overflow is identical to the unculled render (the culling test is conservative).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any
import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from .._geometry import EPS, safe_inv
from ..worlds.types import DEFAULT_WALL_COLOR, FAR, World

CHUNK = 16  # primitives per fori_loop iteration for big worlds
UNROLL_ALL = 96  # at most this many primitives of one kind are unrolled completely
FLOOR_COLOR = (150, 140, 125)  # neutral warm grey
LIGHT = (0.42, 0.25, 0.87)  # direction towards the light (normalised below)


def _num(name, v):
    try:
        v = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"Camera: {name} must be a number, got {v!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"Camera: {name} must be finite, got {v}")
    return v


@dataclasses.dataclass(frozen=True)
class Camera:
    """Frozen, hashable pinhole depth-camera config (usable as a static jit argument).

    width, height: image size in pixels (> 0). hfov: horizontal field of view in radians (0, pi).
    z: mount height in metres (> 0). pitch: radians in [-pi/2, pi/2], negative looks down.
    yaw: radians relative to the robot heading (counter-clockwise). max_depth: metres (> 0); pixels
    whose z-depth exceeds it read depth 0, label -1.
    depth_noise_std: Gaussian z-depth noise in metres; depth_dropout: probability in [0, 1) that a
    pixel's depth reads 0 (label kept); rgb_noise_std: Gaussian RGB noise in 0-255 units. Noise is
    applied only when `render` gets a key.
    max_primitives: None (no culling) or the number of box slots kept per robot after view culling
    (see the module docstring); max_objects: object slots kept (default: max_primitives; only used
    with culling on).
    """

    width: int
    height: int
    hfov: float
    z: float
    pitch: float
    yaw: float = 0.0
    max_depth: float = 8.0
    depth_noise_std: float = 0.0
    depth_dropout: float = 0.0
    rgb_noise_std: float = 0.0
    max_primitives: int | None = None
    max_objects: int | None = None

    def __post_init__(self):
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v <= 0:
                raise ValueError(f"Camera: {name} must be an integer > 0, got {v!r}")
            object.__setattr__(self, name, int(v))
        for name in ("hfov", "z", "pitch", "yaw", "max_depth", "depth_noise_std", "depth_dropout", "rgb_noise_std"):
            object.__setattr__(self, name, _num(name, getattr(self, name)))
        if not 0.0 < self.hfov < math.pi:
            raise ValueError(f"Camera: hfov must be in (0, pi) radians, got {self.hfov}")
        if not self.z > 0:
            raise ValueError(f"Camera: z (mount height) must be > 0 metres, got {self.z}")
        if not abs(self.pitch) <= math.pi / 2:
            raise ValueError(f"Camera: pitch must be in [-pi/2, pi/2] radians, got {self.pitch}")
        if not self.max_depth > 0:
            raise ValueError(f"Camera: max_depth must be > 0 metres, got {self.max_depth}")
        if self.depth_noise_std < 0 or self.rgb_noise_std < 0:
            raise ValueError("Camera: depth_noise_std and rgb_noise_std must be >= 0")
        if not 0.0 <= self.depth_dropout < 1.0:
            raise ValueError(f"Camera: depth_dropout must be in [0, 1), got {self.depth_dropout}")
        mp = self.max_primitives
        if mp is not None and (isinstance(mp, bool) or not isinstance(mp, (int, np.integer)) or mp < 1):
            raise ValueError(f"Camera: max_primitives must be None or an integer >= 1, got {mp!r}")
        mo = self.max_objects
        if mo is not None and (isinstance(mo, bool) or not isinstance(mo, (int, np.integer)) or mo < 1):
            raise ValueError(f"Camera: max_objects must be None or an integer >= 1, got {mo!r}")

    @property
    def focal(self) -> float:
        """Focal length in pixels: (width / 2) / tan(hfov / 2)."""
        return (self.width / 2) / math.tan(self.hfov / 2)

    @property
    def noisy(self) -> bool:
        return bool(self.depth_noise_std or self.depth_dropout or self.rgb_noise_std)


@struct.dataclass
class Frame:
    """One rendered image (leading batch dims as the pose's).

    depth (..., H, W) float32 z-depth in metres (0: nothing within max_depth); label (..., H, W) int32
    (0 floor, 1 solid cell / outside the grid, 2 + k object k, -1 nothing); rgb (..., H, W, 3) uint8;
    overflow (...) bool: view culling dropped a reachable primitive (never with max_primitives=None).
    """
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> Frame: ...

    depth: jax.Array
    label: jax.Array
    rgb: jax.Array
    overflow: jax.Array


# ------------------------------------------------------------------------------------------------
# per-camera constants (numpy, at trace time)

def pixel_ab(cam: Camera):
    """(a, b): (H*W,) float64 coefficients of each pixel's ray d = fwd + a*left + b*up (row-major,
    row 0 at the top; see the module docstring), so that d . fwd = 1 and the ray parameter is the
    z-depth in metres."""
    f = cam.focal
    cc, rr = np.meshgrid(np.arange(cam.width) + 0.5 - cam.width / 2, np.arange(cam.height) + 0.5 - cam.height / 2)
    return (-cc / f).reshape(-1), (-rr / f).reshape(-1)


def _view_bounds(cam: Camera, pitch=None, hfov=None):
    """(half-angle of the horizontal wedge in radians (pi = no angular bound), horizontal range in m).
    Python floats for the camera's own pitch / hfov; traced arrays when either is overridden."""
    if pitch is None and hfov is None:
        ta = (cam.width / 2) / cam.focal
        tb = (cam.height / 2) / cam.focal
        cp, sp = math.cos(cam.pitch), abs(math.sin(cam.pitch))
        gmin, gmax = cp - tb * sp, cp + tb * sp
        alpha = math.atan2(ta, gmin) if gmin > 1e-6 else math.pi
        rng = cam.max_depth * math.hypot(gmax, ta)
        return alpha + 1e-4, rng * (1 + 1e-5) + 1e-4
    pitch_a = jnp.asarray(cam.pitch if pitch is None else pitch, jnp.float32)
    ta_a = jnp.tan(jnp.asarray(cam.hfov if hfov is None else hfov, jnp.float32) / 2)
    tb_a = ta_a * (cam.height / cam.width)
    cp_a, sp_a = jnp.cos(pitch_a), jnp.abs(jnp.sin(pitch_a))
    gmin_a, gmax_a = cp_a - tb_a * sp_a, cp_a + tb_a * sp_a
    alpha_a = jnp.where(gmin_a > 1e-6, jnp.arctan2(ta_a, jnp.maximum(gmin_a, 1e-6)), jnp.pi)
    rng_a = cam.max_depth * jnp.hypot(gmax_a, ta_a)
    return alpha_a + 1e-4, rng_a * (1 + 1e-5) + 1e-4


# ------------------------------------------------------------------------------------------------
# the primitive fold

def _fold(fn, params, n: int, carry):
    """carry <- fn(carry, params[k]) for k < n; params a tuple of (n, ...) arrays (unrolled or chunked)."""
    if n == 0:
        return carry
    if n <= UNROLL_ALL:
        for k in range(n):
            carry = fn(carry, *(p[k] for p in params))
        return carry
    nchunk = -(-n // CHUNK)
    pad = nchunk * CHUNK - n
    params = tuple(jnp.concatenate([p, jnp.broadcast_to(p[-1:], (pad,) + p.shape[1:])]) if pad else p
                   for p in params)  # repeating the last primitive changes nothing

    def body(i, c):
        chunk = tuple(jax.lax.dynamic_slice_in_dim(p, i * CHUNK, CHUNK) for p in params)
        for k in range(CHUNK):
            c = fn(c, *(p[k] for p in chunk))
        return c

    return jax.lax.fori_loop(0, nchunk, body, carry)


def camera_primitives(world: World, ox, oy, z, phi, cam: Camera, pitch=None, hfov=None):
    """Per-robot primitive parameters relative to the camera, culled and compacted when asked
    (pitch / hfov: optional run-time overrides of the camera's, radians, for the culling bounds).

    Returns (boxes tuple, objects tuple, overflow) where boxes = (X0, Y0, X1, Y1, Hz, id) with
    coordinates relative to (ox, oy), Hz = top - z and id the primitive id (2 + M + j), and objects =
    (CX, CY, Q, Tz, Bz, id) with Q = |c - o|^2 - r^2 (inf for padding), Tz/Bz top/base - z.
    """
    m = world.obj_xy.shape[0]
    k = world.boxes.shape[0]
    bval = world.box_valid
    b = world.boxes
    X0 = jnp.where(bval, b[:, 0] - ox, FAR)
    Y0 = jnp.where(bval, b[:, 1] - oy, FAR)
    X1 = jnp.where(bval, b[:, 2] - ox, FAR)
    Y1 = jnp.where(bval, b[:, 3] - oy, FAR)
    Hz = world.box_height - z
    bid = 2 + m + jnp.arange(k, dtype=jnp.int32)
    oval = world.obj_valid
    CX = world.obj_xy[:, 0] - ox
    CY = world.obj_xy[:, 1] - oy
    r = world.obj_radius
    Q = jnp.where(oval & (r > 0), CX * CX + CY * CY - r * r, jnp.inf)
    Tz = world.obj_base + world.obj_height - z
    Bz = world.obj_base - z
    oid = 2 + jnp.arange(m, dtype=jnp.int32)
    boxes = (X0, Y0, X1, Y1, Hz, bid)
    objs = (CX, CY, Q, Tz, Bz, oid)
    overflow = jnp.asarray(False)
    if cam.max_primitives is None:
        return boxes, objs, overflow

    alpha, rng = _view_bounds(cam, pitch, hfov)
    # horizontal distance from the camera to each box / object
    ex = jnp.maximum(jnp.maximum(X0, -X1), 0.0)
    ey = jnp.maximum(jnp.maximum(Y0, -Y1), 0.0)
    bdist = jnp.sqrt(ex * ex + ey * ey)
    odist = jnp.sqrt(CX * CX + CY * CY) - r
    bvis = bval & (bdist <= rng)
    ovis = oval & (odist <= rng)
    static = isinstance(alpha, float)
    if not static or alpha < math.pi / 2:  # wedge = intersection of two half-planes through the camera
        wedge = True if static else alpha < math.pi / 2
        for sgn in (1.0, -1.0):
            nx = -jnp.sin(phi + sgn * alpha) * sgn
            ny = jnp.cos(phi + sgn * alpha) * sgn
            cmin = jnp.minimum(jnp.minimum(nx * X0 + ny * Y0, nx * X1 + ny * Y0),
                               jnp.minimum(nx * X0 + ny * Y1, nx * X1 + ny * Y1))
            bvis = bvis & ((cmin <= 1e-4) | ~jnp.asarray(wedge))
            ovis = ovis & ((nx * CX + ny * CY <= r + 1e-4) | ~jnp.asarray(wedge))

    def compact(vis, dist, arrs, pad_vals, cap):
        n = vis.shape[0]
        p = min(cap, n)
        score = jnp.where(vis, -dist, -jnp.inf)
        top, idx = jax.lax.top_k(score, min(p + 1, n))
        ok = top[:p] > -jnp.inf
        idx = idx[:p]
        out = tuple(jnp.where(ok, a[idx], pv) for a, pv in zip(arrs, pad_vals))
        over = (top[p] > -jnp.inf) if p < n else jnp.asarray(False)
        return out, over

    boxes, ob = compact(bvis, bdist, boxes, (FAR, FAR, FAR, FAR, 0.0, 0), cam.max_primitives)
    objs, oo = compact(ovis, odist, objs, (FAR, FAR, jnp.inf, 0.0, 0.0, 0), cam.max_objects or cam.max_primitives)
    return boxes, objs, ob | oo


def cast_rays(world: World, ox, oy, z, dx, dy, dz, prims, t, ident):
    """Nearest hit along rays o + t d (o = (ox, oy, z); d not necessarily unit) from the carry (t, id).

    dx, dy, dz: ray direction components (broadcastable). Starts from the carry (t, ident) and folds
    the floor, the grid's outside, the boxes and the objects in. Returns (t, id): id 0 floor, 1 outside
    the grid, 2 + k object k, 2 + M + j box j; the carry's id where nothing is nearer.
    """
    ix = safe_inv(dx)
    iy = safe_inv(dy)
    iz = safe_inv(dz)
    wx, wy = world.extent
    tz0 = -z * iz  # parameter of the floor plane z = 0
    tfloor = jnp.where(dz < 0, tz0, jnp.inf)
    inside = (ox >= 0) & (ox <= wx) & (oy >= 0) & (oy <= wy)
    texit = jnp.minimum(jnp.maximum(-ox * ix, (wx - ox) * ix), jnp.maximum(-oy * iy, (wy - oy) * iy))
    texit = jnp.where(inside, jnp.maximum(texit, 0.0), 0.0)
    hit = tfloor <= t
    t = jnp.where(hit, tfloor, t)
    ident = jnp.where(hit, 0, ident)
    hit = texit <= t
    t = jnp.where(hit, texit, t)
    ident = jnp.where(hit, 1, ident)

    sx, sy = ix >= 0, iy >= 0
    boxes, objs, _ = prims

    def box(c, X0, Y0, X1, Y1, Hz, bid):
        t, ident = c
        tzh = Hz * iz
        tn = jnp.maximum(jnp.maximum(jnp.where(sx, X0, X1) * ix, jnp.where(sy, Y0, Y1) * iy), jnp.minimum(tz0, tzh))
        tf = jnp.minimum(jnp.minimum(jnp.where(sx, X1, X0) * ix, jnp.where(sy, Y1, Y0) * iy), jnp.maximum(tz0, tzh))
        tn = jnp.maximum(tn, 0.0)
        h = (tn <= tf) & (tn <= t)
        return jnp.where(h, tn, t), jnp.where(h, bid, ident)

    a = dx * dx + dy * dy
    ia = 1.0 / jnp.maximum(a, EPS * EPS)

    def cyl(c, CX, CY, Q, Tz, Bz, oid):
        t, ident = c
        bb = CX * dx + CY * dy
        disc = bb * bb - a * Q
        s = jnp.sqrt(jnp.maximum(disc, 0.0))
        zt = Tz * iz
        zb = Bz * iz
        tn = jnp.maximum(jnp.maximum((bb - s) * ia, jnp.minimum(zt, zb)), 0.0)
        tf = jnp.minimum((bb + s) * ia, jnp.maximum(zt, zb))
        h = (disc >= 0) & (tn <= tf) & (tn <= t)
        return jnp.where(h, tn, t), jnp.where(h, oid, ident)

    c = _fold(box, boxes, boxes[0].shape[0], (t, ident))
    return _fold(cyl, objs, objs[0].shape[0], c)


def camera_basis(pitch, phi):
    """(forward, left, up) unit vectors of a camera at `pitch` (radians: a Python float, or a traced
    scalar) and heading `phi` (radians, any shape): tuples of 3 world-frame components each."""
    if isinstance(pitch, (int, float)):
        cp, sp = math.cos(pitch), math.sin(pitch)
    else:
        cp, sp = jnp.cos(pitch), jnp.sin(pitch)
    c, s = jnp.cos(phi), jnp.sin(phi)
    fwd = (cp * c, cp * s, sp)
    left = (-s, c, 0.0)
    up = (-sp * c, -sp * s, cp)
    return fwd, left, up


def _shade(world: World, ox, oy, z, dx, dy, dz, t, ident, cam: Camera):
    """(P, 3) uint8 colours of the hits: the primitive's colour x (ambient + sun Lambert + headlight)
    x height and distance factors; black where ident < 0."""
    m = world.obj_xy.shape[0]
    k = world.boxes.shape[0]
    px, py, pz = ox + t * dx, oy + t * dy, z + t * dz
    wx, wy = world.extent
    # normals: floor (0, 0, 1); outside wall: nearest grid edge
    isx_w = jnp.minimum(jnp.abs(px), jnp.abs(px - wx)) <= jnp.minimum(jnp.abs(py), jnp.abs(py - wy))
    j = jnp.clip(ident - 2 - m, 0, max(k - 1, 0))
    bx = world.boxes[j]
    bh = world.box_height[j]
    fx = jnp.minimum(jnp.abs(px - bx[..., 0]), jnp.abs(px - bx[..., 2]))
    fy = jnp.minimum(jnp.abs(py - bx[..., 1]), jnp.abs(py - bx[..., 3]))
    fz = jnp.abs(pz - bh)
    if m:
        o = jnp.clip(ident - 2, 0, m - 1)
        cx = px - world.obj_xy[o, 0]
        cy = py - world.obj_xy[o, 1]
        rr = jnp.sqrt(cx * cx + cy * cy)
        top = world.obj_base[o] + world.obj_height[o]
        capd = jnp.minimum(jnp.abs(pz - top), jnp.abs(pz - world.obj_base[o]))
        cap = capd <= jnp.abs(rr - world.obj_radius[o])
        inv = 1.0 / jnp.maximum(rr, 1e-9)
        ocol = world.obj_color[o]
    isbox = ident >= 2 + m
    isobj = (ident >= 2) & ~isbox
    zero = jnp.zeros_like(t)
    one = jnp.ones_like(t)
    bnx = jnp.where((fx <= fy) & (fx <= fz), one, zero)
    bny = jnp.where((fy < fx) & (fy <= fz), one, zero)
    bnz = one - bnx - bny
    nx = jnp.where(ident == 1, jnp.where(isx_w, one, zero), jnp.where(isbox, bnx, zero))
    ny = jnp.where(ident == 1, jnp.where(isx_w, zero, one), jnp.where(isbox, bny, zero))
    nz = jnp.where(ident == 0, one, jnp.where(isbox, bnz, zero))
    if m:
        nx = jnp.where(isobj, jnp.where(cap, zero, cx * inv), nx)
        ny = jnp.where(isobj, jnp.where(cap, zero, cy * inv), ny)
        nz = jnp.where(isobj, jnp.where(cap, one, zero), nz)
    lx, ly, lz = np.asarray(LIGHT) / np.linalg.norm(LIGHT)
    dn = jnp.sqrt(dx * dx + dy * dy + dz * dz)
    sun = jnp.abs(nx * lx + ny * ly + nz * lz)
    head = jnp.abs(nx * dx + ny * dy + nz * dz) / dn
    dist = t * dn
    fac = (0.25 + 0.45 * sun + 0.30 * head) * (0.85 + 0.15 * jnp.clip(pz / 2.5, 0.0, 1.0)) / (1.0 + 0.06 * dist)
    col = jnp.where((ident == 0)[..., None], jnp.asarray(FLOOR_COLOR, jnp.float32),
                    jnp.asarray(DEFAULT_WALL_COLOR, jnp.float32))
    col = jnp.where(isbox[..., None], world.box_color[j].astype(jnp.float32), col)
    if m:
        col = jnp.where(isobj[..., None], ocol.astype(jnp.float32), col)
    rgb = col * fac[..., None]
    return jnp.where((ident >= 0)[..., None], rgb, 0.0)


def _render_one(world: World, pose, yaw, cam: Camera, pitch=None, hfov=None):
    ox, oy, th = pose[0], pose[1], pose[2]
    phi = th + yaw
    z = jnp.float32(cam.z)
    pa, pb = pixel_ab(cam)
    if hfov is not None:  # run-time zoom: the same pixel grid, focal (width / 2) / tan(hfov / 2)
        scale = jnp.tan(hfov / 2) / math.tan(cam.hfov / 2)
        pa, pb = jnp.asarray(pa, jnp.float32) * scale, jnp.asarray(pb, jnp.float32) * scale
    fwd, left, up = camera_basis(cam.pitch if pitch is None else pitch, phi)
    dx = fwd[0] + pa * left[0] + pb * up[0]
    dy = fwd[1] + pa * left[1] + pb * up[1]
    dz = jnp.asarray(fwd[2] + pb * up[2], jnp.float32)  # static per row
    dx = dx.astype(jnp.float32)
    dy = dy.astype(jnp.float32)
    prims = camera_primitives(world, ox, oy, z, phi, cam, pitch, hfov)
    t0 = jnp.full(dx.shape, cam.max_depth, jnp.float32)
    i0 = jnp.full(dx.shape, -1, jnp.int32)
    t, ident = cast_rays(world, ox, oy, z, dx, dy, dz, prims, t0, i0)
    m = world.obj_xy.shape[0]
    label = jnp.where(ident >= 2 + m, 1, ident)
    depth = jnp.where(ident >= 0, t, 0.0)
    rgb = _shade(world, ox, oy, z, dx, dy, dz, t, ident, cam)
    hw = (cam.height, cam.width)
    return depth.reshape(hw), label.reshape(hw).astype(jnp.int32), rgb.reshape(hw + (3,)), prims[2]


def render(world: World, pose, cam: Camera, key=None, yaw=None, pitch=None, hfov=None) -> Frame:
    """Render depth, labels and RGB for one or many robots.

    world: a `World` (unbatched; vmap for a batch of worlds). pose: (..., 3) = (x, y, theta) in metres
    and radians. cam: a `Camera` (static). key: PRNG key for the camera's noise options (required when
    any is set; a noiseless camera ignores it). yaw: optional (...) radians overriding `cam.yaw` at
    run time (gaze control; may be traced). pitch: optional (...) radians overriding `cam.pitch`
    (negative looks down, within [-pi/2, pi/2]); hfov: optional (...) radians in (0, pi) overriding
    `cam.hfov` (zoom: the same width x height pixels over a narrower field). Both may be traced; the
    result equals a render with a `Camera` of those values (view culling uses bounds for them).
    Returns a `Frame`: depth (..., H, W) float32 z-depth in metres, label (..., H, W) int32,
    rgb (..., H, W, 3) uint8, overflow (...) bool.
    """
    if not isinstance(cam, Camera):
        raise ValueError(f"render: cam must be a Camera, got {type(cam).__name__}")
    if not isinstance(world, World):
        raise ValueError(f"render: world must be a World, got {type(world).__name__}")
    if cam.noisy and key is None:
        raise ValueError("render: the camera has noise options set (depth_noise_std, depth_dropout or "
                         "rgb_noise_std) but no `key` was given")
    if world.occupancy.ndim != 2:
        raise ValueError("render: world must be unbatched (vmap over a batch of worlds)")
    pose = jnp.asarray(pose, jnp.float32)
    if pose.ndim < 1 or pose.shape[-1] != 3:
        raise ValueError(f"render: pose must have shape (..., 3), got {pose.shape}")
    lead = pose.shape[:-1]
    yaw = jnp.broadcast_to(jnp.asarray(cam.yaw if yaw is None else yaw, jnp.float32), lead)
    flat = pose.reshape(-1, 3)
    extra = [jnp.broadcast_to(jnp.asarray(v, jnp.float32), lead).reshape(-1) for v in (pitch, hfov) if v is not None]
    has_p, has_h = pitch is not None, hfov is not None

    def one(p, y, *ex):
        it = iter(ex)
        return _render_one(world, p, y, cam, next(it) if has_p else None, next(it) if has_h else None)

    depth, label, rgb, over = jax.vmap(one)(flat, yaw.reshape(-1), *extra)
    if key is not None and cam.noisy:
        k1, k2, k3 = jax.random.split(key, 3)
        valid = depth > 0
        if cam.depth_noise_std:
            noisy = jnp.clip(depth + cam.depth_noise_std * jax.random.normal(k1, depth.shape), 0.0, cam.max_depth)
            depth = jnp.where(valid, noisy, depth)
        if cam.depth_dropout:
            depth = jnp.where(jax.random.bernoulli(k2, cam.depth_dropout, depth.shape), 0.0, depth)
        if cam.rgb_noise_std:
            rgb = rgb + cam.rgb_noise_std * jax.random.normal(k3, rgb.shape)
    rgb = jnp.clip(jnp.round(rgb), 0, 255).astype(jnp.uint8)
    hw = (cam.height, cam.width)
    return Frame(depth=depth.reshape(lead + hw), label=label.reshape(lead + hw), rgb=rgb.reshape(lead + hw + (3,)),
                 overflow=over.reshape(lead))


def visible_counts(world: World, pose, cam: Camera):
    """Per robot, how many boxes and objects pass the view-culling test (int32 (...), (...)).

    pose: (..., 3). Set `Camera.max_primitives` to at least the larger count over the poses you
    care about for an exact culled render (or watch `Frame.overflow`)."""
    big = dataclasses.replace(cam, max_primitives=max(world.boxes.shape[0], 1), max_objects=max(world.obj_xy.shape[0], 1),
                              depth_noise_std=0.0, depth_dropout=0.0, rgb_noise_std=0.0)
    pose = jnp.asarray(pose, jnp.float32)
    lead = pose.shape[:-1]

    def one(p):
        boxes, objs, _ = camera_primitives(world, p[0], p[1], jnp.float32(cam.z), p[2] + cam.yaw, big)
        return jnp.sum(boxes[0] < FAR / 2).astype(jnp.int32), jnp.sum(jnp.isfinite(objs[2])).astype(jnp.int32)

    nb, no = jax.vmap(one)(pose.reshape(-1, 3))
    return nb.reshape(lead), no.reshape(lead)

"""SeAM: semantic annotation layers over the occupancy grid (Ziegler et al., "Towards an Informed
Search Behavior for Domestic Robots", 2010, Sec. 2.2).

Encoding of every layer (as the SLAM map): a probability grid (H, W) in [0, 1]; 0.5 = unknown,
higher = seen and empty of the cue, lower = attention (the cue was registered there). Updates are
log-odds steps: a cell voted "attention" moves by logit(p_hit) < 0, a cell voted "seen, nothing" by
logit(p_free) > 0, clamped to [p_min, p_max]. Three layers:

* colour: cones of possible object locations of colour-detector hits (`register_detections`). The
  cone of a detection box spans the box's horizontal angular extent, from `near` (the nearest distance
  at which the detector works) to the nearest of the camera's range `far`, the resolution limit (the
  distance at which an object of `object_size` metres shrinks to `min_pixels` pixels) and the floor
  distance of the box centre (ground intersection of the box-centre pixel ray: an object is farthest
  when it lies on the floor). Cells that are obstacles or hidden behind obstacles (ray visibility on
  the occupancy grid) stay unchanged. Cells inside the camera's visible field of view (bearing within
  hfov / 2, range in [near, far]) but in no cone move toward 1. Seen from several angles, only the
  cones' intersection stays low: the object's cell (paper Fig. 3).
* surface: horizontal surfaces above the floor, from per-pixel world points flagged horizontal
  (`register_surfaces`): cells holding a flagged point higher than `surface_min_height` move toward 0,
  cells holding only other observed points toward 1.
* on_plane: object-on-plane hypotheses, changed only where both cues vote (`register_on_plane`): the
  colour cue votes in its (not occlusion-cut, since the objects stand on furniture that the laser map
  holds as obstacles) field of view, the surface cue where points were observed; the cell moves
  toward 0 where the cell is in a cone and holds a horizontal surface, toward 1 otherwise.

Camera model (pinhole): image x grows to the right (normalised u in [0, 1]), image y downwards
(v in [0, 1]); a pixel's ray in the camera frame (forward, left, up) is
(1, (0.5 - u) * 2 tan(hfov / 2), (0.5 - v) * 2 tan(vfov / 2)); the camera sits `forward` metres ahead
of the robot centre at height `z`, turned `yaw` radians (counter-clockwise) from the robot heading
and pitched down by `pitch` radians. Grid convention as `World`: cell (i, j) covers
x in [j*res, (j+1)*res], y in [i*res, (i+1)*res] metres.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any
import math

import jax
import jax.numpy as jnp
from flax import struct

from .._geometry import world_to_cell, wrap_angle

__all__ = ["SeamCamera", "SeamParams", "SeamMaps", "init_seam", "detection_cones", "surface_votes",
           "log_odds_update", "register_detections", "register_surfaces", "register_on_plane",
           "seam_update", "box_far_limit", "seam_camera_from"]


@struct.dataclass
class SeamCamera:
    """Camera and detector limits used to turn an image box into a cone (floats can be vmapped)."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> SeamCamera: ...

    hfov: float = 1.0  # horizontal field of view, radians
    vfov: float = 0.78  # vertical field of view, radians
    width: float = 160.0  # image width, pixels (for the resolution limit)
    yaw: float = 0.0  # camera heading relative to the robot heading, radians (counter-clockwise)
    forward: float = 0.0  # camera position ahead of the robot centre, metres
    z: float = 0.6  # camera height above the floor, metres
    pitch: float = 0.0  # downward tilt of the optical axis, radians
    near: float = 0.3  # nearest distance at which the detector works, metres
    far: float = struct.field(pytree_node=False, default=5.0)  # metres: farthest distance the field of view
    # covers (static: it fixes the number of visibility steps)
    object_size: float = 0.2  # physical width of the searched object, metres
    min_pixels: float = 3.0  # smallest box width (pixels) at which the detector is reliable


def seam_camera_from(camera, **limits) -> SeamCamera:
    """SeamCamera for a `jaxrobot.sensors.camera.Camera`-like config (fields width, height, hfov, z,
    pitch with negative = looking down, yaw; one focal length for both axes): vfov =
    2 atan(tan(hfov / 2) height / width), pitch negated, `far` = its max_depth unless given. `limits`
    sets the detector fields (near, far, object_size, min_pixels, forward)."""
    vfov = 2.0 * math.atan(math.tan(camera.hfov / 2) * camera.height / camera.width)
    limits.setdefault("far", float(getattr(camera, "max_depth", 5.0)))
    return SeamCamera(hfov=camera.hfov, vfov=vfov, width=float(camera.width), yaw=camera.yaw, z=camera.z,
                      pitch=-camera.pitch, **limits)


@struct.dataclass
class SeamParams:
    """Update strengths and options of the SeAM layers."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> SeamParams: ...

    p_hit: float = 0.35  # probability a cone / surface vote moves a cell toward (< 0.5)
    p_free: float = 0.6  # probability a seen-nothing vote moves a cell toward (> 0.5)
    p_min: float = 0.02  # clamp of the layers
    p_max: float = 0.98
    occ_threshold: float = 0.65  # occupancy probability above which a cell is an obstacle
    surface_min_height: float = 0.05  # metres: horizontal points lower than this are floor
    rays: int = struct.field(pytree_node=False, default=160)  # visibility rays across the field of view


@struct.dataclass
class SeamMaps:
    """The SeAM layers, each (H, W) float32 in [0, 1] (0.5 unknown, low = attention)."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> SeamMaps: ...

    colour: jax.Array
    surface: jax.Array
    on_plane: jax.Array


def init_seam(shape: tuple[int, int]) -> SeamMaps:
    """Fresh layers of `shape` (H, W), every cell 0.5 (unknown)."""
    h, w = shape
    if h < 1 or w < 1:
        raise ValueError(f"init_seam: shape must be positive, got {shape}")
    half = jnp.full((h, w), 0.5, jnp.float32)
    return SeamMaps(colour=half, surface=half, on_plane=half)


def _check_camera(cam: SeamCamera):
    for name in ("hfov", "vfov", "width", "far", "object_size", "min_pixels"):
        v = getattr(cam, name)
        if not isinstance(v, jax.core.Tracer) and jnp.ndim(v) == 0 and not float(v) > 0:
            raise ValueError(f"SeamCamera: {name} must be > 0, got {v}")
    if not isinstance(cam.hfov, jax.core.Tracer) and jnp.ndim(cam.hfov) == 0 and not float(cam.hfov) < math.pi:
        raise ValueError(f"SeamCamera: hfov must be < pi radians, got {cam.hfov}")
    if not isinstance(cam.near, jax.core.Tracer) and jnp.ndim(cam.near) == 0 and float(cam.near) < 0:
        raise ValueError(f"SeamCamera: near must be >= 0 metres, got {cam.near}")


def _pixel_ray(cam: SeamCamera, u, v):
    """World-frame-free ray of normalised pixel (u, v): (forward, left, up) after the pitch."""
    ly = (0.5 - u) * 2.0 * jnp.tan(cam.hfov / 2)
    lz = (0.5 - v) * 2.0 * jnp.tan(cam.vfov / 2)
    cp, sp = jnp.cos(cam.pitch), jnp.sin(cam.pitch)
    return cp + sp * lz, ly, -sp + cp * lz


def box_far_limit(cam: SeamCamera, boxes) -> jax.Array:
    """(D,) metres: the far end of each detection box's cone: min(far, resolution limit, floor distance
    of the box centre). boxes: (D, 4) normalised [x_min, y_min, x_max, y_max]. The floor distance is the
    horizontal distance at which the box-centre pixel ray meets the floor (inf if it points upwards)."""
    boxes = jnp.asarray(boxes, jnp.float32)
    uc = 0.5 * (boxes[:, 0] + boxes[:, 2])
    vc = 0.5 * (boxes[:, 1] + boxes[:, 3])
    fx, fy, fz = _pixel_ray(cam, uc, vc)
    down = fz < 0
    floor = jnp.where(down, cam.z / jnp.where(down, -fz, 1.0) * jnp.hypot(fx, fy), jnp.inf)
    focal = 0.5 * cam.width / jnp.tan(cam.hfov / 2)  # pixels
    resolve = cam.object_size * focal / cam.min_pixels
    return jnp.minimum(jnp.minimum(cam.far, resolve), floor)


def _box_bearings(cam: SeamCamera, boxes):
    """(lo, hi) (D,) bearings (radians, relative to the camera heading, counter-clockwise) of each
    box's right and left edges, taken on the box-centre row (exact for a level camera)."""
    vc = 0.5 * (boxes[:, 1] + boxes[:, 3])
    fx_r, fy_r, _ = _pixel_ray(cam, boxes[:, 2], vc)
    fx_l, fy_l, _ = _pixel_ray(cam, boxes[:, 0], vc)
    return jnp.arctan2(fy_r, fx_r), jnp.arctan2(fy_l, fx_l)


def _geometry(shape, res, pose, cam: SeamCamera):
    """Camera position (2,), heading, and per-cell (H, W) range and relative bearing of cell centres."""
    h, w = shape
    pose = jnp.asarray(pose, jnp.float32)
    phi = pose[2] + cam.yaw
    cx = pose[0] + cam.forward * jnp.cos(pose[2])
    cy = pose[1] + cam.forward * jnp.sin(pose[2])
    xs = (jnp.arange(w, dtype=jnp.float32) + 0.5) * res
    ys = (jnp.arange(h, dtype=jnp.float32) + 0.5) * res
    dx = xs[None, :] - cx
    dy = ys[:, None] - cy
    rng = jnp.sqrt(dx * dx + dy * dy)
    rel = wrap_angle(jnp.arctan2(dy, dx) - phi)
    return cx, cy, phi, rng, rel


def _visible(obstacle, res, cx, cy, phi, rng, rel, cam: SeamCamera, rays: int):
    """(H, W) bool: cell centres in front of the first obstacle along the camera's rays.

    `rays` rays spread over the field of view are marched in steps of res / 2 up to `far`; a cell is
    visible when its range is below the free depth of both rays bracketing its bearing."""
    h, w = obstacle.shape
    n_steps = int(math.ceil(float(cam.far) / (0.5 * float(res))))
    ang = phi + jnp.linspace(-cam.hfov / 2, cam.hfov / 2, rays)
    t = (jnp.arange(n_steps, dtype=jnp.float32) + 1.0) * (0.5 * res)
    px = cx + jnp.cos(ang)[:, None] * t[None, :]
    py = cy + jnp.sin(ang)[:, None] * t[None, :]
    i, j = world_to_cell(jnp.stack([px, py], -1), res)
    inside = (i >= 0) & (i < h) & (j >= 0) & (j < w)
    hit = ~inside | obstacle[jnp.clip(i, 0, h - 1), jnp.clip(j, 0, w - 1)]
    first = jnp.argmax(hit, axis=1)
    depth = jnp.where(jnp.any(hit, axis=1), t[first] - 0.5 * res, jnp.inf)  # (rays,)
    # rays bracketing each cell's bearing
    step = cam.hfov / (rays - 1)
    f = jnp.clip((rel + cam.hfov / 2) / step, 0.0, rays - 1.0)
    k0 = jnp.floor(f).astype(jnp.int32)
    k1 = jnp.minimum(k0 + 1, rays - 1)
    return rng < jnp.minimum(depth[k0], depth[k1])


def detection_cones(occupancy, pose, boxes, box_valid, cam: SeamCamera, res: float,
                    params: SeamParams = SeamParams(), occlusion: bool = True):
    """Cells voted by one camera frame's detections.

    occupancy: (H, W) occupancy probability (or bool). pose: (3,) robot (x, y, theta) metres/radians.
    boxes: (D, 4) normalised image boxes [x_min, y_min, x_max, y_max] in [0, 1]; box_valid: (D,) bool.
    res: metres per cell. Returns (cone, view), both (H, W) bool: `view` = cells in the field of view
    (|bearing| <= hfov / 2, range in [near, far]) and `cone` = cells inside any valid box's cone (a
    subset of view). With `occlusion`, both exclude obstacle cells and cells behind obstacles.
    """
    occ = jnp.asarray(occupancy)
    if occ.ndim != 2:
        raise ValueError(f"detection_cones: occupancy must be (H, W), got shape {occ.shape}")
    boxes = jnp.asarray(boxes, jnp.float32)
    if boxes.ndim != 2 or boxes.shape[-1] != 4:
        raise ValueError(f"detection_cones: boxes must be (D, 4) [x_min, y_min, x_max, y_max], got {boxes.shape}")
    box_valid = jnp.asarray(box_valid, bool)
    if box_valid.shape != boxes.shape[:1]:
        raise ValueError(f"detection_cones: box_valid must be ({boxes.shape[0]},), got {box_valid.shape}")
    _check_camera(cam)
    if params.rays < 2:
        raise ValueError(f"SeamParams: rays must be >= 2, got {params.rays}")
    obstacle = occ if occ.dtype == bool else occ > params.occ_threshold
    cx, cy, phi, rng, rel = _geometry(occ.shape, res, pose, cam)
    view = (jnp.abs(rel) <= cam.hfov / 2) & (rng >= cam.near) & (rng <= cam.far)
    if occlusion:
        view = view & ~obstacle & _visible(obstacle, res, cx, cy, phi, rng, rel, cam, params.rays)
    lo, hi = _box_bearings(cam, boxes)
    far = box_far_limit(cam, boxes)
    cone = jnp.zeros(occ.shape, bool)
    for d in range(boxes.shape[0]):  # D is small and static (detections per frame)
        cone = cone | (box_valid[d] & (rel >= lo[d]) & (rel <= hi[d]) & (rng <= far[d]))
    return cone & view, view


def surface_votes(points, horizontal, valid, shape: tuple[int, ...], res: float,
                  min_height: float = 0.05):
    """Cells voted by one frame of per-pixel world points.

    points: (N, 3) world (x, y, z) metres; horizontal: (N,) bool, the pixel lies on a horizontal
    surface; valid: (N,) bool, the pixel has a measured point. Returns (surface, seen) (H, W) bool:
    `surface` = cells holding a valid horizontal point with z > min_height metres, `seen` = cells
    holding any valid point. Points outside the grid are dropped.
    """
    points = jnp.asarray(points, jnp.float32)
    if points.ndim != 2 or points.shape[-1] != 3:
        raise ValueError(f"surface_votes: points must be (N, 3), got {points.shape}")
    n = points.shape[0]
    horizontal = jnp.asarray(horizontal, bool)
    valid = jnp.asarray(valid, bool)
    if horizontal.shape != (n,) or valid.shape != (n,):
        raise ValueError(f"surface_votes: horizontal {horizontal.shape} and valid {valid.shape} must be ({n},)")
    h, w = shape
    x, y = points[:, 0], points[:, 1]
    fin = jnp.isfinite(x) & jnp.isfinite(y) & jnp.isfinite(points[:, 2])
    i, j = world_to_cell(jnp.stack([jnp.where(fin, x, -1.0), jnp.where(fin, y, -1.0)], -1), res)
    ok = valid & fin & (i >= 0) & (i < h) & (j >= 0) & (j < w)
    flat = jnp.where(ok, i * w + j, h * w)
    seen = jnp.zeros(h * w, bool).at[flat].set(True, mode="drop")
    srf = ok & horizontal & (points[:, 2] > min_height)
    surface = jnp.zeros(h * w, bool).at[jnp.where(srf, flat, h * w)].set(True, mode="drop")
    return surface.reshape(h, w), seen.reshape(h, w)


def _logit(p):
    return jnp.log(p) - jnp.log1p(-p)


def log_odds_update(layer, lower, higher, params: SeamParams = SeamParams()) -> jax.Array:
    """One log-odds step of a layer (H, W): cells in `lower` move by logit(p_hit) (toward 0), cells in
    `higher` but not `lower` by logit(p_free) (toward 1); the result is clamped to [p_min, p_max]."""
    layer = jnp.asarray(layer, jnp.float32)
    p = jnp.clip(layer, 1e-6, 1 - 1e-6)
    step = jnp.where(lower, _logit(jnp.float32(params.p_hit)),
                     jnp.where(higher, _logit(jnp.float32(params.p_free)), 0.0))
    out = jax.nn.sigmoid(_logit(p) + step)
    out = jnp.clip(out, params.p_min, params.p_max)
    return jnp.where(lower | higher, out, layer)


def register_detections(layer, occupancy, pose, boxes, box_valid, cam: SeamCamera, res: float,
                        params: SeamParams = SeamParams()) -> jax.Array:
    """Colour layer (H, W) after one frame: cone cells lowered, visible field-of-view cells outside
    every cone raised, obstacle and occluded cells unchanged (see `detection_cones`)."""
    cone, view = detection_cones(occupancy, pose, boxes, box_valid, cam, res, params, occlusion=True)
    return log_odds_update(layer, cone, view, params)


def register_surfaces(layer, points, horizontal, valid, res: float,
                      params: SeamParams = SeamParams()) -> jax.Array:
    """Surface layer (H, W) after one frame of points (N, 3) metres with horizontal / valid (N,) flags:
    cells holding a horizontal point above `surface_min_height` lowered, other observed cells raised."""
    layer = jnp.asarray(layer, jnp.float32)
    surface, seen = surface_votes(points, horizontal, valid, layer.shape, res, params.surface_min_height)
    return log_odds_update(layer, surface, seen, params)


def register_on_plane(layer, cone, view, surface, seen, params: SeamParams = SeamParams()) -> jax.Array:
    """Object-on-plane layer (H, W), changed only where both cues vote (view & seen): lowered where the
    cell is in a colour cone and holds a horizontal surface, raised elsewhere in that overlap. Pass the
    colour votes of `detection_cones(..., occlusion=False)` and the votes of `surface_votes`."""
    both = view & seen
    return log_odds_update(layer, both & cone & surface, both, params)


def seam_update(maps: SeamMaps, occupancy, pose, boxes, box_valid, points, horizontal, valid,
                cam: SeamCamera, res: float, params: SeamParams = SeamParams()) -> SeamMaps:
    """All three layers after one camera frame: detections (D, 4) normalised boxes + (D,) valid, and
    per-pixel points (N, 3) metres with horizontal / valid (N,) flags (see the register_* functions)."""
    cone, view = detection_cones(occupancy, pose, boxes, box_valid, cam, res, params, occlusion=True)
    raw_cone, raw_view = detection_cones(occupancy, pose, boxes, box_valid, cam, res, params, occlusion=False)
    surface, seen = surface_votes(points, horizontal, valid, maps.colour.shape, res, params.surface_min_height)
    return SeamMaps(colour=log_odds_update(maps.colour, cone, view, params),
                    surface=log_odds_update(maps.surface, surface, seen, params),
                    on_plane=register_on_plane(maps.on_plane, raw_cone, raw_view, surface, seen, params))

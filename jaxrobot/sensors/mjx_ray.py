"""Lidar and depth camera through MuJoCo MJX's `mjx.ray`: a ray back end for any MJX scene, including
the geoms a `World` cannot express.

`jaxrobot.sensors.lidar` casts exactly against a World's boxes and upright cylinders; `lidar_mjx`
casts against the geoms of an MJX model that `mjx.ray` (mujoco-mjx 4.1) intersects: planes, spheres,
capsules, ellipsoids, boxes (any orientation) and meshes. `mjx.ray` has no test for cylinders, height
fields or SDF geoms (it skips them); `lidar_mjx` raises when the selected geoms include any, unless
told to ignore them. The two back ends combine by an elementwise minimum of their ranges (see
docs/mjcf.md). `render_mjx` casts a `Camera`'s pixel rays the same way: z-depth and geom id per
pixel. `mujoco.mjx` is imported lazily, on the first call.
"""
from __future__ import annotations

import copy
from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from ..worlds.mjcf import MjcfOthers, geom_rgb
from .camera import Camera, Frame, camera_basis, pixel_ab

UNSUPPORTED_MODES = ("raise", "ignore")
# MuJoCo geom type ids (mjtGeom) that mjx.ray skips: hfield 1, cylinder 5, sdf 8
_MJX_SKIPS = {1: "hfield", 5: "cylinder", 8: "sdf"}


def mjx_ray_unsupported(mjx_model, geomgroup=None) -> list[tuple[int, str]]:
    """(geom id, type name) of the geoms in `geomgroup` (6 flags, None: all) that `mjx.ray` skips."""
    types = np.asarray(mjx_model.geom_type)
    sel = _group_mask(mjx_model, geomgroup)
    return [(int(g), _MJX_SKIPS[int(t)]) for g, t in enumerate(types) if sel[g] and int(t) in _MJX_SKIPS]


def _geom_label(mjx_model, g: int) -> str:
    """'name' of geom g (quoted), or "geom <g>" when it has none."""
    names, adr = getattr(mjx_model, "names", b""), getattr(mjx_model, "name_geomadr", None)
    if adr is None or g >= len(adr):
        return f"geom {g}"
    a = int(adr[g])
    name = bytes(names[a:names.find(b"\0", a)]).decode(errors="replace") if a < len(names) else ""
    return f"'{name}' (geom {g})" if name else f"geom {g}"


def _group_mask(mjx_model, geomgroup) -> np.ndarray:
    """(ngeom,) bool: geoms selected by a 6-flag geomgroup (None: all)."""
    groups = np.clip(np.asarray(mjx_model.geom_group), 0, 5)
    if geomgroup is None:
        return np.ones(groups.shape, bool)
    return np.asarray(geomgroup, bool)[groups]


def _prepare(where: str, mjx_model, geomgroup, unsupported: str):
    """(model, geomgroup tuple or None) after the checks shared by `lidar_mjx` and `render_mjx`."""
    if unsupported not in UNSUPPORTED_MODES:
        raise ValueError(f"{where}: unsupported must be one of {UNSUPPORTED_MODES}, got {unsupported!r}")
    if geomgroup is not None:
        geomgroup = tuple(int(bool(v)) for v in geomgroup)
        if len(geomgroup) != 6:
            raise ValueError(f"{where}: geomgroup must have 6 flags (MuJoCo's geom groups 0-5), got {len(geomgroup)}")
    if unsupported == "raise":
        bad = mjx_ray_unsupported(mjx_model, geomgroup)
        if bad:
            listed = ", ".join(f"{_geom_label(mjx_model, g)}: {t}" for g, t in bad[:8]) + (f" and {len(bad) - 8} more" if len(bad) > 8 else "")
            raise ValueError(f"{where}: mjx.ray cannot intersect {listed}; cast those with "
                             "jaxrobot.sensors.lidar / render (upright cylinders as World objects) or mujoco.mj_ray, "
                             "leave them out by geomgroup, or pass unsupported='ignore'")
    if mjx_model.mat_rgba.shape[0] == 0:  # mjx.ray gathers mat_rgba[geom_matid] even when every matid is -1
        mjx_model = mjx_model.replace(mat_rgba=jnp.ones((1, 4), jnp.float32))
    return mjx_model, geomgroup


def lidar_mjx(mjx_model, mjx_data, pose, angles, max_range, *, z: float = 0.25, geomgroup=None,
              origin=(0.0, 0.0), bodyexclude=-1, unsupported: str = "raise") -> jax.Array:
    """Planar lidar scan by `mjx.ray`, with the conventions of `jaxrobot.sensors.lidar`.

    mjx_model / mjx_data: `mjx.put_model(m)` and an `mjx.Data` whose geom poses are set (e.g.
    `mjx.put_data(m, d)` after CPU `mujoco.mj_forward`, or `mjx.forward`). pose: (..., 3) = (x, y,
    theta) in metres and radians, theta counter-clockwise from +x, in the frame whose (0, 0) is the
    MuJoCo point `origin` (2,) metres (`MjcfOthers.origin` for a World from `from_mjcf`; default the
    MuJoCo frame itself). angles: (N,) beam angles relative to the heading, radians. max_range:
    metres (> 0). z: height of the horizontal beams, metres. geomgroup: 6 geom-group flags (a static
    tuple; None: every group). bodyexclude: body id (or ids) whose geoms are skipped, e.g. the robot's.
    Returns (..., N) float32: distance in metres along each beam to the first geom surface,
    `max_range` where nothing is closer (misses included). Jittable and vmappable over poses.

    unsupported: "raise" (default) raises a ValueError when the selected geoms include types that
    `mjx.ray` skips (cylinder, hfield, sdf), naming them; "ignore" casts past them. A model without
    any material (which `mjx.ray` cannot index) is given one opaque placeholder material row.
    """
    from mujoco import mjx

    if isinstance(max_range, (int, float)) and not max_range > 0:
        raise ValueError(f"lidar_mjx: max_range must be > 0 metres, got {max_range}")
    mjx_model, geomgroup = _prepare("lidar_mjx", mjx_model, geomgroup, unsupported)
    pose = jnp.asarray(pose, jnp.float32)
    angles = jnp.asarray(angles, jnp.float32)
    lead = pose.shape[:-1]
    flat = pose.reshape(-1, 3)
    org = jnp.asarray(origin, jnp.float32)
    kw = dict(geomgroup=geomgroup if geomgroup is not None else ())
    if bodyexclude != -1:
        kw["bodyexclude"] = bodyexclude

    def beam(p, a):
        th = p[2] + a
        pnt = jnp.stack([p[0] + org[0], p[1] + org[1], jnp.float32(z)])
        vec = jnp.stack([jnp.cos(th), jnp.sin(th), jnp.float32(0.0)])
        dist, _ = mjx.ray(mjx_model, mjx_data, pnt, vec, **kw)
        return dist

    dist = jax.vmap(lambda p: jax.vmap(lambda a: beam(p, a))(angles))(flat)
    rmax = jnp.asarray(max_range, jnp.float32)
    out = jnp.where(dist < 0, rmax, jnp.minimum(dist, rmax))
    return out.reshape(lead + angles.shape)


@struct.dataclass
class MjxFrame:
    """One image of `render_mjx` (leading batch dims as the pose's): depth (..., H, W) float32 z-depth
    in metres (0: nothing within max_depth); geom (..., H, W) int32 MuJoCo geom id hit (-1: none)."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> MjxFrame: ...

    depth: jax.Array
    geom: jax.Array


def render_mjx(mjx_model, mjx_data, pose, cam: Camera, *, origin=(0.0, 0.0), geomgroup=None, bodyexclude=-1,
               unsupported: str = "raise") -> MjxFrame:
    """Depth camera by `mjx.ray`, with the pixel rays of `jaxrobot.sensors.render` (its module
    docstring: pixel (r, c), f = (width / 2) / tan(hfov / 2), the camera at (x, y, cam.z) looking
    along theta + cam.yaw, pitched by cam.pitch), against every geom type `mjx.ray` intersects
    (plane, sphere, capsule, ellipsoid, box in any orientation, mesh).

    mjx_model / mjx_data: `mjx.put_model(m)` and an `mjx.Data` with posed geoms (vmap over a batch of
    Data for a batch of scenes). pose: (..., 3) = (x, y, theta) metres / radians in the frame whose
    (0, 0) is the MuJoCo point `origin` (2,) metres (`MjcfOthers.origin` for a World from `from_mjcf`).
    cam: a noiseless `Camera` (static). geomgroup (6 flags, static; None: all), bodyexclude and
    unsupported as for `lidar_mjx` (cylinders, height fields and SDFs raise unless "ignore").
    Returns an `MjxFrame`: depth (..., H, W) float32 z-depth in metres, 0 where nothing is hit within
    `cam.max_depth`; geom (..., H, W) int32 geom id, -1 there. Jittable and vmappable over poses.
    """
    from mujoco import mjx

    if not isinstance(cam, Camera):
        raise ValueError(f"render_mjx: cam must be a Camera, got {type(cam).__name__}")
    if cam.noisy:
        raise ValueError("render_mjx: the camera has noise options set (depth_noise_std, depth_dropout or "
                         "rgb_noise_std), which render_mjx does not model; pass a noiseless Camera")
    mjx_model, geomgroup = _prepare("render_mjx", mjx_model, geomgroup, unsupported)
    pose = jnp.asarray(pose, jnp.float32)
    if pose.ndim < 1 or pose.shape[-1] != 3:
        raise ValueError(f"render_mjx: pose must have shape (..., 3), got {pose.shape}")
    lead = pose.shape[:-1]
    pa, pb = (jnp.asarray(v, jnp.float32) for v in pixel_ab(cam))
    org = jnp.asarray(origin, jnp.float32)
    kw = dict(geomgroup=geomgroup if geomgroup is not None else ())
    if bodyexclude != -1:
        kw["bodyexclude"] = bodyexclude

    def one(p):
        fwd, left, up = camera_basis(cam.pitch, p[2] + cam.yaw)
        vec = jnp.stack([fwd[0] + pa * left[0] + pb * up[0], fwd[1] + pa * left[1] + pb * up[1],
                         jnp.broadcast_to(fwd[2] + pb * up[2], pa.shape)], -1).astype(jnp.float32)
        pnt = jnp.stack([p[0] + org[0], p[1] + org[1], jnp.float32(cam.z)])
        # the ray parameter along d (d . fwd = 1) is the z-depth
        return jax.vmap(lambda v: mjx.ray(mjx_model, mjx_data, pnt, v, **kw))(vec)

    t, gid = jax.vmap(one)(pose.reshape(-1, 3))
    hit = (t >= 0) & (t <= cam.max_depth) & (gid >= 0)
    hw = (cam.height, cam.width)
    return MjxFrame(depth=jnp.where(hit, t, 0.0).astype(jnp.float32).reshape(lead + hw),
                    geom=jnp.where(hit, gid, -1).astype(jnp.int32).reshape(lead + hw))


@struct.dataclass
class MjxView:
    """The geoms of a scene that a World does not hold, ready for `render_mjx` / `lidar_mjx`: model
    (`mjx.Model` in which only those geoms are in group 0, every other geom in group 5), data (its
    posed `mjx.Data`), origin (2,) metres (the MuJoCo xy of the World's (0, 0)), rgb (ngeom, 3)
    uint8 geom colours. Cast with `geomgroup=MjxView.GEOMGROUP`."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> MjxView: ...

    model: Any = struct.field(pytree_node=False)
    data: Any
    origin: jax.Array
    rgb: jax.Array

    GEOMGROUP = (1, 0, 0, 0, 0, 0)


def mjx_view(others: MjcfOthers) -> MjxView:
    """An `MjxView` of `from_mjcf(..., others="return")`'s `MjcfOthers` (host function): the scene's
    model with only the others selectable (group 0), on MJX. Raises ValueError naming the others that
    `mjx.ray` cannot intersect (cylinders, height fields, SDFs)."""
    from mujoco import mjx

    m = copy.copy(others.model)  # an independent MjModel: the scene's own keeps its groups
    groups = np.full(m.ngeom, 5, np.int32)
    groups[np.asarray(others.geom_ids, np.int64)] = 0
    m.geom_group[:] = groups
    mx = mjx.put_model(m)
    _prepare("mjx_view", mx, MjxView.GEOMGROUP, "raise")
    rgb = np.stack([geom_rgb(m, g) for g in range(m.ngeom)]) if m.ngeom else np.zeros((0, 3), np.uint8)
    return MjxView(model=mx, data=mjx.put_data(m, others.data), origin=jnp.asarray(others.origin, jnp.float32),
                   rgb=jnp.asarray(rgb, jnp.uint8))


def merge_frames(frame: Frame, extra: MjxFrame, rgb) -> Frame:
    """`frame` (of `render` on a World) with the pixels where `extra` (of `render_mjx`, same camera
    and poses) hits nearer replaced: depth from `extra`, label 1 (solid), rgb the hit geom's colour
    `rgb[geom]` ((ngeom, 3) uint8, unshaded). Shapes (..., H, W) as `render`'s."""
    nearer = (extra.depth > 0) & ((frame.depth <= 0) | (extra.depth < frame.depth))
    col = jnp.asarray(rgb)[jnp.maximum(extra.geom, 0)]
    return frame.replace(depth=jnp.where(nearer, extra.depth, frame.depth),
                         label=jnp.where(nearer, 1, frame.label).astype(frame.label.dtype),
                         rgb=jnp.where(nearer[..., None], col, frame.rgb).astype(frame.rgb.dtype))

"""Geometry from a depth image: back-projection to 3D and horizontal-surface maps (table tops, shelves).

Camera model (the same as `jaxrobot.sensors.camera`): focal length f = (W/2) / tan(hfov/2) pixels,
principal point at the image centre; pixel (r, c) is the ray through (c + 0.5 - W/2, r + 0.5 - H/2),
row 0 at the top. The camera sits at height z (metres) above the robot's (x, y), looks along
theta + yaw, pitched by `pitch` (radians, negative looks down). Depth is z-depth along the optical
axis in metres, 0 = invalid.

Intrinsics are given either as a duck-typed `cam` (anything with `hfov`, `z`, `pitch`, and optionally
`yaw`) or as keyword arguments, which override the `cam` attributes.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

__all__ = ["backproject", "horizontal_surfaces", "Surfaces"]


def _intrinsics(cam, hfov, z, pitch, yaw, who: str):
    """Resolve (hfov, z, pitch, yaw) from keyword args or a duck-typed camera object."""
    def pick(name, val, default=None):
        if val is not None:
            return val
        if cam is not None and hasattr(cam, name):
            return getattr(cam, name)
        if default is not None:
            return default
        raise ValueError(f"{who}: camera `{name}` is required (pass cam= or {name}=)")

    hfov = pick("hfov", hfov)
    z = pick("z", z)
    pitch = pick("pitch", pitch)
    yaw = pick("yaw", yaw, 0.0)
    if not isinstance(hfov, jax.core.Tracer) and jnp.ndim(hfov) == 0:
        if not 0.0 < float(hfov) < math.pi:
            raise ValueError(f"{who}: hfov must be in (0, pi) radians, got {hfov}")
    return hfov, z, pitch, yaw


def _check_depth(depth, who: str):
    depth = jnp.asarray(depth, jnp.float32)
    if depth.ndim != 2:
        raise ValueError(f"{who}: depth must be (H, W), got shape {depth.shape}")
    return depth


def backproject(depth, cam=None, pose=None, *, hfov=None, z=None, pitch=None, yaw=None):
    """Back-project a z-depth image to 3D points.

    depth: (H, W) float32 z-depth in metres (0 = invalid). cam: object with hfov (radians), z (metres),
    pitch (radians), optional yaw (radians); keyword args override. pose: (3,) robot (x, y, theta) in
    metres/radians; None = (0, 0, 0), i.e. points in the robot frame (x forward, y left, z up, origin
    on the floor below the camera).
    Returns (xyz (H, W, 3) float32 in metres, valid (H, W) bool = depth > 0). Invalid pixels get the
    point of depth 0 (the camera centre). Works under jit/vmap.
    """
    depth = _check_depth(depth, "backproject")
    hfov, z, pitch, yaw = _intrinsics(cam, hfov, z, pitch, yaw, "backproject")
    h, w = depth.shape
    f = (w / 2) / jnp.tan(jnp.asarray(hfov, jnp.float32) / 2)
    xr = (jnp.arange(w, dtype=jnp.float32) + 0.5 - w / 2) / f  # right, per unit z-depth
    yd = (jnp.arange(h, dtype=jnp.float32) + 0.5 - h / 2) / f  # down, per unit z-depth
    sp, cp = jnp.sin(pitch), jnp.cos(pitch)
    fwd = depth * (cp + yd[:, None] * sp)  # camera axes in (forward, left, up): fwd=(cp,0,sp),
    left = -depth * xr[None, :]  # down=(sp,0,-cp), right=(0,-1,0)
    up = z + depth * (sp - yd[:, None] * cp)
    if pose is None:
        px, py, th = 0.0, 0.0, 0.0
    else:
        pose = jnp.asarray(pose, jnp.float32)
        if pose.shape != (3,):
            raise ValueError(f"backproject: pose must be (3,) = (x, y, theta), got shape {pose.shape}")
        px, py, th = pose[0], pose[1], pose[2]
    hd = th + yaw
    ch, sh = jnp.cos(hd), jnp.sin(hd)
    x = px + fwd * ch - left * sh
    y = py + fwd * sh + left * ch
    xyz = jnp.stack([x, y, jnp.broadcast_to(up, depth.shape)], -1).astype(jnp.float32)
    return xyz, depth > 0


class Surfaces(NamedTuple):
    """Per-pixel horizontal-surface maps (all (H, W) or (H, W, 3))."""
    mask: jax.Array  # bool: valid pixel on a near-horizontal surface with height in the band
    height: jax.Array  # float32 metres above the floor (0 where depth invalid)
    xyz: jax.Array  # float32 (H, W, 3) world (x, y, z) in metres
    normal: jax.Array  # float32 (H, W, 3) unit upward-facing normal (0 where undefined)
    valid: jax.Array  # bool: depth > 0


def horizontal_surfaces(depth, cam=None, pose=None, *, min_height: float = 0.2, max_height: float = 2.0,
                        max_tilt: float = math.radians(10.0), hfov=None, z=None, pitch=None, yaw=None):
    """Pixels lying on horizontal planes above the floor (table tops, shelves).

    depth: (H, W) z-depth in metres (0 = invalid); cam / keyword intrinsics as in `backproject`;
    pose: (3,) robot (x, y, theta) or None (robot frame). Each pixel's normal is the cross product of
    the central differences of the back-projected points along columns and rows (all four neighbours
    must be valid; border pixels have no normal). A pixel is on a horizontal surface when the normal
    is within `max_tilt` (radians) of vertical and its height is in [min_height, max_height] metres.
    Returns `Surfaces(mask, height, xyz, normal, valid)`. Works under jit/vmap.
    """
    depth = _check_depth(depth, "horizontal_surfaces")
    if not min_height <= max_height:
        raise ValueError(f"horizontal_surfaces: min_height {min_height} must be <= max_height {max_height}")
    if not 0.0 <= max_tilt < math.pi / 2:
        raise ValueError(f"horizontal_surfaces: max_tilt must be in [0, pi/2) radians, got {max_tilt}")
    xyz, valid = backproject(depth, cam, pose, hfov=hfov, z=z, pitch=pitch, yaw=yaw)
    h, w = depth.shape
    pp = jnp.pad(xyz, ((1, 1), (1, 1), (0, 0)))
    vp = jnp.pad(valid, 1)
    dc = pp[1:-1, 2:] - pp[1:-1, :-2]  # along columns (to the right)
    dr = pp[2:, 1:-1] - pp[:-2, 1:-1]  # along rows (downwards)
    nbr_ok = vp[1:-1, 2:] & vp[1:-1, :-2] & vp[2:, 1:-1] & vp[:-2, 1:-1] & valid
    n = jnp.cross(dc, dr)
    norm = jnp.linalg.norm(n, axis=-1)
    ok = nbr_ok & (norm > 0)
    n = n / jnp.where(ok, norm, 1.0)[..., None]
    n = jnp.where((n[..., 2] < 0)[..., None], -n, n)
    n = jnp.where(ok[..., None], n, 0.0)
    height = jnp.where(valid, xyz[..., 2], 0.0)
    flat = ok & (n[..., 2] >= math.cos(max_tilt))
    mask = flat & (height >= min_height) & (height <= max_height)
    return Surfaces(mask, height, xyz, n.astype(jnp.float32), valid)

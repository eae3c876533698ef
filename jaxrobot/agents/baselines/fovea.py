"""Gaze control of a foveal camera (Curious George, Meger et al. 2008, section III-C): aim the narrow
camera at a point and pick the tightest zoom at which the attended region fits in its image.

The env's foveal command (`ObjectSearch` with `fovea_hfovs`) is three numbers in [-1, 1] appended
to the (4,) action: yaw relative to the heading / fovea_max_yaw, pitch / fovea_max_tilt (negative
looks down), zoom z selecting setting round((z + 1) / 2 (Z - 1)) of the Z settings.

- `aim`: yaw (relative to the heading) and pitch of the ray from the camera to a world point.
- `tightest_zoom`: the paper's rule, "the tightest zoom at which the MSER fits entirely inside the
  image": the narrowest setting whose horizontal and vertical fields hold the region's angular
  width and height (times a `margin`); the widest setting when none does.
- `fovea_command`: the three action entries for a yaw, pitch and zoom index.
- `follow_peripheral`: a behaviour wrapper for behaviours that know nothing of the fovea: the
  foveal camera looks where the peripheral camera looks (its pan and pitch) at the widest zoom.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from ..._geometry import wrap_angle
from .runner import Behaviour

__all__ = ["aim", "tightest_zoom", "fovea_command", "follow_peripheral"]


def aim(pose, point, cam_z: float):
    """(yaw, pitch, distance) from a camera at (pose x, y, height cam_z metres) to `point` (3,)
    (x, y, z metres): yaw () radians relative to the heading pose[2] (wrapped), pitch () radians
    (negative = below the camera), distance () horizontal metres."""
    pose = jnp.asarray(pose, jnp.float32)
    point = jnp.asarray(point, jnp.float32)
    dx, dy = point[0] - pose[0], point[1] - pose[1]
    dist = jnp.hypot(dx, dy)
    yaw = wrap_angle(jnp.arctan2(dy, dx) - pose[2])
    pitch = jnp.arctan2(point[2] - cam_z, jnp.maximum(dist, 1e-6))
    return yaw, pitch, dist


def tightest_zoom(width, height, dist, hfovs, aspect: float, margin: float = 1.2) -> jax.Array:
    """Index of the narrowest zoom setting holding a region of `width` x `height` metres at `dist`
    metres (all ()): its angular size 2 atan(margin size / (2 dist)) must be <= the setting's
    horizontal field (width) and vertical field 2 atan(tan(hfov / 2) aspect) (height), aspect =
    image height / width. hfovs: (Z,) radians, any order. Returns () int32 index into hfovs (the
    widest setting when none holds the region)."""
    hfovs = jnp.asarray(hfovs, jnp.float32)
    d = jnp.maximum(jnp.asarray(dist, jnp.float32), 1e-6)
    aw = 2.0 * jnp.arctan(margin * jnp.asarray(width, jnp.float32) / (2.0 * d))
    ah = 2.0 * jnp.arctan(margin * jnp.asarray(height, jnp.float32) / (2.0 * d))
    vf = 2.0 * jnp.arctan(jnp.tan(hfovs / 2.0) * aspect)
    fits = (aw <= hfovs) & (ah <= vf)
    narrowest = jnp.argmin(jnp.where(fits, hfovs, jnp.inf))
    return jnp.where(jnp.any(fits), narrowest, jnp.argmax(hfovs)).astype(jnp.int32)


def fovea_command(yaw, pitch, zoom_index, num_zooms: int, max_yaw: float, max_tilt: float) -> jax.Array:
    """(3,) float32 action entries in [-1, 1] for a foveal aim: yaw / max_yaw, pitch / max_tilt (both
    clipped; radians) and the zoom index as (2 i / (Z - 1) - 1) (0 for Z = 1)."""
    y = jnp.clip(jnp.asarray(yaw, jnp.float32) / max(max_yaw, 1e-6), -1.0, 1.0)
    p = jnp.clip(jnp.asarray(pitch, jnp.float32) / max(max_tilt, 1e-6), -1.0, 1.0)
    z = 2.0 * jnp.asarray(zoom_index, jnp.float32) / max(num_zooms - 1, 1) - 1.0 if num_zooms > 1 else jnp.float32(0.0)
    return jnp.stack([y, p, jnp.asarray(z, jnp.float32)]).astype(jnp.float32)


def follow_peripheral(behaviour: Behaviour, env) -> Behaviour:
    """`behaviour` for an ObjectSearch env with a foveal camera: its (4,) actions get the foveal
    command of the peripheral camera's direction (yaw = pan, pitch = camera_pitch) at the widest zoom.
    An env without a foveal camera gets the behaviour unchanged."""
    c = env.config
    if not c.fovea:
        return behaviour
    z = list(c.fovea_hfovs)
    widest = z.index(max(z))

    def policy(state, memory, key):
        action, memory = behaviour.policy(state, memory, key)
        ps = getattr(state, "pipeline_state", state)
        cmd = fovea_command(ps.pan, c.camera_pitch, widest, len(z), c.fovea_max_yaw, c.fovea_max_tilt)
        return jnp.concatenate([action[:4], cmd]), memory

    return behaviour._replace(policy=policy)

"""Differential-drive robot: kinematics, collision against a world's boxes and objects, odometry."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any
import jax
import jax.numpy as jnp
from flax import struct

from ._geometry import box_t, circle_t, safe_inv, wrap_angle
from .worlds.clearance import clearance, clearance_xy
from .worlds.types import World

__all__ = ["RobotParams", "RobotState", "wrap_angle", "init_robot", "clearance", "cast_disc", "sanitize_action",
           "step_robot", "moved_to"]


@struct.dataclass
class RobotParams:
    """Robot parameters (a pytree: every float field can be vmapped for sweeps)."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> RobotParams: ...

    radius: float = 0.15  # body radius, metres
    max_speed: float = 0.5  # linear speed at action 1, m/s
    max_turn: float = 1.5  # angular speed at action 1, rad/s
    dt: float = 0.1  # control period, seconds
    odom_noise_v: float = 0.0  # relative std of the odometry's linear increment
    odom_noise_w: float = 0.0  # relative std of the odometry's angular increment
    odom_noise_drift: float = 0.0  # std of an additive heading drift, rad per metre travelled
    substeps: int = struct.field(pytree_node=False, default=2)  # collision sub-steps per control period


@struct.dataclass
class RobotState:
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> RobotState: ...
    pose: jax.Array  # (3,) float32 (x, y, theta) metres, radians; true pose
    velocity: jax.Array  # (2,) float32 (linear m/s, angular rad/s) actually achieved last step
    odom_pose: jax.Array  # (3,) float32 pose integrated from noisy odometry
    collided: jax.Array  # () bool, the last step was blocked by a solid cell or an object


def init_robot(pose) -> RobotState:
    """Robot at rest at `pose` (3,) metres/radians."""
    pose = jnp.asarray(pose, jnp.float32)
    return RobotState(pose=pose, velocity=jnp.zeros((2,), jnp.float32), odom_pose=pose,
                      collided=jnp.zeros((), bool))


def cast_disc(world: World, xy, direction, radius, max_dist) -> jax.Array:
    """Exact distance (metres) a disc of `radius` at xy (2,) can travel along the unit `direction` (2,)
    before touching a solid cell, the grid's edge or an object, capped at `max_dist` (metres).

    Sweeping a disc is a ray cast of its centre against the primitives grown by the radius: each box
    becomes two slabs and four corner circles, each object a circle of radius R + radius, and the grid
    shrinks by the radius. A disc already touching a surface may slide along it or move away.
    """
    return _cast_disc(world, xy[0], xy[1], direction[0], direction[1], radius, max_dist)


def _cast_disc(world: World, ox, oy, dx, dy, r, max_dist):
    # vectorised over primitives with a min-reduce (see clearance_xy); ox ... dy are scalars
    ix, iy = safe_inv(dx), safe_inv(dy)
    wx, wy = world.extent
    t = jnp.minimum(jnp.maximum((r - ox) * ix, (wx - r - ox) * ix), jnp.maximum((r - oy) * iy, (wy - r - oy) * iy))
    inside = (ox >= r) & (ox <= wx - r) & (oy >= r) & (oy <= wy - r)
    t = jnp.minimum(jnp.where(inside, jnp.maximum(t, 0.0), 0.0), max_dist)
    b = jnp.where(world.box_valid[:, None], world.boxes, 1e6)
    x0, y0, x1, y1 = b[:, 0], b[:, 1], b[:, 2], b[:, 3]
    tb = jnp.minimum(box_t(x0 - r, y0, x1 + r, y1, ox, oy, ix, iy, strict=True),
                     box_t(x0, y0 - r, x1, y1 + r, ox, oy, ix, iy, strict=True))
    cx = jnp.concatenate([x0, x1, x0, x1, world.obj_xy[:, 0]])
    cy = jnp.concatenate([y0, y1, y1, y0, world.obj_xy[:, 1]])
    cr = jnp.concatenate([jnp.full((4 * b.shape[0],), r, jnp.float32),
                          jnp.where(world.obj_valid, world.obj_radius + r, 0.0)])
    tc = circle_t(cx, cy, cr, ox, oy, dx, dy)
    return jnp.minimum(t, jnp.minimum(jnp.min(tb, initial=jnp.inf), jnp.min(tc, initial=jnp.inf)))


_BACKOFF = 1e-4  # metres kept between a blocked body and the surface it stopped at


def _move(world: World, x, y, mx, my, r):
    """The body's move from (x, y) by (mx, my) metres: straight to contact (exact swept-disc cast),
    then the rest of the motion slides along x, then y, where the disc stays free.
    Returns (new x, new y, blocked)."""
    dist = jnp.sqrt(mx * mx + my * my)
    moving = dist > 0
    safe = jnp.where(moving, dist, 1.0)
    ux, uy = jnp.where(moving, mx / safe, 1.0), jnp.where(moving, my / safe, 0.0)
    toi = _cast_disc(world, x, y, ux, uy, r, dist)
    blocked = moving & (toi < dist)
    s = jnp.where(blocked, jnp.maximum(toi - _BACKOFF, 0.0), dist)
    px, py = x + s * ux, y + s * uy
    rx = jnp.where(blocked, x + mx - px, 0.0)
    ry = jnp.where(blocked, y + my - py, 0.0)
    px = jnp.where(clearance_xy(world, px + rx, py) >= r, px + rx, px)
    py = jnp.where(clearance_xy(world, px, py + ry) >= r, py + ry, py)
    # never end a step overlapping (guards rounding): stay put unless the new place is free
    ok = (clearance_xy(world, px, py) >= r) | (clearance_xy(world, x, y) < r)
    return jnp.where(ok, px, x), jnp.where(ok, py, y), blocked


def sanitize_action(action) -> jax.Array:
    """(2,) action with non-finite components set to 0 and clipped to [-1, 1]."""
    a = jnp.asarray(action, jnp.float32)
    return jnp.clip(jnp.where(jnp.isfinite(a), a, 0.0), -1.0, 1.0)


def step_robot(world: World, state: RobotState, action, params: RobotParams, key=None) -> RobotState:
    """Advance the robot by one control period `params.dt` seconds.

    action: (2,) (linear, angular) command in [-1, 1] (clipped; non-finite components count as 0),
    scaled by max_speed (m/s) and max_turn (rad/s). The body (radius metres) never overlaps a solid
    cell, the grid's edge or an object: a blocked move stops at contact (exact swept-disc cast) and
    the rest of the motion slides along x and y. `key` drives the odometry noise (needed only when a noise level is non-zero).
    """
    a = sanitize_action(action)
    v = a[0] * params.max_speed
    w = a[1] * params.max_turn
    n = params.substeps
    h = params.dt / n
    x, y, th = state.pose[0], state.pose[1], state.pose[2]
    collided = jnp.zeros((), bool)
    for _ in range(n):
        th_mid = th + 0.5 * w * h
        x, y, hit = _move(world, x, y, v * h * jnp.cos(th_mid), v * h * jnp.sin(th_mid), params.radius)
        th = wrap_angle(th + w * h)
        collided = collided | hit
    return moved_to(state, jnp.stack([x, y, th]), collided, params, key)


def moved_to(state: RobotState, pose, collided, params: RobotParams, key=None) -> RobotState:
    """The robot after one control period `params.dt` seconds that took it from `state.pose` to
    `pose` (3,) (x, y metres, theta radians), whatever moved it (kinematics or physics): the
    achieved velocity (forward m/s, turn rad/s) and the odometry, which integrates the achieved
    increment corrupted by the odometry noise (`key` needed when a noise level is non-zero).
    collided: () bool, the move was blocked."""
    pose = jnp.asarray(pose, jnp.float32)
    # achieved increment in the robot frame at the mid heading: forward, lateral (slides), turn
    disp = pose[:2] - state.pose[:2]
    dist = jnp.sqrt(jnp.sum(disp * disp) + 1e-20)
    dth = wrap_angle(pose[2] - state.pose[2])
    c, sn = jnp.cos(state.pose[2] + 0.5 * dth), jnp.sin(state.pose[2] + 0.5 * dth)
    fwd = disp[0] * c + disp[1] * sn
    lat = -disp[0] * sn + disp[1] * c
    velocity = jnp.stack([fwd / params.dt, dth / params.dt])

    # odometry integrates that increment, corrupted multiplicatively (exact when the noise is 0)
    noisy = [params.odom_noise_v, params.odom_noise_w, params.odom_noise_drift]
    if key is None and all(isinstance(v, (int, float)) for v in noisy) and any(v > 0 for v in noisy):
        raise ValueError("step_robot / moved_to: odometry noise is set but no `key` was given")
    ds, dl, dphi = fwd, lat, dth
    if key is not None:
        e = jax.random.normal(key, (3,))
        ds = ds * (1.0 + params.odom_noise_v * e[0])
        dl = dl * (1.0 + params.odom_noise_v * e[0])
        dphi = dphi * (1.0 + params.odom_noise_w * e[1]) + params.odom_noise_drift * dist * e[2]
    o = state.odom_pose
    th_m = o[2] + 0.5 * dphi
    cm, sm = jnp.cos(th_m), jnp.sin(th_m)
    odom = jnp.stack([o[0] + ds * cm - dl * sm, o[1] + ds * sm + dl * cm, wrap_angle(o[2] + dphi)])
    return RobotState(pose=pose, velocity=velocity, odom_pose=odom, collided=jnp.asarray(collided, bool))

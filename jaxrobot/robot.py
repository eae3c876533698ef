"""Differential-drive robot: kinematics, collision against a world's boxes and objects, odometry."""
from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from .worlds.types import World


@struct.dataclass
class RobotParams:
    """Robot parameters (a pytree: every float field can be vmapped for sweeps)."""

    radius: float = 0.15  # body radius, metres
    max_speed: float = 0.5  # linear speed at action 1, m/s
    max_turn: float = 1.5  # angular speed at action 1, rad/s
    dt: float = 0.1  # control period, seconds
    odom_noise_v: float = 0.0  # relative std of the odometry's linear increment
    odom_noise_w: float = 0.0  # relative std of the odometry's angular increment
    odom_noise_drift: float = 0.0  # std of an additive heading drift, rad per metre travelled
    substeps: int = struct.field(pytree_node=False, default=2)  # collision sub-steps per control period
    bisection: int = struct.field(pytree_node=False, default=6)  # halvings to find the contact point


@struct.dataclass
class RobotState:
    pose: jax.Array  # (3,) float32 (x, y, theta) metres, radians; true pose
    velocity: jax.Array  # (2,) float32 (linear m/s, angular rad/s) actually achieved last step
    odom_pose: jax.Array  # (3,) float32 pose integrated from noisy odometry
    collided: jax.Array  # () bool, the last step was blocked by a solid cell or an object


def wrap_angle(a):
    """Angle(s) wrapped to [-pi, pi)."""
    return (a + jnp.pi) % (2 * jnp.pi) - jnp.pi


def init_robot(pose) -> RobotState:
    """Robot at rest at `pose` (3,) metres/radians."""
    pose = jnp.asarray(pose, jnp.float32)
    return RobotState(pose=pose, velocity=jnp.zeros((2,), jnp.float32), odom_pose=pose,
                      collided=jnp.zeros((), bool))


def clearance(world: World, xy, ignore_targets: bool = False) -> jax.Array:
    """Distance in metres from point(s) xy (..., 2) to the nearest solid cell, grid edge or object surface.

    Negative inside an object (its depth), 0 inside a solid cell or outside the grid. A body of radius r
    at xy overlaps nothing exactly when clearance >= r.
    """
    xy = jnp.asarray(xy, jnp.float32)
    x, y = xy[..., 0], xy[..., 1]
    wx, wy = world.extent
    d = jnp.maximum(jnp.minimum(jnp.minimum(x, wx - x), jnp.minimum(y, wy - y)), 0.0)
    b = world.boxes
    for k in range(b.shape[0]):
        ex = jnp.maximum(jnp.maximum(b[k, 0] - x, x - b[k, 2]), 0.0)
        ey = jnp.maximum(jnp.maximum(b[k, 1] - y, y - b[k, 3]), 0.0)
        dk = jnp.sqrt(ex * ex + ey * ey + 1e-20)
        d = jnp.minimum(d, jnp.where(world.box_valid[k], dk, jnp.inf))
    o = world.obj_xy
    valid = world.obj_valid & ~world.obj_target if ignore_targets else world.obj_valid
    for k in range(o.shape[0]):
        ddx, ddy = x - o[k, 0], y - o[k, 1]
        dk = jnp.sqrt(ddx * ddx + ddy * ddy + 1e-20) - world.obj_radius[k]
        d = jnp.minimum(d, jnp.where(valid[k], dk, jnp.inf))
    return d


def _free(world, xy, r):
    return clearance(world, xy) >= r


def _move(world: World, xy, delta, r, bisection: int):
    """Largest collision-free part of the straight move xy -> xy + delta, then axis slides."""
    ok_full = _free(world, xy + delta, r)

    def search(_):
        lo, hi = jnp.float32(0.0), jnp.float32(1.0)

        def body(_, lh):
            lo, hi = lh
            mid = 0.5 * (lo + hi)
            ok = _free(world, xy + mid * delta, r)
            return jnp.where(ok, mid, lo), jnp.where(ok, hi, mid)

        lo, _ = jax.lax.fori_loop(0, bisection, body, (lo, hi))
        p = xy + lo * delta
        rest = (1.0 - lo) * delta
        px = p + jnp.stack([rest[0], 0.0])
        p = jnp.where(_free(world, px, r), px, p)
        py = p + jnp.stack([0.0, rest[1]])
        p = jnp.where(_free(world, py, r), py, p)
        return p

    new = jnp.where(ok_full, xy + delta, search(None))
    # never end a step overlapping: stay put if even the start was not free (e.g. a bad start pose)
    new = jnp.where(_free(world, new, r) | ~_free(world, xy, r), new, xy)
    return new, ~ok_full


def sanitize_action(action) -> jax.Array:
    """(2,) action with non-finite components set to 0 and clipped to [-1, 1]."""
    a = jnp.asarray(action, jnp.float32)
    return jnp.clip(jnp.where(jnp.isfinite(a), a, 0.0), -1.0, 1.0)


def step_robot(world: World, state: RobotState, action, params: RobotParams, key=None) -> RobotState:
    """Advance the robot by one control period `params.dt` seconds.

    action: (2,) (linear, angular) command in [-1, 1] (clipped; non-finite components count as 0),
    scaled by max_speed (m/s) and max_turn (rad/s). The body (radius metres) never overlaps a solid
    cell, the grid's edge or an object: a blocked move stops at contact and slides along the blocking
    axis. `key` drives the odometry noise (needed only when a noise level is non-zero).
    """
    a = sanitize_action(action)
    v = a[0] * params.max_speed
    w = a[1] * params.max_turn
    n = params.substeps
    h = params.dt / n
    pose = state.pose
    collided = jnp.zeros((), bool)
    for _ in range(n):
        th_mid = pose[2] + 0.5 * w * h
        delta = v * h * jnp.stack([jnp.cos(th_mid), jnp.sin(th_mid)])
        xy, hit = _move(world, pose[:2], delta, params.radius, params.bisection)
        pose = jnp.concatenate([xy, wrap_angle(pose[2:3] + w * h)])
        collided = collided | hit
    disp = pose[:2] - state.pose[:2]
    dist = jnp.sqrt(jnp.sum(disp * disp) + 1e-20)
    dth = wrap_angle(pose[2] - state.pose[2])
    fwd = disp[0] * jnp.cos(state.pose[2] + 0.5 * dth) + disp[1] * jnp.sin(state.pose[2] + 0.5 * dth)
    velocity = jnp.stack([fwd / params.dt, dth / params.dt])

    # odometry: the achieved increment in the robot frame, corrupted multiplicatively
    ds, dphi = fwd, dth
    if key is not None:
        e = jax.random.normal(key, (3,))
        ds = ds * (1.0 + params.odom_noise_v * e[0])
        dphi = dphi * (1.0 + params.odom_noise_w * e[1]) + params.odom_noise_drift * dist * e[2]
    o = state.odom_pose
    th_m = o[2] + 0.5 * dphi
    odom = jnp.stack([o[0] + ds * jnp.cos(th_m), o[1] + ds * jnp.sin(th_m), wrap_angle(o[2] + dphi)])
    return RobotState(pose=pose, velocity=velocity, odom_pose=odom, collided=collided)

"""Rigid-body backend on MuJoCo MJX: the robot as a planar body with mass and friction, driven by
velocity actuators, and the world's objects as fixed or movable (pushable) bodies.

The physics lives in one horizontal plane (z = `PLANE_Z`): the robot is a sphere of the robot's
radius, every object a sphere of the object's radius, every merged box of the world (and four
boundary walls just outside the grid) a tall static box. A sphere cut by that plane is the disc of
the kinematic backend, so contact geometry is exactly the kinematic one; MJX adds mass, inertia,
friction and momentum. (MJX has no box-cylinder collision pair, so the world's cylinders cannot be
used as they are; sphere-box and sphere-sphere are exact.) The sensors still see the World's
primitives (cylinders), at the positions MJX gives the objects.

Robot drive (a planar base): slide joints along world x and y and a hinge about z, each with a
velocity actuator (force = kv (ctrl - qvel), kv = mass / `drive_tau`, limited to mass * max_accel).
Every MJX step sets the x / y targets to (v cos theta, v sin theta) at the heading mid-step, and the
hinge target to w, for the (linear m/s, angular rad/s) command: a differential drive whose wheels do
not slip sideways until a contact force exceeds the actuator limit.

Objects: a movable object has two slide joints (x, y) and mass `object_mass`, with Coulomb friction
against the floor (`floor_friction` * mass * g as the joints' friction loss); a fixed object is a
static sphere. Which objects move is set per object by `PhysicsConfig.movable`; only objects on the
floor and clear of every box can move (`movable_mask`): one on furniture stays where it is.

Everything here that touches MuJoCo imports it lazily, so `import jaxrobot` never imports mujoco.
"""
from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from . import robot as rb
from ._geometry import wrap_angle
from .worlds.clearance import clearance
from .worlds.mjcf import boundary_walls
from .worlds.types import World

__all__ = ["PhysicsConfig", "MjxScene", "MOVABLE", "movable_mask", "BACKENDS", "PLANE_Z", "CONTACT_GAP", "mjcf_scene",
           "check_backend"]

MOVABLE = ("none", "targets", "others", "all")
PLANE_Z = 0.2  # metres: height of the contact plane (sphere centres)
_FAR = 1.0e4  # metres: where unused geoms and bodies are parked (each at its own spot)
_WALL_HALF_Z = 0.5  # metres: half-height of the static boxes, centred on the contact plane
_G = 9.81  # m/s^2
BACKENDS = ("kinematic", "mjx")
CONTACT_GAP = 2e-3  # metres: a robot closer than this to a surface (or into it) counts as in contact


def check_backend(where: str, backend: str, dt: float, physics: PhysicsConfig) -> None:
    """Raise ValueError naming `where` unless `backend` is known and, for "mjx", the control period
    `dt` seconds is a whole number of `physics.timestep`."""
    if backend not in BACKENDS:
        raise ValueError(f"{where}: backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "mjx":
        n = dt / physics.timestep
        if abs(n - round(n)) > 1e-6 or round(n) < 1:
            raise ValueError(f"{where}: dt ({dt} s) must be a whole number of physics.timestep "
                             f"({physics.timestep} s) for the mjx backend")


@dataclasses.dataclass(frozen=True)
class PhysicsConfig:
    """Physical parameters of the MJX backend (static; SI units)."""

    timestep: float = 0.01  # seconds per MJX step (the env's dt must be a whole number of them)
    robot_mass: float = 10.0  # kg
    drive_tau: float = 0.005  # seconds: time constant of the velocity servos (kv = mass / tau)
    max_accel: float = 40.0  # m/s^2: actuator force limit = robot_mass * max_accel
    max_ang_accel: float = 400.0  # rad/s^2: yaw torque limit = robot inertia * max_ang_accel
    friction: float = 0.5  # sliding friction coefficient of every contact
    contact_timeconst: float = 0.02  # seconds: MuJoCo solref time constant of the contacts
    contact_margin: float = 0.004  # metres: contacts act from this gap on (a skin that absorbs one step's approach)
    contact_dmin: float = 0.95  # MuJoCo solimp impedance at zero / full penetration (closer to 1: harder
    contact_dmax: float = 0.99  # contacts, shallower penetration under a steady push)
    movable: str = "none"  # objects that are free bodies: "none" | "targets" | "others" | "all"
    object_mass: float = 2.0  # kg, each movable object
    floor_friction: float = 0.3  # Coulomb friction coefficient of a movable object on the floor
    solver_iterations: int = 4  # MJX Newton iterations per step
    ls_iterations: int = 8  # line-search iterations

    def __post_init__(self):
        for name in ("timestep", "robot_mass", "drive_tau", "max_accel", "max_ang_accel", "contact_timeconst",
                     "object_mass"):
            if not getattr(self, name) > 0:
                raise ValueError(f"PhysicsConfig: {name} must be > 0, got {getattr(self, name)}")
        for name in ("friction", "floor_friction", "contact_margin"):
            if getattr(self, name) < 0:
                raise ValueError(f"PhysicsConfig: {name} must be >= 0, got {getattr(self, name)}")
        if self.movable not in MOVABLE:
            raise ValueError(f"PhysicsConfig: movable must be one of {MOVABLE}, got {self.movable!r}")
        if not 0 < self.contact_dmin <= self.contact_dmax < 1:
            raise ValueError(f"PhysicsConfig: need 0 < contact_dmin <= contact_dmax < 1, got "
                             f"{self.contact_dmin}, {self.contact_dmax}")
        if self.solver_iterations < 1 or self.ls_iterations < 1:
            raise ValueError("PhysicsConfig: solver_iterations and ls_iterations must be >= 1")
        if self.contact_timeconst < 2 * self.timestep:
            raise ValueError(f"PhysicsConfig: contact_timeconst ({self.contact_timeconst} s) must be at least "
                             f"twice the timestep ({self.timestep} s), or contacts become unstable")


def _f(v) -> str:
    return f"{float(v):.9g}"


def mjcf_scene(num_boxes: int, num_objects: int, robot_radius: float, config: PhysicsConfig) -> str:
    """MJCF XML of the physics model: `num_boxes` static boxes ("wall<k>"), `num_objects` static
    spheres ("fixed<k>"), the robot body ("robot": joints "robot_x", "robot_y", "robot_yaw" and
    their velocity actuators) and, unless `config.movable` is "none", `num_objects` movable bodies
    ("object<k>": joints "object<k>_x", "object<k>_y"). Geom sizes and positions are placeholders:
    `MjxScene` sets them per world."""
    c = config
    r = float(robot_radius)
    inertia = 0.4 * c.robot_mass * r * r  # solid sphere about z, kg m^2
    kv_lin = c.robot_mass / c.drive_tau
    kv_yaw = inertia / c.drive_tau
    f_max = c.robot_mass * c.max_accel
    t_max = inertia * c.max_ang_accel
    lines = ['<mujoco model="jaxrobot_physics">',
             '  <compiler angle="radian" autolimits="true"/>',
             f'  <option timestep="{_f(c.timestep)}" gravity="0 0 0" integrator="implicitfast" '
             f'iterations="{c.solver_iterations}" ls_iterations="{c.ls_iterations}"/>',
             '  <default>',
             # condim 1 (frictionless) when friction is 0: MJX drops pyramidal contacts of zero friction
             f'    <geom condim="{1 if c.friction == 0 else 3}" friction="{_f(c.friction)} 0.005 0.0001" '
             f'solref="{_f(c.contact_timeconst)} 1" solimp="{_f(c.contact_dmin)} {_f(c.contact_dmax)} 0.001" '
             f'margin="{_f(c.contact_margin)}"/>',
             '  </default>',
             '  <worldbody>']
    for k in range(num_boxes):
        lines.append(f'    <geom name="wall{k}" type="box" pos="{_f(_FAR + k)} {_f(_FAR)} {_f(PLANE_Z)}" '
                     f'size="0.1 0.1 {_f(_WALL_HALF_Z)}"/>')
    for k in range(num_objects):
        lines.append(f'    <geom name="fixed{k}" type="sphere" pos="{_f(_FAR + k)} {_f(-_FAR)} {_f(PLANE_Z)}" size="0.05"/>')
    lines += [f'    <body name="robot" pos="0 0 {_f(PLANE_Z)}">',
              '      <joint name="robot_x" type="slide" axis="1 0 0"/>',
              '      <joint name="robot_y" type="slide" axis="0 1 0"/>',
              '      <joint name="robot_yaw" type="hinge" axis="0 0 1"/>',
              f'      <geom name="robot" type="sphere" size="{_f(r)}" mass="{_f(c.robot_mass)}"/>',
              '    </body>']
    if c.movable != "none":
        loss = c.floor_friction * c.object_mass * _G
        fl = f' frictionloss="{_f(loss)}"' if loss > 0 else ""
        for k in range(num_objects):
            lines += [f'    <body name="object{k}" pos="0 0 {_f(PLANE_Z)}">',
                      f'      <joint name="object{k}_x" type="slide" axis="1 0 0"{fl}/>',
                      f'      <joint name="object{k}_y" type="slide" axis="0 1 0"{fl}/>',
                      f'      <geom name="object{k}" type="sphere" size="0.05" mass="{_f(c.object_mass)}"/>',
                      '    </body>']
    lines += ['  </worldbody>',
              '  <actuator>',
              f'    <velocity name="drive_x" joint="robot_x" kv="{_f(kv_lin)}" forcerange="{_f(-f_max)} {_f(f_max)}"/>',
              f'    <velocity name="drive_y" joint="robot_y" kv="{_f(kv_lin)}" forcerange="{_f(-f_max)} {_f(f_max)}"/>',
              f'    <velocity name="drive_yaw" joint="robot_yaw" kv="{_f(kv_yaw)}" forcerange="{_f(-t_max)} {_f(t_max)}"/>',
              '  </actuator>',
              '</mujoco>']
    return "\n".join(lines) + "\n"


def movable_mask(worlds: World, movable: str) -> np.ndarray:
    """(N, M) bool: the objects of a stacked World that are free bodies under the `movable` rule
    ("none" | "targets" | "others" | "all"), among those the planar model can move: valid objects
    standing on the floor (base below 1 cm) and clear of every box (an object on furniture, or
    touching a wall, stays fixed)."""
    if movable not in MOVABLE:
        raise ValueError(f"movable must be one of {MOVABLE}, got {movable!r}")
    valid = np.asarray(worlds.obj_valid, bool)
    target = np.asarray(worlds.obj_target, bool)
    chosen = {"none": np.zeros_like(valid), "targets": valid & target, "others": valid & ~target,
              "all": valid}[movable]
    xy = np.asarray(worlds.obj_xy, np.float64)  # (N, M, 2)
    rad = np.asarray(worlds.obj_radius, np.float64)
    b = np.asarray(worlds.boxes, np.float64)  # (N, K, 4)
    bv = np.asarray(worlds.box_valid, bool)
    dx = np.maximum(np.maximum(b[:, None, :, 0] - xy[..., 0:1], xy[..., 0:1] - b[:, None, :, 2]), 0.0)
    dy = np.maximum(np.maximum(b[:, None, :, 1] - xy[..., 1:2], xy[..., 1:2] - b[:, None, :, 3]), 0.0)
    gap = np.where(bv[:, None, :], np.hypot(dx, dy), np.inf).min(-1, initial=np.inf)  # (N, M) metres
    wx, wy = worlds.extent
    edge = np.minimum(np.minimum(xy[..., 0], wx - xy[..., 0]), np.minimum(xy[..., 1], wy - xy[..., 1]))
    free = (np.asarray(worlds.obj_base, np.float64) < 0.01) & (gap > rad + 1e-3) & (edge > rad + 1e-3)
    return chosen & free


class MjxScene:
    """The MJX model of a bank of worlds (stacked `World`, leading axis N) with one robot.

    Built once on the host. Per world it holds the static geoms' positions and sizes (the model's
    `geom_pos` / `geom_size` are swapped in per episode, so one compiled model serves every world)
    and which objects move. Methods are pure and work under `jit` / `vmap`.
    """

    def __init__(self, worlds: World, robot_radius: float, config: PhysicsConfig = PhysicsConfig()):
        import mujoco
        from mujoco import mjx

        occ = np.asarray(worlds.occupancy)
        if occ.ndim != 3:
            raise ValueError(f"MjxScene needs a stacked World (occupancy (N, H, W)), got shape {occ.shape}")
        self.config = config
        n, k_max, m_max = occ.shape[0], worlds.num_boxes, worlds.num_objects
        self.num_walls = k_max + 4
        self.num_objects = m_max
        self.has_bodies = config.movable != "none"
        xml = mjcf_scene(self.num_walls, m_max, robot_radius, config)
        self.mj_model = mujoco.MjModel.from_xml_string(xml)
        self.model = mjx.put_model(self.mj_model)

        def gid(name):
            return mujoco.mj_name2id(self.mj_model, mujoco.mjtObj.mjOBJ_GEOM, name)

        wall_ids = np.array([gid(f"wall{k}") for k in range(self.num_walls)])
        fixed_ids = np.array([gid(f"fixed{k}") for k in range(m_max)], np.int64)
        obj_ids = np.array([gid(f"object{k}") for k in range(m_max)] if self.has_bodies else [], np.int64)
        pos = np.repeat(np.asarray(self.mj_model.geom_pos, np.float64)[None], n, 0)
        size = np.repeat(np.asarray(self.mj_model.geom_size, np.float64)[None], n, 0)
        boxes = np.asarray(worlds.boxes, np.float64)
        bvalid = np.asarray(worlds.box_valid, bool) & (boxes[..., 2] > boxes[..., 0]) & (boxes[..., 3] > boxes[..., 1])
        walls = boundary_walls(worlds.extent)
        for i in range(n):
            rects = np.concatenate([walls, boxes[i]])
            ok = np.concatenate([np.ones(4, bool), bvalid[i]])
            for j, (g, (x0, y0, x1, y1), v) in enumerate(zip(wall_ids, rects, ok)):
                if v:
                    pos[i, g] = [(x0 + x1) / 2, (y0 + y1) / 2, PLANE_Z]
                    size[i, g] = [(x1 - x0) / 2, (y1 - y0) / 2, _WALL_HALF_Z]
                else:
                    pos[i, g] = [_FAR + 10.0 * j, _FAR, PLANE_Z]
        move = movable_mask(worlds, config.movable)
        ovalid = np.asarray(worlds.obj_valid, bool)
        oxy = np.asarray(worlds.obj_xy, np.float64)
        orad = np.asarray(worlds.obj_radius, np.float64)
        for i in range(n):
            for k in range(m_max):
                fixed = ovalid[i, k] and not move[i, k]
                pos[i, fixed_ids[k]] = [oxy[i, k, 0], oxy[i, k, 1], PLANE_Z] if fixed else \
                    [_FAR + 10.0 * k, -_FAR, PLANE_Z]
                size[i, fixed_ids[k], 0] = max(orad[i, k], 1e-3)
                if self.has_bodies:
                    size[i, obj_ids[k], 0] = max(orad[i, k], 1e-3)
        self.geom_pos = jnp.asarray(pos, jnp.float32)  # (N, ngeom, 3) metres
        self.geom_size = jnp.asarray(size, jnp.float32)  # (N, ngeom, 3) metres
        self.geom_rbound = jnp.asarray(np.linalg.norm(size, axis=-1), jnp.float32)
        self.movable = jnp.asarray(move)  # (N, M) bool
        # parking spots of unused object bodies (qpos), metres
        self.park = jnp.asarray(np.stack([_FAR + 10.0 * np.arange(m_max), np.full(m_max, _FAR + 100.0)], -1),
                                jnp.float32)

    # ------------------------------------------------------------------ model and state
    def world_model(self, world_id) -> Any:
        """The `mjx.Model` of world `world_id` () int (traced allowed)."""
        return self.model.replace(geom_pos=self.geom_pos[world_id], geom_size=self.geom_size[world_id],
                                  geom_rbound=self.geom_rbound[world_id])

    def init(self, world_id, pose, obj_xy) -> Any:
        """`mjx.Data` at rest: robot at `pose` (3,) (x, y metres, theta radians), movable objects at
        `obj_xy` (M, 2) metres (the world's), time 0."""
        from mujoco import mjx

        data = mjx.make_data(self.model)
        pose = jnp.asarray(pose, jnp.float32)
        qpos = [pose]
        if self.has_bodies:
            xy = jnp.where(self.movable[world_id][:, None], jnp.asarray(obj_xy, jnp.float32), self.park)
            qpos.append(xy.reshape(-1))
        qpos_a = jnp.concatenate(qpos).astype(data.qpos.dtype)
        return data.replace(qpos=qpos_a, qvel=jnp.zeros_like(data.qvel), ctrl=jnp.zeros_like(data.ctrl))

    def step(self, data, world_id, command, duration: float) -> Any:
        """`data` advanced by `duration` seconds (a whole number of timesteps) under `command` (2,)
        (linear m/s, angular rad/s), held constant; returns the new `mjx.Data`."""
        from mujoco import mjx

        c = self.config
        n = int(round(duration / c.timestep))
        if n < 1 or abs(n * c.timestep - duration) > 1e-6 * max(duration, 1.0):
            raise ValueError(f"MjxScene.step: duration {duration} s is not a whole number of "
                             f"timesteps ({c.timestep} s)")
        m = self.world_model(world_id)
        v, w = command[0], command[1]
        h = c.timestep

        def one(d, _):
            th = d.qpos[2] + 0.5 * w * h
            ctrl = jnp.stack([v * jnp.cos(th), v * jnp.sin(th), w]).astype(d.ctrl.dtype)
            return mjx.step(m, d.replace(ctrl=ctrl)), None

        data, _ = jax.lax.scan(one, data, None, length=n)
        return data

    # ------------------------------------------------------------------ readouts
    @staticmethod
    def pose(data) -> jax.Array:
        """(3,) float32 robot pose (x, y metres, theta radians in [-pi, pi))."""
        q = data.qpos
        return jnp.stack([q[0], q[1], wrap_angle(q[2])]).astype(jnp.float32)

    def object_xy(self, data, world_id, obj_xy) -> jax.Array:
        """(M, 2) float32 object centres (metres): movable ones from `data`, the others `obj_xy`."""
        if not self.has_bodies:
            return jnp.asarray(obj_xy, jnp.float32)
        q = data.qpos[3:3 + 2 * self.num_objects].reshape(self.num_objects, 2).astype(jnp.float32)
        return jnp.where(self.movable[world_id][:, None], q, jnp.asarray(obj_xy, jnp.float32))

    def drive(self, data, world_id, world: World, robot: rb.RobotState, action, params: rb.RobotParams,
              key=None) -> tuple[rb.RobotState, Any, World]:
        """One control period `params.dt` seconds of the robot under `action` (2,) (linear, angular)
        in [-1, 1] (non-finite components count as 0; scaled by params.max_speed m/s and
        params.max_turn rad/s). world: the episode's World from the bank (objects where the world
        put them). Returns (robot state with the MJX pose, achieved velocity and odometry as
        `jaxrobot.robot.moved_to` gives them; collided = the body ends within `CONTACT_GAP` of a
        surface or object), the new `mjx.Data`, the World with the objects where MJX has them)."""
        a = rb.sanitize_action(action)
        cmd = jnp.stack([a[0] * params.max_speed, a[1] * params.max_turn])
        data = self.step(data, world_id, cmd, float(params.dt))
        pose = self.pose(data)
        moved = self.world(world, data, world_id)
        collided = clearance(moved, pose[:2]) < params.radius + CONTACT_GAP
        return rb.moved_to(robot, pose, collided, params, key), data, moved

    def world(self, world: World, data, world_id) -> World:
        """`world` (one world of the bank) with its objects where `data` has them."""
        if not self.has_bodies:
            return world
        return world.replace(obj_xy=self.object_xy(data, world_id, world.obj_xy))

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

The wheeled robot (`PhysicsConfig.robot = "wheeled"`): a free body under gravity on a floor plane
(z = 0): a chassis of `robot_mass` (wheels included) with its centre of mass `com_height` above
the axle's midpoint, two spherical tyres of `wheel_radius` on hinges `axle_width` apart, each
driven by a velocity servo that tracks `wheel_speeds(v, w)` (rolling without slip), and two
frictionless ball casters front and back. Its bumper, the sphere that meets walls and objects,
is the robot's disc in the contact plane z = `bumper_height` (low, so that a push cannot tip the
robot over), where the objects and walls meet it; only the tyres and casters touch the floor. The
tyres' grip (`wheel_friction`) limits what the drive can do: accelerating, turning, pushing.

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
from ._geometry import device_array, wrap_angle
from .worlds.clearance import clearance
from .worlds.mjcf import boundary_walls
from .worlds.types import World

__all__ = ["PhysicsConfig", "MjxScene", "MOVABLE", "ROBOTS", "movable_mask", "BACKENDS", "PLANE_Z", "CONTACT_GAP",
           "mjcf_scene", "wheel_speeds", "check_backend"]

MOVABLE = ("none", "targets", "others", "all")
ROBOTS = ("planar", "wheeled")  # the robot models of the MJX backend (PhysicsConfig.robot)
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
        n = dt / physics.mjx_timestep
        if abs(n - round(n)) > 1e-6 or round(n) < 1:
            raise ValueError(f"{where}: dt ({dt} s) must be a whole number of physics.timestep "
                             f"({physics.mjx_timestep} s) for the mjx backend")


@dataclasses.dataclass(frozen=True)
class PhysicsConfig:
    """Physical parameters of the MJX backend (static; SI units)."""

    timestep: float | None = None  # seconds per MJX step (the env's dt must be a whole number of them); None: 0.01
    #                                (planar), 0.005 (wheeled); read `mjx_timestep`
    robot_mass: float = 10.0  # kg
    drive_tau: float = 0.005  # seconds: time constant of the velocity servos (kv = mass / tau)
    max_accel: float = 40.0  # m/s^2: actuator force limit = robot_mass * max_accel
    max_ang_accel: float = 400.0  # rad/s^2: yaw torque limit = robot inertia * max_ang_accel
    friction: float = 0.5  # sliding friction coefficient of every contact
    contact_timeconst: float | None = None  # seconds: MuJoCo solref time constant of the contacts; None: twice the
    #                                         timestep (0.02 planar, 0.01 wheeled); read `mjx_timeconst`
    contact_margin: float = 0.004  # metres: contacts act from this gap on (a skin that absorbs one step's approach)
    contact_dmin: float = 0.95  # MuJoCo solimp impedance at zero / full penetration (closer to 1: harder
    contact_dmax: float = 0.99  # contacts, shallower penetration under a steady push)
    movable: str = "none"  # objects that are free bodies: "none" | "targets" | "others" | "all"
    object_mass: float = 2.0  # kg, each movable object
    floor_friction: float = 0.3  # Coulomb friction coefficient of a movable object on the floor
    solver_iterations: int = 4  # MJX Newton iterations per step
    ls_iterations: int = 8  # line-search iterations
    robot: str = "planar"  # robot model: "planar" (servoed x / y / yaw, no gravity) | "wheeled" (differential
    #                        drive under gravity)
    # the wheeled robot (robot="wheeled"; robot_mass is its total mass, wheels included)
    wheel_radius: float = 0.05  # metres
    axle_width: float = 0.2  # metres between the wheels' contact points (axle_width / 2 + wheel_radius <= robot radius)
    wheel_mass: float = 0.5  # kg, each wheel
    wheel_friction: float = 1.0  # Coulomb friction coefficient of the tyres on the floor
    wheel_tau: float = 0.005  # seconds: wheel-speed servo time constant (kv = the load's inertia at the wheel / tau)
    wheel_accel: float = 8.0  # m/s^2: the wheel-speed targets ramp towards the command at most this fast at the tyre
    #                           (both wheels together, so the turn rate keeps its ratio to the speed); 0: a step
    wheel_max_torque: float = 100.0  # N m: torque limit of each wheel motor (above what the tyres' grip can pass on:
    #                                  friction, not the motor, limits the acceleration; a clamped servo loses its
    #                                  implicit damping and rings)
    com_height: float = 0.05  # metres: the chassis's centre of mass above the floor
    caster_radius: float = 0.02  # metres: the two frictionless ball casters, front and back
    caster_gap: float = 0.002  # metres: the casters' clearance above the floor at rest (they touch when the body
    #                            pitches)
    bumper_height: float = 0.05  # metres: the wheeled model's contact plane (bumper, objects and walls meet there);
    #                              low, so that pushing with the tyres' full grip cannot tip the body onto a caster

    def __post_init__(self):
        for name in ("timestep", "contact_timeconst"):
            if getattr(self, name) is not None and not getattr(self, name) > 0:
                raise ValueError(f"PhysicsConfig: {name} must be > 0 (or None for the robot's default), got "
                                 f"{getattr(self, name)}")
        for name in ("robot_mass", "drive_tau", "max_accel", "max_ang_accel",
                     "object_mass", "wheel_radius", "axle_width", "wheel_mass", "wheel_tau", "wheel_max_torque",
                     "com_height", "caster_radius", "bumper_height"):
            if not getattr(self, name) > 0:
                raise ValueError(f"PhysicsConfig: {name} must be > 0, got {getattr(self, name)}")
        for name in ("friction", "floor_friction", "contact_margin", "wheel_friction", "caster_gap", "wheel_accel"):
            if getattr(self, name) < 0:
                raise ValueError(f"PhysicsConfig: {name} must be >= 0, got {getattr(self, name)}")
        if self.robot not in ROBOTS:
            raise ValueError(f"PhysicsConfig: robot must be one of {ROBOTS}, got {self.robot!r}")
        if self.robot == "wheeled" and not 2 * self.wheel_mass < self.robot_mass:
            raise ValueError(f"PhysicsConfig: the wheels (2 x wheel_mass = {2 * self.wheel_mass} kg) must weigh less "
                             f"than robot_mass ({self.robot_mass} kg)")
        if self.movable not in MOVABLE:
            raise ValueError(f"PhysicsConfig: movable must be one of {MOVABLE}, got {self.movable!r}")
        if not 0 < self.contact_dmin <= self.contact_dmax < 1:
            raise ValueError(f"PhysicsConfig: need 0 < contact_dmin <= contact_dmax < 1, got "
                             f"{self.contact_dmin}, {self.contact_dmax}")
        if self.solver_iterations < 1 or self.ls_iterations < 1:
            raise ValueError("PhysicsConfig: solver_iterations and ls_iterations must be >= 1")
        if self.mjx_timeconst < 2 * self.mjx_timestep - 1e-12:
            raise ValueError(f"PhysicsConfig: contact_timeconst ({self.mjx_timeconst} s) must be at least "
                             f"twice the timestep ({self.mjx_timestep} s), or contacts become unstable")

    @property
    def plane_z(self) -> float:
        """Metres: height of the contact plane, where the robot's bumper, the objects' spheres and the
        walls' centres are: `PLANE_Z` (planar) or `bumper_height` (wheeled)."""
        return float(self.bumper_height) if self.robot == "wheeled" else PLANE_Z

    @property
    def mjx_timestep(self) -> float:
        """Seconds per MJX step: `timestep`, or the robot model's default (0.01 planar, 0.005 wheeled)."""
        if self.timestep is not None:
            return float(self.timestep)
        return 0.005 if self.robot == "wheeled" else 0.01

    @property
    def mjx_timeconst(self) -> float:
        """Seconds: the contacts' solref time constant, `contact_timeconst` or twice `mjx_timestep`."""
        return float(self.contact_timeconst) if self.contact_timeconst is not None else 2 * self.mjx_timestep


def _f(v) -> str:
    return f"{float(v):.9g}"


def mjcf_scene(num_boxes: int, num_objects: int, robot_radius: float, config: PhysicsConfig) -> str:
    """MJCF XML of the physics model: `num_boxes` static boxes ("wall<k>"), `num_objects` static
    spheres ("fixed<k>"), the robot body ("robot") and, unless `config.movable` is "none",
    `num_objects` movable bodies ("object<k>": joints "object<k>_x", "object<k>_y"). Geom sizes and
    positions are placeholders: `MjxScene` sets them per world.

    The robot (`config.robot`): "planar", joints "robot_x", "robot_y", "robot_yaw" with velocity
    actuators "drive_x", "drive_y", "drive_yaw", no gravity; "wheeled", a free body (joint "robot")
    under gravity on a floor plane ("floor", z = 0) with hinged wheels "wheel_left" / "wheel_right"
    (velocity actuators of the same names), ball casters "caster_front" / "caster_back" and the
    bumper sphere "robot" (radius `robot_radius`, centre at z = `bumper_height`) that meets walls
    and objects, which stand in that plane (`config.plane_z`)."""
    c = config
    r = float(robot_radius)
    wheeled = c.robot == "wheeled"
    if wheeled:
        if c.axle_width / 2 + c.wheel_radius > r + 1e-9:
            raise ValueError(f"PhysicsConfig: the wheels must fit inside the robot's radius ({r} m): need "
                             f"axle_width / 2 + wheel_radius <= {r}, got {c.axle_width} / 2 + {c.wheel_radius}")
        lever = r - c.caster_radius - 0.01  # metres from the axle to a caster
        if c.wheel_friction * c.bumper_height >= lever:
            raise ValueError(f"PhysicsConfig: bumper_height ({c.bumper_height} m) too high: pushing with the tyres' "
                             f"full grip (wheel_friction {c.wheel_friction}) would tip the robot onto a caster "
                             f"{lever:.3f} m from the axle; need wheel_friction * bumper_height < {lever:.3f}")
        if 2 * c.caster_radius + 0.01 > r:
            raise ValueError(f"PhysicsConfig: caster_radius ({c.caster_radius} m) too large for the robot's radius "
                             f"({r} m): need 2 caster_radius + 0.01 <= radius")
    gravity = f"0 0 {_f(-_G)}" if wheeled else "0 0 0"
    lines = ['<mujoco model="jaxrobot_physics">',
             '  <compiler angle="radian" autolimits="true"/>',
             f'  <option timestep="{_f(c.mjx_timestep)}" gravity="{gravity}" integrator="implicitfast" '
             f'iterations="{c.solver_iterations}" ls_iterations="{c.ls_iterations}"/>',
             '  <default>',
             # condim 1 (frictionless) when friction is 0: MJX drops pyramidal contacts of zero friction.
             # contype / conaffinity bit 1: the contact plane (walls, objects, the robot's bumper); bit 2: the
             # floor and what rolls on it (wheels, casters)
             f'    <geom condim="{1 if c.friction == 0 else 3}" friction="{_f(c.friction)} 0.005 0.0001" '
             f'solref="{_f(c.mjx_timeconst)} 1" solimp="{_f(c.contact_dmin)} {_f(c.contact_dmax)} 0.001" '
             f'margin="{_f(c.contact_margin)}" contype="1" conaffinity="1"/>',
             '  </default>',
             '  <worldbody>']
    if wheeled:
        lines.append('    <geom name="floor" type="plane" size="0 0 1" condim="1" friction="0 0 0" margin="0" '
                     'contype="2" conaffinity="2"/>')
    for k in range(num_boxes):
        lines.append(f'    <geom name="wall{k}" type="box" pos="{_f(_FAR + k)} {_f(_FAR)} {_f(c.plane_z)}" '
                     f'size="0.1 0.1 {_f(_WALL_HALF_Z)}"/>')
    for k in range(num_objects):
        lines.append(f'    <geom name="fixed{k}" type="sphere" pos="{_f(_FAR + k)} {_f(-_FAR)} {_f(c.plane_z)}" size="0.05"/>')
    if wheeled:
        body, actuators = _wheeled_robot(r, c)
    else:
        body, actuators = _planar_robot(r, c)
    lines += body
    if c.movable != "none":
        loss = c.floor_friction * c.object_mass * _G
        fl = f' frictionloss="{_f(loss)}"' if loss > 0 else ""
        for k in range(num_objects):
            lines += [f'    <body name="object{k}" pos="0 0 {_f(c.plane_z)}">',
                      f'      <joint name="object{k}_x" type="slide" axis="1 0 0"{fl}/>',
                      f'      <joint name="object{k}_y" type="slide" axis="0 1 0"{fl}/>',
                      f'      <geom name="object{k}" type="sphere" size="0.05" mass="{_f(c.object_mass)}"/>',
                      '    </body>']
    lines += ['  </worldbody>', '  <actuator>'] + actuators + ['  </actuator>', '</mujoco>']
    return "\n".join(lines) + "\n"


def _planar_robot(r: float, c: PhysicsConfig) -> tuple[list[str], list[str]]:
    """Body and actuator XML lines of the planar robot (slides x, y and a yaw hinge, servoed)."""
    inertia = 0.4 * c.robot_mass * r * r  # solid sphere about z, kg m^2
    kv_lin = c.robot_mass / c.drive_tau
    kv_yaw = inertia / c.drive_tau
    f_max = c.robot_mass * c.max_accel
    t_max = inertia * c.max_ang_accel
    body = [f'    <body name="robot" pos="0 0 {_f(c.plane_z)}">',
            '      <joint name="robot_x" type="slide" axis="1 0 0"/>',
            '      <joint name="robot_y" type="slide" axis="0 1 0"/>',
            '      <joint name="robot_yaw" type="hinge" axis="0 0 1"/>',
            f'      <geom name="robot" type="sphere" size="{_f(r)}" mass="{_f(c.robot_mass)}"/>',
            '    </body>']
    act = [f'    <velocity name="drive_x" joint="robot_x" kv="{_f(kv_lin)}" forcerange="{_f(-f_max)} {_f(f_max)}"/>',
           f'    <velocity name="drive_y" joint="robot_y" kv="{_f(kv_lin)}" forcerange="{_f(-f_max)} {_f(f_max)}"/>',
           f'    <velocity name="drive_yaw" joint="robot_yaw" kv="{_f(kv_yaw)}" forcerange="{_f(-t_max)} {_f(t_max)}"/>']
    return body, act


def _wheel_kv(c: PhysicsConfig) -> float:
    """Gain (N m s / rad) of each wheel's speed servo: the inertia one wheel drives (its half of the
    body's mass at the tyre, plus its own spin inertia) over `wheel_tau`."""
    load = 0.5 * c.robot_mass * c.wheel_radius ** 2 + 0.4 * c.wheel_mass * c.wheel_radius ** 2
    return load / c.wheel_tau


def _wheeled_robot(r: float, c: PhysicsConfig) -> tuple[list[str], list[str]]:
    """Body and actuator XML lines of the wheeled robot: a free chassis (body frame on the floor
    below the axle's midpoint, x forward, y left), two spherical tyres on hinges about y, two
    frictionless ball casters with `caster_gap` clearance, and the bumper sphere."""
    m_c = c.robot_mass - 2 * c.wheel_mass
    h = 2 * c.com_height  # the chassis as a solid cylinder of the robot's radius, standing on the floor
    ixx = m_c * (3 * r * r + h * h) / 12
    izz = 0.5 * m_c * r * r
    rw, half = c.wheel_radius, c.axle_width / 2
    cx = r - c.caster_radius - 0.01
    cz = c.caster_radius + c.caster_gap
    kv = _wheel_kv(c)
    t = c.wheel_max_torque
    roll = (f'condim="3" friction="{_f(c.wheel_friction)} 0 0" margin="0" contype="2" conaffinity="2"')
    body = ['    <body name="robot" pos="0 0 0">',
            '      <freejoint name="robot"/>',
            f'      <inertial pos="0 0 {_f(c.com_height)}" mass="{_f(m_c)}" diaginertia="{_f(ixx)} {_f(ixx)} {_f(izz)}"/>',
            f'      <geom name="robot" type="sphere" size="{_f(r)}" pos="0 0 {_f(c.plane_z)}" mass="0"/>',
            f'      <geom name="caster_front" type="sphere" size="{_f(c.caster_radius)}" pos="{_f(cx)} 0 {_f(cz)}" '
            'condim="1" friction="0 0 0" margin="0" contype="2" conaffinity="2" mass="0"/>',
            f'      <geom name="caster_back" type="sphere" size="{_f(c.caster_radius)}" pos="{_f(-cx)} 0 {_f(cz)}" '
            'condim="1" friction="0 0 0" margin="0" contype="2" conaffinity="2" mass="0"/>']
    for side, y in (("left", half), ("right", -half)):
        body += [f'      <body name="wheel_{side}" pos="0 {_f(y)} {_f(rw)}">',
                 f'        <joint name="wheel_{side}" type="hinge" axis="0 1 0"/>',
                 f'        <geom name="wheel_{side}" type="sphere" size="{_f(rw)}" mass="{_f(c.wheel_mass)}" {roll}/>',
                 '      </body>']
    body.append('    </body>')
    act = [f'    <velocity name="wheel_{side}" joint="wheel_{side}" kv="{_f(kv)}" forcerange="{_f(-t)} {_f(t)}"/>'
           for side in ("left", "right")]
    return body, act


def wheel_speeds(command, config: PhysicsConfig) -> jax.Array:
    """(2,) wheel spin rates (left, right) in rad/s of the wheeled robot for `command` (2,) (linear
    m/s, angular rad/s, counter-clockwise positive): rolling without slip, v -/+ w axle_width / 2
    over the wheel radius."""
    v, w = command[0], command[1]
    half = 0.5 * config.axle_width
    return jnp.stack([v - w * half, v + w * half]) / config.wheel_radius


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
        self.wheeled = config.robot == "wheeled"
        # where the movable objects' (x, y) pairs start in qpos / qvel (after the robot's joints)
        self.obj_qpos0, self.obj_qvel0 = (9, 8) if self.wheeled else (3, 3)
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
                    pos[i, g] = [(x0 + x1) / 2, (y0 + y1) / 2, config.plane_z]
                    size[i, g] = [(x1 - x0) / 2, (y1 - y0) / 2, _WALL_HALF_Z]
                else:
                    pos[i, g] = [_FAR + 10.0 * j, _FAR, config.plane_z]
        move = movable_mask(worlds, config.movable)
        ovalid = np.asarray(worlds.obj_valid, bool)
        oxy = np.asarray(worlds.obj_xy, np.float64)
        orad = np.asarray(worlds.obj_radius, np.float64)
        for i in range(n):
            for k in range(m_max):
                fixed = ovalid[i, k] and not move[i, k]
                pos[i, fixed_ids[k]] = [oxy[i, k, 0], oxy[i, k, 1], config.plane_z] if fixed else \
                    [_FAR + 10.0 * k, -_FAR, config.plane_z]
                size[i, fixed_ids[k], 0] = max(orad[i, k], 1e-3)
                if self.has_bodies:
                    size[i, obj_ids[k], 0] = max(orad[i, k], 1e-3)
        # host arrays to the device by one transfer each (no program compiled: `device_array`)
        self.geom_pos = device_array(pos, np.float32)  # (N, ngeom, 3) metres
        self.geom_size = device_array(size, np.float32)  # (N, ngeom, 3) metres
        self.geom_rbound = device_array(np.linalg.norm(size, axis=-1), np.float32)
        self.movable = device_array(move)  # (N, M) bool
        # parking spots of unused object bodies (qpos), metres
        self.park = device_array(np.stack([_FAR + 10.0 * np.arange(m_max), np.full(m_max, _FAR + 100.0)], -1),
                                 np.float32)

    # ------------------------------------------------------------------ model and state
    def world_model(self, world_id) -> Any:
        """The `mjx.Model` of world `world_id` () int (traced allowed)."""
        return self.model.replace(geom_pos=self.geom_pos[world_id], geom_size=self.geom_size[world_id],
                                  geom_rbound=self.geom_rbound[world_id])

    def init(self, world_id, pose, obj_xy) -> Any:
        """`mjx.Data` at rest: robot at `pose` (3,) (x, y metres, theta radians; the wheeled robot
        standing on the floor), movable objects at `obj_xy` (M, 2) metres (the world's), time 0."""
        from mujoco import mjx

        data = mjx.make_data(self.model)
        pose = jnp.asarray(pose, jnp.float32)
        if self.wheeled:  # free joint (x, y, z, quaternion w x y z), then the two wheel angles
            half = 0.5 * pose[2]
            z = jnp.zeros((), jnp.float32)
            qpos = [jnp.stack([pose[0], pose[1], z, jnp.cos(half), z, z, jnp.sin(half), z, z])]
        else:
            qpos = [pose]
        if self.has_bodies:
            xy = jnp.where(self.movable[world_id][:, None], jnp.asarray(obj_xy, jnp.float32), self.park)
            qpos.append(xy.reshape(-1))
        qpos_a = jnp.concatenate(qpos).astype(data.qpos.dtype)
        return data.replace(qpos=qpos_a, qvel=jnp.zeros_like(data.qvel), ctrl=jnp.zeros_like(data.ctrl))

    def step(self, data, world_id, command, duration: float) -> Any:
        """`data` advanced by `duration` seconds (a whole number of timesteps) under `command` (2,)
        (linear m/s, angular rad/s), held constant; returns the new `mjx.Data`. The planar robot's
        servos track (v cos theta, v sin theta, w) at the heading mid-step; the wheeled robot's
        wheels track `wheel_speeds(command)`, reached by a ramp of at most `wheel_accel` m/s^2 at
        the tyres from the last targets (`data.ctrl`)."""
        from mujoco import mjx

        c = self.config
        n = int(round(duration / c.mjx_timestep))
        if n < 1 or abs(n * c.mjx_timestep - duration) > 1e-6 * max(duration, 1.0):
            raise ValueError(f"MjxScene.step: duration {duration} s is not a whole number of "
                             f"timesteps ({c.mjx_timestep} s)")
        m = self.world_model(world_id)
        v, w = command[0], command[1]
        h = c.mjx_timestep

        if self.wheeled:
            target = wheel_speeds(command, c).astype(data.ctrl.dtype)
            dw = c.wheel_accel * h / c.wheel_radius  # rad/s per step

            def one(d, _):
                ctrl = target
                if c.wheel_accel > 0:  # d.ctrl holds the last targets: ramp both wheels along one line
                    diff = target - d.ctrl
                    big = jnp.max(jnp.abs(diff))
                    ctrl = d.ctrl + diff * jnp.minimum(1.0, dw / jnp.maximum(big, 1e-9))
                return mjx.step(m, d.replace(ctrl=ctrl)), None
        else:
            def one(d, _):
                th = d.qpos[2] + 0.5 * w * h
                ctrl = jnp.stack([v * jnp.cos(th), v * jnp.sin(th), w]).astype(d.ctrl.dtype)
                return mjx.step(m, d.replace(ctrl=ctrl)), None

        data, _ = jax.lax.scan(one, data, None, length=n)
        return data

    # ------------------------------------------------------------------ readouts
    def pose(self, data) -> jax.Array:
        """(3,) float32 robot pose (x, y metres, theta radians in [-pi, pi)); for the wheeled robot
        the heading is the yaw of the chassis's orientation."""
        q = data.qpos
        if self.wheeled:
            qw, qx, qy, qz = q[3], q[4], q[5], q[6]
            th = jnp.arctan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
            return jnp.stack([q[0], q[1], wrap_angle(th)]).astype(jnp.float32)
        return jnp.stack([q[0], q[1], wrap_angle(q[2])]).astype(jnp.float32)

    def object_xy(self, data, world_id, obj_xy) -> jax.Array:
        """(M, 2) float32 object centres (metres): movable ones from `data`, the others `obj_xy`."""
        if not self.has_bodies:
            return jnp.asarray(obj_xy, jnp.float32)
        q0 = self.obj_qpos0
        q = data.qpos[q0:q0 + 2 * self.num_objects].reshape(self.num_objects, 2).astype(jnp.float32)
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

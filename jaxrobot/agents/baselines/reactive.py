"""The uninformed reactive baseline of Ziegler et al. 2010, Sec. 4: movement led only by the obstacles
the laser currently sees; every `period` seconds the robot turns to the nearest obstacle and runs
the recognition component there.

Modes (memory.mode): WANDER (0): drive forward at `speed`; when the nearest return inside the
+-`front_half_angle` sector is closer than `avoid_dist` metres, turn in place toward the most open
direction of the scan (the beam with the largest range; it does not flip between steps). After `period` seconds of wandering:
TURN (1): the target heading is the world bearing of the lidar beam with the smallest range (the
nearest obstacle), fixed when the turn starts; turn in place (angular = clip(turn_gain * error))
until |error| < `turn_tol` radians, then trigger a classification and go to CLASSIFY (2): wait
until the env's classification is over (`busy` == 0), then WANDER again with the timer reset.
The camera pan is driven back to 0 throughout. For `ObjectSearch` (action: linear, turn, pan rate,
classify).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any
import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from ..._geometry import wrap_angle
from .runner import Behaviour

WANDER, TURN, CLASSIFY = 0, 1, 2
MODE_NAMES = ("wander", "turn", "classify")


@dataclasses.dataclass(frozen=True)
class ReactiveConfig:
    """Options of the reactive baseline (seconds, metres, radians)."""

    period: float = 4.0  # seconds of wandering between two turn-and-classify manoeuvres
    speed: float = 0.8  # linear action while wandering (x max_speed)
    avoid_dist: float = 0.5  # metres: obstacle in front closer than this -> turn away
    front_half_angle: float = 0.6  # radians: half-width of the front sector
    turn_gain: float = 2.0  # angular action per radian of heading error
    turn_tol: float = 0.12  # radians: facing the obstacle

    def __post_init__(self):
        for name in ("period", "avoid_dist", "front_half_angle", "turn_gain", "turn_tol"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ReactiveConfig: {name} must be > 0, got {getattr(self, name)}")
        if not 0 <= self.speed <= 1:
            raise ValueError(f"ReactiveConfig: speed must be in [0, 1], got {self.speed}")


@struct.dataclass
class ReactiveMemory:
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> ReactiveMemory: ...
    mode: jax.Array  # () int32 WANDER / TURN / CLASSIFY
    timer: jax.Array  # () float32 seconds spent wandering since the last classification
    target: jax.Array  # () float32 world heading (radians) of the nearest obstacle when TURN began
    turns: jax.Array  # () int32 turn-and-classify manoeuvres started



def nearest_obstacle_bearing(ranges, angles, theta):
    """World heading (radians, wrapped) of the beam with the smallest range: theta + angles[argmin]."""
    return wrap_angle(theta + angles[jnp.argmin(ranges)])


def make_reactive(env, cfg: ReactiveConfig = ReactiveConfig()) -> Behaviour:
    """The reactive baseline for an `ObjectSearch` env (uses env.lidar_angles, env.config.dt / max_pan_rate)."""
    angles = jnp.asarray(env.lidar_angles, jnp.float32)
    dt = float(env.config.dt)
    pan_step = float(env.config.max_pan_rate) * dt
    front = jnp.abs(angles) <= cfg.front_half_angle

    def init(state, key):
        z = jnp.zeros((), jnp.float32)
        return ReactiveMemory(mode=jnp.zeros((), jnp.int32), timer=z, target=z, turns=jnp.zeros((), jnp.int32))

    def policy(state, mem: ReactiveMemory, key):
        ps = state.pipeline_state
        pose, r = ps.robot.pose, ps.ranges
        pan = jnp.clip(-ps.pan / pan_step, -1.0, 1.0)
        # WANDER
        blocked = jnp.min(jnp.where(front, r, jnp.inf)) < cfg.avoid_dist
        open_dir = angles[jnp.argmax(r)]  # the most open direction of the scan (robot frame)
        w_act = jnp.where(blocked, jnp.stack([0.0, jnp.where(open_dir >= 0, 1.0, -1.0)]),
                          jnp.stack([cfg.speed, 0.0]))
        timer = jnp.where(mem.mode == WANDER, mem.timer + dt, mem.timer)
        start_turn = (mem.mode == WANDER) & (timer >= cfg.period)
        target = jnp.where(start_turn, nearest_obstacle_bearing(r, angles, pose[2]), mem.target)
        turning = (mem.mode == TURN) | start_turn
        err = wrap_angle(target - pose[2])
        faced = turning & (jnp.abs(err) < cfg.turn_tol)
        t_act = jnp.stack([0.0, jnp.clip(cfg.turn_gain * err, -1.0, 1.0)])
        # CLASSIFY: wait for the env
        released = (mem.mode == CLASSIFY) & (ps.busy == 0)
        mode = jnp.where(faced, CLASSIFY, jnp.where(turning, TURN, jnp.where(released, WANDER, mem.mode)))
        timer = jnp.where(released | start_turn, 0.0, timer)
        drive = jnp.where(turning & ~faced, t_act, jnp.where(mem.mode == WANDER, w_act, 0.0))
        drive = jnp.where(faced | (mem.mode == CLASSIFY), 0.0, drive)
        action = jnp.concatenate([drive, jnp.stack([pan, jnp.where(faced, 1.0, -1.0)])]).astype(jnp.float32)
        mem = ReactiveMemory(mode=mode.astype(jnp.int32), timer=timer.astype(jnp.float32),
                             target=target.astype(jnp.float32), turns=mem.turns + start_turn.astype(jnp.int32))
        return action, mem

    return Behaviour(init=init, policy=policy, plan=None, plan_every=1, name="uninformed")

"""`TMazeSearch`: the SLAYO-RL task. Drive from the foot of a T-maze to a hidden target.

Observation (18,) float32, in this order:
  true pose x, y (metres) and heading theta (radians, wrapped to [-pi, pi))          3
  `slayo` lidar (13 beams, see `jaxrobot.sensors.slayo_angles`), range / max_range in [0, 1]  13
  linear speed achieved in the last step (m/s)                                        1
  change of heading in the last step (radians)                                        1
Action (2,): (linear, angular) in [-1, 1], scaled to the robot's max speed and turn rate.
Reward (placeholder until the training issue): R_hit = `hit_reward` on reaching the target,
minus `step_penalty` every step. The episode ends (done = 1) when the body touches a target.
"""
from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from .. import robot as rb
from ..sensors.lidar import lidar, slayo_angles
from ..worlds.bank import WorldBank, make_generator
from ..worlds.types import World
from .base import JaxRobotEnv, State, raw_key


@dataclasses.dataclass(frozen=True)
class TMazeSearchConfig:
    """Options of TMazeSearch (all static; the robot's floats also go into a vmappable pytree)."""

    world: str = "t_maze"  # world generator name
    world_options: tuple = ()  # (key, value) pairs passed to the generator
    bank_size: int = 4  # worlds built once; reset draws one (t_maze: one per target candidate)
    bank_seed: int = 0
    robot_radius: float = 0.15  # metres
    max_speed: float = 0.5  # m/s
    max_turn: float = 1.5  # rad/s
    dt: float = 0.1  # seconds per step
    substeps: int = 2
    odom_noise_v: float = 0.0
    odom_noise_w: float = 0.0
    lidar_max_range: float = 4.0  # metres
    lidar_noise_std: float = 0.0  # metres
    lidar_dropout: float = 0.0  # probability
    contact_tolerance: float = 0.02  # metres: body-to-target gap that counts as touching
    hit_reward: float = 10.0
    step_penalty: float = 0.001
    episode_length: int = 500  # steps, used by `jaxrobot.envs.wrap`

    def __post_init__(self):
        for name in ("robot_radius", "max_speed", "max_turn", "dt", "lidar_max_range"):
            if not getattr(self, name) > 0:
                raise ValueError(f"TMazeSearch: {name} must be > 0, got {getattr(self, name)}")
        for name in ("lidar_noise_std", "odom_noise_v", "odom_noise_w", "contact_tolerance", "step_penalty"):
            if getattr(self, name) < 0:
                raise ValueError(f"TMazeSearch: {name} must be >= 0, got {getattr(self, name)}")
        if not 0 <= self.lidar_dropout <= 1:
            raise ValueError(f"TMazeSearch: lidar_dropout must be in [0, 1], got {self.lidar_dropout}")
        if self.substeps < 1 or self.bank_size < 1 or self.episode_length < 1:
            raise ValueError("TMazeSearch: substeps, bank_size and episode_length must be >= 1")
        if self.max_speed * self.dt / self.substeps > self.robot_radius:
            raise ValueError("TMazeSearch: max_speed * dt / substeps must not exceed robot_radius "
                             "(a sub-step could jump through a thin wall); raise substeps")


@struct.dataclass
class TMazeState:
    """pipeline_state of TMazeSearch: everything that changes within an episode."""

    robot: rb.RobotState
    world_id: jax.Array  # () int32, index into the env's world bank
    key: jax.Array  # (2,) uint32 raw PRNG key
    t: jax.Array  # () int32 steps since reset
    ranges: jax.Array  # (13,) float32 last lidar scan, metres


class TMazeSearch(JaxRobotEnv):
    """SLAYO-RL's T-maze search task (see module docstring for observation / action / reward)."""

    def __init__(self, config: TMazeSearchConfig = TMazeSearchConfig()):
        super().__init__(config)
        gen = make_generator(config.world, robot_radius=config.robot_radius, **dict(config.world_options))
        self.generator = gen
        self.bank: WorldBank = gen.bank(config.bank_size, config.bank_seed)
        self.angles = slayo_angles()
        self.params = rb.RobotParams(radius=config.robot_radius, max_speed=config.max_speed,
                                     max_turn=config.max_turn, dt=config.dt, odom_noise_v=config.odom_noise_v,
                                     odom_noise_w=config.odom_noise_w, substeps=config.substeps)

    @property
    def observation_size(self) -> int:
        return 3 + self.angles.shape[0] + 2

    @property
    def action_size(self) -> int:
        return 2

    def world(self, pipeline_state: TMazeState) -> World:
        """The World of an episode (unbatched state)."""
        return self.bank.world(pipeline_state.world_id)

    def _scan(self, world, pose, key):
        c = self.config
        return lidar(world, pose, self.angles, c.lidar_max_range, noise_std=c.lidar_noise_std,
                     dropout=c.lidar_dropout, key=key if (c.lidar_noise_std or c.lidar_dropout) else None)

    def _obs(self, ps: TMazeState) -> jax.Array:
        r = ps.robot
        return jnp.concatenate([r.pose, ps.ranges / self.config.lidar_max_range,
                                jnp.stack([r.velocity[0], r.velocity[1] * self.config.dt])]).astype(jnp.float32)

    def _target_gap(self, world: World, xy) -> jax.Array:
        d = jnp.sqrt(jnp.sum((world.obj_xy - xy) ** 2, -1) + 1e-20) - world.obj_radius - self.config.robot_radius
        return jnp.min(jnp.where(world.obj_valid & world.obj_target, d, jnp.inf))

    def reset(self, rng) -> State:
        key = raw_key(rng)
        key, k_world, k_scan = jax.random.split(key, 3)
        wid, pose = self.bank.sample(k_world)
        world = self.bank.world(wid)
        robot = rb.init_robot(pose)
        ps = TMazeState(robot=robot, world_id=wid, key=key, t=jnp.zeros((), jnp.int32),
                        ranges=self._scan(world, pose, k_scan))
        zero = jnp.zeros((), jnp.float32)
        metrics = {"success": zero, "collision": zero, "r_hit": zero, "r_step": zero,
                   "target_distance": self._target_gap(world, pose[:2])}
        return State(pipeline_state=ps, obs=self._obs(ps), reward=zero, done=zero, metrics=metrics,
                     info={"t": ps.t})

    def step(self, state: State, action) -> State:
        c = self.config
        ps: TMazeState = state.pipeline_state
        key, k_odom, k_scan = jax.random.split(ps.key, 3)
        world = self.bank.world(ps.world_id)
        robot = rb.step_robot(world, ps.robot, action, self.params,
                              key=k_odom if (c.odom_noise_v or c.odom_noise_w) else None)
        ranges = self._scan(world, robot.pose, k_scan)
        ps = TMazeState(robot=robot, world_id=ps.world_id, key=key, t=ps.t + 1, ranges=ranges)
        gap = self._target_gap(world, robot.pose[:2])
        success = (gap <= c.contact_tolerance).astype(jnp.float32)
        r_hit = success * c.hit_reward
        r_step = jnp.float32(-c.step_penalty)
        reward = (r_hit + r_step).astype(jnp.float32)
        metrics = {"success": success, "collision": robot.collided.astype(jnp.float32), "r_hit": r_hit,
                   "r_step": r_step, "target_distance": gap}
        return state.replace(pipeline_state=ps, obs=self._obs(ps), reward=reward, done=success,
                             metrics=metrics, info={**state.info, "t": ps.t})

"""`TMazeSearch`: the SLAYO-RL task. Drive from the foot of a T-maze to a hidden target.

Observation (22,) float32, in this order (the paper's state):
  detector box [x_min, y_min, x_max, y_max] of the target in the camera image, in [0, 1]; zeros
    when the target is not detected (the env's detector noise model applied)                    4
  pose (x, y metres, theta radians in [-pi, pi)) from `pose_source`: "slam" (the SLAM estimate:
    odometry prediction corrected by scan matching against the robot's own map), "odometry"
    (dead reckoning) or "true"                                                                  3
  `slayo` lidar (13 beams, see `jaxrobot.sensors.slayo_angles`), range / max_range in [0, 1]     13
  linear speed achieved in the last step (m/s)                                                  1
  change of heading in the last step (radians)                                                  1
With `obs_images` set (any of "depth", "rgb", "label" (target mask), "saliency"; e.g. ("depth",)),
the observation is a dict {"vector": (22,), "image":
(height, width, C)} with the camera's channels stacked (CNN-ready, float32 in [0, 1]). With
`obs_box=False` the vector leaves out the detector box ((18,): pose, lidar, speed, turn), so a policy
sees the target only through the image (the reward still uses the detector's box for R_yolo).
With `camera_mjx` (on `world: mjcf` with `world_options: {others: return}`) the camera images also
show the scene's geoms that are no part of the World (spheres, meshes, tilted boxes, ...), cast by
`mjx.ray` (`jaxrobot.sensors.render_mjx`): nearer pixels take their depth, label 1 and flat colour;
the lidar, collision and geometric detector still see only the World.
Action (2,): (linear, angular) in [-1, 1]. angular * max_turn is the turn rate (rad/s). With
`linear_action="forward"` (the default) the linear command maps affinely onto forward speeds,
(linear + 1) / 2 * max_speed in [0, max_speed] m/s: a differential-drive search robot whose camera and
lidar look ahead, as in the paper. With "signed" it is linear * max_speed in [-max_speed, max_speed].
The default matters for learning: a fresh Gaussian policy under "signed" random-walks in place (on
512 random 30 s episodes it never once saw the target), under "forward" it drifts ahead and sees
the target in about a quarter of them (docs/slayo.md).

Reward (`jaxrobot.rewards`, weights in the dynamic `SlayoWeights` pytree `state.pipeline_state.params`):
  exp · R_exp (Eq. 1-2, exploration map of the mapping lidar at the true pose; with
  `exp_source="slam"` of the SLAM scan placed at the SLAM estimate; `exp_map_size` > 0 makes it a
  square map of that side in metres around the world, so MapSize = (exp_map_size / map_resolution)^2) + yolo · R_yolo (Eq. 3-4, from the
  detector box) + hit · [body touches the target] − step. Each weighted term is logged separately
  in `state.metrics` (r_exp, r_yolo, r_hit, r_step), with success, collision, coverage (fraction
  of the map's cells observed), target_distance and pose_error (metres, estimate vs truth).
The episode ends (done = 1) when the body touches a target; `metrics["success"]` is 1.0 on that step.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any
import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from .. import rewards as rw
from .._geometry import device_array
from .. import robot as rb
from ..physics import MjxScene, PhysicsConfig, check_backend
from ..mapping import exploration as ex
from ..mapping import occupancy as mp
from ..mapping import slam as sl
from ..perception.detector import box_from_labels, detect_geometric
from ..perception.saliency import saliency
from ..sensors.camera import Camera, render
from ..sensors.lidar import lidar, slayo_angles
from ..sensors.mjx_ray import merge_frames, mjx_view, render_mjx
from ..worlds.bank import WorldBank, make_generator
from ..worlds.types import World
from . import specs
from .base import JaxRobotEnv, check_physics_used, State, raw_key

POSE_SOURCES = ("slam", "odometry", "true")
EXP_SOURCES = ("mapping", "slam")
MAP_MODES = ("hard", "soft")
LINEAR_ACTIONS = ("forward", "signed")
DETECTORS = ("geometric", "render")
# label: 1 where the target is, else 0; saliency: Curious George's spectral-residual map in [0, 1]
IMAGE_CHANNELS = {"depth": 1, "rgb": 3, "label": 1, "saliency": 1}


@dataclasses.dataclass(frozen=True)
class TMazeSearchConfig:
    """Options of TMazeSearch. Static fields (shapes, sensors, world) and the defaults of the
    dynamic reward weights (w_exp, w_yolo, hit_reward, step_penalty -> `SlayoWeights`)."""

    world: str = "t_maze"  # world generator name
    world_options: tuple = ()  # (key, value) pairs passed to the generator
    bank_size: int = 4  # worlds built once; reset draws one (t_maze: one per target candidate)
    bank_seed: int = 0
    robot_radius: float = 0.15  # metres
    max_speed: float = 0.5  # m/s
    max_turn: float = 1.5  # rad/s
    linear_action: str = "forward"  # "forward": speed (a+1)/2 * max_speed; "signed": a * max_speed
    dt: float = 0.1  # seconds per step
    substeps: int = 2
    odom_noise_v: float = 0.05  # relative std of the odometry's linear increment
    odom_noise_w: float = 0.05  # relative std of the odometry's angular increment
    odom_noise_drift: float = 0.02  # rad of heading drift per metre travelled (std)
    lidar_max_range: float = 4.0  # metres, the 13-beam observation lidar
    lidar_noise_std: float = 0.0  # metres
    lidar_dropout: float = 0.0  # probability
    # mapping lidar (SLAM + exploration map): field of view close to the camera's, as in the paper
    map_beams: int = 4
    map_fov: float = 1.2  # radians (~69 deg); 2*pi for a full scan
    map_max_range: float = 4.0  # metres
    map_resolution: float = 0.1  # metres per cell of the SLAM / exploration maps
    exp_increment: int = 64  # exploration-map increment per observation (saturates at 255)
    exp_source: str = "mapping"  # exploration map fed by: "mapping" (mapping lidar at the true pose) | "slam"
    exp_map_size: float = 0.0  # metres: side of a square exploration map around the world (0: the world's extent)
    pose_source: str = "odometry"  # "slam" | "odometry" | "true" (the CPU default; see docs/slayo.md)
    slam_beams: int = 32  # SLAM lidar (its own scan; the exploration map uses the mapping lidar)
    slam_fov: float = 6.283185307179586  # radians (full turn)
    slam_levels: tuple = (2, 1)  # scan-matching pyramid (max-pool factors, coarse to fine)
    slam_iters: tuple = (3, 3)  # Gauss-Newton iterations per level and step
    slam_gate: float = 0.3  # metres: a match moving the pose more than this from odometry is rejected
    map_method: str = "auto"  # SLAM map and exploration-map update: "auto" (dense), "dense" or "exact"
    map_mode: str = "hard"  # SLAM map update form: "hard" (cell indicators) | "soft" (continuous in pose, differentiable)
    # detector camera (YOLO's view) and the detector's noise model (applied by the env)
    detector: str = "geometric"  # "geometric" (projected cylinder + occlusion rays) | "render"
    camera_width: int = 64
    camera_height: int = 48
    camera_hfov: float = 1.0472  # radians (60 deg)
    camera_z: float = 0.3  # metres
    camera_pitch: float = -0.1  # radians (negative looks down)
    camera_max_depth: float = 6.0  # metres
    det_jitter: float = 0.0  # std of box-corner noise, in box sizes
    det_miss_rate: float = 0.0  # probability a visible target is not reported
    det_false_positive_rate: float = 0.0  # probability a visible look-alike distractor is reported
    det_similar_colour: float = 60.0  # RGB distance under which a distractor looks like the target
    obs_images: tuple = ()  # camera channels in the observation: any of "depth", "rgb", "label"
    obs_box: bool = True  # the detector box in the observation vector (False: the policy sees no box)
    camera_mjx: bool = False  # camera images also see an MJCF scene's others by mjx.ray (world mjcf, others: return)
    contact_tolerance: float = 0.02  # metres: body-to-target gap that counts as touching
    w_exp: float = 1.0  # default weights of the reward terms (the dynamic params override them)
    w_yolo: float = 1.0
    hit_reward: float = 10.0
    step_penalty: float = 0.001
    episode_length: int = 300  # steps (30 s), used by `jaxrobot.envs.wrap` and the trainer
    backend: str = "kinematic"  # robot motion: "kinematic" (exact swept disc) | "mjx" (MuJoCo MJX rigid bodies)
    physics: PhysicsConfig = PhysicsConfig()  # the mjx backend's physical parameters (docs/mjx.md)

    def __post_init__(self):
        check_backend("TMazeSearch", self.backend, self.dt, self.physics)
        check_physics_used("TMazeSearch", self.backend, self.physics)
        for name in ("robot_radius", "max_speed", "max_turn", "dt", "lidar_max_range", "map_fov",
                     "map_max_range", "map_resolution", "slam_gate", "camera_hfov", "camera_z", "camera_max_depth"):
            if not getattr(self, name) > 0:
                raise ValueError(f"TMazeSearch: {name} must be > 0, got {getattr(self, name)}")
        for name in ("lidar_noise_std", "odom_noise_v", "odom_noise_w", "odom_noise_drift", "contact_tolerance",
                     "step_penalty", "det_jitter", "det_similar_colour"):
            if getattr(self, name) < 0:
                raise ValueError(f"TMazeSearch: {name} must be >= 0, got {getattr(self, name)}")
        for name in ("lidar_dropout", "det_miss_rate", "det_false_positive_rate"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"TMazeSearch: {name} must be in [0, 1], got {getattr(self, name)}")
        for name in ("map_fov", "slam_fov"):
            if not 0 < getattr(self, name) <= 2 * math.pi + 1e-6:
                raise ValueError(f"TMazeSearch: {name} must be in (0, 2*pi] radians, got {getattr(self, name)}")
        if not 1 <= self.exp_increment <= 255:
            raise ValueError(f"TMazeSearch: exp_increment must be in [1, 255], got {self.exp_increment}")
        if self.substeps < 1 or self.bank_size < 1 or self.episode_length < 1 or self.map_beams < 1 \
                or self.slam_beams < 1:
            raise ValueError("TMazeSearch: substeps, bank_size, episode_length map_beams and slam_beams must be >= 1")
        if len(self.slam_levels) != len(self.slam_iters) or not self.slam_levels \
                or min(self.slam_levels) < 1 or min(self.slam_iters) < 0:
            raise ValueError("TMazeSearch: slam_levels and slam_iters must be non-empty, of equal length, "
                             f"levels >= 1 and iterations >= 0; got {self.slam_levels}, {self.slam_iters}")
        if self.max_speed * self.dt / self.substeps > self.robot_radius:
            raise ValueError("TMazeSearch: max_speed * dt / substeps must not exceed robot_radius "
                             "(a sub-step could jump through a thin wall); raise substeps")
        if self.map_method not in ("auto", "dense", "exact"):
            raise ValueError(f"TMazeSearch: map_method must be 'auto', 'dense' or 'exact', got {self.map_method!r}")
        if self.map_mode not in MAP_MODES:
            raise ValueError(f"TMazeSearch: map_mode must be one of {MAP_MODES} (the SLAM map's update form), "
                             f"got {self.map_mode!r}")
        if self.exp_source not in EXP_SOURCES:
            raise ValueError(f"TMazeSearch: exp_source must be one of {EXP_SOURCES}, got {self.exp_source!r}")
        if self.exp_source == "slam" and self.pose_source != "slam":
            raise ValueError("TMazeSearch: exp_source='slam' (the exploration map at the SLAM pose) needs "
                             f"pose_source='slam', got pose_source={self.pose_source!r}")
        if self.exp_map_size < 0:
            raise ValueError(f"TMazeSearch: exp_map_size must be >= 0 metres (0: the world's extent), "
                             f"got {self.exp_map_size}")
        if self.pose_source not in POSE_SOURCES:
            raise ValueError(f"TMazeSearch: pose_source must be one of {POSE_SOURCES}, got {self.pose_source!r}")
        if self.linear_action not in LINEAR_ACTIONS:
            raise ValueError(f"TMazeSearch: linear_action must be one of {LINEAR_ACTIONS}, got {self.linear_action!r}")
        if self.detector not in DETECTORS:
            raise ValueError(f"TMazeSearch: detector must be one of {DETECTORS}, got {self.detector!r}")
        bad = [c for c in self.obs_images if c not in IMAGE_CHANNELS]
        if bad or len(set(self.obs_images)) != len(self.obs_images):
            raise ValueError(f"TMazeSearch: obs_images must be distinct names from {sorted(IMAGE_CHANNELS)}, "
                             f"got {self.obs_images!r}")
        if not -math.pi / 2 <= self.camera_pitch <= math.pi / 2 or not self.camera_hfov < math.pi:
            raise ValueError("TMazeSearch: camera_pitch must be in [-pi/2, pi/2] and camera_hfov < pi")


@struct.dataclass
class TMazeState:
    """pipeline_state of TMazeSearch: everything that changes within an episode."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> TMazeState: ...

    robot: rb.RobotState
    world_id: jax.Array  # () int32, index into the env's world bank
    key: jax.Array  # (2,) uint32 raw PRNG key
    t: jax.Array  # () int32 steps since reset
    ranges: jax.Array  # (13,) float32 last observation-lidar scan, metres
    box: jax.Array  # (4,) float32 last reported detector box, [0, 1] (zeros: nothing)
    slam: sl.SlamState  # SLAM map (log-odds (Hm, Wm)) and estimated pose (3,)
    prev_odom: jax.Array  # (3,) odometry pose at the last SLAM update
    explore: ex.ExplorationState  # SLAYO exploration map (Hm, Wm) uint8 and its running Map_exp
    params: rw.SlayoWeights  # dynamic reward weights (vmappable for sweeps)
    physics: Any = None  # the mjx backend's `mjx.Data` (its `time` advances by dt per step); None when kinematic


class TMazeSearch(JaxRobotEnv):
    """SLAYO-RL's T-maze search task (see the module docstring for observation / action / reward)."""

    def __init__(self, config: TMazeSearchConfig = TMazeSearchConfig()):
        super().__init__(config)
        c = config
        gen = make_generator(c.world, robot_radius=c.robot_radius, **dict(c.world_options))
        self.generator = gen
        self.bank: WorldBank = gen.bank(c.bank_size, c.bank_seed)
        self.angles = slayo_angles()
        self.map_angles = ex.mapping_angles(c.map_beams, c.map_fov)
        self.slam_angles = ex.mapping_angles(c.slam_beams, c.slam_fov)
        wx, wy = self.bank.worlds.extent
        self.map_shape = (int(math.ceil(wy / c.map_resolution - 1e-6)), int(math.ceil(wx / c.map_resolution - 1e-6)))
        if c.exp_map_size > 0:  # a square map of exp_map_size metres with the world at its centre
            if c.exp_map_size < max(float(wx), float(wy)):
                raise ValueError(f"TMazeSearch: exp_map_size={c.exp_map_size} m is smaller than the world "
                                 f"({float(wx):.2f} x {float(wy):.2f} m)")
            n = int(math.ceil(c.exp_map_size / c.map_resolution - 1e-6))
            self.exp_shape = (n, n)
            self.exp_offset = device_array([(n * c.map_resolution - float(wx)) / 2,
                                            (n * c.map_resolution - float(wy)) / 2, 0.0], np.float32)
        else:
            self.exp_shape = self.map_shape
            self.exp_offset = device_array(np.zeros(3), np.float32)
        self.camera = Camera(width=c.camera_width, height=c.camera_height, hfov=c.camera_hfov, z=c.camera_z,
                             pitch=c.camera_pitch, max_depth=c.camera_max_depth)
        self.params = rb.RobotParams(radius=c.robot_radius, max_speed=c.max_speed, max_turn=c.max_turn, dt=c.dt,
                                     odom_noise_v=c.odom_noise_v, odom_noise_w=c.odom_noise_w,
                                     odom_noise_drift=c.odom_noise_drift, substeps=c.substeps)
        self._odom_noisy = bool(c.odom_noise_v or c.odom_noise_w or c.odom_noise_drift)
        self.physics = MjxScene(self.bank.worlds, c.robot_radius, c.physics) if c.backend == "mjx" else None
        self.camera_view = None  # the scene's others for the camera (`camera_mjx`), an MjxView
        if c.camera_mjx:
            if getattr(gen, "name", None) != "mjcf" or getattr(gen, "others", None) != "return":
                raise ValueError("TMazeSearch: camera_mjx needs world='mjcf' with world_options others='return' "
                                 f"(the scene's geoms that are no part of the World), got world={c.world!r}"
                                 + (f", others={gen.others!r}" if hasattr(gen, "others") else ""))
            self.camera_view = mjx_view(gen.scene_others())  # type: ignore[attr-defined]  # an MjcfScene

    # ------------------------------------------------------------------ interface
    @property
    def observation_spec(self) -> specs.Spec:
        """(22,) float32 vector ((18,) with obs_box False; see the module docstring), or with `obs_images` a dict {"vector": (22,),
        "image": (height, width, C) float32 in [0, 1]}. Bounds: box and scaled ranges in [0, 1];
        theta in [-pi, pi]; x, y within the world for pose_source "true", unbounded otherwise (the
        estimate may drift); speed in [-max_speed, max_speed] m/s and heading change in [-max_turn dt,
        max_turn dt] radians, each widened by 1e-4 relative (float32 rounding of the sub-step sums)."""
        c = self.config
        n = int(self.angles.shape[0])
        if c.pose_source == "true":
            wx, wy = (float(v) for v in self.bank.worlds.extent)
            xy_lo, xy_hi = [0.0, 0.0], [wx, wy]
        else:
            xy_lo, xy_hi = [-math.inf, -math.inf], [math.inf, math.inf]
        v, w = c.max_speed * (1 + 1e-4), c.max_turn * c.dt * (1 + 1e-4)  # + float32 rounding of the sums
        nb = 4 if c.obs_box else 0
        lo = [0.0] * nb + xy_lo + [-math.pi] + [0.0] * n + [-v, -w]
        hi = [1.0] * nb + xy_hi + [math.pi] + [1.0] * n + [v, w]
        vec = specs.BoundedArray((len(lo),), jnp.float32, lo, hi, name="observation")
        if not c.obs_images:
            return vec
        assert self.image_shape is not None  # obs_images is set
        image = specs.BoundedArray(self.image_shape, jnp.float32, 0.0, 1.0, name="observation['image']")
        return specs.DictSpec({"vector": vec.replace(name="observation['vector']"), "image": image},
                              name="observation")

    @property
    def action_spec(self) -> specs.BoundedArray:
        """(2,) float32 (linear, angular) in [-1, 1]."""
        return specs.BoundedArray((2,), jnp.float32, -1.0, 1.0, name="action")

    @property
    def observation_size(self) -> int:
        """Length of the observation vector (of its "vector" entry with `obs_images`)."""
        spec = self.observation_spec
        return specs.brax_size(spec["vector"] if isinstance(spec, specs.DictSpec) else spec)

    @property
    def image_shape(self) -> tuple[int, int, int] | None:
        """(height, width, channels) of the image observation, or None without images."""
        if not self.config.obs_images:
            return None
        return (self.config.camera_height, self.config.camera_width,
                sum(IMAGE_CHANNELS[ch] for ch in self.config.obs_images))

    def drive_command(self, action) -> jax.Array:
        """Env action (2,) in [-1, 1] -> the robot's (linear, angular) command in [-1, 1] of
        `jaxrobot.robot.step_robot` (see `linear_action`). A non-finite component commands no
        motion on its axis (no speed, no turn)."""
        raw = jnp.asarray(action, jnp.float32)
        a = rb.sanitize_action(raw)
        if self.config.linear_action == "forward":
            a = a.at[0].set(jnp.where(jnp.isfinite(raw[0]), 0.5 * (a[0] + 1.0), 0.0))
        return a

    def default_params(self) -> rw.SlayoWeights:
        """The config's reward weights as a `SlayoWeights` pytree."""
        return self.config_params(self.config)

    @staticmethod
    def config_params(config: TMazeSearchConfig) -> rw.SlayoWeights:
        """The dynamic reward weights (exp, yolo, hit, step) of a config, as `SlayoWeights`."""
        c = config
        return rw.SlayoWeights.make(exp=c.w_exp, yolo=c.w_yolo, hit=c.hit_reward, step=c.step_penalty)

    def world(self, pipeline_state: TMazeState) -> World:
        """The World of an episode (unbatched state)."""
        w = self.bank.world(pipeline_state.world_id)
        if self.physics is None:
            return w
        return self.physics.world(w, pipeline_state.physics, pipeline_state.world_id)

    def viewer_beams(self, pipeline_state: TMazeState) -> tuple[jax.Array, jax.Array]:
        """The 13-beam observation lidar: (angles (13,) radians, last ranges (13,) metres)."""
        return self.angles, pipeline_state.ranges

    # ------------------------------------------------------------------ sensing
    def _scan(self, world, pose, key):
        c = self.config
        return lidar(world, pose, self.angles, c.lidar_max_range, noise_std=c.lidar_noise_std,
                     dropout=c.lidar_dropout, key=key if (c.lidar_noise_std or c.lidar_dropout) else None)

    def _map_scan(self, world, pose):
        return lidar(world, pose, self.map_angles, self.config.map_max_range)

    def _slam_scan(self, world, pose):
        return lidar(world, pose, self.slam_angles, self.config.map_max_range)

    def _boxes(self, world, pose, frame):
        """(M, 4) exact/geometric boxes of every object (zeros when not visible)."""
        labels = 2 + jnp.arange(world.num_objects, dtype=jnp.int32)
        if self.config.detector == "render":
            return jax.vmap(lambda l: box_from_labels(frame.label, l))(labels)
        return jax.vmap(lambda l: detect_geometric(world, pose, self.camera, l))(labels)

    def _detect(self, world, pose, key, frame=None):
        """The reported box (4,): the target's box with the noise model (jitter, misses, false
        positives on visible look-alike distractors)."""
        c = self.config
        boxes = self._boxes(world, pose, frame)
        visible = jnp.any(boxes != 0, -1) & world.obj_valid
        is_t = world.obj_target & visible
        t_idx = jnp.argmax(is_t)
        box = jnp.where(jnp.any(is_t), boxes[t_idx], 0.0)
        k_miss, k_fp, k_pick, k_jit = jax.random.split(key, 4)
        if c.det_miss_rate > 0:
            box = jnp.where(jax.random.uniform(k_miss) < c.det_miss_rate, 0.0, box)
        if c.det_false_positive_rate > 0:
            tcol = world.obj_color[jnp.argmax(world.obj_target)].astype(jnp.float32)  # the target's colour
            dist = jnp.sqrt(jnp.sum((world.obj_color.astype(jnp.float32) - tcol) ** 2, -1))
            look = visible & ~world.obj_target & (dist <= c.det_similar_colour)
            logits = jnp.where(look, 0.0, -jnp.inf)
            pick = jax.random.categorical(k_pick, jnp.where(jnp.any(look), logits, 0.0))
            fp = jnp.any(look) & (jax.random.uniform(k_fp) < c.det_false_positive_rate) & jnp.all(box == 0)
            box = jnp.where(fp, boxes[pick], box)
        if c.det_jitter > 0:
            size = jnp.stack([box[2] - box[0], box[3] - box[1]] * 2)
            noisy = jnp.clip(box + c.det_jitter * size * jax.random.normal(k_jit, (4,)), 0.0, 1.0)
            lo = jnp.minimum(noisy[:2], noisy[2:])
            hi = jnp.maximum(noisy[:2], noisy[2:])
            box = jnp.where(jnp.any(box != 0), jnp.concatenate([lo, hi]), 0.0)
        return box.astype(jnp.float32)

    def _frame(self, world, pose):
        need = self.config.detector == "render" or bool(self.config.obs_images)
        if not need:
            return None
        frame = render(world, pose, self.camera)
        v = self.camera_view
        if v is None:
            return frame
        extra = render_mjx(v.model, v.data, pose, self.camera, origin=v.origin, geomgroup=v.GEOMGROUP)
        return merge_frames(frame, extra, v.rgb)

    def _image(self, world, frame):
        c = self.config
        chans = []
        for ch in c.obs_images:
            if ch == "depth":
                chans.append((frame.depth / c.camera_max_depth)[..., None])
            elif ch == "rgb":
                chans.append(frame.rgb.astype(jnp.float32) / 255.0)
            elif ch == "saliency":
                chans.append(saliency(frame.rgb, width=c.camera_width)[..., None])
            else:
                tl = 2 + jnp.arange(world.num_objects, dtype=jnp.int32)
                tl = jnp.where(world.obj_target & world.obj_valid, tl, -2)
                chans.append(jnp.any(frame.label[..., None] == tl, -1, keepdims=True).astype(jnp.float32))
        return jnp.concatenate(chans, -1).astype(jnp.float32)

    def _pose_obs(self, ps: TMazeState):
        c = self.config
        if c.pose_source == "true":
            return ps.robot.pose
        if c.pose_source == "odometry":
            return ps.robot.odom_pose
        return ps.slam.pose

    def _obs(self, ps: TMazeState, world, frame):
        r = ps.robot
        parts = [ps.box] if self.config.obs_box else []
        vec = jnp.concatenate(parts + [self._pose_obs(ps), ps.ranges / self.config.lidar_max_range,
                                       jnp.stack([r.velocity[0], r.velocity[1] * self.config.dt])]).astype(jnp.float32)
        if not self.config.obs_images:
            return vec
        return {"vector": vec, "image": self._image(world, frame)}

    def _target_gap(self, world: World, xy) -> jax.Array:
        d = jnp.sqrt(jnp.sum((world.obj_xy - xy) ** 2, -1) + 1e-20) - world.obj_radius - self.config.robot_radius
        return jnp.min(jnp.where(world.obj_valid & world.obj_target, d, jnp.inf))

    def _slam_update(self, slam: sl.SlamState, prev_odom, odom, world, true_pose):
        """SLAM step: odometry prediction, scan-to-map matching (gated), map update at the estimate.
        Returns (SlamState, odometry pose of this update, the SLAM scan (slam_beams,) metres or None)."""
        c = self.config
        if c.pose_source != "slam":
            return slam, prev_odom, None
        pred = sl.compose(slam.pose, sl.odometry_delta(prev_odom, odom))
        ranges = self._slam_scan(world, true_pose)  # the sensor is where the robot really is
        if sum(c.slam_iters) > 0:
            matched = sl.match_scan(slam.grid, ranges, self.slam_angles, pred, c.map_max_range,
                                    levels=c.slam_levels, iters=c.slam_iters)
            use = jnp.hypot(matched[0] - pred[0], matched[1] - pred[1]) <= c.slam_gate
            pose = jnp.where(use, matched, pred)
        else:
            pose = pred
        grid = mp.update(slam.grid, pose, ranges, self.slam_angles, c.map_max_range, mode=c.map_mode, method=c.map_method)
        return sl.SlamState(grid=grid, pose=pose, steps=slam.steps + 1), odom, ranges

    def _explore(self, explore: ex.ExplorationState, world, true_pose, slam: sl.SlamState, slam_ranges):
        """Exploration-map update (R_exp, Eq. 1-2): the mapping lidar's scan at the true pose
        ("mapping"), or the SLAM scan placed at the SLAM estimate ("slam"), in the exploration map's
        frame (the world shifted by `exp_offset`). Returns (state, R_exp () float32)."""
        c = self.config
        if c.exp_source == "slam":
            return ex.update(explore, slam.pose + self.exp_offset, slam_ranges, self.slam_angles, c.map_max_range,
                             method=c.map_method)
        return ex.update(explore, true_pose + self.exp_offset, self._map_scan(world, true_pose), self.map_angles,
                         c.map_max_range, method=c.map_method)

    # ------------------------------------------------------------------ reset / step
    def reset(self, rng, params: rw.SlayoWeights | None = None) -> State:
        c = self.config
        key = raw_key(rng)
        key, k_world, k_scan, k_det = jax.random.split(key, 4)
        if params is None:
            params = self.default_params()
        params = jax.tree_util.tree_map(lambda v: jnp.asarray(v, jnp.float32), params)
        wid, pose = self.bank.sample(k_world)
        world = self.bank.world(wid)
        robot = rb.init_robot(pose)
        physics = None if self.physics is None else self.physics.init(wid, pose, world.obj_xy)
        slam = sl.slam_init(self.map_shape, c.map_resolution, pose)
        slam_ranges = None
        if c.pose_source == "slam":
            slam_ranges = self._slam_scan(world, pose)
            slam = slam.replace(grid=mp.update(slam.grid, pose, slam_ranges, self.slam_angles,
                                               c.map_max_range, mode=c.map_mode, method=c.map_method),
                                steps=slam.steps + 1)
        explore = ex.init(self.exp_shape, c.map_resolution, step=c.exp_increment)
        explore, _ = self._explore(explore, world, pose, slam, slam_ranges)
        frame = self._frame(world, pose)
        box = self._detect(world, pose, k_det, frame)
        ps = TMazeState(robot=robot, world_id=wid, key=key, t=jnp.zeros((), jnp.int32),
                        ranges=self._scan(world, pose, k_scan), box=box, slam=slam, prev_odom=robot.odom_pose,
                        explore=explore, params=params, physics=physics)
        zero = jnp.zeros((), jnp.float32)
        metrics = {"success": zero, "collision": zero, "r_exp": zero, "r_yolo": zero, "r_hit": zero,
                   "r_step": zero, "coverage": ex.coverage(explore), "target_distance": self._target_gap(world, pose[:2]),
                   "pose_error": jnp.linalg.norm(self._pose_obs(ps)[:2] - pose[:2])}
        return State(pipeline_state=ps, obs=self._obs(ps, world, frame), reward=zero, done=zero, metrics=metrics,
                     info={"t": ps.t})

    def step(self, state: State, action) -> State:
        c = self.config
        ps: TMazeState = state.pipeline_state
        key, k_odom, k_scan, k_det = jax.random.split(ps.key, 4)
        k_odom_or_none = k_odom if self._odom_noisy else None
        physics = ps.physics
        if self.physics is None:
            world = self.bank.world(ps.world_id)
            robot = rb.step_robot(world, ps.robot, self.drive_command(action), self.params, key=k_odom_or_none)
        else:
            robot, physics, world = self.physics.drive(physics, ps.world_id, self.bank.world(ps.world_id), ps.robot,
                                                       self.drive_command(action), self.params, key=k_odom_or_none)
        pose = robot.pose
        t = ps.t + 1
        ranges = self._scan(world, pose, k_scan)
        slam, prev_odom, slam_ranges = self._slam_update(ps.slam, ps.prev_odom, robot.odom_pose, world, pose)
        explore, exp_inc = self._explore(ps.explore, world, pose, slam, slam_ranges)
        frame = self._frame(world, pose)
        box = self._detect(world, pose, k_det, frame)
        gap = self._target_gap(world, pose[:2])
        success = (gap <= c.contact_tolerance).astype(jnp.float32)
        w = ps.params
        terms = {"r_exp": w.exp * exp_inc, "r_yolo": w.yolo * rw.r_yolo(box), "r_hit": w.hit * success,
                 "r_step": -w.step * jnp.ones((), jnp.float32)}
        reward = (terms["r_exp"] + terms["r_yolo"] + terms["r_hit"] + terms["r_step"]).astype(jnp.float32)
        ps = TMazeState(robot=robot, world_id=ps.world_id, key=key, t=t, ranges=ranges, box=box, slam=slam,
                        prev_odom=prev_odom, explore=explore, params=ps.params, physics=physics)
        metrics = {**state.metrics, "success": success, "collision": robot.collided.astype(jnp.float32),
                   **{k: v.astype(jnp.float32) for k, v in terms.items()}, "coverage": ex.coverage(explore),
                   "target_distance": gap, "pose_error": jnp.linalg.norm(self._pose_obs(ps)[:2] - pose[:2])}
        return state.replace(pipeline_state=ps, obs=self._obs(ps, world, frame), reward=reward, done=success,
                             metrics=metrics, info={**state.info, "t": ps.t})

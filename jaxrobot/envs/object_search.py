"""`ObjectSearch`: find three known objects in a furnished apartment (Ziegler et al. 2010, Sec. 4).

World: the `apartment` generator (living room + kitchen, furniture, `num_candidates` = 3 candidate
cylinders on furniture tops or the floor, 2-4 distractors). The env recolours the bank on the host
(the generator gives all targets one red): candidate k becomes target class k with the known colour
`target_colours[k]`; each distractor, with probability `similar_fraction`, takes a colour of similar
chromaticity to a random target (shifted by `similar_shift` in rg chromaticity, same brightness:
the colour detector fires on it and the classifier may confuse it, `RecognitionConfig.fp_rate`), and
otherwise a palette colour at least 0.12 away in chromaticity from every target.

Sensing per step (all inside `step`, pure JAX): a full-circle mapping lidar (`lidar_beams`, hard
log-odds occupancy grid at `map_resolution`), the camera (`camera_width` x `camera_height`, `hfov`,
mounted at `camera_z`, pitched, panned by `pan` relative to the heading) rendered exactly (view
culling to `camera_max_boxes` boxes; metric `overflow` flags a frame that dropped one), the colour
detector of the known colour models (`detect_models`: `detect_colour`'s back-projection, one
connected-components pass shared by the models), horizontal surfaces
from the depth image, the three SeAM layers (all colour models' cones in one colour layer; the
object-on-plane layer), and a camera coverage count grid (rays over the camera's hfov up to
`coverage_range`). `reset` maps the first lidar scan only; the first camera frame comes with the
first step (so that `reset` does not compile the camera pipeline a second time).

Action (4,) in [-1, 1]: linear speed (x max_speed m/s), turn rate (x max_turn rad/s), camera pan
rate (x max_pan_rate rad/s; pan clipped to [-max_pan, max_pan]), classify trigger (> 0: classify
the current frame now). With a foveal camera (`fovea_hfovs` non-empty: the peripheral-foveal pair
of Curious George, a second, narrow camera of `fovea_width` x `fovea_height` pixels whose zoom is
one of the `fovea_hfovs` settings) the action is (7,): the four above, then the fovea's yaw
relative to the robot heading (x fovea_max_yaw rad), its pitch (x fovea_max_tilt rad, negative
looks down) and its zoom (z in [-1, 1] picks setting round((z + 1) / 2 (Z - 1)), widest first as
given); a classification then uses the foveal frame rendered at the commanded aim (through
`sensors.camera.render` with run-time yaw, pitch and hfov), not the peripheral one. A classification takes `classify_time` seconds of simulated time with the
robot still: the step that triggers it and the following round(classify_time / dt) - 1 steps ignore
the motion commands (`busy` counts them down). Its result (`perception.recognition.classify`) is
stored: `identified[t]` becomes True the first time target t is correctly recognised; each report
without the real object is a false positive. A classification counts as a new viewpoint when the
robot has moved > `vp_min_move` metres or turned its gaze (heading + pan) > `vp_min_turn` radians
since the last one.

Observation (`observation_size` = 5 + obs_lidar + 5 T + 2 crop^2 + 2 floats, T = 3), in this order:
pose (x / world width, y / world height, cos theta, sin theta), pan / max_pan; `obs_lidar` lidar
ranges / lidar_max_range (every lidar_beams // obs_lidar-th beam); per colour model the best
detector box [x0, y0, x1, y1] in [0, 1] (zeros: none) and identified[t]; a crop x crop robot-centred
map sample (spacing `crop_spacing` metres, rows along the heading) of occupancy probability and of
the object-on-plane layer; busy fraction; elapsed time / (episode_length dt).

Targets (`search_mode`): "shared" (all three at once: the colour detector's boxes of every model
go into one SeAM colour layer and the classifier reports every class) or "sequential" (Ziegler et
al. search one object at a time: only the current target's detections are registered, only its
class is reported; when it is identified the next one becomes current and the colour and
object-on-plane layers start afresh; `current` = T when all are found).

Recognition results (`fusion`): without fusion each classification counts on its own (a correct
report identifies the target, each false report is a false positive). With fusion (Ziegler et al.
Sec. 2.1: "successive classification results are combined over time") every (class t, object m)
hypothesis keeps a log-odds: a report of t attributed to m (the recognised instance, or the
look-alike most likely to be confused) adds log(fuse_p_detect / fuse_p_false), and m in view
(>= rec_min_pixels pixels) without that report adds log((1 - fuse_p_detect) / (1 - fuse_p_false));
the robot declares t at m once the log-odds reaches logit(fuse_confidence): a correct
identification when m is an instance of t, a false positive otherwise (each hypothesis once).
Reports backed by no object (the base rate fp_base) have no place to accumulate and are dropped.

Characteristic views: with `rec_views` > 0, every object of a generated bank has that many
characteristic viewing directions (`perception.recognition.characteristic_views`, drawn on the
host) and the recognition probability carries the view factor with `rec_view_kappa`.

Reward: w_correct per newly identified target - w_fp per false positive - step_penalty.
done = 1 when all targets are identified. Metrics: correct, false_positives, viewpoints,
classifications (all counts so far), coverage (fraction of the map's cells seen by the camera),
t (seconds), success, collision, overflow.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, Optional
import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from jax import lax

from .. import robot as rb
from .._geometry import device_array, world_to_cell
from ..physics import MjxScene, PhysicsConfig, check_backend
from ..mapping import coverage as cv
from ..mapping import occupancy as mp
from ..mapping import semantic as sm
from ..perception.colour import back_project, colour_model
from ..perception.components import component_boxes, component_reduce, label_components
from ..perception.recognition import RecognitionConfig, characteristic_views, classify
from ..perception.surfaces import horizontal_surfaces
from ..sensors.camera import Camera, Frame, render
from ..sensors.lidar import lidar, uniform_angles
from ..worlds.bank import NUM_STARTS, Generator, WorldBank, make_generator
from ..worlds.types import World, stack_worlds
from . import specs
from .base import JaxRobotEnv, check_physics_used, State, raw_key

NUM_TARGETS = 3
# palette for distractors that should not look like any target (filtered against the targets)
_PALETTE = ((30, 110, 230), (40, 170, 60), (150, 60, 190), (245, 245, 245), (35, 35, 35),
            (230, 90, 170), (120, 80, 40), (240, 130, 20), (90, 200, 120), (200, 120, 200))


def _chroma(c):
    c = np.asarray(c, np.float64)
    s = max(c.sum(), 1e-6)
    return np.array([c[0] / s, c[1] / s])


def detect_models(rgb, models, *, threshold: float = 0.3, smooth: int = 3, max_detections: int = 2,
                  min_size: int = 3, max_candidates: int = 8, min_sum: float = 30.0):
    """Colour-distribution detector for several known colour models at once.

    rgb: (h, w, 3) uint8 image; models: (T, B, B) rg colour models. Each model's likelihood is the
    normalised back-projection (`perception.colour.back_project`) smoothed by a `smooth` x `smooth`
    box mean, as in `detect_colour`; pixels at or above `threshold` for any model are labelled once
    (8-connected; one connected-components pass for all models instead of T), each of the
    `max_candidates` largest blobs with >= `min_size` pixels goes to the model with the largest summed
    likelihood over it, and each model keeps its `max_detections` strongest blobs. Equals T separate
    `detect_colour` calls when no blob is above threshold for two models.
    Returns (boxes (T, K, 4) float32 normalised [x0, y0, x1, y1] in [0, 1], valid (T, K) bool)."""
    h, w = rgb.shape[:2]
    t = models.shape[0]
    like = jax.vmap(lambda m: back_project(rgb, m, min_sum=min_sum))(models)  # (T, h, w)
    if smooth > 1:
        like = jax.vmap(lambda l: lax.reduce_window(l, 0.0, lax.add, (smooth, smooth), (1, 1), "SAME"))(like)
        like = like / (smooth * smooth)
    lab = label_components(jnp.any(like >= threshold, axis=0), connectivity=8)
    cb, sizes, valid, ids = component_boxes(lab, max(max_candidates, max_detections), return_ids=True)
    score = jax.vmap(lambda l: component_reduce(lab, l, ids, "sum"))(like)  # (T, C)
    owner = jnp.argmax(score, axis=0)  # (C,)
    keep = valid & (sizes >= min_size)
    mine = keep[None, :] & (owner[None, :] == jnp.arange(t)[:, None])  # (T, C)
    best = jnp.max(score, axis=0)
    _, idx = lax.top_k(jnp.where(mine, best[None, :], -jnp.inf), max_detections)  # (T, K)
    ok = jnp.take_along_axis(mine, idx, axis=1)
    b = cb[idx].astype(jnp.float32)  # (T, K, 4) [r0, c0, r1, c1]
    boxes = jnp.stack([b[..., 1] / w, b[..., 0] / h, b[..., 3] / w, b[..., 2] / h], -1)
    return jnp.where(ok[..., None], boxes, 0.0).astype(jnp.float32), ok


@dataclasses.dataclass(frozen=True)
class ObjectSearchConfig:
    """Options of ObjectSearch (static: shapes, sensors, world; floats set defaults of the models)."""

    world: str = "apartment"
    world_options: tuple = ()  # (key, value) pairs for the generator (num_candidates / targets are forced to 3)
    bank_size: int = 8
    bank_seed: int = 0
    target_colours: tuple = ((220, 30, 30), (230, 200, 20), (20, 190, 200))  # RGB of target classes 0, 1, 2
    similar_fraction: float = 0.5  # probability that a distractor looks like a target
    similar_shift: float = 0.03  # chromaticity distance of a look-alike from its target
    robot_radius: float = 0.15  # metres
    max_speed: float = 0.4  # m/s
    max_turn: float = 1.0  # rad/s
    max_pan: float = 1.5708  # radians, camera pan limit either side
    max_pan_rate: float = 1.0  # rad/s
    dt: float = 0.25  # seconds per step
    substeps: int = 2
    lidar_beams: int = 64  # full-circle mapping lidar
    lidar_max_range: float = 5.0  # metres
    map_resolution: float = 0.1  # metres per cell of every map
    map_mode: str = "hard"  # occupancy map update form: "hard" (cell indicators) | "soft" (continuous in pose)
    camera_width: int = 48
    camera_height: int = 36
    camera_hfov: float = 1.0472  # radians (60 deg)
    camera_z: float = 1.0  # metres
    camera_pitch: float = -0.35  # radians (negative looks down)
    camera_max_depth: float = 5.0  # metres
    camera_max_boxes: int = 12  # view culling: box slots kept per frame (0: no culling; see sensors.camera)
    camera_max_objects: int = 8  # object slots kept per frame with culling on
    colour_spread: float = 0.03  # chromaticity std of the known colour models
    det_threshold: float = 0.3  # colour detector likelihood threshold
    det_min_size: int = 3  # pixels
    det_max: int = 2  # detections per colour model and frame
    seam_near: float = 0.3  # metres: nearest detection distance (cone start)
    seam_object_size: float = 0.12  # metres: width of the searched objects (cone resolution limit)
    seam_min_pixels: float = 2.0  # pixels: narrowest reliable detection
    seam_rays: int = 64  # visibility rays of the SeAM colour layer
    coverage_rays: int = 24  # camera coverage rays
    coverage_range: float = 3.0  # metres
    classify_time: float = 2.0  # seconds of standing still per classification
    vp_min_move: float = 0.3  # metres: a classification this far from the last is a new viewpoint
    vp_min_turn: float = 0.5  # radians: ... or with the gaze turned this much
    # recognition stand-in (defaults of `RecognitionConfig`; hfov comes from the camera)
    rec_p_max: float = 0.95
    rec_n_scale: float = 20.0
    rec_min_pixels: float = 4.0
    rec_d_half: float = 2.5
    rec_d_width: float = 0.4
    rec_angle_power: float = 2.0
    rec_fp_rate: float = 0.3
    rec_fp_base: float = 0.01
    rec_views: int = 2  # characteristic views per object of a generated bank (0: view-independent)
    rec_view_kappa: float = 2.0  # concentration of the characteristic-view factor
    search_mode: str = "shared"  # "shared" (all targets at once) or "sequential" (one at a time)
    fusion: bool = False  # fuse successive classification results (see the module docstring)
    fuse_p_detect: float = 0.5  # sensor model of the fusion: P(report | object is the class)
    fuse_p_false: float = 0.1  # P(report | object is not the class)
    fuse_confidence: float = 0.95  # posterior at which a hypothesis is declared
    fovea_hfovs: tuple = ()  # zoom settings of the foveal camera, radians (empty: no foveal camera)
    fovea_width: int = 32
    fovea_height: int = 24
    fovea_max_yaw: float = 1.5708  # radians either side of the heading
    fovea_max_tilt: float = 0.8  # radians up / down
    obs_lidar: int = 16
    crop: int = 7
    crop_spacing: float = 0.4  # metres
    w_correct: float = 1.0
    w_fp: float = 0.5
    step_penalty: float = 0.0
    episode_length: int = 480  # steps (120 s at dt 0.25)
    backend: str = "kinematic"  # robot motion: "kinematic" (exact swept disc) | "mjx" (MuJoCo MJX rigid bodies)
    physics: PhysicsConfig = PhysicsConfig()  # the mjx backend's physical parameters (docs/mjx.md)

    def __post_init__(self):
        check_backend("ObjectSearch", self.backend, self.dt, self.physics)
        check_physics_used("ObjectSearch", self.backend, self.physics)
        for name in ("robot_radius", "max_speed", "max_turn", "max_pan_rate", "dt", "lidar_max_range",
                     "map_resolution", "camera_hfov", "camera_z", "camera_max_depth", "colour_spread",
                     "seam_object_size", "seam_min_pixels", "coverage_range", "classify_time", "crop_spacing",
                     "rec_n_scale", "rec_d_width"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ObjectSearch: {name} must be > 0, got {getattr(self, name)}")
        for name in ("max_pan", "similar_shift", "seam_near", "vp_min_move", "vp_min_turn", "w_fp", "step_penalty",
                     "rec_min_pixels", "rec_angle_power"):
            if getattr(self, name) < 0:
                raise ValueError(f"ObjectSearch: {name} must be >= 0, got {getattr(self, name)}")
        for name in ("similar_fraction", "rec_p_max", "rec_fp_rate", "rec_fp_base", "det_threshold"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"ObjectSearch: {name} must be in [0, 1], got {getattr(self, name)}")
        for name in ("bank_size", "substeps", "lidar_beams", "camera_width", "camera_height", "det_max",
                     "seam_rays", "coverage_rays", "obs_lidar", "crop", "episode_length", "det_min_size"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"ObjectSearch: {name} must be >= 1, got {getattr(self, name)}")
        if self.seam_rays < 2:
            raise ValueError("ObjectSearch: seam_rays must be >= 2")
        if self.lidar_beams % self.obs_lidar:
            raise ValueError(f"ObjectSearch: obs_lidar ({self.obs_lidar}) must divide lidar_beams ({self.lidar_beams})")
        if len(self.target_colours) != NUM_TARGETS or any(len(c) != 3 for c in self.target_colours):
            raise ValueError(f"ObjectSearch: target_colours must be {NUM_TARGETS} RGB triples, got {self.target_colours}")
        if not self.camera_hfov < math.pi or not -math.pi / 2 <= self.camera_pitch <= math.pi / 2:
            raise ValueError("ObjectSearch: camera_hfov must be < pi and camera_pitch in [-pi/2, pi/2]")
        if self.max_speed * self.dt / self.substeps > self.robot_radius:
            raise ValueError("ObjectSearch: max_speed * dt / substeps must not exceed robot_radius; raise substeps")
        if self.map_mode not in ("hard", "soft"):
            raise ValueError(f"ObjectSearch: map_mode must be 'hard' or 'soft' (the occupancy map's update form), "
                             f"got {self.map_mode!r}")
        if self.search_mode not in ("shared", "sequential"):
            raise ValueError(f"ObjectSearch: search_mode must be 'shared' or 'sequential', got {self.search_mode!r}")
        if int(self.rec_views) < 0 or self.rec_view_kappa < 0:
            raise ValueError("ObjectSearch: rec_views and rec_view_kappa must be >= 0")
        if not 0 < self.fuse_p_false < self.fuse_p_detect < 1 or not 0.5 < self.fuse_confidence < 1:
            raise ValueError("ObjectSearch: need 0 < fuse_p_false < fuse_p_detect < 1 and 0.5 < fuse_confidence < 1, got "
                             f"{self.fuse_p_false}, {self.fuse_p_detect}, {self.fuse_confidence}")
        if any(not 0 < float(h) < math.pi for h in self.fovea_hfovs):
            raise ValueError(f"ObjectSearch: fovea_hfovs must be zoom settings in (0, pi) radians, got {self.fovea_hfovs}")
        if self.fovea_width < 1 or self.fovea_height < 1 or not self.fovea_max_yaw >= 0 \
                or not 0 <= self.fovea_max_tilt <= math.pi / 2:
            raise ValueError("ObjectSearch: fovea_width / fovea_height must be >= 1, fovea_max_yaw >= 0 and "
                             "fovea_max_tilt in [0, pi/2]")
        if self.world != "apartment":
            raise ValueError(f"ObjectSearch: world must be 'apartment' (its first 3 objects are the candidates), "
                             f"got {self.world!r}")

    @property
    def fovea(self) -> bool:
        """Whether the env has a foveal camera (non-empty `fovea_hfovs`)."""
        return len(self.fovea_hfovs) > 0

    @property
    def action_size(self) -> int:
        """4, or 7 with a foveal camera (see the module docstring)."""
        return 7 if self.fovea else 4

    @property
    def classify_steps(self) -> int:
        """Steps a classification occupies: max(1, round(classify_time / dt))."""
        return max(1, int(round(self.classify_time / self.dt)))


@struct.dataclass
class ObjectSearchState:
    """pipeline_state of ObjectSearch (unbatched shapes; Hm x Wm = the map grid at map_resolution,
    B = lidar_beams, T = 3 targets, M = the world's object slots, h x w = camera pixels)."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> ObjectSearchState: ...

    world_id: jax.Array  # () int32 index into env.bank (env.world(state) gives the World)
    robot: rb.RobotState  # pose (3,) x, y metres / theta rad; velocity (2,); odom_pose (3,); collided ()
    pan: jax.Array  # () float32 camera pan relative to the heading, radians (counter-clockwise)
    key: jax.Array  # (2,) uint32 raw PRNG key
    step: jax.Array  # () int32 steps since reset
    t: jax.Array  # () float32 simulated seconds since reset (= step * dt)
    busy: jax.Array  # () int32 steps of the running classification left (0: free to move)
    ranges: jax.Array  # (B,) float32 last mapping-lidar scan, metres, beams at env.lidar_angles
    occupancy: mp.OccupancyGrid  # log_odds (Hm, Wm) float32 (0 unknown)
    coverage: cv.CoverageState  # counts (Hm, Wm) int32 camera sightings per cell, seen () int32
    seam: sm.SeamMaps  # colour, surface, on_plane (Hm, Wm) float32 in [0, 1], 0.5 unknown, low = attention
    depth: jax.Array  # (h, w) float32 last camera z-depth, metres (0 = nothing)
    rgb: jax.Array  # (h, w, 3) uint8 last camera image
    label: jax.Array  # (h, w) int32 last label image (object k: 2 + k)
    boxes: jax.Array  # (T, det_max, 4) float32 colour-detector boxes [x0, y0, x1, y1] in [0, 1] per model
    box_valid: jax.Array  # (T, det_max) bool
    models: jax.Array  # (T, 16, 16) float32 the known objects' rg colour models
    identified: jax.Array  # (T,) bool target t correctly recognised at least once
    false_positives: jax.Array  # () int32 reports without the real object
    viewpoints: jax.Array  # () int32 classifications at a new view (see the module docstring)
    classifications: jax.Array  # () int32 all classifications
    last_view: jax.Array  # (3,) float32 (x, y, gaze) of the last classification (far away at reset)
    last_present: jax.Array  # (T,) bool result of the last classification (active classes only)
    params: RecognitionConfig  # dynamic recognition parameters (vmappable)
    current: jax.Array  # () int32 target searched ("sequential"; T when all found; 0 in "shared")
    evidence: jax.Array  # (T, M) float32 fused log-odds of "object m is class t" (fusion)
    declared: jax.Array  # (T, M) bool hypotheses declared (fusion)
    view_label: jax.Array  # (hv, wv) int32 label image of the frame the last classification used
    physics: Any = None  # the mjx backend's `mjx.Data` (its `time` advances by dt per step); None when kinematic


class ObjectSearch(JaxRobotEnv):
    """Informed-search task: find three known objects in an apartment (see the module docstring)."""

    def __init__(self, config: ObjectSearchConfig = ObjectSearchConfig(), bank: WorldBank | None = None,
                 obj_class=None, obj_like=None, obj_views=None):
        """Build the env. By default the world bank comes from the `apartment` generator (recoloured, see
        the module docstring). A hand-built `bank` (WorldBank of N worlds with M object slots) may be
        given instead, with obj_class (N, M) int target class of each object (-1: none), obj_like
        (N, M) int class a distractor resembles (-1: none) and obj_views (N, M, K) characteristic
        viewing directions in radians (NaN: none; default none: view-independent recognition); its
        colours are used as they are."""
        super().__init__(config)
        c = config
        if bank is None:
            opts = dict(c.world_options)
            opts.update(num_candidates=NUM_TARGETS, num_targets=NUM_TARGETS)
            self.generator: Optional[Generator] = make_generator(c.world, robot_radius=c.robot_radius, **opts)
            self.bank, obj_class, obj_like = self._recolour(self.generator.bank(c.bank_size, c.bank_seed))
            n, m = obj_class.shape
            vrng = np.random.default_rng(c.bank_seed + 104729)
            obj_views = characteristic_views(vrng, n * m, int(c.rec_views)).reshape(n, m, int(c.rec_views))
        else:
            n, m = bank.worlds.obj_valid.shape
            obj_class = np.asarray(obj_class if obj_class is not None else np.full((n, m), -1), np.int32)
            obj_like = np.asarray(obj_like if obj_like is not None else np.full((n, m), -1), np.int32)
            if obj_class.shape != (n, m) or obj_like.shape != (n, m):
                raise ValueError(f"ObjectSearch: obj_class and obj_like must be ({n}, {m}), got "
                                 f"{obj_class.shape} and {obj_like.shape}")
            self.generator = None
            self.bank = bank
        self.obj_class = jnp.asarray(obj_class)  # (N, M) int32 target class of each object, -1 none
        self.obj_like = jnp.asarray(obj_like)  # (N, M) int32 class a look-alike distractor resembles, -1 none
        n, m = self.obj_class.shape
        ov = np.full((n, m, 0), np.nan, np.float32) if obj_views is None else np.asarray(obj_views, np.float32)
        if ov.ndim != 3 or ov.shape[:2] != (n, m):
            raise ValueError(f"ObjectSearch: obj_views must be ({n}, {m}, K) radians, got {ov.shape}")
        self.obj_views = device_array(np.nan_to_num(ov))  # (N, M, K) characteristic viewing directions, radians
        self.obj_views_valid = device_array(np.isfinite(ov))  # (N, M, K) bool
        wx, wy = self.bank.worlds.extent
        self.extent = (float(wx), float(wy))
        r = c.map_resolution
        self.map_shape = (int(math.ceil(wy / r - 1e-6)), int(math.ceil(wx / r - 1e-6)))
        self.lidar_angles = uniform_angles(c.lidar_beams)
        self.camera = Camera(width=c.camera_width, height=c.camera_height, hfov=c.camera_hfov, z=c.camera_z,
                             pitch=c.camera_pitch, max_depth=c.camera_max_depth,
                             max_primitives=c.camera_max_boxes or None, max_objects=c.camera_max_objects or None)
        self.seam_camera = sm.seam_camera_from(self.camera, near=c.seam_near, object_size=c.seam_object_size,
                                               min_pixels=c.seam_min_pixels)
        self.seam_params = sm.SeamParams(rays=c.seam_rays)
        self.cov_angles = uniform_angles(c.coverage_rays, c.camera_hfov)
        self.robot_params = rb.RobotParams(radius=c.robot_radius, max_speed=c.max_speed, max_turn=c.max_turn,
                                           dt=c.dt, substeps=c.substeps)
        self.physics = MjxScene(self.bank.worlds, c.robot_radius, c.physics) if c.backend == "mjx" else None
        self.models = jnp.stack([colour_model(jnp.asarray(col, jnp.float32), c.colour_spread)
                                 for col in c.target_colours])
        # the foveal camera: its Camera holds the widest zoom; yaw, pitch and hfov come at run time
        self.fovea_hfovs = jnp.asarray(c.fovea_hfovs if c.fovea else (c.camera_hfov,), jnp.float32)
        self.fovea_camera = Camera(width=c.fovea_width, height=c.fovea_height, hfov=float(max(c.fovea_hfovs)),
                                   z=c.camera_z, pitch=0.0, max_depth=c.camera_max_depth,
                                   max_primitives=c.camera_max_boxes or None,
                                   max_objects=c.camera_max_objects or None) if c.fovea else None

    @classmethod
    def from_world(cls, config: ObjectSearchConfig, world: World, starts, obj_class, obj_like=None,
                   obj_views=None) -> "ObjectSearch":
        """An env on one hand-built `World` (host): starts (S, 3) start poses (x, y, theta) metres /
        radians (resampled to the bank's 32), obj_class (M,) target class of each object slot (-1:
        none), obj_like (M,) class a look-alike distractor resembles (-1: none; default none),
        obj_views (M, K) characteristic viewing directions in radians (NaN: none; default: none,
        view-independent). The world's own colours are used; `obj_target` is set from obj_class."""
        starts = np.asarray(starts, np.float32).reshape(-1, 3)
        if len(starts) == 0:
            raise ValueError("ObjectSearch.from_world: need at least one start pose")
        m = world.num_objects
        obj_class = np.asarray(obj_class, np.int32).reshape(-1)
        obj_like = np.full(m, -1, np.int32) if obj_like is None else np.asarray(obj_like, np.int32).reshape(-1)
        if obj_class.shape != (m,) or obj_like.shape != (m,):
            raise ValueError(f"ObjectSearch.from_world: obj_class and obj_like must be ({m},), got "
                             f"{obj_class.shape} and {obj_like.shape}")
        world = world.replace(obj_target=jnp.asarray((obj_class >= 0) & np.asarray(world.obj_valid)))
        idx = np.arange(NUM_STARTS) % len(starts)
        bank = WorldBank(worlds=stack_worlds([world]), starts=jnp.asarray(starts[idx][None]),
                         heading_jitter=jnp.float32(0.0), position_jitter=jnp.float32(0.0),
                         robot_radius=config.robot_radius)
        ov = None if obj_views is None else np.asarray(obj_views, np.float32).reshape(m, -1)[None]
        return cls(config, bank=bank, obj_class=obj_class[None], obj_like=obj_like[None], obj_views=ov)

    # ------------------------------------------------------------------ world bank
    def _recolour(self, bank: WorldBank):
        """Host: the bank with target / distractor colours set; (bank, obj_class (N, M), obj_like (N, M))."""
        c = self.config
        rng = np.random.default_rng(c.bank_seed + 7919)
        col = np.array(bank.worlds.obj_color)
        valid = np.array(bank.worlds.obj_valid)
        n, m = valid.shape
        targets = [tuple(int(v) for v in t) for t in c.target_colours]
        tch = [_chroma(t) for t in targets]
        far = [p for p in _PALETTE if min(np.linalg.norm(_chroma(p) - q) for q in tch) >= 0.12]
        obj_class = np.full((n, m), -1, np.int32)
        obj_like = np.full((n, m), -1, np.int32)
        for i in range(n):
            for k in range(m):
                if not valid[i, k]:
                    continue
                if k < NUM_TARGETS:
                    col[i, k] = targets[k]
                    obj_class[i, k] = k
                elif rng.random() < c.similar_fraction:
                    t = int(rng.integers(NUM_TARGETS))
                    base = np.asarray(targets[t], np.float64)
                    s = base.sum()
                    ang = rng.uniform(0, 2 * np.pi)
                    r, g = tch[t] + c.similar_shift * np.array([np.cos(ang), np.sin(ang)])
                    rgb = np.clip(np.array([r, g, 1.0 - r - g]) * s, 0, 255)
                    col[i, k] = np.round(rgb)
                    obj_like[i, k] = t
                else:
                    col[i, k] = far[int(rng.integers(len(far)))]
        target = (obj_class >= 0) & valid
        worlds = bank.worlds.replace(obj_color=jnp.asarray(col.astype(np.uint8)), obj_target=jnp.asarray(target))
        return bank.replace(worlds=worlds), obj_class, obj_like

    # ------------------------------------------------------------------ interface
    @property
    def observation_spec(self) -> specs.BoundedArray:
        """(5 + obs_lidar + 5 T + 2 crop^2 + 2,) float32 (layout in the module docstring): every entry in
        [0, 1] except cos / sin theta and pan / max_pan in [-1, 1] and the elapsed-time fraction in
        [0, inf) (it passes 1 only when an episode runs past episode_length without truncation)."""
        c = self.config
        lo = [0.0, 0.0, -1.0, -1.0, -1.0] + [0.0] * (c.obs_lidar + 5 * NUM_TARGETS + 2 * c.crop * c.crop) + [0.0, 0.0]
        hi = [1.0] * (len(lo) - 1) + [math.inf]
        return specs.BoundedArray((len(lo),), jnp.float32, lo, hi, name="observation")

    @property
    def action_spec(self) -> specs.BoundedArray:
        """(4,) float32 in [-1, 1]: linear speed, turn rate, camera pan rate, classify trigger; (7,) with a
        foveal camera: then fovea yaw, pitch and zoom (see the module docstring)."""
        return specs.BoundedArray((self.config.action_size,), jnp.float32, -1.0, 1.0, name="action")

    def default_params(self) -> RecognitionConfig:
        """The config's recognition parameters as a `RecognitionConfig` pytree."""
        return self.config_params(self.config)

    @staticmethod
    def config_params(config: ObjectSearchConfig) -> RecognitionConfig:
        """The dynamic recognition parameters of a config, as `RecognitionConfig` (hfov from the camera)."""
        c = config
        return RecognitionConfig(hfov=c.camera_hfov, p_max=c.rec_p_max, n_scale=c.rec_n_scale,
                                 min_pixels=c.rec_min_pixels, d_half=c.rec_d_half, d_width=c.rec_d_width,
                                 angle_power=c.rec_angle_power, fp_rate=c.rec_fp_rate, fp_base=c.rec_fp_base,
                                 view_kappa=c.rec_view_kappa)

    def viewer_beams(self, ps: ObjectSearchState) -> tuple[jax.Array, jax.Array]:
        """The mapping lidar: (angles (lidar_beams,) radians, last ranges (lidar_beams,) metres)."""
        return self.lidar_angles, ps.ranges

    def world(self, ps: ObjectSearchState) -> World:
        """The World of an episode (unbatched state), with the objects where the physics has them."""
        w = self.bank.world(ps.world_id)
        if self.physics is None:
            return w
        return self.physics.world(w, ps.physics, ps.world_id)

    def masks(self, ps: ObjectSearchState):
        """(object_ids (M,) int32 labels, target_mask (T, M) bool, similar_mask (T, M) bool) of the episode."""
        world = self.world(ps)
        m = world.num_objects
        ids = jnp.where(world.obj_valid, 2 + jnp.arange(m, dtype=jnp.int32), -2)
        t = jnp.arange(NUM_TARGETS, dtype=jnp.int32)[:, None]
        return ids, self.obj_class[ps.world_id][None, :] == t, self.obj_like[ps.world_id][None, :] == t

    def occupancy_prob(self, ps: ObjectSearchState) -> jax.Array:
        """(Hm, Wm) float32 occupancy probability (exactly 0.5 where unknown)."""
        return mp.occupancy_probability(ps.occupancy)

    # ------------------------------------------------------------------ sensing
    def _active(self, current):
        """(T,) bool classes being searched: all ("shared") or the current one ("sequential")."""
        if self.config.search_mode == "shared":
            return jnp.ones((NUM_TARGETS,), bool)
        return jnp.arange(NUM_TARGETS) == current

    def _sense(self, world: World, pose, pan, occ_grid, coverage, seam, active):
        """Lidar + occupancy, camera + detector (models `active` (T,) only) + surfaces + SeAM, coverage
        at `pose` with camera `pan`."""
        c = self.config
        ranges = lidar(world, pose, self.lidar_angles, c.lidar_max_range)
        occ_grid = mp.update(occ_grid, pose, ranges, self.lidar_angles, c.lidar_max_range, mode=c.map_mode)
        frame = render(world, pose, self.camera, yaw=pan)
        boxes, bvalid = detect_models(frame.rgb, self.models, threshold=c.det_threshold, max_detections=c.det_max,
                                      min_size=c.det_min_size)
        bvalid = bvalid & active[:, None]
        boxes = jnp.where(bvalid[..., None], boxes, 0.0)
        srf = horizontal_surfaces(frame.depth, self.camera, pose, yaw=pan)
        scam = self.seam_camera.replace(yaw=pan)
        seam = sm.seam_update(seam, mp.occupancy_probability(occ_grid), pose, boxes.reshape(-1, 4),
                              bvalid.reshape(-1), srf.xyz.reshape(-1, 3), srf.mask.reshape(-1),
                              srf.valid.reshape(-1), scam, c.map_resolution, self.seam_params)
        gaze = pose.at[2].add(pan)
        cranges = lidar(world, gaze, self.cov_angles, c.coverage_range)
        coverage = cv.update(coverage, gaze, cranges, self.cov_angles, c.coverage_range)
        return ranges, occ_grid, coverage, seam, frame, boxes, bvalid

    def _crop(self, grid, pose):
        """(crop, crop) nearest-cell samples of `grid` (Hm, Wm) around the robot, rows along the heading
        (0.5 outside the map)."""
        c = self.config
        h, w = grid.shape
        o = (jnp.arange(c.crop, dtype=jnp.float32) - (c.crop - 1) / 2) * c.crop_spacing
        fwd, left = o[:, None], o[None, :]
        cs, sn = jnp.cos(pose[2]), jnp.sin(pose[2])
        x = pose[0] + fwd * cs - left * sn
        y = pose[1] + fwd * sn + left * cs
        i, j = world_to_cell(jnp.stack([x, y], -1), c.map_resolution)
        inside = (i >= 0) & (i < h) & (j >= 0) & (j < w)
        return jnp.where(inside, grid[jnp.clip(i, 0, h - 1), jnp.clip(j, 0, w - 1)], 0.5)

    def _obs(self, ps: ObjectSearchState) -> jax.Array:
        c = self.config
        p = ps.robot.pose
        best = ps.boxes[:, 0, :]  # (T, 4) strongest detection per model
        stride = c.lidar_beams // c.obs_lidar
        parts = [jnp.stack([p[0] / self.extent[0], p[1] / self.extent[1], jnp.cos(p[2]), jnp.sin(p[2]),
                            ps.pan / max(c.max_pan, 1e-6)]),
                 ps.ranges[::stride] / c.lidar_max_range,
                 jnp.concatenate([best, ps.identified[:, None].astype(jnp.float32)], -1).reshape(-1),
                 self._crop(mp.occupancy_probability(ps.occupancy), p).reshape(-1),
                 self._crop(ps.seam.on_plane, p).reshape(-1),
                 jnp.stack([ps.busy.astype(jnp.float32) / c.classify_steps,
                            ps.t / (c.episode_length * c.dt)])]
        return jnp.concatenate(parts).astype(jnp.float32)

    def _metrics(self, ps: ObjectSearchState, success, collision, overflow):
        return {"correct": jnp.sum(ps.identified).astype(jnp.float32),
                "false_positives": ps.false_positives.astype(jnp.float32),
                "viewpoints": ps.viewpoints.astype(jnp.float32),
                "classifications": ps.classifications.astype(jnp.float32),
                "coverage": ps.coverage.fraction,
                "t": ps.t.astype(jnp.float32), "success": success, "collision": collision,
                "overflow": overflow}

    # ------------------------------------------------------------------ reset / step
    def reset(self, rng, params: RecognitionConfig | None = None, world_id=None) -> State:
        """A fresh episode: world and start pose drawn by `rng` (or world `world_id` () int of the bank
        with a start pose drawn by `rng`). params: recognition parameters (default `default_params()`)."""
        c = self.config
        key = raw_key(rng)
        key, k_world = jax.random.split(key)
        if params is None:
            params = self.default_params()
        params = jax.tree_util.tree_map(lambda v: jnp.asarray(v, jnp.float32), params)
        wid, pose = self.bank.sample(k_world)
        if world_id is not None:
            wid = jnp.asarray(world_id, jnp.int32) % self.bank.size
            s = jax.random.randint(jax.random.fold_in(k_world, 1), (), 0, self.bank.starts.shape[1])
            pose = self.bank.starts[wid, s]
        world = self.bank.world(wid)
        pan = jnp.zeros((), jnp.float32)
        # the lidar scan is mapped at reset; the first camera frame (and its detections, SeAM and
        # coverage votes) comes with the first step, so reset does not compile the camera pipeline
        ranges = lidar(world, pose, self.lidar_angles, c.lidar_max_range)
        occ = mp.update(mp.init(self.map_shape, c.map_resolution), pose, ranges, self.lidar_angles,
                        c.lidar_max_range, mode=c.map_mode)
        cov, seam = cv.init(self.map_shape, c.map_resolution), sm.init_seam(self.map_shape)
        hw = (c.camera_height, c.camera_width)
        frame = Frame(depth=jnp.zeros(hw, jnp.float32), label=jnp.full(hw, -1, jnp.int32),
                      rgb=jnp.zeros(hw + (3,), jnp.uint8), overflow=jnp.zeros((), bool))
        boxes = jnp.zeros((NUM_TARGETS, c.det_max, 4), jnp.float32)
        bvalid = jnp.zeros((NUM_TARGETS, c.det_max), bool)
        ps = ObjectSearchState(
            world_id=wid, robot=rb.init_robot(pose), pan=pan, key=key, step=jnp.zeros((), jnp.int32),
            t=jnp.zeros((), jnp.float32), busy=jnp.zeros((), jnp.int32), ranges=ranges, occupancy=occ, coverage=cov,
            seam=seam, depth=frame.depth, rgb=frame.rgb, label=frame.label, boxes=boxes, box_valid=bvalid,
            models=self.models, identified=jnp.zeros((NUM_TARGETS,), bool), false_positives=jnp.zeros((), jnp.int32),
            viewpoints=jnp.zeros((), jnp.int32), classifications=jnp.zeros((), jnp.int32),
            last_view=jnp.full((3,), 1e6, jnp.float32), last_present=jnp.zeros((NUM_TARGETS,), bool), params=params,
            current=jnp.zeros((), jnp.int32), evidence=jnp.zeros((NUM_TARGETS, world.num_objects), jnp.float32),
            declared=jnp.zeros((NUM_TARGETS, world.num_objects), bool),
            view_label=jnp.full((c.fovea_height, c.fovea_width) if c.fovea else hw, -1, jnp.int32),
            physics=None if self.physics is None else self.physics.init(wid, pose, world.obj_xy))
        zero = jnp.zeros((), jnp.float32)
        return State(pipeline_state=ps, obs=self._obs(ps), reward=zero, done=zero,
                     metrics=self._metrics(ps, zero, zero, zero), info={"t": ps.step})

    def _view(self, world: World, ps: ObjectSearchState, a):
        """The frame a classification uses: (label, depth, recognition params, gaze radians). The
        peripheral frame, or with a foveal camera the foveal frame at the aim of action `a` (7,)."""
        c = self.config
        pose = ps.robot.pose
        if not c.fovea:
            return ps.label, ps.depth, ps.params, pose[2] + ps.pan
        nz = len(c.fovea_hfovs)
        yaw = a[4] * c.fovea_max_yaw
        pitch = a[5] * c.fovea_max_tilt
        zi = jnp.clip(jnp.round((a[6] + 1.0) / 2.0 * (nz - 1)), 0, nz - 1).astype(jnp.int32)
        hfov = self.fovea_hfovs[zi]
        cam = self.fovea_camera
        assert cam is not None  # built whenever c.fovea
        fr = render(world, pose, cam, yaw=yaw, pitch=pitch, hfov=hfov)
        return fr.label, fr.depth, ps.params.replace(hfov=hfov), pose[2] + yaw

    def _outcome(self, ps: ObjectSearchState, rec, trigger, active, tmask, smask, params):
        """(identified (T,), new false positives () int32, evidence (T, M), declared (T, M)) after a
        classification `rec` (see the module docstring: without / with fusion)."""
        c = self.config
        if not c.fusion:
            ok = trigger & active & rec.correct
            n_fp = jnp.where(trigger, jnp.sum(rec.false_classes & active), 0).astype(jnp.int32)
            return ps.identified | ok, n_fp, ps.evidence, ps.declared
        m = tmask.shape[1]
        l_hit = math.log(c.fuse_p_detect / c.fuse_p_false)
        l_miss = math.log((1.0 - c.fuse_p_detect) / (1.0 - c.fuse_p_false))
        thr = math.log(c.fuse_confidence / (1.0 - c.fuse_confidence))
        true_m = jnp.argmax(jnp.where(tmask, rec.p_object[None, :], -1.0), axis=1)
        false_m = jnp.argmax(jnp.where(smask, rec.q_object[None, :], -1.0), axis=1)
        has_false = jnp.any(smask & (rec.q_object[None, :] > 0), axis=1)
        rep_m = jnp.where(rec.correct, true_m, false_m)
        rep_ok = trigger & active & (rec.correct | (rec.false_classes & has_false))
        hit = (jnp.arange(m)[None, :] == rep_m[:, None]) & rep_ok[:, None]  # (T, M)
        inview = rec.pixels >= params.min_pixels
        miss = trigger & active[:, None] & inview[None, :] & ~hit
        evidence = ps.evidence + jnp.where(hit, l_hit, 0.0) + jnp.where(miss, l_miss, 0.0)
        new = (evidence >= thr) & ~ps.declared
        identified = ps.identified | jnp.any(new & tmask, axis=1)
        n_fp = jnp.sum(new & ~tmask).astype(jnp.int32)
        return identified, n_fp, evidence.astype(jnp.float32), ps.declared | new

    def step(self, state: State, action) -> State:
        c = self.config
        ps: ObjectSearchState = state.pipeline_state
        a = rb.sanitize_action(jnp.reshape(jnp.asarray(action, jnp.float32), (c.action_size,)))
        key, k_cls = jax.random.split(ps.key)
        world = self.world(ps)
        free = ps.busy == 0
        trigger = free & (a[3] > 0)
        still = ~free | trigger
        # classification of the current frame (taken at the current pose: the robot has not moved)
        ids, tmask, smask = self.masks(ps)
        active = self._active(ps.current)
        vlabel, vdepth, params, gaze = self._view(world, ps, a)
        views = (ps.robot.pose[:2], world.obj_xy, self.obj_views[ps.world_id], self.obj_views_valid[ps.world_id])
        rec = classify(vlabel, vdepth, ids, tmask, smask, params, k_cls, views=views)
        identified, n_fp, evidence, declared = self._outcome(ps, rec, trigger, active, tmask, smask, params)
        new_ok = identified & ~ps.identified
        current = ps.current
        if c.search_mode == "sequential":
            current = jnp.where(jnp.all(identified), NUM_TARGETS, jnp.argmax(~identified)).astype(jnp.int32)
        switched = current != ps.current
        seam = ps.seam
        half = jnp.full_like(seam.colour, 0.5)
        seam = seam.replace(colour=jnp.where(switched, half, seam.colour),
                            on_plane=jnp.where(switched, half, seam.on_plane))
        moved = jnp.hypot(ps.robot.pose[0] - ps.last_view[0], ps.robot.pose[1] - ps.last_view[1])
        turned = jnp.abs(rb.wrap_angle(gaze - ps.last_view[2]))
        new_vp = trigger & ((moved > c.vp_min_move) | (turned > c.vp_min_turn))
        last_view = jnp.where(trigger, jnp.stack([ps.robot.pose[0], ps.robot.pose[1], gaze]), ps.last_view)
        busy = jnp.where(trigger, c.classify_steps - 1, jnp.maximum(ps.busy - 1, 0)).astype(jnp.int32)
        # motion
        drive = jnp.where(still, 0.0, a[:2])
        physics = ps.physics
        if self.physics is None:
            robot = rb.step_robot(world, ps.robot, drive, self.robot_params)
        else:
            robot, physics, world = self.physics.drive(physics, ps.world_id, world, ps.robot, drive,
                                                       self.robot_params)
        pan = jnp.where(still, ps.pan, jnp.clip(ps.pan + a[2] * c.max_pan_rate * c.dt, -c.max_pan, c.max_pan))
        ranges, occ, cov, seam, frame, boxes, bvalid = self._sense(world, robot.pose, pan, ps.occupancy,
                                                                   ps.coverage, seam, self._active(current))
        step = ps.step + 1
        ps = ps.replace(robot=robot, pan=pan.astype(jnp.float32), key=key, step=step,
                        t=(step.astype(jnp.float32) * c.dt), busy=busy, ranges=ranges, occupancy=occ, coverage=cov,
                        seam=seam, depth=frame.depth, rgb=frame.rgb, label=frame.label, boxes=boxes,
                        box_valid=bvalid, identified=identified, false_positives=ps.false_positives + n_fp,
                        viewpoints=ps.viewpoints + new_vp.astype(jnp.int32),
                        classifications=ps.classifications + trigger.astype(jnp.int32), last_view=last_view,
                        last_present=jnp.where(trigger, rec.present & active, ps.last_present),
                        current=current, evidence=evidence, declared=declared,
                        view_label=jnp.where(trigger, vlabel, ps.view_label), physics=physics)
        reward = (c.w_correct * jnp.sum(new_ok) - c.w_fp * n_fp - c.step_penalty).astype(jnp.float32)
        success = jnp.all(identified).astype(jnp.float32)
        metrics = {**state.metrics, **self._metrics(ps, success, robot.collided.astype(jnp.float32),
                                                    frame.overflow.astype(jnp.float32))}
        return state.replace(pipeline_state=ps, obs=self._obs(ps), reward=reward, done=success, metrics=metrics,
                             info={**state.info, "t": ps.step})

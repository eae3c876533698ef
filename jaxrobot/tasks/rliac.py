"""The RL-IAC simulation shared by `jaxrobot experiment rliac`, `rliac-ppo` and the
`SaliencyExploration` env (Craye, Filliat, Goudou, IROS 2016).

`RliacSimConfig` holds the world, region graph, camera, frame bank, meta-learner and learner
settings. From it: the office world and its navigation graph of regions (`build_world`), the frame
bank rendered and depth-segmented once (`build_bank`, `render_frames`), and one action of one robot
(`make_act`: a move costs its displacement time, *learn* draws a frame of the current region,
records the region error Err = 1 - F1 against the depth segmentation (Eq. 2) in the meta-learner
and updates the online saliency learner). `progress_of` gives the learning progress per region.

Fidelity to the paper (each a config field; the paper's reading is the default):

* segmentation (`seg_remove_supports=False`): Sec. II-A.2's rule, the floor and the walls are
  removed and the remaining 3D clusters of 10-150 cm are salient (`segment_depth` with
  `remove_supports=False`; True also removes table tops and shelves);
* ground truth (`ground_truth="interest"`): the objects of interest are what that rule is meant to
  find, elements of 10-150 cm standing on the floor or a support: the objects and the furniture
  pieces of that size (`interest_boxes`: cabinets, small tables), per pixel `interest_ids`;
  "objects" scores against the small objects alone;
* the learner (`learner="ferns"`, `memory_kind="reservoir"`): a random-fern ensemble whose leaf
  counts hold every sample since the start (the paper retrains an online random forest on all
  samples), and a memory that is a uniform reservoir sample of the whole run for the gradient
  learners (`logistic`, `mlp`);
* the frame bank (`bank_poses="spread"`): `frames_per_region` poses spread across each region
  (`spread_poses`: farthest-point positions, stratified headings), as the paper's frames covered
  every position of its recorded sequence.

Every function takes a `RliacSimConfig` (or any object with its fields): the experiment's
`RliacConfig` and the env's `SaliencyExplorationConfig` both embed one as their `sim` field.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any
import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from .._errors import ConfigError
from ..curiosity import LearnerConfig, frame_errors, learner_learn, meta_record, region_progress
from ..perception.features import rgb_features
from ..perception.proposals import segboxes_xyxy
from ..perception.segmentation import SegConfig, backproject, segment_depth
from ..planning.regions import LEARN, office_regions, sample_pose
from ..sensors.camera import Camera, render
from ..worlds.generators import Office

__all__ = ["RliacSimConfig", "Act", "camera_of", "seg_config", "learner_config", "build_world",
           "interest_boxes", "interest_ids", "render_frames", "frame_key", "pose_sampler", "spread_poses", "build_bank",
           "progress_of", "make_act"]


@dataclasses.dataclass(frozen=True)
class RliacSimConfig:
    """World, regions, camera, frames, meta-learner and learner of the RL-IAC simulation (defaults:
    the experiment's 2-core CPU size)."""

    world_seed: int = 0
    # regions / navigation graph
    regions: str = "graph"  # graph (the paper's Fig. 2: a few bases per area) | grid | rooms
    bases_per_area: int = 4  # graph: bases per area (x num_orientations regions)
    cell_size: float = 2.0  # metres (grid)
    num_orientations: int = 2
    distance: str = "euclidean"  # euclidean | wavefront
    speed: float = 0.3  # m/s
    turn_speed: float = 0.5  # rad/s
    learn_time: float = 1.0  # s
    # frames
    frames_per_region: int = 50  # 0: render and segment live at every learn action
    bank_poses: str = "spread"  # spread (farthest-point positions, stratified headings) | random
    camera_width: int = 64
    camera_height: int = 48
    camera_hfov: float = 1.0  # radians (Kinect: 57 deg)
    camera_z: float = 1.0  # metres (the paper's Kinect at 1 m)
    camera_pitch: float = -0.35  # radians, tilted down
    camera_max_depth: float = 6.0  # metres
    # segmentation and ground truth
    seg_remove_supports: bool = False  # False: the paper's rule, floor and walls removed only
    ground_truth: str = "interest"  # interest (objects + furniture of 10-150 cm) | objects
    # meta-learner
    tau: int = 10
    rmax_samples: int = 3
    rmax_value: float = 1.0
    smooth: int = 0
    history: int = 16
    # learner
    learner: str = "ferns"  # ferns (random-fern ensemble, the paper's tree family) | logistic | mlp
    trees: int = 32  # ferns
    tree_depth: int = 12  # ferns: 2^12 leaves each
    balance: bool = True  # draw a frame's samples half salient / half not salient
    random_features: int = 128  # logistic
    memory_kind: str = "reservoir"  # reservoir (uniform over the whole run) | ring (the newest samples)
    memory: int = 16384  # samples; ~64 frames' worth, a uniform sample of every frame learnt
    samples_per_learn: int = 256
    steps_per_learn: int = 8
    batch_size: int = 128
    lr: float = 0.01
    threshold: float = 0.5

    def validate(self, where: str = "RliacSimConfig"):
        """Raise ConfigError naming the first impossible value (`where` prefixes the field name)."""
        check_sim(self, where)


def check_sim(cfg, where: str) -> None:
    """ConfigError naming `where.field` for the first impossible `RliacSimConfig` field of `cfg`."""
    for name in ("num_orientations", "bases_per_area", "camera_width", "camera_height", "tau", "history", "memory",
                 "samples_per_learn", "batch_size", "trees", "tree_depth"):
        if getattr(cfg, name) < 1:
            raise ConfigError(f"{where}.{name} must be >= 1, got {getattr(cfg, name)}")
    for name in ("cell_size", "speed", "turn_speed", "learn_time", "camera_max_depth", "lr"):
        if not getattr(cfg, name) > 0:
            raise ConfigError(f"{where}.{name} must be > 0, got {getattr(cfg, name)}")
    if cfg.frames_per_region < 0:
        raise ConfigError(f"{where}.frames_per_region must be >= 0, got {cfg.frames_per_region}")
    if cfg.bank_poses not in ("spread", "random"):
        raise ConfigError(f"{where}.bank_poses must be 'spread' or 'random', got {cfg.bank_poses!r}")
    if cfg.ground_truth not in ("interest", "objects"):
        raise ConfigError(f"{where}.ground_truth must be 'interest' or 'objects', got {cfg.ground_truth!r}")
    if cfg.regions not in ("graph", "grid", "rooms"):
        raise ConfigError(f"{where}.regions must be 'graph', 'grid' or 'rooms', got {cfg.regions!r}")
    if cfg.distance not in ("euclidean", "wavefront"):
        raise ConfigError(f"{where}.distance must be 'euclidean' or 'wavefront', got {cfg.distance!r}")
    if cfg.learner not in ("ferns", "logistic", "mlp"):
        raise ConfigError(f"{where}.learner must be 'ferns', 'logistic' or 'mlp', got {cfg.learner!r}")
    if cfg.memory_kind not in ("reservoir", "ring"):
        raise ConfigError(f"{where}.memory_kind must be 'reservoir' or 'ring', got {cfg.memory_kind!r}")
    if cfg.tree_depth > 16:
        raise ConfigError(f"{where}.tree_depth must be <= 16, got {cfg.tree_depth}")
    if not 0.0 <= cfg.threshold <= 1.0:
        raise ConfigError(f"{where}.threshold must be in [0, 1], got {cfg.threshold}")
    if cfg.history < cfg.tau + max(cfg.smooth, 1):
        raise ConfigError(f"{where}.history ({cfg.history}) must be >= tau + max(smooth, 1) "
                          f"({cfg.tau + max(cfg.smooth, 1)})")
    if cfg.samples_per_learn > cfg.memory:
        raise ConfigError(f"{where}.samples_per_learn must be <= memory")
    if cfg.learner == "ferns" and cfg.memory < 3 * cfg.samples_per_learn:
        raise ConfigError(f"{where}.memory must be >= 3 x samples_per_learn for the ferns' warm-up")


def camera_of(cfg) -> Camera:
    """The robot's camera (pixels, radians, metres) of a sim config."""
    return Camera(width=cfg.camera_width, height=cfg.camera_height, hfov=cfg.camera_hfov, z=cfg.camera_z,
                  pitch=cfg.camera_pitch, max_depth=cfg.camera_max_depth)


def learner_config(cfg) -> LearnerConfig:
    """The online saliency learner's `LearnerConfig` of a sim config."""
    return LearnerConfig(kind=cfg.learner, random_features=cfg.random_features, memory=cfg.memory,
                         memory_kind=cfg.memory_kind, num_trees=cfg.trees, depth=cfg.tree_depth, warmup=3,
                         balance=cfg.balance, samples_per_learn=cfg.samples_per_learn,
                         steps_per_learn=cfg.steps_per_learn, batch_size=cfg.batch_size, lr=cfg.lr)


def build_world(cfg):
    """Host: (World, Regions) of the simulation: the `Office` world of `world_seed` and its graph."""
    world, _ = Office().make(cfg.world_seed)
    kw = dict(num_orientations=cfg.num_orientations, speed=cfg.speed, turn_speed=cfg.turn_speed,
              learn_time=cfg.learn_time, distance=cfg.distance, seed=cfg.world_seed)
    if cfg.regions == "grid":
        kw["cell_size"] = cfg.cell_size
    if cfg.regions == "graph":
        kw["bases_per_area"] = cfg.bases_per_area
    return world, office_regions(world, kind=cfg.regions, **kw)


def seg_config(cfg) -> SegConfig:
    """The depth segmentation's `SegConfig` of a sim config (the paper's rule unless
    `seg_remove_supports`)."""
    return SegConfig(remove_supports=bool(cfg.seg_remove_supports))


def interest_boxes(seg: SegConfig | None = None) -> np.ndarray:
    """(F, 5) float32 [x0, y0, x1, y1, height] metres of the `Office` furniture pieces that are objects
    of interest: metric size max(hypot(dx, dy), height) within [seg.min_size, seg.max_size]
    (10-150 cm, the paper's salient elements): small cabinets, tables; not desks, benches, shelves."""
    seg = SegConfig() if seg is None else seg
    out = []
    for _, _, (x0, y0, x1, y1), h, _, _ in Office().furniture():
        size = max(math.hypot(x1 - x0, y1 - y0), h)
        if float(seg.min_size) <= size <= float(seg.max_size):
            out.append((x0, y0, x1, y1, h))
    return np.asarray(out, np.float32).reshape(-1, 5)


def interest_ids(depth, label, pose, cam: Camera, boxes, num_objects: int, tol: float = 0.03) -> jax.Array:
    """Ground truth of the objects of interest of one frame: (H, W) int32 id map, 2 + k for object k
    (the renderer's label), 2 + num_objects + f for a pixel of furniture piece f of `boxes` ((F, 5)
    [x0, y0, x1, y1, height] metres, `interest_boxes`: the structure pixel's 3D point, from the
    z-depth (H, W) metres and the pose [x, y, theta], lies within `tol` metres of the piece's
    block), else the label (0 floor, 1 structure, -1 nothing)."""
    p = backproject(depth, cam)  # camera-foot gravity frame: x forward, y left, z up
    c, s_ = jnp.cos(pose[2]), jnp.sin(pose[2])
    wx = pose[0] + c * p[..., 0] - s_ * p[..., 1]
    wy = pose[1] + s_ * p[..., 0] + c * p[..., 1]
    b = jnp.asarray(boxes, jnp.float32)
    if b.shape[0] == 0:
        return jnp.asarray(label, jnp.int32)
    inside = ((wx[..., None] >= b[:, 0] - tol) & (wx[..., None] <= b[:, 2] + tol) & (wy[..., None] >= b[:, 1] - tol)
              & (wy[..., None] <= b[:, 3] + tol) & (p[..., 2:3] <= b[:, 4] + tol))  # (H, W, F)
    hit = inside.any(-1) & (label == 1) & (depth > 0)
    return jnp.where(hit, 2 + num_objects + jnp.argmax(inside, -1), label).astype(jnp.int32)


def render_frames(world, cam: Camera, poses, chunk: int = 128, seg: SegConfig | None = None, boxes=None):
    """Host loop over chunks of poses (N, 3) [x m, y m, theta rad]: (rgb (N, H, W, 3) uint8, seg
    classes (N, H, W) int8, label (N, H, W) int32, SegBoxes (N, K, 4) int32 [x0, y0, x1, y1]
    pixels, SegBox valid (N, K) bool, ground truth of interest (N, H, W) int32 `interest_ids` with
    `boxes` (default `interest_boxes(seg)`)). `seg`: the segmentation's `SegConfig` (default
    `SegConfig()`)."""
    seg = SegConfig() if seg is None else seg
    boxes = interest_boxes(seg) if boxes is None else np.asarray(boxes, np.float32)
    m = int(world.obj_xy.shape[0])

    @jax.jit
    def one(p):
        f = render(world, p, cam)
        sg = segment_depth(f.depth, cam, seg)
        gt = jax.vmap(lambda d, lab, q: interest_ids(d, lab, q, cam, boxes, m))(f.depth, f.label, p)
        return f.rgb, sg.classes.astype(jnp.int8), f.label, segboxes_xyxy(sg.boxes), sg.box_valid, gt

    n = poses.shape[0]
    pad = (-n) % chunk
    pp = jnp.concatenate([poses, jnp.repeat(poses[-1:], pad, 0)]) if pad else poses
    outs = [one(pp[i:i + chunk]) for i in range(0, n + pad, chunk)]
    return tuple(np.concatenate([np.asarray(o[k]) for o in outs])[:n] for k in range(6))


def frame_key(cfg) -> jax.Array:
    """The PRNG key of the frame poses (bank and evaluation set) of a sim config."""
    return jax.random.PRNGKey(cfg.world_seed + 7919)


def pose_sampler(regions):
    """Jitted `draw(regions (N,) int32, keys (N, 2)) -> (N, 3)` random poses in the given regions."""
    return jax.jit(jax.vmap(lambda r, k: sample_pose(regions, r, k)))


def spread_poses(regions, n: int, seed: int = 0) -> np.ndarray:
    """Host: (R, n, 3) poses [x m, y m, theta rad] spread across each region: positions by
    farthest-point sampling over the region's stored floor points (`regions.samples`; the first one
    at random, each next one the point farthest from those chosen; after all P points the order
    repeats) and headings stratified over the orientation bin (the n strata of the bin in random
    order, a uniform heading within each)."""
    if n < 1:
        raise ValueError(f"spread_poses: n must be >= 1, got {n}")
    rng = np.random.default_rng(seed)
    pts = np.asarray(regions.samples, np.float64)
    th, half = np.asarray(regions.theta, np.float64), np.asarray(regions.theta_half, np.float64)
    r, p = regions.num_regions, pts.shape[1]
    out = np.zeros((r, n, 3), np.float32)
    for i in range(r):
        order = [int(rng.integers(p))]
        d = np.linalg.norm(pts[i] - pts[i, order[0]], axis=1)
        while len(order) < min(n, p):
            j = int(np.argmax(d))
            order.append(j)
            d = np.minimum(d, np.linalg.norm(pts[i] - pts[i, j], axis=1))
        idx = np.resize(np.asarray(order), n)
        strata = (rng.permutation(n) + rng.random(n)) / n  # in [0, 1), one per stratum
        out[i, :, :2] = pts[i, idx]
        out[i, :, 2] = th[i] + (2.0 * strata - 1.0) * half[i]
    return out


def build_bank(cfg, world, regions):
    """Host: the frame bank {rgb (R, F, H, W, 3) uint8, seg (R, F, H, W) int8, label (R, F, H, W),
    interest (R, F, H, W) int32 (`interest_ids`), pose (R, F, 3) [x m, y m, theta rad]}
    (F = frames_per_region; poses `spread_poses` or, with bank_poses='random', `sample_pose`), or
    None when F = 0."""
    if cfg.frames_per_region <= 0:
        return None
    cam = camera_of(cfg)
    n, f = regions.num_regions, cfg.frames_per_region
    if cfg.bank_poses == "spread":
        poses = jnp.asarray(spread_poses(regions, f, seed=cfg.world_seed + 1).reshape(n * f, 3))
    else:
        rr = jnp.repeat(jnp.arange(n, dtype=jnp.int32), f)
        poses = pose_sampler(regions)(rr, jax.random.split(jax.random.fold_in(frame_key(cfg), 1), n * f))
    rgb, seg, lab, _, _, gt = render_frames(world, cam, poses, seg=seg_config(cfg))
    h, w = cfg.camera_height, cfg.camera_width
    return {"rgb": rgb.reshape(n, f, h, w, 3), "seg": seg.reshape(n, f, h, w), "label": lab.reshape(n, f, h, w),
            "interest": gt.reshape(n, f, h, w), "pose": np.asarray(poses).reshape(n, f, -1)}


def progress_of(cfg, meta) -> jax.Array:
    """(R,) learning progress per region of a `MetaState` with the config's tau / R-MAX / smoothing."""
    return region_progress(meta, tau=cfg.tau, rmax_samples=cfg.rmax_samples, rmax_value=cfg.rmax_value,
                           smooth=cfg.smooth)


@struct.dataclass
class Act:
    """Outcome of one action of one robot (`make_act`)."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> Act: ...

    learner: object  # LearnerState after the action (updated only when a learn was taken)
    meta: object  # MetaState (the region error recorded only when a learn was taken)
    region: jax.Array  # () int32 region after the action
    clock: jax.Array  # () float32 seconds after the action
    learned: jax.Array  # () bool: the action was an active learn
    err_seg: jax.Array  # () float32 region error of the frame before learning (Eq. 2)
    rgb: jax.Array  # (H, W, 3) uint8 the frame the robot saw in its region (learnt when `learned`)
    frame: jax.Array  # () int32 index of that frame in the region's bank (0 when rendered live)


def make_act(cfg, world, regions, bank):
    """`act(learner, meta, region, clock, a, active, k_frame, k_learn) -> Act`: one action `a` (an
    action slot of `regions`, () int32) of one robot. A move takes the robot to
    `next_region()[region, a]` and costs `action_time()[region, a]` seconds; *learn* (1 s) draws a
    frame of the current region (bank frame with key k_frame, or a live render), measures
    Err = 1 - F1 against the depth segmentation (Eq. 2), records it in the meta-learner and updates
    the learner (key k_learn). `active` false: nothing changes (clock, region, learner, meta).
    Pure, unbatched: vmap over robots."""
    lc, cam, seg = learner_config(cfg), camera_of(cfg), seg_config(cfg)
    nxt = regions.next_region()
    dur = regions.action_time()
    if bank is not None:
        b_rgb, b_seg, b_lab = (jnp.asarray(bank[k]) for k in ("rgb", "seg", "label"))

    def frame(region, key):
        if bank is None:
            f = render(world, sample_pose(regions, region, key), cam)
            return f.rgb, segment_depth(f.depth, cam, seg).classes, f.label, jnp.int32(0)
        i = jax.random.randint(key, (), 0, b_rgb.shape[1])
        return b_rgb[region, i], b_seg[region, i].astype(jnp.int32), b_lab[region, i], i

    def act(learner, meta, region, clock, a, active, k_frame, k_learn) -> Act:
        learn = a == LEARN
        rgb, seg, lab, idx = frame(region, k_frame)
        feats = rgb_features(rgb, space=lc.space)
        err_seg, _ = frame_errors(lc, learner, rgb, seg, lab, cfg.threshold, feats=feats)
        new_learner = learner_learn(lc, learner, feats, seg, k_learn)
        do_learn = active & learn
        learner = jax.tree.map(lambda n, o: jnp.where(do_learn, n, o), new_learner, learner)
        meta = meta_record(meta, region, err_seg, valid=do_learn)
        new_region = jnp.where(active, nxt[region, a], region)
        new_clock = clock + jnp.where(active, dur[region, a], 0.0)
        return Act(learner=learner, meta=meta, region=new_region.astype(jnp.int32),
                   clock=new_clock.astype(jnp.float32), learned=do_learn, err_seg=err_seg, rgb=rgb, frame=idx)

    return act

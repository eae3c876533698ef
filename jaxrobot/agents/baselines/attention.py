"""Curious George's attentive exploration (Meger et al. 2008, sections III-IV): spectral saliency +
obstacle map -> bright salient regions -> potential objects registered in the map, then looked at
again from new directions (object permanence), while frontier exploration and coverage planning
move the robot and the camera.

Per plan (every `plan_every` steps under the runner):
  1. attention on the last camera frame: `perception.saliency.salient_regions` (spectral residual
     on intensity / red-green / yellow-blue, bright regions above k x mean intensity, >= 20 %
     smaller than their parent, >= 20 % on the obstacle map of `obstacle_map`: elevation > 10 cm);
  2. `register_potential_objects`: each region's saliency peak is back-projected through the depth
     image to a map point; points within `assoc_radius` of a registered potential object update it
     (running mean), others take a free slot (at most `max_objects`, padded);
  3. a potential object that still needs views (fewer than `views_wanted`, seen in at least
     `min_detections` plans, fewer than `max_tries` plans spent approaching it) gets a viewpoint
     from its view histogram (`permanence.choose_viewpoint`: the least-seen direction at
     `view_distance` metres on a reachable free cell); the nearest such viewpoint (path length)
     becomes the goal. Otherwise the frontier goal (Yamauchi), otherwise the nearest never-seen free
     cell (coverage), otherwise spin;
  4. the camera gaze: at the target object while approaching it, else `coverage.gaze_step`.
Per step (`act`): follow the goal field, pan towards the gaze (the target object's bearing is
recomputed from the current pose), and trigger a view when (a) at the viewpoint with the target
centred, or (b) a registered object that still needs views is centred in the camera, at a usable
distance, from a direction whose histogram score is below `new_view_score` ("looking back" while
moving). Every view votes into the histograms of the registered objects inside the camera's view.
With a foveal camera (`fovea_hfovs`, from `config_for` of an env that has one) every step's action
also aims the fovea (`fovea`: gaze control, section III-C) at the object being viewed (the approach
target, or the object being looked back at): yaw and pitch towards its registered point, zoom the
tightest setting at which its registered region (width x height metres) fits; with no object in
view it follows the peripheral camera at the widest zoom.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any
import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
from flax import struct
from jax import lax

from ..._geometry import world_to_cell, wrap_angle
from ...perception.saliency import BrightRegions, obstacle_map, salient_regions
from ...perception.surfaces import backproject
from . import coverage as cov
from . import fovea as fv
from . import frontier as fr
from . import permanence as pm
from .runner import Behaviour

__all__ = ["AttentionConfig", "PotentialObjects", "AttentionMemory", "empty_objects", "object_cells",
           "attend", "register_potential_objects", "choose_target", "views_in_frame", "init", "plan", "act",
           "policy", "behaviour", "config_for"]

EXPLORE, APPROACH, UNSEEN, IDLE = 0, 1, 2, 3


@dataclasses.dataclass(frozen=True)
class AttentionConfig:
    """Options of the attention behaviour (static).

    coverage: navigation + coverage gaze options. Camera (must match the env's): hfov radians,
    cam_z metres, cam_pitch radians. Saliency: sal_width (map columns), sal_k (threshold = k x mean
    intensity on the raw saliency map, `salient_regions`), sal_levels, min_region (pixels), min_elevation (metres, the obstacle map).
    Registry: max_objects slots, assoc_radius metres, max_range metres (farther points are not
    registered), bins of the view histograms, kappa (vote concentration).
    Views: views_wanted per potential object, min_detections, max_tries (plans spent approaching one
    object before giving up), view_distance metres from the object, vp_tol metres (at the
    viewpoint), aim_tol radians (object centred), view_range (min, max) metres for looking back,
    new_view_score (histogram score below which a direction counts as new).
    Foveal camera (empty fovea_hfovs: none, actions are (4,)): fovea_hfovs zoom settings (radians),
    fovea_aspect (image height / width), fovea_max_yaw and fovea_max_tilt (radians, the env's
    action scales), zoom_margin (the region must fit this many times over).
    """

    coverage: cov.CoverageConfig = cov.CoverageConfig()
    hfov: float = 1.0472
    cam_z: float = 1.0
    cam_pitch: float = -0.35
    sal_width: int = 64
    sal_k: float = 20.0
    sal_levels: int = 4
    min_region: int = 3
    min_elevation: float = 0.10
    max_objects: int = 10
    assoc_radius: float = 0.2
    max_range: float = 3.5
    bins: int = 8
    kappa: float = 2.0
    views_wanted: int = 3
    min_detections: int = 2
    max_tries: int = 12
    view_distance: float = 1.2
    vp_tol: float = 0.3
    aim_tol: float = 0.2
    view_range: tuple[float, float] = (0.5, 2.5)
    new_view_score: float = 0.5
    fovea_hfovs: tuple = ()
    fovea_aspect: float = 0.75
    fovea_max_yaw: float = 1.5708
    fovea_max_tilt: float = 0.8
    zoom_margin: float = 1.2

    def __post_init__(self):
        if self.max_objects < 1 or self.bins < 2:
            raise ValueError("AttentionConfig: max_objects must be >= 1 and bins >= 2")
        if not 0 < self.hfov < math.pi:
            raise ValueError(f"AttentionConfig: hfov must be in (0, pi) radians, got {self.hfov}")
        if not (self.assoc_radius > 0 and self.view_distance > 0 and self.max_range > 0):
            raise ValueError("AttentionConfig: assoc_radius, view_distance and max_range must be > 0 metres")
        if not 0 <= self.view_range[0] < self.view_range[1]:
            raise ValueError(f"AttentionConfig: view_range must be (min, max) with 0 <= min < max, got {self.view_range}")


def config_for(env, **kw) -> AttentionConfig:
    """An AttentionConfig whose camera (hfov, cam_z, cam_pitch) and pan limit match an ObjectSearch env."""
    c = env.config
    covc = kw.pop("coverage", cov.CoverageConfig())
    covc = dataclasses.replace(covc, hfov=c.camera_hfov, max_pan=c.max_pan)
    fov = dict(fovea_hfovs=tuple(float(h) for h in c.fovea_hfovs), fovea_aspect=c.fovea_height / c.fovea_width,
               fovea_max_yaw=c.fovea_max_yaw, fovea_max_tilt=c.fovea_max_tilt)
    fov.update(kw)
    return AttentionConfig(coverage=covc, hfov=c.camera_hfov, cam_z=c.camera_z, cam_pitch=c.camera_pitch, **fov)


@struct.dataclass
class PotentialObjects:
    """Registered potential objects, padded to P slots (B view-histogram bins).

    xy (P, 2) float32 metres (mean of the registered points); z (P,) float32 metres (mean height of
    the points); size (P, 2) float32 metres (mean width, height of the regions); count (P,) int32
    registrations; views (P,) int32 views taken of it; hist (P, B) float32 view-angle histogram
    (`permanence`); tries (P,) int32 plans spent approaching it; valid (P,) bool."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> PotentialObjects: ...

    xy: jax.Array
    z: jax.Array
    size: jax.Array
    count: jax.Array
    views: jax.Array
    hist: jax.Array
    tries: jax.Array
    valid: jax.Array


def empty_objects(max_objects: int, bins: int) -> PotentialObjects:
    """An empty registry of `max_objects` slots with `bins`-bin histograms."""
    p = int(max_objects)
    return PotentialObjects(xy=jnp.zeros((p, 2), jnp.float32), z=jnp.zeros((p,), jnp.float32),
                            size=jnp.zeros((p, 2), jnp.float32), count=jnp.zeros((p,), jnp.int32),
                            views=jnp.zeros((p,), jnp.int32), hist=jnp.zeros((p, int(bins)), jnp.float32),
                            tries=jnp.zeros((p,), jnp.int32), valid=jnp.zeros((p,), bool))


def object_cells(reg: PotentialObjects, res: float) -> jax.Array:
    """(P, 2) int32 (row, col) map cell of each potential object (floor(y / res), floor(x / res));
    (-1, -1) for empty slots."""
    ij = jnp.stack(world_to_cell(reg.xy, res), -1)
    return jnp.where(reg.valid[:, None], ij, -1)


def attend(rgb, depth, cfg: AttentionConfig):
    """Attention on one frame: (saliency map (h, w), `BrightRegions` with boxes in image pixels,
    obstacle map (H, W) bool). rgb (H, W, 3) uint8, depth (H, W) metres."""
    obst = obstacle_map(depth, None, min_elevation=cfg.min_elevation, hfov=cfg.hfov, z=cfg.cam_z, pitch=cfg.cam_pitch)
    sal, reg = salient_regions(rgb, obst, k=cfg.sal_k, width=cfg.sal_width, levels=cfg.sal_levels,
                               min_size=cfg.min_region)
    return sal, reg, obst


def _region_points(regions: BrightRegions, sal, depth, pose, pan, cfg: AttentionConfig):
    """(R, 3) world points of the regions' saliency peaks, (R,) validity (depth > 0, above
    min_elevation / 2, within max_range) and (R, 2) region sizes (width, height) in metres at the
    peak's depth (box pixels x depth / focal length)."""
    hs, ws = sal.shape
    h, w = depth.shape
    f = max(1, w // cfg.sal_width)
    b = regions.boxes / f  # map pixels
    rr = jnp.arange(hs, dtype=jnp.float32)[None, :, None] + 0.5
    cc = jnp.arange(ws, dtype=jnp.float32)[None, None, :] + 0.5
    inb = (rr >= b[:, 0, None, None]) & (rr < b[:, 2, None, None]) & (cc >= b[:, 1, None, None]) & (cc < b[:, 3, None, None])
    flat = jnp.argmax(jnp.where(inb, sal[None], -jnp.inf).reshape(b.shape[0], -1), axis=1)
    ri = jnp.clip((flat // ws) * f + f // 2, 0, h - 1)
    ci = jnp.clip((flat % ws) * f + f // 2, 0, w - 1)
    xyz, valid = backproject(depth, None, pose, hfov=cfg.hfov, z=cfg.cam_z, pitch=cfg.cam_pitch, yaw=pan)
    pt = xyz[ri, ci]
    ok = regions.valid & valid[ri, ci] & jnp.any(inb.reshape(b.shape[0], -1), axis=1)
    ok = ok & (pt[:, 2] > 0.5 * cfg.min_elevation)
    ok = ok & (jnp.hypot(pt[:, 0] - pose[0], pt[:, 1] - pose[1]) <= cfg.max_range)
    focal = (w / 2) / math.tan(cfg.hfov / 2)
    zd = depth[ri, ci]
    size = jnp.stack([regions.boxes[:, 3] - regions.boxes[:, 1], regions.boxes[:, 2] - regions.boxes[:, 0]], -1)
    return pt, ok, size * zd[:, None] / focal


def register_potential_objects(reg: PotentialObjects, points, ok, assoc_radius: float, z=None,
                               size=None) -> PotentialObjects:
    """Register map points as potential objects.

    reg: the registry (P slots). points: (R, 2) metres; ok: (R,) bool; z: (R,) heights and size:
    (R, 2) region width, height in metres (default 0). In order, each valid point joins the nearest
    registered object within `assoc_radius` metres (its xy, z and size become running means, count
    + 1) or, if none is that close, takes the first empty slot (count 1, empty histogram); with no
    empty slot it is dropped. Returns the new registry."""
    points = jnp.asarray(points, jnp.float32)
    ok = jnp.asarray(ok, bool)
    nr = points.shape[0]
    z = jnp.zeros((nr,), jnp.float32) if z is None else jnp.asarray(z, jnp.float32)
    size = jnp.zeros((nr, 2), jnp.float32) if size is None else jnp.asarray(size, jnp.float32)

    def one(r: PotentialObjects, x):
        p, good, pz, ps = x
        d = jnp.where(r.valid, jnp.hypot(r.xy[:, 0] - p[0], r.xy[:, 1] - p[1]), jnp.inf)
        k = jnp.argmin(d)
        join = good & (d[k] < assoc_radius)
        free = ~r.valid
        e = jnp.argmax(free)
        new = good & ~join & jnp.any(free)
        n = r.count[k].astype(jnp.float32)
        xy = r.xy.at[k].set(jnp.where(join, (r.xy[k] * n + p) / (n + 1.0), r.xy[k]))
        xy = xy.at[e].set(jnp.where(new, p, xy[e]))
        zz = r.z.at[k].set(jnp.where(join, (r.z[k] * n + pz) / (n + 1.0), r.z[k]))
        zz = zz.at[e].set(jnp.where(new, pz, zz[e]))
        sz = r.size.at[k].set(jnp.where(join, (r.size[k] * n + ps) / (n + 1.0), r.size[k]))
        sz = sz.at[e].set(jnp.where(new, ps, sz[e]))
        count = r.count.at[k].add(join.astype(jnp.int32))
        count = count.at[e].set(jnp.where(new, 1, count[e]))
        valid = r.valid.at[e].set(r.valid[e] | new)
        hist = r.hist.at[e].set(jnp.where(new, 0.0, r.hist[e]))
        views = r.views.at[e].set(jnp.where(new, 0, r.views[e]))
        tries = r.tries.at[e].set(jnp.where(new, 0, r.tries[e]))
        return PotentialObjects(xy=xy, z=zz, size=sz, count=count, views=views, hist=hist, tries=tries,
                                valid=valid), None

    reg, _ = lax.scan(one, reg, (points, ok, z, size))
    return reg


def choose_target(reg: PotentialObjects, free, dist, res: float, cfg: AttentionConfig):
    """The potential object to view next and where from.

    free: (h, w) bool planning cells; dist: (h, w) metres from the robot (`frontier.robot_field`);
    res: planning resolution. Candidates: valid, views < views_wanted, count >= min_detections,
    tries < max_tries, with a usable viewpoint (`permanence.choose_viewpoint` at view_distance).
    The nearest viewpoint (path metres) wins. Returns (target () int32, -1 = none; viewpoint xy (2,)
    metres; viewpoint cell (2,) int32 (row, col))."""
    xy, cell, _, ok = jax.vmap(lambda hst, o: pm.choose_viewpoint(hst, o, cfg.view_distance, free, dist, res))(
        reg.hist, reg.xy)
    need = reg.valid & (reg.views < cfg.views_wanted) & (reg.count >= cfg.min_detections) & (reg.tries < cfg.max_tries)
    h, w = free.shape
    d = dist[jnp.clip(cell[:, 0], 0, h - 1), jnp.clip(cell[:, 1], 0, w - 1)]
    cost = jnp.where(need & ok, d, jnp.inf)
    k = jnp.argmin(cost).astype(jnp.int32)
    has = jnp.isfinite(cost[k])
    return jnp.where(has, k, -1), xy[k], jnp.where(has, cell[k], -1)


def views_in_frame(reg: PotentialObjects, pose, pan, hfov: float, max_dist: float, margin: float = 0.0):
    """(P,) bool registered objects inside the camera's horizontal view: bearing within hfov / 2 -
    margin of the gaze (heading + pan) and at most max_dist metres away."""
    d = reg.xy - pose[None, :2]
    b = jnp.arctan2(d[:, 1], d[:, 0])
    e = jnp.abs(wrap_angle(b - pose[2] - pan))
    return reg.valid & (e <= hfov / 2 - margin) & (jnp.hypot(d[:, 0], d[:, 1]) <= max_dist)


@struct.dataclass
class AttentionMemory:
    """nav: frontier memory (goal = frontier goal cell kept for hysteresis; field = the active goal's
    wavefront on the planning grid); gaze () absolute radians; objects: `PotentialObjects`; target ()
    int32 object being approached (-1 none); vp (2,) float32 its viewpoint, metres; mode () int32
    (0 explore, 1 approach, 2 unseen cell, 3 idle); views () int32 views triggered."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> AttentionMemory: ...

    nav: fr.FrontierMemory
    gaze: jax.Array
    objects: PotentialObjects
    target: jax.Array
    vp: jax.Array
    mode: jax.Array
    views: jax.Array


def init(env_state, key=None, cfg: AttentionConfig = AttentionConfig()) -> AttentionMemory:
    """Empty registry, no goal, gaze ahead. env_state: an ObjectSearch state or a `Percept`."""
    p = fr.percept(env_state)
    return AttentionMemory(nav=fr.init(p, key, cfg.coverage.nav), gaze=(p.pose[2] + p.pan).astype(jnp.float32),
                           objects=empty_objects(cfg.max_objects, cfg.bins), target=jnp.int32(-1),
                           vp=jnp.zeros((2,), jnp.float32), mode=jnp.int32(IDLE), views=jnp.int32(0))


def plan(env_state, memory: AttentionMemory, key=None, cfg: AttentionConfig = AttentionConfig()) -> AttentionMemory:
    """Attention, registration, target / frontier / coverage goal and gaze (see the module docstring)."""
    p = fr.percept(env_state)
    navc = cfg.coverage.nav
    sal, regions, _ = attend(p.rgb, p.depth, cfg)
    pts, ok, size = _region_points(regions, sal, p.depth, p.pose, p.pan, cfg)
    objs = register_potential_objects(memory.objects, pts[:, :2], ok, cfg.assoc_radius, pts[:, 2], size)
    # frontier decision (also gives the robot field and free space)
    g, r = fr.planning_grid(p.prob, p.res, navc.factor)
    free = fr.free_space(g, r, navc.radius)
    dist = fr.robot_field(free, p.pose, r, g > 0.5, navc.max_iters)
    fronts = fr.frontiers(g, r, navc.max_frontiers)
    _, fgoal, _ = fr.choose_frontier(fronts, dist, navc.min_size, memory.nav.goal, navc.hysteresis)
    ugoal = cov.unseen_goal(p, dist, cfg.coverage)
    target, vp, vcell = choose_target(objs, free, dist, r, cfg)
    mode = jnp.where(target >= 0, APPROACH, jnp.where(fgoal[0] >= 0, EXPLORE, jnp.where(ugoal[0] >= 0, UNSEEN, IDLE)))
    goal = jnp.where(mode == APPROACH, vcell, jnp.where(mode == EXPLORE, fgoal, ugoal))
    field = fr.goal_field(free, goal, r, navc.max_iters)
    objs = objs.replace(tries=objs.tries.at[jnp.maximum(target, 0)].add((target >= 0).astype(jnp.int32)))
    gz, _, _ = cov.gaze_step(p, memory.gaze, cfg.coverage)
    txy = objs.xy[jnp.maximum(target, 0)]
    gaze = jnp.where(mode == APPROACH, jnp.arctan2(txy[1] - p.pose[1], txy[0] - p.pose[0]), gz)
    return memory.replace(nav=memory.nav.replace(goal=fgoal, field=field), gaze=gaze.astype(jnp.float32),
                          objects=objs, target=target, vp=vp.astype(jnp.float32), mode=mode.astype(jnp.int32))


def act(env_state, memory: AttentionMemory, key=None, cfg: AttentionConfig = AttentionConfig()):
    """Per step: drive along the goal field, pan to the gaze, trigger views (see the module
    docstring). Returns (action (4,) (linear, angular, pan rate, view trigger), or (7,) with the
    foveal command when cfg.fovea_hfovs is set, memory)."""
    p = fr.percept(env_state)
    navc = cfg.coverage.nav
    r = p.res * navc.factor
    busy = fr.is_busy(p)
    objs = memory.objects
    approach = memory.mode == APPROACH
    t = jnp.maximum(memory.target, 0)
    txy = objs.xy[t]
    tb = jnp.arctan2(txy[1] - p.pose[1], txy[0] - p.pose[0])
    gaze = jnp.where(approach, tb, memory.gaze)
    pan_t = jnp.clip(wrap_angle(gaze - p.pose[2]), -cfg.coverage.max_pan, cfg.coverage.max_pan)
    at_vp = jnp.hypot(p.pose[0] - memory.vp[0], p.pose[1] - memory.vp[1]) <= cfg.vp_tol
    cam = p.pose[2] + p.pan
    centred = jnp.abs(wrap_angle(tb - cam)) <= cfg.aim_tol
    view_a = approach & at_vp & centred
    # looking back: an object that needs views, centred, at a usable distance, from a new direction
    d = objs.xy - p.pose[None, :2]
    dn = jnp.hypot(d[:, 0], d[:, 1])
    e = jnp.abs(wrap_angle(jnp.arctan2(d[:, 1], d[:, 0]) - cam))
    ang = pm.view_angle(objs.xy, p.pose[None, :2])
    b = jnp.floor(ang / (2 * jnp.pi) * cfg.bins).astype(jnp.int32) % cfg.bins
    score = jnp.take_along_axis(objs.hist, b[:, None], axis=1)[:, 0]
    back = (objs.valid & (objs.views < cfg.views_wanted) & (objs.count >= cfg.min_detections) & (e <= cfg.aim_tol)
            & (dn >= cfg.view_range[0]) & (dn <= cfg.view_range[1]) & (score < cfg.new_view_score))
    view = (view_a | jnp.any(back)) & ~busy
    seen = views_in_frame(objs, p.pose, p.pan, cfg.hfov, cfg.view_range[1], margin=0.1) & view
    objs = objs.replace(hist=pm.view_histogram_update(objs.hist, objs.xy, p.pose, seen, cfg.kappa),
                        views=objs.views + seen.astype(jnp.int32))
    drive = jnp.where(busy | view | (approach & at_vp), 0.0, fr.drive_to(memory.nav.field, p.pose, r, navc))
    # at the viewpoint: turn the body towards the object if the pan cannot reach it
    rel = wrap_angle(tb - p.pose[2])
    turn = jnp.clip(2.0 * (rel - jnp.clip(rel, -cfg.coverage.max_pan * 0.8, cfg.coverage.max_pan * 0.8)), -1, 1)
    drive = jnp.where(approach & at_vp & ~busy & ~view, jnp.stack([0.0, turn]), drive)
    action = fr.make_action(drive, pan_t, p.pan, view)
    if cfg.fovea_hfovs:
        # aim the fovea at the object being viewed (approach target, else the one looked back at)
        j = jnp.where(approach, t, jnp.argmax(back)).astype(jnp.int32)
        has = approach | jnp.any(back)
        point = jnp.concatenate([objs.xy[j], objs.z[j][None]])
        yaw, pitch, dist = fv.aim(p.pose, point, cfg.cam_z)
        zi = fv.tightest_zoom(objs.size[j, 0], objs.size[j, 1], dist, cfg.fovea_hfovs, cfg.fovea_aspect,
                              cfg.zoom_margin)
        widest = int(max(range(len(cfg.fovea_hfovs)), key=lambda i: cfg.fovea_hfovs[i]))
        yaw = jnp.where(has, yaw, p.pan)
        pitch = jnp.where(has, pitch, cfg.cam_pitch)
        zi = jnp.where(has, zi, widest)
        action = jnp.concatenate([action, fv.fovea_command(yaw, pitch, zi, len(cfg.fovea_hfovs), cfg.fovea_max_yaw,
                                                           cfg.fovea_max_tilt)])
    done_t = view_a  # the approach ends with its view; the next plan picks anew
    mem = memory.replace(objects=objs, mode=jnp.where(done_t, IDLE, memory.mode).astype(jnp.int32),
                         target=jnp.where(done_t, -1, memory.target).astype(jnp.int32),
                         views=memory.views + view.astype(jnp.int32),
                         nav=memory.nav.replace(steps=memory.nav.steps + 1,
                                                last_view=jnp.where(view, p.t, memory.nav.last_view)))
    return action, mem


def policy(env_state, memory: AttentionMemory, key=None, cfg: AttentionConfig = AttentionConfig()):
    """The attention behaviour in one call: `plan` then `act`. Returns (action (4,), memory)."""
    return act(env_state, plan(env_state, memory, key, cfg), key, cfg)


def behaviour(cfg: AttentionConfig = AttentionConfig(), plan_every: int = 4, name: str = "attention"):
    """The attention behaviour for `jaxrobot.agents.baselines.runner.rollout` (plan every
    `plan_every` steps, act every step). Use `config_for(env)` to match the env's camera."""
    return Behaviour(init=functools.partial(init, cfg=cfg), policy=functools.partial(act, cfg=cfg),
                     plan=functools.partial(plan, cfg=cfg), plan_every=int(plan_every), name=name)

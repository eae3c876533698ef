"""Coverage planning (Curious George, Meger et al. 2008, section IV-C): point the camera where it
covers the most territory, each cell weighted by how often it has been seen before.

- `visible_window`: the cells within `max_range` of the robot (a static (2R+1)^2 window) and whether
  each is in line of sight on the occupancy map (no known-occupied cell strictly between the robot and
  the cell's centre; the blocking cell itself is visible, it is a surface objects stand on).
- `coverage_gains`: for candidate gaze directions (absolute, radians), the visible area (m^2) inside
  the camera's horizontal field of view, each cell weighted by 1 / (1 + times seen).
- `greedy_gazes`: the paper's iterated greedy search: pick the best direction, count its cells as
  seen once more, pick again (n directions).

The behaviour drives like `frontier` (and, once no frontier is left, to the nearest known-free cell
the camera has never seen) and pans the camera to the greedy best direction (chosen at each plan
among the directions within the pan limit), keeping the current gaze while its gain is at least
`keep` times the best.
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
from . import frontier as fr
from .runner import Behaviour

__all__ = ["CoverageConfig", "CoverageMemory", "visible_window", "coverage_gains", "greedy_gazes",
           "coarse_counts", "candidate_headings", "gaze_step", "unseen_goal", "init", "plan", "act", "policy",
           "behaviour"]


def visible_window(blocked, pose, res: float, max_range: float, samples: int = 24):
    """Line of sight from the robot to the cells around it.

    blocked: (H, W) bool cells that stop the view (known occupied). pose: (3,) metres / radians.
    max_range: metres (static); the window is the (2R+1)^2 cells around the robot's cell with
    R = ceil(max_range / res). A window cell is `visible` when it is inside the grid, its centre lies
    within max_range of the robot, and none of `samples` points evenly spaced strictly between the
    robot and the centre falls in a blocked cell other than the target cell itself.
    Returns (rows (N,), cols (N,) int32, visible (N,) bool, bearing (N,) float32 absolute direction
    from the robot to each centre in radians), N = (2R+1)^2.
    """
    blocked = jnp.asarray(blocked, bool)
    if blocked.ndim != 2:
        raise ValueError(f"visible_window: blocked must be (H, W), got shape {blocked.shape}")
    if not max_range > 0:
        raise ValueError(f"visible_window: max_range must be > 0 metres, got {max_range}")
    h, w = blocked.shape
    pose = jnp.asarray(pose, jnp.float32)
    rr = int(math.ceil(max_range / res))
    i0, j0 = world_to_cell(pose[:2], res, (h, w))
    o = jnp.arange(-rr, rr + 1, dtype=jnp.int32)
    ii = (i0 + o[:, None] + 0 * o[None, :]).reshape(-1)
    jj = (j0 + 0 * o[:, None] + o[None, :]).reshape(-1)
    inside = (ii >= 0) & (ii < h) & (jj >= 0) & (jj < w)
    cx = (jj.astype(jnp.float32) + 0.5) * res
    cy = (ii.astype(jnp.float32) + 0.5) * res
    dx, dy = cx - pose[0], cy - pose[1]
    near = jnp.hypot(dx, dy) <= max_range
    s = (jnp.arange(samples, dtype=jnp.float32) + 0.5) / samples  # (S,) in (0, 1)
    px = pose[0] + s[None, :] * dx[:, None]
    py = pose[1] + s[None, :] * dy[:, None]
    pi, pj = world_to_cell(jnp.stack([px, py], -1), res)
    pin = (pi >= 0) & (pi < h) & (pj >= 0) & (pj < w)
    own = (pi == ii[:, None]) & (pj == jj[:, None])
    hit = jnp.where(pin & ~own, blocked[jnp.clip(pi, 0, h - 1), jnp.clip(pj, 0, w - 1)], False)
    visible = inside & near & ~jnp.any(hit, axis=1)
    bearing = jnp.arctan2(dy, dx)
    return ii, jj, visible, bearing


def _wedge(bearing, headings, hfov):
    """(A, N) bool: bearing (N,) within hfov / 2 of each heading (A,)."""
    e = wrap_angle(bearing[None, :] - headings[:, None])
    return jnp.abs(e) <= hfov / 2


def coverage_gains(counts, prob, pose, headings, res: float, hfov: float = math.radians(60.0),
                   max_range: float = 3.0, samples: int = 24) -> jax.Array:
    """Weighted visible area for each candidate gaze direction (the paper's coverage criterion).

    counts: (H, W) float or int, times each cell has been seen by the camera. prob: (H, W) occupancy
    probability (cells with p > 0.5 block the view). pose: (3,) metres / radians. headings: (A,)
    absolute gaze directions in radians. A cell contributes res^2 / (1 + counts) m^2 to a direction
    when it is `visible_window`-visible and its bearing is within hfov / 2 of the direction.
    Returns (A,) float32 m^2.
    """
    counts = jnp.asarray(counts, jnp.float32)
    prob = jnp.asarray(prob, jnp.float32)
    if counts.shape != prob.shape:
        raise ValueError(f"coverage_gains: counts {counts.shape} and prob {prob.shape} must have one shape")
    if not 0 < hfov <= 2 * math.pi:
        raise ValueError(f"coverage_gains: hfov must be in (0, 2 pi] radians, got {hfov}")
    h, w = counts.shape
    ii, jj, vis, bearing = visible_window(prob > 0.5, pose, res, max_range, samples)
    c = counts[jnp.clip(ii, 0, h - 1), jnp.clip(jj, 0, w - 1)]
    wgt = jnp.where(vis, res * res / (1.0 + c), 0.0)
    inw = _wedge(bearing, jnp.asarray(headings, jnp.float32), hfov)
    return jnp.sum(jnp.where(inw, wgt[None, :], 0.0), axis=1).astype(jnp.float32)


def greedy_gazes(counts, prob, pose, headings, n: int, res: float, hfov: float = math.radians(60.0),
                 max_range: float = 3.0, samples: int = 24):
    """Iterated greedy gaze plan: n times, choose the direction of largest `coverage_gains` and count
    the cells it sees as seen once more (counts + 1 on its visible wedge).

    Arguments as `coverage_gains`; n: static number of picks. Returns (order (n,) int32 indices into
    headings, gains (n,) float32 m^2 of each pick at the time it was made)."""
    counts = jnp.asarray(counts, jnp.float32)
    prob = jnp.asarray(prob, jnp.float32)
    h, w = counts.shape
    hd = jnp.asarray(headings, jnp.float32)
    ii, jj, vis, bearing = visible_window(prob > 0.5, pose, res, max_range, samples)
    inw = _wedge(bearing, hd, hfov) & vis[None, :]
    ci, cj = jnp.clip(ii, 0, h - 1), jnp.clip(jj, 0, w - 1)
    flat = jnp.where(vis, ci * w + cj, h * w)

    def pick(c, _):
        cw = c.reshape(-1).at[flat].get(mode="fill", fill_value=0.0)
        g = jnp.sum(jnp.where(inw, res * res / (1.0 + cw[None, :]), 0.0), axis=1)
        k = jnp.argmax(g).astype(jnp.int32)
        add = jnp.where(inw[k], 1.0, 0.0)
        c = c.reshape(-1).at[flat].add(add, mode="drop").reshape(h, w)
        return c, (k, g[k])

    _, (order, gains) = lax.scan(pick, counts, None, length=int(n))
    return order, gains.astype(jnp.float32)


def coarse_counts(counts, factor: int) -> jax.Array:
    """(H // f, W // f) float32 mean of `counts` (H, W) over f x f blocks (matches `planning_grid`)."""
    counts = jnp.asarray(counts, jnp.float32)
    f = int(factor)
    h, w = counts.shape[0] // f, counts.shape[1] // f
    return counts[: h * f, : w * f].reshape(h, f, w, f).mean(axis=(1, 3))


# ------------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class CoverageConfig:
    """Options of the coverage behaviour. nav: the frontier navigation options; headings: number of
    candidate gaze directions spread over the full turn; hfov: camera field of view (radians);
    max_range: metres the camera is taken to see; keep: the current gaze is kept while its gain is
    >= keep * best gain; max_pan: |pan| limit relative to the heading (radians, pi = full turn)."""

    nav: fr.FrontierConfig = fr.FrontierConfig()
    headings: int = 12
    hfov: float = math.radians(60.0)
    max_range: float = 3.0
    samples: int = 20
    keep: float = 0.8
    max_pan: float = 1.5708  # ObjectSearch's pan limit

    def __post_init__(self):
        if self.headings < 1:
            raise ValueError(f"CoverageConfig: headings must be >= 1, got {self.headings}")
        if not 0 <= self.keep <= 1:
            raise ValueError(f"CoverageConfig: keep must be in [0, 1], got {self.keep}")


@struct.dataclass
class CoverageMemory:
    """nav: the frontier memory (goal cell, last view); gaze () float32 absolute gaze direction in
    radians currently pursued."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> CoverageMemory: ...

    nav: fr.FrontierMemory
    gaze: jax.Array


def candidate_headings(n: int) -> jax.Array:
    """(n,) float32 absolute directions 2 pi k / n - pi, k = 0 .. n-1 (radians)."""
    return (2 * jnp.pi * jnp.arange(n, dtype=jnp.float32) / n - jnp.pi).astype(jnp.float32)


def gaze_step(p: fr.Percept, gaze, cfg: CoverageConfig):
    """Choose the gaze direction: (new gaze () absolute radians, pan target () relative to the
    heading in [-max_pan, max_pan], gains (A,) m^2). Directions beyond the pan limit are excluded."""
    g, r = fr.planning_grid(p.prob, p.res, cfg.nav.factor)
    cnt = coarse_counts(p.counts, cfg.nav.factor)
    hd = candidate_headings(cfg.headings)
    gains = coverage_gains(cnt, g, p.pose, hd, r, cfg.hfov, cfg.max_range, cfg.samples)
    rel = wrap_angle(hd - p.pose[2])
    gains = jnp.where(jnp.abs(rel) <= cfg.max_pan + 1e-6, gains, -1.0)
    best = jnp.argmax(gains)
    cur = coverage_gains(cnt, g, p.pose, gaze[None], r, cfg.hfov, cfg.max_range, cfg.samples)[0]
    keep = cur >= cfg.keep * gains[best]
    new = jnp.where(keep, gaze, hd[best])
    pan = jnp.clip(wrap_angle(new - p.pose[2]), -cfg.max_pan, cfg.max_pan)
    return new, pan, gains


def unseen_goal(p: fr.Percept, dist, cfg: CoverageConfig):
    """When no frontier is left: the nearest (along `dist`, the robot field) known-free planning
    cell the camera has never seen. Returns (goal (2,) int32 (row, col), (-1, -1) when none)."""
    g, _ = fr.planning_grid(p.prob, p.res, cfg.nav.factor)
    cnt = coarse_counts(p.counts, cfg.nav.factor)
    cand = (g < 0.5) & (cnt == 0) & jnp.isfinite(dist)
    h, w = g.shape
    flat = jnp.argmin(jnp.where(cand, dist, jnp.inf).reshape(-1))
    goal = jnp.stack([flat // w, flat % w]).astype(jnp.int32)
    return jnp.where(jnp.any(cand), goal, -1)


def init(env_state, key=None, cfg: CoverageConfig = CoverageConfig()) -> CoverageMemory:
    """Initial memory: no goal, gaze straight ahead. env_state: an ObjectSearch state or a Percept."""
    p = fr.percept(env_state)
    return CoverageMemory(nav=fr.init(p, key, cfg.nav), gaze=(p.pose[2] + p.pan).astype(jnp.float32))


def plan(env_state, memory: CoverageMemory, key=None, cfg: CoverageConfig = CoverageConfig()) -> CoverageMemory:
    """Re-plan: the frontier goal (or, with none left, the nearest never-seen free cell) and its
    goal field; the greedy gaze. Returns the new memory."""
    p = fr.percept(env_state)
    goal, field, dist, free, r = fr.explore_plan(p, memory.nav.goal, cfg.nav)
    ug = unseen_goal(p, dist, cfg)
    use_u = (goal[0] < 0) & (ug[0] >= 0)
    field = jnp.where(use_u, fr.goal_field(free, ug, r, cfg.nav.max_iters), field)
    goal = jnp.where(use_u, ug, goal)
    gaze, _, _ = gaze_step(p, memory.gaze, cfg)
    return CoverageMemory(nav=memory.nav.replace(goal=goal, field=field), gaze=gaze)


def act(env_state, memory: CoverageMemory, key=None, cfg: CoverageConfig = CoverageConfig()):
    """Per step: follow the goal field, pan the camera to the planned gaze (relative pan clipped to
    max_pan). Returns (action (4,) (linear, angular, pan rate, view trigger), memory)."""
    p = fr.percept(env_state)
    a, nav = fr.act(p, memory.nav, key, cfg.nav)
    pan = jnp.clip(wrap_angle(memory.gaze - p.pose[2]), -cfg.max_pan, cfg.max_pan)
    a = fr.make_action(a[:2], pan, p.pan, a[3] > 0)
    return a, CoverageMemory(nav=nav, gaze=memory.gaze)


def policy(env_state, memory: CoverageMemory, key=None, cfg: CoverageConfig = CoverageConfig()):
    """Coverage planning in one call: `plan` then `act`. Returns (action (4,), memory)."""
    return act(env_state, plan(env_state, memory, key, cfg), key, cfg)


def behaviour(cfg: CoverageConfig = CoverageConfig(), plan_every: int = 4, name: str = "coverage"):
    """The coverage behaviour for `jaxrobot.agents.baselines.runner.rollout` (plan every
    `plan_every` steps, act every step)."""
    return Behaviour(init=functools.partial(init, cfg=cfg), policy=functools.partial(act, cfg=cfg),
                     plan=functools.partial(plan, cfg=cfg), plan_every=int(plan_every), name=name)

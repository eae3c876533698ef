"""Frontier exploration (Yamauchi 1997), as Curious George's exploration planner (Meger et al. 2008,
section IV-B): choose a frontier of the occupancy map, follow the grid path towards it, re-plan.

Everything is a pure function of arrays with static shapes (works under `jit` and `vmap`):
- `planning_grid`: the occupancy probability map coarsened by an integer factor (planning cost
  grows with the number of cells; a coarse cell is occupied if any fine cell is, unknown if more
  than half its fine cells are unknown, else free).
- `free_space`: traversable cells = known free and not within the robot radius of a known obstacle.
- `robot_field`: one `wavefront` whose source is the robot's cell: path length (metres) from the
  robot to every cell. Every decision (which frontier, which viewpoint) and the steering use this
  single field per step.
- `choose_frontier`: the frontier whose nearest cell is closest along the grid path (Yamauchi's
  rule), among those of at least `min_size` cells, with hysteresis towards the current goal.

The behaviour: `plan` (every `plan_every` steps under the runner) re-chooses the frontier on the
robot field (keeping the previous goal unless another frontier is cheaper by more than `hysteresis`
metres) and stores a `goal_field` (wavefront from the goal cell); `act` (every step) follows that
field with `planning.wavefront.follow`, spins in place when nothing is left, holds the camera pan at
`FrontierConfig.pan` and, with `view_period` > 0, triggers a view every that many seconds (the
frontier-only baseline of the Curious George experiment). `policy` = plan + act in one call.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, Optional
import dataclasses
import functools

import jax
import jax.numpy as jnp
from flax import struct

from ..._geometry import world_to_cell, wrap_angle
from ...mapping.frontiers import Frontiers, frontiers
from ...mapping.occupancy import occupancy_probability
from ...planning.wavefront import follow, inflate, wavefront
from .runner import Behaviour

__all__ = ["Percept", "percept", "FrontierConfig", "FrontierMemory", "planning_grid", "free_space", "robot_field",
           "choose_frontier", "make_action", "goal_field", "explore_plan", "drive_to", "init",
           "plan", "act", "policy", "behaviour"]

INF = float("inf")


# ------------------------------------------------------------------------------------------------
# what a behaviour sees


@struct.dataclass
class Percept:
    """What the Curious George behaviours read from the env state each step (no ground truth).

    pose (3,) float32 (x, y metres, theta radians): the robot's pose estimate. prob (H, W) float32
    occupancy probability of the robot's map (0.5 = unknown), cell (i, j) at ((j+.5) res, (i+.5) res).
    counts (H, W) int32: how many steps each map cell was seen by the camera (0 = never).
    pan () float32 radians: the camera's yaw relative to the heading. t () float32 seconds.
    depth (h, w) float32 z-depth metres and rgb (h, w, 3) uint8: the last camera frame (may be
    (1, 1) dummies for behaviours that do not look at images). busy () int32: steps of a running
    view left (None = 0). res: metres per map cell (static).
    """
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> Percept: ...

    pose: jax.Array
    prob: jax.Array
    counts: jax.Array
    pan: jax.Array
    t: jax.Array
    depth: jax.Array
    rgb: jax.Array
    busy: Optional[jax.Array] = None  # () int32 steps of a running view (classification) left; 0 = free
    res: float = struct.field(pytree_node=False, default=0.1)


def percept(env_state) -> Percept:
    """The `Percept` of an env state: a `Percept` is returned as is; an `ObjectSearch` env `State` or
    its `pipeline_state` (`jaxrobot.envs.object_search.ObjectSearchState`) is read field by field:
    pose = robot.pose, prob = occupancy probability (any log-odds storage dtype), counts = coverage.counts, pan, t, depth,
    rgb, busy, res = occupancy.resolution."""
    if isinstance(env_state, Percept):
        return env_state
    ps = getattr(env_state, "pipeline_state", env_state)
    for name in ("robot", "occupancy", "coverage", "pan", "t", "depth", "rgb", "busy"):
        if not hasattr(ps, name):
            raise ValueError(f"percept: env state {type(ps).__name__} has no field {name!r} (expected an "
                             "ObjectSearch state or a Percept)")
    occ = ps.occupancy
    return Percept(pose=ps.robot.pose, prob=occupancy_probability(occ), counts=ps.coverage.counts, pan=ps.pan,
                   t=ps.t, depth=ps.depth, rgb=ps.rgb, busy=ps.busy, res=occ.resolution)


def is_busy(p: Percept) -> jax.Array:
    """() bool: the robot is busy (a view is being taken); False when the percept has no busy count."""
    return jnp.zeros((), bool) if p.busy is None else p.busy > 0


# ------------------------------------------------------------------------------------------------
# pure planning functions


def planning_grid(prob, res: float, factor: int = 1):
    """Coarsen an occupancy probability map by an integer `factor` (static) for planning.

    prob: (H, W) float in [0, 1] (0.5 = unknown). A coarse cell (block of factor x factor fine cells;
    the last rows / columns that do not fill a block are dropped) is 1.0 (occupied) if any fine cell
    has p > 0.5, else 0.5 (unknown) if more than half its fine cells are unknown, else 0.0 (free).
    Returns ((H // factor, W // factor) float32, coarse resolution res * factor metres).
    factor 1 returns the map thresholded the same way per cell.
    """
    prob = jnp.asarray(prob, jnp.float32)
    if prob.ndim != 2:
        raise ValueError(f"planning_grid: prob must be (H, W), got shape {prob.shape}")
    f = int(factor)
    if f < 1:
        raise ValueError(f"planning_grid: factor must be an integer >= 1, got {factor}")
    h, w = prob.shape[0] // f, prob.shape[1] // f
    if h < 1 or w < 1:
        raise ValueError(f"planning_grid: factor {f} is larger than the map {prob.shape}")
    b = prob[: h * f, : w * f].reshape(h, f, w, f)
    occ = jnp.any(b > 0.5, axis=(1, 3))
    unk = jnp.mean((b == 0.5).astype(jnp.float32), axis=(1, 3)) > 0.5
    return jnp.where(occ, 1.0, jnp.where(unk, 0.5, 0.0)).astype(jnp.float32), float(res) * f


def free_space(prob, res: float, radius: float) -> jax.Array:
    """(H, W) bool traversable cells: known free (p < 0.5) and not within `radius` metres of a known
    obstacle (p > 0.5) or of the map's edge (`inflate`)."""
    prob = jnp.asarray(prob, jnp.float32)
    return (prob < 0.5) & ~inflate(prob > 0.5, res, radius)


def robot_field(free, pose, res: float, occupied=None, max_iters: int | None = None) -> jax.Array:
    """Path length (metres) from the robot to every cell through `free` (H, W) bool cells.

    pose: (3,) metres / radians. The sources (distance 0) are the robot's cell and those of its 8
    neighbours that are not `occupied` (H, W) bool (None: those that are `free`), so a robot standing
    inside an obstacle's inflation margin still gets a field;
    distances are therefore from the robot's 3 x 3 block (an error of at most 1.5 cells).
    Returns (H, W) float32, inf where unreachable (8-connected `wavefront`, no corner cutting;
    max_iters caps the relaxation sweeps)."""
    free = jnp.asarray(free, bool)
    h, w = free.shape
    pose = jnp.asarray(pose, jnp.float32)
    i, j = world_to_cell(pose[:2], res, (h, w))
    ii = jnp.arange(h)[:, None]
    jj = jnp.arange(w)[None, :]
    block = (jnp.abs(ii - i) <= 1) & (jnp.abs(jj - j) <= 1)
    ok = free if occupied is None else ~jnp.asarray(occupied, bool)
    src = (block & ok) | ((ii == i) & (jj == j))
    return wavefront(free | src, src, res, max_iters=max_iters)


def choose_frontier(fr: Frontiers, dist, min_size: int = 2, current=None, hysteresis: float = 0.0):
    """Which frontier to explore next (Yamauchi: the nearest one along the grid path).

    fr: `Frontiers` of the map (K slots). dist: (H, W) metres from the robot (`robot_field`).
    A frontier's cost is its cheapest cell's dist; candidates are valid slots with size >= min_size
    and finite cost. current: optional (2,) int32 (row, col) goal cell of the previous decision
    (row < 0 = none); if it still lies on a candidate frontier it is kept unless another frontier is
    cheaper by more than `hysteresis` metres.
    Returns (slot () int32, -1 if none; goal cell (2,) int32 (row, col) = the chosen frontier's
    cheapest cell, (-1, -1) if none; cost (K,) float32 metres, inf for non-candidates).
    """
    dist = jnp.asarray(dist, jnp.float32)
    if dist.shape != fr.labels.shape:
        raise ValueError(f"choose_frontier: dist {dist.shape} must match the frontier labels {fr.labels.shape}")
    k = fr.size.shape[0]
    h, w = dist.shape
    lab = fr.labels.reshape(-1)
    dv = jnp.where(lab > 0, dist.reshape(-1), INF)
    cost = jax.ops.segment_min(dv, lab, num_segments=k + 1)[1:]
    cand = fr.valid & (fr.size >= min_size) & jnp.isfinite(cost)
    cost = jnp.where(cand, cost, INF)
    best = jnp.argmin(cost).astype(jnp.int32)
    if current is not None:
        cur = jnp.asarray(current, jnp.int32)
        inside = (cur[0] >= 0) & (cur[0] < h) & (cur[1] >= 0) & (cur[1] < w)
        cflat = jnp.clip(cur[0], 0, h - 1) * w + jnp.clip(cur[1], 0, w - 1)
        cslot = lab[cflat] - 1
        keep = inside & (cslot >= 0) & cand[jnp.maximum(cslot, 0)]
        keep = keep & (cost[jnp.maximum(cslot, 0)] <= cost[best] + hysteresis)
        best = jnp.where(keep, cslot, best)
    any_c = jnp.any(cand)
    slot = jnp.where(any_c, best, -1)
    # the chosen frontier's cheapest cell (the kept goal cell itself when keeping)
    on = (lab == slot + 1) & any_c
    flat = jnp.argmin(jnp.where(on, dv, INF))
    goal = jnp.stack([flat // w, flat % w]).astype(jnp.int32)
    if current is not None:
        goal = jnp.where(keep & any_c, cur, goal)
    goal = jnp.where(any_c, goal, -1)
    return slot, goal, cost


def make_action(drive, pan_target, pan, view, pan_gain: float = 2.0) -> jax.Array:
    """The env action (4,) float32 in [-1, 1]: (linear, angular, camera pan rate, view trigger).

    drive: (2,) (linear, angular). pan_target / pan: desired and current camera yaw relative to the
    heading, radians; the pan rate is clip(pan_gain * wrapped difference, -1, 1). view: () bool, True
    = take a (foveal) view now (trigger 1, else -1)."""
    e = wrap_angle(jnp.asarray(pan_target, jnp.float32) - pan)
    rate = jnp.clip(pan_gain * e, -1.0, 1.0)
    trig = jnp.where(view, 1.0, -1.0)
    return jnp.concatenate([jnp.asarray(drive, jnp.float32), jnp.stack([rate, trig])]).astype(jnp.float32)


# ------------------------------------------------------------------------------------------------
# the behaviour


@dataclasses.dataclass(frozen=True)
class FrontierConfig:
    """Options of the frontier behaviour (static). factor: map cells per planning cell; radius:
    inflation radius in metres; min_size: smallest frontier (planning cells) worth a visit;
    hysteresis: metres another frontier must save to switch goal; lookahead: metres; pan: camera yaw
    (radians, relative to the heading) held; view_period: seconds between views (0 = never);
    max_iters: wavefront sweep cap (None = to convergence)."""

    factor: int = 2
    radius: float = 0.2
    min_size: int = 2
    hysteresis: float = 0.5
    lookahead: float = 0.6
    pan: float = 0.0
    view_period: float = 0.0
    max_frontiers: int = 16
    max_iters: int | None = None
    spin: float = 0.6  # angular command when there is nothing to explore (look around)
    goal_tol: float = 0.15  # metres: at the goal

    def __post_init__(self):
        if int(self.factor) < 1:
            raise ValueError(f"FrontierConfig: factor must be >= 1, got {self.factor}")
        if not self.radius >= 0:
            raise ValueError(f"FrontierConfig: radius must be >= 0 metres, got {self.radius}")
        if not self.lookahead > 0:
            raise ValueError(f"FrontierConfig: lookahead must be > 0 metres, got {self.lookahead}")
        if self.view_period < 0:
            raise ValueError(f"FrontierConfig: view_period must be >= 0 seconds, got {self.view_period}")


@struct.dataclass
class FrontierMemory:
    """goal (2,) int32 (row, col) planning cell of the current frontier goal ((-1, -1) = none);
    field (h, w) float32 metres to the goal on the planning grid (`wavefront`; inf everywhere when
    there is no goal); last_view () float32 seconds of the last view trigger; steps () int32 policy
    calls so far."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> FrontierMemory: ...

    goal: jax.Array
    field: jax.Array
    last_view: jax.Array
    steps: jax.Array


def goal_field(free, goal, res: float, max_iters: int | None = None) -> jax.Array:
    """(h, w) float32 `wavefront` metres to the goal cell (2,) int32 (row, col) through `free`
    (the goal counts as free); all inf when goal row < 0."""
    h, w = free.shape
    goal = jnp.asarray(goal, jnp.int32)
    mask = (jnp.arange(h)[:, None] == goal[0]) & (jnp.arange(w)[None, :] == goal[1]) & (goal[0] >= 0)
    return wavefront(free | mask, mask, res, max_iters=max_iters)


def explore_plan(p: Percept, goal, cfg: FrontierConfig):
    """One frontier-exploration decision on the planning grid (shared by the other behaviours).

    Returns (new goal (2,) int32 ((-1, -1): nothing left to explore), goal field (h, w) metres,
    robot field (h, w) metres, free (h, w) bool, planning resolution metres)."""
    g, r = planning_grid(p.prob, p.res, cfg.factor)
    free = free_space(g, r, cfg.radius)
    dist = robot_field(free, p.pose, r, g > 0.5, cfg.max_iters)
    fr = frontiers(g, r, cfg.max_frontiers)
    _, new_goal, _ = choose_frontier(fr, dist, cfg.min_size, goal, cfg.hysteresis)
    return new_goal, goal_field(free, new_goal, r, cfg.max_iters), dist, free, r


def drive_to(field, pose, res: float, cfg: FrontierConfig) -> jax.Array:
    """(2,) (linear, angular): `follow` the goal field; spin at `cfg.spin` when it gives nothing
    (at the goal, or no reachable goal)."""
    a = follow(field, pose, res, lookahead=cfg.lookahead, goal_tol=cfg.goal_tol)
    idle = jnp.all(a == 0.0)
    return jnp.where(idle, jnp.asarray([0.0, cfg.spin], jnp.float32), a)


def _plan_shape(p: Percept, cfg: FrontierConfig):
    return (p.prob.shape[0] // cfg.factor, p.prob.shape[1] // cfg.factor)


def init(env_state, key=None, cfg: FrontierConfig = FrontierConfig()) -> FrontierMemory:
    """Initial memory (no goal). env_state: an ObjectSearch state or a `Percept`; key unused."""
    p = percept(env_state)
    return FrontierMemory(goal=jnp.full((2,), -1, jnp.int32), field=jnp.full(_plan_shape(p, cfg), INF, jnp.float32),
                          last_view=p.t - 1e9, steps=jnp.int32(0))


def plan(env_state, memory: FrontierMemory, key=None, cfg: FrontierConfig = FrontierConfig()) -> FrontierMemory:
    """Re-plan: re-choose the frontier (the current one is kept unless another is `hysteresis`
    metres cheaper) and compute the goal field. Returns the new memory."""
    p = percept(env_state)
    goal, field, _, _, _ = explore_plan(p, memory.goal, cfg)
    return memory.replace(goal=goal, field=field)


def act(env_state, memory: FrontierMemory, key=None, cfg: FrontierConfig = FrontierConfig()):
    """The cheap per-step part: follow the memory's goal field (spin when there is none), hold the
    pan at cfg.pan, trigger a view every cfg.view_period seconds. Returns (action (4,), memory)."""
    p = percept(env_state)
    r = p.res * cfg.factor
    busy = is_busy(p)
    drive = jnp.where(busy, 0.0, drive_to(memory.field, p.pose, r, cfg))
    view = (cfg.view_period > 0) & (p.t - memory.last_view >= cfg.view_period) & ~busy
    action = make_action(drive, cfg.pan, p.pan, view)
    return action, memory.replace(last_view=jnp.where(view, p.t, memory.last_view), steps=memory.steps + 1)


def policy(env_state, memory: FrontierMemory, key=None, cfg: FrontierConfig = FrontierConfig()):
    """Frontier exploration in one function: `plan` every step, then `act`. Returns (action (4,)
    float32 (linear, angular, pan rate, view trigger), memory)."""
    return act(env_state, plan(env_state, memory, key, cfg), key, cfg)


def behaviour(cfg: FrontierConfig = FrontierConfig(), plan_every: int = 4, name: str = "frontier"):
    """The frontier behaviour for `jaxrobot.agents.baselines.runner.rollout`: `plan` every
    `plan_every` steps (skipped on the others even under vmap), `act` every step."""
    return Behaviour(init=functools.partial(init, cfg=cfg), policy=functools.partial(act, cfg=cfg),
                     plan=functools.partial(plan, cfg=cfg), plan_every=int(plan_every), name=name)

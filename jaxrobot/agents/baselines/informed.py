"""Informed search (Ziegler et al. 2010, Sec. 3 "Behavior Implementation") for `ObjectSearch`.

A state machine with explicit modes (memory.mode):
  EXPLORE (0)  laser exploration: follow the wavefront to the nearest reachable frontier of the
               occupancy map (free cells next to unknown ones; Yamauchi).
  VISUAL (1)   visual exploration: the same on the camera's attention map: the nearest reachable,
               known-free cell the SeAM colour layer has never registered (value exactly 0.5).
  APPROACH (2) drive (wavefront + `follow`) to the chosen viewpoint.
  ALIGN (3)    turn in place to the viewpoint's heading (toward its attention region).
  CLASSIFY (4) trigger the recognition component and wait while the env runs it; the viewpoint is
               stored as visited (the env stores the result).
  DONE (5)     nothing left: turn slowly in place (the maps keep updating; plans may find more).
Every `plan_every_s` seconds `plan` analyses the maps: a wavefront from the robot gives the
reachable cells; strong viewpoint suggestions come from the object-on-plane layer, weak ones from
the colour layer (`planning.viewpoints`); suggestions within `visited_radius` of a visited viewpoint
are ignored. Unless a viewpoint is being approached / classified, the next mode is chosen in the
paper's order: a strong suggestion suspends exploration (APPROACH, starting a viewpoint session);
within a session, weak suggestions follow when no strong one remains; then laser exploration while
frontiers remain (ending the session), visual exploration, remaining weak suggestions, DONE. An
approach that takes longer than `approach_timeout` seconds or whose goal becomes unreachable is
abandoned (the goal counts as visited). Frontier and visual-exploration cells within
`reached_radius` of a place the robot has been at a plan are not goals any more (progress).
Camera pan is driven back to 0 (the robot turns instead). When the env searches one target at a
time (`ObjectSearch` search_mode "sequential") and moves on to the next target, the visited
viewpoints are forgotten (they were chosen on the previous target's attention layers, which the env
clears) and a running viewpoint session ends.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any
import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from ..._geometry import world_to_cell, wrap_angle
from ...mapping.frontiers import frontier_mask
from ...planning.viewpoints import viewpoints
from ...planning.wavefront import follow, inflate, point_mask, wavefront
from .runner import Behaviour

EXPLORE, VISUAL, APPROACH, ALIGN, CLASSIFY, DONE = range(6)
MODE_NAMES = ("explore", "visual", "approach", "align", "classify", "done")


@dataclasses.dataclass(frozen=True)
class InformedConfig:
    """Options of the informed search (seconds, metres, radians, cells)."""

    plan_every_s: float = 2.0  # seconds between map analyses
    clearance: float = 0.25  # metres: obstacles are inflated by this for planning
    occ_threshold: float = 0.65  # occupancy probability of an obstacle
    k_strong: int = 4  # viewpoint clusters on the object-on-plane layer
    k_weak: int = 4  # viewpoint clusters on the colour layer
    vp_dilate: float = 1.0  # metres: attention regions are dilated by this (paper: ~1 m)
    vp_clearance: float = 0.3  # metres: viewpoints keep this from obstacles
    vp_max_regions: int = 4
    vp_iters: int = 8  # k-means iterations
    visited_radius: float = 0.5  # metres: suggestions this close to a visited viewpoint are ignored
    max_visited: int = 16  # visited viewpoints remembered (ring buffer)
    min_frontier: int = 3  # cells: fewer reachable frontier cells = laser exploration done
    min_visual: int = 3  # cells: fewer unseen reachable cells = visual exploration done
    reached_radius: float = 0.5  # metres: exploration goals near places visited at plans are dropped
    arrive_dist: float = 0.2  # metres: viewpoint reached
    align_tol: float = 0.15  # radians
    turn_gain: float = 2.0
    approach_timeout: float = 30.0  # seconds
    done_turn: float = 0.3  # angular action in DONE

    def __post_init__(self):
        for name in ("plan_every_s", "vp_dilate", "visited_radius", "arrive_dist", "align_tol", "turn_gain",
                     "approach_timeout", "reached_radius"):
            if not getattr(self, name) > 0:
                raise ValueError(f"InformedConfig: {name} must be > 0, got {getattr(self, name)}")
        for name in ("k_strong", "k_weak", "vp_max_regions", "max_visited"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"InformedConfig: {name} must be >= 1, got {getattr(self, name)}")
        if self.clearance < 0 or self.vp_clearance < 0 or self.vp_iters < 0:
            raise ValueError("InformedConfig: clearance, vp_clearance and vp_iters must be >= 0")
        if not 0.5 < self.occ_threshold < 1:
            raise ValueError(f"InformedConfig: occ_threshold must be in (0.5, 1), got {self.occ_threshold}")


@struct.dataclass
class InformedMemory:
    """Memory of the informed search (Hm x Wm: the env's map grid; ks / kw: k_strong / k_weak)."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> InformedMemory: ...

    mode: jax.Array  # () int32, one of EXPLORE ... DONE
    session: jax.Array  # () bool, processing viewpoint suggestions (weak ones allowed)
    goal: jax.Array  # (2,) float32 metres, viewpoint being approached
    goal_heading: jax.Array  # () float32 radians, heading to take at the viewpoint
    goal_strong: jax.Array  # () bool, the viewpoint is a strong suggestion
    field: jax.Array  # (Hm, Wm) float32 metres to the current goal set (wavefront; inf unreachable)
    reached: jax.Array  # (Hm, Wm) bool cells within reached_radius of the robot at some plan
    visited: jax.Array  # (V, 2) float32 metres, visited viewpoints (far away when unused)
    n_visited: jax.Array  # () int32 viewpoints stored so far (ring buffer index)
    mode_time: jax.Array  # () float32 seconds in the current mode
    plans: jax.Array  # () int32 plans run
    strong_xy: jax.Array  # (ks, 2) float32 last strong suggestions (unvisited ones valid)
    strong_valid: jax.Array  # (ks,) bool
    weak_xy: jax.Array  # (kw, 2) float32 last weak suggestions
    weak_valid: jax.Array  # (kw,) bool
    n_frontier: jax.Array  # () int32 reachable laser-frontier goal cells at the last plan
    n_visual: jax.Array  # () int32 reachable unseen goal cells at the last plan
    target: jax.Array  # () int32 the env's current target when the visited list was started



def make_informed(env, cfg: InformedConfig = InformedConfig()) -> Behaviour:
    """The informed search for an `ObjectSearch` env (uses its map grid, resolution, dt and pan limits)."""
    c = env.config
    res = float(c.map_resolution)
    shape = tuple(env.map_shape)
    dt = float(c.dt)
    pan_step = float(c.max_pan_rate) * dt
    every = max(1, int(round(cfg.plan_every_s / dt)))
    far = jnp.float32(1e6)
    h, w = shape
    ys = (jnp.arange(h, dtype=jnp.float32) + 0.5) * res
    xs = (jnp.arange(w, dtype=jnp.float32) + 0.5) * res

    def init(state, key):
        ks, kw = cfg.k_strong, cfg.k_weak
        z = jnp.zeros((), jnp.float32)
        return InformedMemory(
            mode=jnp.int32(EXPLORE), session=jnp.zeros((), bool), goal=jnp.zeros((2,), jnp.float32),
            goal_heading=z, goal_strong=jnp.zeros((), bool), field=jnp.full(shape, jnp.inf, jnp.float32),
            reached=jnp.zeros(shape, bool), visited=jnp.full((cfg.max_visited, 2), far, jnp.float32),
            n_visited=jnp.zeros((), jnp.int32), mode_time=z, plans=jnp.zeros((), jnp.int32),
            strong_xy=jnp.zeros((ks, 2), jnp.float32), strong_valid=jnp.zeros((ks,), bool),
            weak_xy=jnp.zeros((kw, 2), jnp.float32), weak_valid=jnp.zeros((kw,), bool),
            n_frontier=jnp.zeros((), jnp.int32), n_visual=jnp.zeros((), jnp.int32),
            target=jnp.asarray(getattr(state.pipeline_state, "current", 0), jnp.int32))

    def _store(mem, xy, do):
        slot = mem.n_visited % cfg.max_visited
        visited = jnp.where(do, mem.visited.at[slot].set(xy), mem.visited)
        return mem.replace(visited=visited, n_visited=mem.n_visited + do.astype(jnp.int32))

    def _unvisited(vp, visited):
        d = jnp.sqrt(jnp.sum((vp.xy[:, None, :] - visited[None, :, :]) ** 2, -1))  # (k, V)
        return vp.valid & jnp.all(d > cfg.visited_radius, axis=1)

    def _at(grid, xy):
        i, j = world_to_cell(xy, res, (h, w))
        return grid[i, j]

    def plan(state, mem: InformedMemory, key):
        ps = state.pipeline_state
        pose = ps.robot.pose
        cur = jnp.asarray(getattr(ps, "current", 0), jnp.int32)
        new_target = cur != mem.target
        mem = mem.replace(visited=jnp.where(new_target, far, mem.visited),
                          n_visited=jnp.where(new_target, 0, mem.n_visited).astype(jnp.int32),
                          session=mem.session & ~new_target, target=cur)
        occ = env.occupancy_prob(ps)
        obstacle = occ > cfg.occ_threshold
        free = ~inflate(obstacle, res, cfg.clearance) & (occ < 0.5)
        dist_r = wavefront(free, point_mask(shape, res, pose[:2]), res)
        reach = jnp.isfinite(dist_r)
        near = (xs[None, :] - pose[0]) ** 2 + (ys[:, None] - pose[1]) ** 2 <= cfg.reached_radius ** 2
        reached = mem.reached | near
        fr_goal = frontier_mask(occ) & reach & free & ~reached
        vis_goal = (ps.seam.colour == 0.5) & reach & free & ~reached
        n_fr, n_vis = jnp.sum(fr_goal).astype(jnp.int32), jnp.sum(vis_goal).astype(jnp.int32)
        kw: dict[str, Any] = dict(dilate_m=cfg.vp_dilate, min_clearance=cfg.vp_clearance,
                                  occ_threshold=cfg.occ_threshold, max_regions=cfg.vp_max_regions, iters=cfg.vp_iters)
        strong = viewpoints(ps.seam.on_plane, occ, dist_r, res, cfg.k_strong, **kw)
        weak = viewpoints(ps.seam.colour, occ, dist_r, res, cfg.k_weak, **kw)
        # abandon an approach that takes too long or whose goal became unreachable
        timeout = (mem.mode == APPROACH) & ((mem.mode_time > cfg.approach_timeout) | ~jnp.isfinite(_at(dist_r, mem.goal)))
        mem = _store(mem, mem.goal, timeout)
        s_ok_m, w_ok_m = _unvisited(strong, mem.visited), _unvisited(weak, mem.visited)
        s_ok, w_ok = jnp.any(s_ok_m), jnp.any(w_ok_m)
        s_pick = jnp.argmin(jnp.where(s_ok_m, jax.vmap(lambda p: _at(dist_r, p))(strong.xy), jnp.inf))
        w_pick = jnp.argmin(jnp.where(w_ok_m, jax.vmap(lambda p: _at(dist_r, p))(weak.xy), jnp.inf))
        busy = ((mem.mode == APPROACH) | (mem.mode == ALIGN) | (mem.mode == CLASSIFY)) & ~timeout
        f_ok, v_ok = n_fr >= cfg.min_frontier, n_vis >= cfg.min_visual
        take_s = ~busy & s_ok
        take_w = ~busy & ~s_ok & ((mem.session & w_ok) | (~f_ok & ~v_ok & w_ok))
        new_mode = jnp.where(take_s | take_w, APPROACH,
                             jnp.where(f_ok, EXPLORE, jnp.where(v_ok, VISUAL, DONE)))
        mode = jnp.where(busy, mem.mode, new_mode).astype(jnp.int32)
        session = jnp.where(busy, mem.session, take_s | take_w)
        goal = jnp.where(take_s, strong.xy[s_pick], jnp.where(take_w, weak.xy[w_pick], mem.goal))
        heading = jnp.where(take_s, strong.heading[s_pick], jnp.where(take_w, weak.heading[w_pick], mem.goal_heading))
        gmask = jnp.where(mode == APPROACH, point_mask(shape, res, goal),
                          jnp.where(mode == EXPLORE, fr_goal, vis_goal))
        field = wavefront(free, gmask, res)
        return mem.replace(mode=mode, session=session, goal=goal.astype(jnp.float32),
                           goal_heading=heading.astype(jnp.float32),
                           goal_strong=jnp.where(busy, mem.goal_strong, take_s), field=field, reached=reached,
                           mode_time=jnp.where(mode == mem.mode, mem.mode_time, 0.0).astype(jnp.float32),
                           plans=mem.plans + 1, strong_xy=strong.xy, strong_valid=s_ok_m, weak_xy=weak.xy,
                           weak_valid=w_ok_m, n_frontier=n_fr, n_visual=n_vis)

    def policy(state, mem: InformedMemory, key):
        ps = state.pipeline_state
        pose = ps.robot.pose
        pan = jnp.clip(-ps.pan / pan_step, -1.0, 1.0)
        mode = mem.mode
        go = follow(mem.field, pose, res)
        arrive = (mode == APPROACH) & (jnp.hypot(pose[0] - mem.goal[0], pose[1] - mem.goal[1]) < cfg.arrive_dist)
        aligning = (mode == ALIGN) | arrive
        err = wrap_angle(mem.goal_heading - pose[2])
        faced = aligning & (jnp.abs(err) < cfg.align_tol)
        released = (mode == CLASSIFY) & (ps.busy == 0)
        turn = jnp.stack([0.0, jnp.clip(cfg.turn_gain * err, -1.0, 1.0)])
        drive = jnp.where((mode == EXPLORE) | (mode == VISUAL) | ((mode == APPROACH) & ~arrive), go,
                          jnp.where(aligning & ~faced, turn,
                                    jnp.where(mode == DONE, jnp.stack([0.0, cfg.done_turn]), 0.0)))
        new_mode = jnp.where(faced, CLASSIFY, jnp.where(arrive, ALIGN, jnp.where(released, EXPLORE, mode)))
        mem = _store(mem, mem.goal, faced)
        action = jnp.concatenate([drive, jnp.stack([pan, jnp.where(faced, 1.0, -1.0)])]).astype(jnp.float32)
        mem = mem.replace(mode=new_mode.astype(jnp.int32),
                          mode_time=jnp.where(new_mode == mode, mem.mode_time + dt, 0.0).astype(jnp.float32))
        return action, mem

    return Behaviour(init=init, policy=policy, plan=plan, plan_every=every, name="informed")


def exhausted(state, mem: InformedMemory) -> jax.Array:
    """() bool: the informed search has nothing left to do: its last plan found no unvisited strong or
    weak viewpoint suggestion, fewer than `min_frontier` reachable laser-frontier cells and fewer than
    `min_visual` reachable unseen cells (mode DONE). A stopping rule for `runner.rollout(stop=...)`."""
    return mem.mode == DONE

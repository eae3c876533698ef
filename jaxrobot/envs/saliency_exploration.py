"""SaliencyExploration: PPO explores RL-IAC's office world to learn saliency, driven by a curiosity
reward (RL-IAC, Craye, Filliat, Goudou, IROS 2016).

One episode is one exploration run of the RL-IAC experiment (`jaxrobot experiment rliac`) for one
robot, with PPO choosing the actions instead of a planner. Everything physical is the RL-IAC
simulation (`jaxrobot.tasks.rliac`, shared with the experiment; its settings are the config's nested
`sim`): the office world and its navigation graph of regions (`build_world`), the frame bank
rendered and depth-segmented once (`build_bank`), and one action of one robot (`make_act`: a move
costs its displacement time at 0.3 m/s, *learn* costs 1 s, draws a frame of the current region,
records the region error Err = 1 - F1 against the segmentation (Eq. 2) in the meta-learner and
updates the online saliency learner). An episode ends when the simulated clock reaches `budget_s`
seconds.

Action (8,) in [-1, 1]: decoded as the argmax over the action slots available in the current
region (stay, up, down, left, right, ccw, cw, learn; `jaxrobot.planning.regions`), so PPO's Gaussian
policy on the vector acts as a stochastic choice among the graph's actions.

Observation (3 R + 1,) float32, R = regions: one-hot of the current region; the learning progress
of every region (`region_progress`, R-MAX value for regions with < `rmax_samples` samples), clipped
to [-1, 1]; min(samples, rmax_samples) / rmax_samples per region; clock / budget_s.

Reward (`reward`, static; only a *learn* action earns one, every kind times `reward_scale`):

* ``lp``: RL-IAC Eq. 5, r = LP_j of the region j learnt in, from the progress before the action
  (the value the planner holds constant; `jaxrobot.curiosity.learning_progress_reward`).
* ``distill``: random network distillation (Burda et al. 2018) prediction-error curiosity (`distill_reward`) of the learnt view (the frame mean-pooled
  by `distill_pool` px, RGB / 255, flattened); the distillation predictor takes one Adam step on it
  (`distill_update`) after each learn: the distillation network is per robot and trained alongside.
* ``novelty``: count-based novelty on an exploration map of `novelty_cell` m cells over the world
  (`novelty_reward`): beta * sum over the cells in the learnt view's footprint of 1 / sqrt(1 + n);
  the footprint of each bank frame is precomputed on the host as the cells whose centres lie within
  `novelty_range` m and hfov / 2 of the camera's pose (`view_footprints`; occlusion ignored);
  counts added after.

All three are computed every step (and reported as metrics reward_lp / reward_distill /
reward_novelty); `reward` picks the one PPO gets. Metrics: learned (1 for a learn action), err_seg
(region error of the learnt frame, 0 for moves), clock_s, success (1 at the episode's end: the
budget was used; PPO's evaluation counts it).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any
import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from .._geometry import wrap_angle
from ..curiosity import (DistillConfig, learner_init, learning_progress_reward, meta_init, novelty_reward, novelty_update,
                         distill_init, distill_reward, distill_update)
from ..planning.regions import NUM_ACTIONS
from ..tasks import rliac as T
from ..tasks.rliac import RliacSimConfig
from . import specs
from .base import JaxRobotEnv, State, apply_overrides, raw_key

if TYPE_CHECKING:
    from ..curiosity.intrinsic import DistillState
    from ..curiosity.progress import MetaState

__all__ = ["SaliencyExploration", "SaliencyExplorationConfig", "SaliencyState", "SaliencyParams", "REWARDS",
           "view_footprints", "pool_view"]

REWARDS = ("lp", "distill", "novelty")

@dataclasses.dataclass(frozen=True)
class SaliencyExplorationConfig:
    """Settings (defaults: CPU-sized). `sim`: the RL-IAC simulation's world, regions, camera, frame
    bank, meta-learner and learner (`jaxrobot.tasks.rliac.RliacSimConfig`)."""

    reward: str = "lp"  # lp | distill | novelty
    reward_scale: float = 1.0
    budget_s: float = 300.0  # simulated seconds per episode
    episode_length: int = 400  # step limit (PPO's truncation); > budget_s / shortest action
    dt: float = 1.0  # nominal (the clock advances by each action's own duration)
    # world, regions, camera, frames, meta-learner, learner (a YAML / override mapping is accepted)
    sim: RliacSimConfig = RliacSimConfig(regions="rooms", frames_per_region=4, camera_width=32, camera_height=24,
                                         random_features=64, memory=1024, samples_per_learn=128, batch_size=64,
                                         lr=0.03)
    # random network distillation
    distill_pool: int = 4
    distill_features: int = 16
    distill_hidden: int = 32
    distill_lr: float = 1e-3
    # count-based novelty
    novelty_cell: float = 0.5
    novelty_range: float = 3.0
    novelty_beta: float = 1.0

    def __post_init__(self):
        if isinstance(self.sim, dict):  # a YAML section or override mapping, applied to the default sim
            default = next(f.default for f in dataclasses.fields(self) if f.name == "sim")
            object.__setattr__(self, "sim", apply_overrides(default, self.sim, "SaliencyExplorationConfig.sim"))
        if not isinstance(self.sim, RliacSimConfig):
            raise ValueError(f"SaliencyExplorationConfig: sim must be a RliacSimConfig or a mapping, got {self.sim!r}")
        if self.reward not in REWARDS:
            raise ValueError(f"SaliencyExplorationConfig: reward must be one of {REWARDS}, got {self.reward!r}")
        for name in ("budget_s", "novelty_cell", "novelty_range", "distill_lr"):
            if not getattr(self, name) > 0:
                raise ValueError(f"SaliencyExplorationConfig: {name} must be > 0, got {getattr(self, name)}")
        for name in ("episode_length", "distill_pool", "distill_features", "distill_hidden"):
            if getattr(self, name) < 1:
                raise ValueError(f"SaliencyExplorationConfig: {name} must be >= 1, got {getattr(self, name)}")
        if self.sim.frames_per_region < 1:
            raise ValueError(f"SaliencyExplorationConfig: sim.frames_per_region must be >= 1, "
                             f"got {self.sim.frames_per_region}")
        if self.sim.camera_width % self.distill_pool or self.sim.camera_height % self.distill_pool:
            raise ValueError(f"SaliencyExplorationConfig: distill_pool={self.distill_pool} must divide the camera size "
                             f"{self.sim.camera_width} x {self.sim.camera_height}")


@struct.dataclass
class SaliencyParams:
    """Dynamic params of SaliencyExploration (float32 scalars, vmappable for sweeps)."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> SaliencyParams: ...

    reward_scale: jax.Array | float = 1.0  # factor on the selected curiosity reward
    novelty_beta: jax.Array | float = 1.0  # weight of the count-based novelty reward


@struct.dataclass
class SaliencyState:
    """pipeline_state of SaliencyExploration (one robot)."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> SaliencyState: ...

    region: jax.Array  # () int32
    clock: jax.Array  # () float32 seconds
    learner: object  # LearnerState
    meta: MetaState
    distill: DistillState
    counts: jax.Array  # (Hn, Wn) int32 novelty visit counts
    key: jax.Array
    t: jax.Array  # () int32 steps
    params: SaliencyParams  # dynamic reward params (vmappable)


def pool_view(rgb, pool: int) -> jax.Array:
    """Distillation input of a view: rgb (H, W, 3) uint8 -> (H / pool * W / pool * 3,) float32, the mean of
    RGB / 255 over pool x pool blocks, row-major."""
    rgb = jnp.asarray(rgb, jnp.float32) / 255.0
    h, w, _ = rgb.shape
    return rgb.reshape(h // pool, pool, w // pool, pool, 3).mean((1, 3)).reshape(-1)


def view_footprints(poses, grid_shape, cell: float, rng: float, hfov: float) -> np.ndarray:
    """Host: flat novelty-map cells seen from each pose. poses (..., 3) [x, y, theta] (m, rad);
    grid_shape (Hn, Wn) of `cell` m cells (cell (i, j) centred at ((j + .5) cell, (i + .5) cell)).
    A cell is seen when its centre is within `rng` m of (x, y) (and not exactly at it) and within
    hfov / 2 of the heading.
    Returns (..., M) int32 indices i * Wn + j, padded with Hn * Wn (M = the most cells any pose sees)."""
    poses = np.asarray(poses, np.float64)
    hn, wn = grid_shape
    cy: np.ndarray
    cx: np.ndarray
    cy, cx = np.meshgrid((np.arange(hn) + 0.5) * cell, (np.arange(wn) + 0.5) * cell, indexing="ij")
    cx, cy = cx.reshape(-1), cy.reshape(-1)
    flat = poses.reshape(-1, 3)
    seen = []
    for x, y, th in flat:
        dx, dy = cx - x, cy - y
        d = np.hypot(dx, dy)
        ang = np.abs(wrap_angle(np.arctan2(dy, dx) - th))
        seen.append(np.flatnonzero((d > 0) & (d <= rng) & (ang <= hfov / 2)))
    m = max(1, max(len(s) for s in seen))
    out = np.full((len(flat), m), hn * wn, np.int32)
    for i, s in enumerate(seen):
        out[i, :len(s)] = s
    return out.reshape(poses.shape[:-1] + (m,))


class SaliencyExploration(JaxRobotEnv):
    """Brax-style env (see module docstring). Building it renders the frame bank (host, once)."""

    def __init__(self, config: SaliencyExplorationConfig = SaliencyExplorationConfig()):
        super().__init__(config)
        c = config
        self.rcfg = c.sim
        try:
            self.rcfg.validate("sim")
        except ValueError as e:  # ConfigError: name the env
            raise ValueError(f"SaliencyExplorationConfig: {e}") from e
        self.office, self.regions = T.build_world(self.rcfg)  # the World (constant) and its regions
        self.bank = T.build_bank(self.rcfg, self.office, self.regions)
        self.lc = T.learner_config(self.rcfg)
        self.act_fn = T.make_act(self.rcfg, self.office, self.regions, self.bank)
        ww, wh = self.office.extent
        self.grid_shape = (int(math.ceil(wh / c.novelty_cell)), int(math.ceil(ww / c.novelty_cell)))
        self.footprints = jnp.asarray(view_footprints(self.bank["pose"], self.grid_shape, c.novelty_cell,
                                                      c.novelty_range, c.sim.camera_hfov))  # (R, F, M)
        self.distill_cfg = DistillConfig(obs_size=(c.sim.camera_width // c.distill_pool) * (c.sim.camera_height // c.distill_pool) * 3,
                                 features=c.distill_features, hidden=(c.distill_hidden, c.distill_hidden), lr=c.distill_lr)
        self._mask = self.regions.action_mask()

    # ------------------------------------------------------------------ sizes
    @property
    def num_regions(self) -> int:
        return int(self.regions.max_regions)

    @property
    def observation_spec(self) -> specs.BoundedArray:
        """(3 R + 1,) float32: one-hot region and sample fractions in [0, 1], progress in [-1, 1],
        clock / budget_s in [0, inf) (the last action may end past the budget)."""
        r = self.num_regions
        lo = [0.0] * r + [-1.0] * r + [0.0] * r + [0.0]
        hi = [1.0] * r + [1.0] * r + [1.0] * r + [math.inf]
        return specs.BoundedArray((3 * r + 1,), jnp.float32, lo, hi, name="observation")

    @property
    def action_spec(self) -> specs.BoundedArray:
        """(NUM_ACTIONS,) float32 in [-1, 1]: one score per action slot (argmax over available ones)."""
        return specs.BoundedArray((NUM_ACTIONS,), jnp.float32, -1.0, 1.0, name="action")

    def default_params(self) -> SaliencyParams:
        """The config's reward params as a `SaliencyParams` pytree."""
        return self.config_params(self.config)

    @staticmethod
    def config_params(config: SaliencyExplorationConfig) -> SaliencyParams:
        """The dynamic reward params (reward_scale, novelty_beta) of a config."""
        return SaliencyParams(reward_scale=jnp.float32(config.reward_scale),
                              novelty_beta=jnp.float32(config.novelty_beta))

    def world(self, pipeline_state=None):
        """The World of an episode: the office, the same for every episode."""
        return self.office

    def viewer_pose(self, pipeline_state: SaliencyState) -> jax.Array:
        """(3,) the current region's centroid (x, y metres) and orientation-bin centre (radians)."""
        reg = pipeline_state.region
        return jnp.concatenate([self.regions.centroid[reg], self.regions.theta[reg][None]]).astype(jnp.float32)

    @property
    def viewer_radius(self) -> float:
        """Robot body radius drawn by the viewer, metres."""
        return 0.2

    # ------------------------------------------------------------------ pieces
    def progress(self, meta) -> jax.Array:
        """(R,) learning progress per region of a MetaState (the experiment's tau / R-MAX)."""
        return T.progress_of(self.rcfg, meta)

    def decode(self, region, action) -> jax.Array:
        """() int32 action slot: argmax of action (A,) over the slots available in `region`."""
        a = jnp.asarray(action, jnp.float32)
        return jnp.argmax(jnp.where(self._mask[region], a, -jnp.inf)).astype(jnp.int32)

    def _obs(self, ps: SaliencyState) -> jax.Array:
        c = self.config
        r = self.num_regions
        count = jnp.minimum(ps.meta.count, c.sim.rmax_samples).astype(jnp.float32) / max(c.sim.rmax_samples, 1)
        return jnp.concatenate([jax.nn.one_hot(ps.region, r, dtype=jnp.float32),
                                jnp.clip(self.progress(ps.meta), -1.0, 1.0), count,
                                jnp.reshape(ps.clock / c.budget_s, (1,))]).astype(jnp.float32)

    def rewards(self, ps: SaliencyState, view, cells, learned):
        """The three curiosity rewards of one step, before `reward_scale`: {"lp", "distill", "novelty"}
        () float32, each 0 unless `learned`. ps: the state before the action; view (1, D): the
        learnt frame pooled (`pool_view`); cells (M,): its novelty-map footprint."""
        lp = learning_progress_reward(self.progress(ps.meta), ps.region, 1.0, learned)
        distill = jnp.where(learned, distill_reward(self.distill_cfg, ps.distill, view)[0], 0.0)
        nov = jnp.where(learned, novelty_reward(ps.counts, cells, ps.params.novelty_beta), 0.0)
        return {"lp": lp, "distill": distill.astype(jnp.float32), "novelty": nov.astype(jnp.float32)}

    # ------------------------------------------------------------------ Brax API
    def reset(self, rng, params: SaliencyParams | None = None) -> State:
        """A fresh run in a random region; params: dynamic reward params (default `default_params()`)."""
        if params is None:
            params = self.default_params()
        params = jax.tree_util.tree_map(lambda v: jnp.asarray(v, jnp.float32), params)
        key = raw_key(rng)
        key, k1, k2, k3 = jax.random.split(key, 4)
        region = jax.random.randint(k1, (), 0, self.regions.num_regions, dtype=jnp.int32)
        ps = SaliencyState(region=region, clock=jnp.zeros((), jnp.float32), learner=learner_init(self.lc, k2),
                           meta=meta_init(self.num_regions, self.config.sim.history), distill=distill_init(self.distill_cfg, k3),
                           counts=jnp.zeros(self.grid_shape, jnp.int32), key=key, t=jnp.zeros((), jnp.int32),
                           params=params)
        zero = jnp.zeros((), jnp.float32)
        metrics = {"learned": zero, "err_seg": zero, "clock_s": zero, "success": zero, "reward_lp": zero,
                   "reward_distill": zero, "reward_novelty": zero}
        return State(pipeline_state=ps, obs=self._obs(ps), reward=zero, done=zero, metrics=metrics,
                     info={"t": ps.t})

    def step(self, state: State, action) -> State:
        c = self.config
        ps: SaliencyState = state.pipeline_state
        key, k_frame, k_learn = jax.random.split(ps.key, 3)
        a = self.decode(ps.region, action)
        active = ps.clock < c.budget_s
        out = self.act_fn(ps.learner, ps.meta, ps.region, ps.clock, a, active, k_frame, k_learn)
        learned = out.learned
        view = pool_view(out.rgb, c.distill_pool)[None]
        cells = self.footprints[ps.region, out.frame]
        rw = self.rewards(ps, view, cells, learned)
        new_rnd, _ = distill_update(self.distill_cfg, ps.distill, view)
        distill = jax.tree.map(lambda n, o: jnp.where(learned, n, o), new_rnd, ps.distill)
        counts = jnp.where(learned, novelty_update(ps.counts, cells), ps.counts)
        t = ps.t + 1
        nps = SaliencyState(region=out.region, clock=out.clock, learner=out.learner, meta=out.meta, distill=distill,
                            counts=counts, key=key, t=t, params=ps.params)
        done = (out.clock >= c.budget_s).astype(jnp.float32)
        reward = (ps.params.reward_scale * rw[c.reward]).astype(jnp.float32)
        lf = learned.astype(jnp.float32)
        metrics = {**state.metrics, "learned": lf, "err_seg": jnp.where(learned, out.err_seg, 0.0).astype(jnp.float32),
                   "clock_s": out.clock, "success": done, "reward_lp": rw["lp"], "reward_distill": rw["distill"],
                   "reward_novelty": rw["novelty"]}
        return state.replace(pipeline_state=nps, obs=self._obs(nps), reward=reward, done=done, metrics=metrics,
                             info={**state.info, "t": t})

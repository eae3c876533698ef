"""`jaxrobot experiment rliac`: RL-IAC's exploration experiment (Craye et al. 2016, Sec. IV-B, Fig. 5-6).

Many robots explore the office world (`Office`, one fixed world) on a navigation graph of regions
(`jaxrobot.planning.regions.office_regions`; default `sim.regions="graph"`: 4 roughly equally
spaced bases per area x 2 orientations = 32 regions, 8 per area, in the style of the paper's Fig. 2); `runs` robots per strategy, the four strategies RND,
IAC, RND+learn and RL-IAC side by side, all vmapped. Each step a strategy picks an action: a move
costs its displacement time, *learn* (1 s) takes a frame at a random pose of the current region,
measures the region error Err = 1 - F1 of the current saliency against the depth segmentation
(Eq. 2; recorded in the meta-learner, which gives the learning progress of Eq. 3-4 with R-MAX),
then updates the online saliency learner with the frame (`jaxrobot.curiosity`). Every `eval_every`
simulated seconds the *overall error rate* is measured: 1 - F1 against the renderer's ground-truth
object masks, averaged over a fixed evaluation set of `eval_frames` (100) frames from every area
(rendered once; `eval_set="paper"`: any content, frames showing no object included, as the paper's
100 labelled frames; `"objects"`: each showing at least `eval_min_object_px` object pixels).

Frames: with `sim.frames_per_region` > 0 (default) every region gets that many frames rendered and
segmented once at random poses of the region, and a learn action draws one of them at random: the
paper's own protocol (its frames came from a recorded dataset with SLAM poses). With 0, each learn
action renders and segments a fresh frame at a random pose (costly on a CPU: the depth segmentation
runs for every robot at every step, as `vmap` evaluates both sides of the learn / move choice).

The simulation is one jitted function: a `lax.scan` over evaluation times, inside it a
`lax.while_loop` that steps every robot whose clock is before the next evaluation time, vmapped
over robots x strategies. The error at time t uses the learner after the action running at t.
Area shares (Fig. 6): per robot, the learn actions (frames) per area in a sliding window of
`window_s` seconds ending at each evaluation time, divided by the frames in the window.

Box proposals (Fig. 3, `rliac_proposals`): after the simulation, the final learners' saliency on
the evaluation frames scores SegBoxes and the EdgeBoxes substitute with the SCscore (Eq. 1); the
detection rate against the number of proposals (top `proposals_k`) at IoU `proposals_iou` against
the ground-truth object boxes of the renderer's labels.

Allocation (`allocation_summary`, per strategy in results.json `allocation`): per run, each area's
share of the frames learnt over the whole run against the run's mean measured learning progress of
the area (Eq. 3-4 without the R-MAX value, averaged over the evaluation times and the area's
regions), Spearman's correlation over the (run, area) pairs with a 95 % bootstrap interval over
runs; the same against the share of regions per area, and share - region share per area.
`epsilon_compare` re-runs the same runs with RL-IAC's epsilon step read another way.

Outputs in DIR: results.json (per strategy: time_s, error_mean, error_ci, area_share, allocation,
plus counts of learn and move actions; `proposals`: the Fig. 3 curves), error.png (Fig. 5),
area_share.png (Fig. 6), proposals.png (Fig. 3) and regions.png (the layout of regions and areas).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any
import dataclasses
import math
import os
import time

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from jax import lax

from .._errors import ConfigError
from ..curiosity import learner_init, meta_init, region_progress
from ..curiosity.metrics import overall_error
from ..perception.features import rgb_features
from ..planning import rliac as P
from ..planning.regions import LEARN
from ..planning.rliac import STRATEGIES, PlannerConfig
from ..tasks.rliac import (Act, RliacSimConfig, build_bank, build_world, camera_of, frame_key,
                           interest_boxes, learner_config, make_act, pose_sampler, progress_of, render_frames,
                           seg_config)
from .._provenance import provenance
from ._common import mean_ci, out_dir, parse_config, write_json
from .rliac_proposals import plot_proposals, run_proposals

NAME = "rliac"

# the simulation's public names, re-exported (they live in `jaxrobot.tasks.rliac`)
__all__ = ["GROUND_TRUTHS", "RliacConfig", "RliacSimConfig", "Act", "build_world", "build_bank", "build_frames", "build_eval",
           "make_act", "make_simulation", "make_overall_error", "progress_of", "area_shares", "area_progress",
           "share_correlation", "allocation_summary", "plot_regions",
           "planner_config", "run", "main"]


@dataclasses.dataclass(frozen=True)
class RliacConfig:
    """Settings of `jaxrobot experiment rliac` (defaults: 2-core CPU, a few minutes): the runs, the
    evaluation set, the planner and the box proposals at the top level; the simulation's world,
    regions, camera, frame bank, meta-learner and learner embedded as `sim` (`RliacSimConfig`)."""

    runs: int = 10  # robots (independent runs) per strategy (the paper: 10)
    duration_s: float = 1500.0  # simulated seconds per run
    eval_every: float = 50.0  # seconds between overall-error evaluations
    window_s: float = 500.0  # sliding window of the area shares, seconds
    seed: int = 0
    # the simulation: world, regions / navigation graph, camera, frame bank, segmentation and ground
    # truth, meta-learner, learner (`--set sim.lr=0.03`, a `sim:` mapping in a config file)
    sim: RliacSimConfig = dataclasses.field(default_factory=RliacSimConfig)
    # evaluation set
    eval_frames: int = 100  # the paper: 100 labelled frames
    eval_set: str = "paper"  # paper (any content, empty frames included) | objects (each shows >= eval_min_object_px)
    eval_min_object_px: int = 30  # eval_set=objects only
    # planner (RL-IAC)
    planner: str = "vi"  # vi | qlearning
    gamma: float = 0.1
    time_aware: bool = False
    episodes: int = 1000
    horizon_s: float = 3600.0
    max_steps: int = 64
    episode_epsilon: float = 0.5
    epsilon: float = 0.1
    # region (the paper's words: travel to a uniformly random region) | action (textbook epsilon-greedy:
    # a uniformly random action of M u {learn}) | adjacent (one uniformly random move, learn excluded)
    epsilon_move: str = "region"
    # also run RL-IAC with this epsilon reading (none | region | action | adjacent): results key
    # "RL-IAC (epsilon_move=<value>)", the same runs' keys; doubles the simulation time
    epsilon_compare: str = "none"
    vi_iters: int = 40
    # box proposals (Fig. 3)
    proposals: bool = True
    proposals_k: int = 100  # proposals per frame
    proposals_iou: float = 0.7
    seg_threshold: float = 0.2  # SCscore threshold of SegBoxes (paper)
    edge_threshold: float = 0.01  # SCscore x edge score threshold of the edge proposals (paper)
    edge_method: str = "edgeboxes"  # edgeboxes (opencv-contrib, on our maps) | substitute (JAX sliding boxes)
    proposals_min_gt_px: int = 10  # an object needs this many pixels in a frame to be a ground-truth box

    def validate(self):
        """Raise ConfigError naming the first impossible value."""
        if not isinstance(self.sim, RliacSimConfig):
            raise ConfigError(f"RliacConfig.sim must be a RliacSimConfig, got {self.sim!r}")
        self.sim.validate("RliacConfig.sim")
        for name in ("runs", "eval_frames", "episodes", "max_steps", "vi_iters", "proposals_k", "proposals_min_gt_px"):
            if getattr(self, name) < 1:
                raise ConfigError(f"RliacConfig.{name} must be >= 1, got {getattr(self, name)}")
        for name in ("duration_s", "eval_every", "window_s", "horizon_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"RliacConfig.{name} must be > 0, got {getattr(self, name)}")
        if self.eval_every > self.duration_s:
            raise ConfigError("RliacConfig.eval_every must be <= duration_s")
        if self.planner not in ("vi", "qlearning"):
            raise ConfigError(f"RliacConfig.planner must be 'vi' or 'qlearning', got {self.planner!r}")
        if self.edge_method not in ("edgeboxes", "substitute"):
            raise ConfigError(f"RliacConfig.edge_method must be 'edgeboxes' or 'substitute', got {self.edge_method!r}")
        if self.epsilon_move not in ("region", "action", "adjacent"):
            raise ConfigError("RliacConfig.epsilon_move must be 'region', 'action' or 'adjacent', "
                              f"got {self.epsilon_move!r}")
        if self.epsilon_compare not in ("none", "region", "action", "adjacent"):
            raise ConfigError("RliacConfig.epsilon_compare must be 'none', 'region', 'action' or 'adjacent', "
                              f"got {self.epsilon_compare!r}")
        if self.eval_set not in ("paper", "objects"):
            raise ConfigError(f"RliacConfig.eval_set must be 'paper' or 'objects', got {self.eval_set!r}")
        if not 0.0 <= self.gamma < 1.0:
            raise ConfigError(f"RliacConfig.gamma must be in [0, 1), got {self.gamma}")
        for name in ("epsilon", "episode_epsilon", "proposals_iou", "seg_threshold", "edge_threshold"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"RliacConfig.{name} must be in [0, 1], got {getattr(self, name)}")


@struct.dataclass
class _Robot:
    """State of one robot (one run of one strategy)."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> _Robot: ...

    strategy: jax.Array  # () int32
    region: jax.Array  # () int32
    clock: jax.Array  # () float32 seconds
    key: jax.Array
    strat: P.StrategyState
    learner: object  # LearnerState
    meta: object  # MetaState
    counts: jax.Array  # (num_bins, num_areas) int32 frames learnt per time bin and area
    learns: jax.Array  # () int32
    moves: jax.Array  # () int32


def planner_config(cfg: RliacConfig) -> PlannerConfig:
    """The RL-IAC planner's `PlannerConfig` of the experiment's config."""
    return PlannerConfig(gamma=cfg.gamma, time_aware=cfg.time_aware, planner=cfg.planner, episodes=cfg.episodes,
                         horizon_s=cfg.horizon_s, max_steps=cfg.max_steps, episode_epsilon=cfg.episode_epsilon,
                         epsilon=cfg.epsilon, epsilon_move=cfg.epsilon_move, vi_iters=cfg.vi_iters)


def build_frames(cfg: RliacConfig, world, regions):
    """Host: the frame bank of `build_bank` and the evaluation set of `build_eval`."""
    return build_bank(cfg.sim, world, regions), build_eval(cfg, world, regions)


def build_eval(cfg: RliacConfig, world, regions):
    """Host: the evaluation set {rgb, seg, label, interest, area, empty, seg_boxes, seg_box_valid} of
    `eval_frames` frames drawn round-robin over the areas (lab, office, corridor, hall, lab, ...)
    from candidate frames at random region poses (a fixed number per region). `eval_set="paper"`:
    any candidate, whatever it shows (the paper's 100 labelled frames of the sequence, frames with
    no object included); "objects": only candidates showing at least `eval_min_object_px` pixels
    of the ground truth (`sim.ground_truth`: objects of interest, or objects). `empty` (N,) bool:
    the frame shows no ground-truth pixel. SegBoxes as [x0, y0, x1, y1] pixels, for the box
    proposals."""
    sim = cfg.sim
    cam = camera_of(sim)
    key = frame_key(sim)
    n = regions.num_regions
    draw = pose_sampler(regions)
    # evaluation set: candidates in every region, keep those showing objects, round-robin over areas
    cand_per_region = max(4, int(math.ceil((8 if cfg.eval_set == "objects" else 2) * cfg.eval_frames / n)))
    rr = jnp.repeat(jnp.arange(n, dtype=jnp.int32), cand_per_region)
    poses = draw(rr, jax.random.split(jax.random.fold_in(key, 2), n * cand_per_region))
    rgb, seg, lab, sboxes, svalid, gt = render_frames(world, cam, poses, seg=seg_config(sim))
    area = np.asarray(regions.area)[np.asarray(rr)]
    obj = ((gt if sim.ground_truth == "interest" else lab) >= 2).reshape(len(lab), -1).sum(1)
    ok = obj >= cfg.eval_min_object_px if cfg.eval_set == "objects" else np.ones(len(obj), bool)
    rng = np.random.default_rng(sim.world_seed)
    pools = [list(rng.permutation(np.flatnonzero(ok & (area == a)))) for a in range(len(regions.area_names))]
    pick: list[int] = []
    while len(pick) < cfg.eval_frames and any(pools):
        for p in pools:
            if p and len(pick) < cfg.eval_frames:
                pick.append(p.pop())
    if len(pick) < cfg.eval_frames:
        raise ConfigError(f"rliac: only {len(pick)} candidate frames qualify (eval_set={cfg.eval_set!r}, "
                          f">= {cfg.eval_min_object_px} ground-truth pixels for 'objects'); lower eval_frames")
    idx = np.asarray(pick)
    return {"rgb": rgb[idx], "seg": seg[idx], "label": lab[idx], "interest": gt[idx], "area": area[idx],
            "empty": obj[idx] == 0,
            "seg_boxes": sboxes[idx], "seg_box_valid": svalid[idx]}


def make_simulation(cfg: RliacConfig, world, regions, bank, ev):
    """A jitted `sim(key) -> (errors (K + 1, S, runs, 2) float32 against GROUND_TRUTHS, counts (S, runs, bins, areas) int32,
    learns (S, runs), moves (S, runs), learners, progress (K + 1, S, runs, R) float32)` for the S = 4
    strategies; K = duration_s // eval_every; learners: the final `LearnerState`s stacked over S x runs
    (strategy-major); progress: each region's measured learning progress (Eq. 3-4, error decrease per
    sample, without the R-MAX value; NaN while a region has fewer than 2 samples) at each evaluation time."""
    lc, pc = learner_config(cfg.sim), planner_config(cfg)
    n_areas = len(regions.area_names)
    k_eval = int(cfg.duration_s // cfg.eval_every)
    n_bins = k_eval + 1
    act = make_act(cfg.sim, world, regions, bank)
    verr = make_overall_error(cfg, ev)

    def progress(meta):
        return progress_of(cfg.sim, meta)

    def init(strategy, key):
        k1, k2, k3 = jax.random.split(key, 3)
        meta = meta_init(regions.max_regions, cfg.sim.history)
        region = jax.random.randint(k1, (), 0, regions.num_regions, dtype=jnp.int32)
        return _Robot(strategy=strategy, region=region, clock=jnp.float32(0.0), key=k3,
                      strat=P.strategy_init(regions, strategy, progress(meta), k2, pc),
                      learner=learner_init(lc, jax.random.fold_in(k2, 1)), meta=meta,
                      counts=jnp.zeros((n_bins, n_areas), jnp.int32), learns=jnp.int32(0), moves=jnp.int32(0))

    def step(rb: _Robot, t_next):
        active = rb.clock < t_next
        key, k1, k2, k3, k4 = jax.random.split(rb.key, 5)
        lp = progress(rb.meta)
        a = P.select_action(regions, rb.strategy, rb.strat, rb.region, lp, k1, pc)
        learn = a == LEARN
        o = act(rb.learner, rb.meta, rb.region, rb.clock, a, active, k2, k3)
        do_learn, learner, meta, region, clock = o.learned, o.learner, o.meta, o.region, o.clock
        strat = P.strategy_update(regions, rb.strategy, rb.strat, rb.region, a, progress(meta), k4, pc)
        strat = jax.tree.map(lambda n, o: jnp.where(active, n, o), strat, rb.strat)
        b = jnp.clip(jnp.floor(rb.clock / cfg.eval_every).astype(jnp.int32) + 1, 0, n_bins - 1)
        counts = rb.counts.at[b, jnp.maximum(regions.area[rb.region], 0)].add(do_learn.astype(jnp.int32))
        return _Robot(strategy=rb.strategy, region=region, clock=clock, key=jnp.where(active, key, rb.key),
                      strat=strat, learner=learner, meta=meta, counts=counts,
                      learns=rb.learns + do_learn.astype(jnp.int32),
                      moves=rb.moves + (active & ~learn).astype(jnp.int32))

    vstep = jax.vmap(step, in_axes=(0, None))

    def measured(meta):  # (R,) Eq. 3-4 progress without R-MAX, NaN below 2 samples
        lp = region_progress(meta, tau=cfg.sim.tau, rmax_samples=0, smooth=cfg.sim.smooth)
        return jnp.where(meta.count >= 2, lp, jnp.nan)

    vmeasured = jax.vmap(measured)

    def interval(robots, k):
        t_next = (k + 1).astype(jnp.float32) * cfg.eval_every
        robots = lax.while_loop(lambda r: jnp.any(r.clock < t_next), lambda r: vstep(r, t_next), robots)
        return robots, (verr(robots.learner), vmeasured(robots.meta))

    @jax.jit
    def sim(key):
        s = len(P.STRATEGIES)
        strategy = jnp.repeat(jnp.arange(s, dtype=jnp.int32), cfg.runs)
        # one key per run index shared by the strategies: the same start region and learner init
        keys = jnp.tile(jax.random.split(key, cfg.runs), (s, 1))
        robots = jax.vmap(init)(strategy, keys)
        e0, p0 = verr(robots.learner), vmeasured(robots.meta)
        robots, (errs, lps) = lax.scan(interval, robots, jnp.arange(k_eval))
        errs = jnp.concatenate([e0[None], errs]).reshape(k_eval + 1, s, cfg.runs, len(GROUND_TRUTHS))
        lps = jnp.concatenate([p0[None], lps]).reshape(k_eval + 1, s, cfg.runs, -1)[..., :regions.num_regions]
        sh = (s, cfg.runs)
        return (errs, robots.counts.reshape(sh + robots.counts.shape[1:]), robots.learns.reshape(sh),
                robots.moves.reshape(sh), robots.learner, lps)

    return sim


GROUND_TRUTHS = ("interest", "objects")


def make_overall_error(cfg: RliacConfig, ev):
    """`verr(learners) -> (B, 2) float32`: the overall error rate (1 - F1, mean over the evaluation
    frames `ev`) of a batch of B `LearnerState`s against the two ground truths of GROUND_TRUTHS:
    the objects of interest (`ev["interest"] >= 2`) and the objects alone (label >= 2)."""
    lc = learner_config(cfg.sim)
    ev_feats = rgb_features(jnp.asarray(ev["rgb"]), space=lc.space)
    ev_label = jnp.asarray(ev["label"])
    targets = (jnp.asarray(ev["interest"]) >= 2, ev_label >= 2)
    one = lambda ls: jnp.stack([overall_error(lc, ls, ev_feats, ev_label, cfg.sim.threshold, target=t)  # noqa: E731
                                for t in targets])
    # one learner at a time: a batch of learners on every evaluation pixel would not fit in memory
    return lambda learners: lax.map(one, learners)


def area_shares(counts, window_bins: int, per_run: bool = False):
    """Sliding-window shares: counts (runs, bins, areas) of frames per time bin -> (bins, areas) mean
    over runs of the fraction of the window's frames in each area (0 where a window has none);
    with `per_run` the (runs, bins, areas) shares of every run."""
    c = np.asarray(counts, np.float64)
    cs = np.cumsum(np.pad(c, ((0, 0), (1, 0), (0, 0))), axis=1)
    nb = c.shape[1]
    hi = np.arange(1, nb + 1)
    lo = np.maximum(hi - window_bins, 0)
    win = cs[:, hi] - cs[:, lo]  # (runs, bins, areas)
    tot = win.sum(-1, keepdims=True)
    share = np.where(tot > 0, win / np.maximum(tot, 1), 0.0)
    return share if per_run else share.mean(0)


def area_progress(progress, area, num_areas: int):
    """Mean measured learning progress per area: progress (runs, T, R) float (NaN = not measured yet)
    at T evaluation times, area (R,) int area of each region -> (runs, num_areas) float64, the mean
    over times and the area's regions of the measured values (NaN where an area has none)."""
    p = np.asarray(progress, np.float64)
    a = np.asarray(area)
    out = np.full((p.shape[0], num_areas), np.nan)
    for k in range(num_areas):
        v = p[:, :, a == k].reshape(p.shape[0], -1)
        n = np.isfinite(v).sum(1)
        out[:, k] = np.where(n > 0, np.nansum(v, 1) / np.maximum(n, 1), np.nan)
    return out


def _pearson(x, y):
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    dx, dy = x - x.mean(), y - y.mean()
    den = math.sqrt(float((dx * dx).sum() * (dy * dy).sum()))
    return float((dx * dy).sum() / den) if den > 0 else float("nan")


def _rank(v):
    """Average ranks (ties share the mean rank), 0-based."""
    v = np.asarray(v, np.float64)
    order = np.argsort(v, kind="mergesort")
    r = np.empty(len(v))
    r[order] = np.arange(len(v), dtype=np.float64)
    for u in np.unique(v):
        m = v == u
        r[m] = r[m].mean()
    return r


def share_correlation(share, x, method: str = "spearman", resamples: int = 2000, seed: int = 0) -> dict:
    """Correlation between each run's area shares and a per-area quantity, with a bootstrap over runs.

    share: (runs, areas) fraction of a run's learnt frames in each area; x: (runs, areas) (e.g. the
    run's mean learning progress per area, `area_progress`) or (areas,) (the same for every run, e.g.
    the share of regions per area). The statistic is the correlation (Pearson, or Spearman = Pearson
    of average ranks) over the pooled (run, area) pairs with finite values; the 95 % interval is the
    2.5 / 97.5 percentiles over `resamples` resamples of whole runs with replacement (NaN
    resamples, e.g. constant x, left out). Returns {"r", "ci95": [lo, hi], "pairs", "runs",
    "method"}; r is NaN when x or share is constant."""
    if method not in ("pearson", "spearman"):
        raise ValueError(f"share_correlation: method must be 'pearson' or 'spearman', got {method!r}")
    s = np.asarray(share, np.float64)
    xv = np.broadcast_to(np.asarray(x, np.float64), s.shape)
    corr = _pearson if method == "pearson" else (lambda a, b: _pearson(_rank(a), _rank(b)))

    def stat(rows):
        a, b = s[rows].ravel(), xv[rows].ravel()
        ok = np.isfinite(a) & np.isfinite(b)
        return corr(a[ok], b[ok]) if ok.sum() >= 3 else float("nan")

    n = s.shape[0]
    r = stat(np.arange(n))
    rng = np.random.default_rng(seed)
    boots = np.asarray([stat(rng.integers(0, n, n)) for _ in range(resamples)])
    boots = boots[np.isfinite(boots)]
    ci = [float(np.percentile(boots, 2.5)), float(np.percentile(boots, 97.5))] if len(boots) else [float("nan")] * 2
    ok = np.isfinite(s) & np.isfinite(xv)
    return {"r": r, "ci95": ci, "pairs": int(ok.sum()), "runs": int(n), "method": method}


def allocation_summary(counts, progress, area, num_areas: int, seed: int = 0) -> dict:
    """Per-strategy allocation analysis of one strategy's runs: counts (runs, bins, areas) frames
    learnt per time bin and area, progress (runs, T, R) measured progress per region, area (R,) int.
    Returns {"share_runs" (runs, areas) frames share per area over the whole run, "progress_runs"
    (runs, areas) `area_progress`, "region_share" (areas,) share of regions per area,
    "share_vs_progress" and "share_vs_regions": `share_correlation` (Spearman), "share_minus_regions":
    per area mean and 95 % bootstrap CI over runs of share - region share}."""
    c = np.asarray(counts, np.float64).sum(1)
    tot = c.sum(1, keepdims=True)
    share = np.where(tot > 0, c / np.maximum(tot, 1), np.nan)
    lp = area_progress(progress, area, num_areas)
    a = np.asarray(area)
    rshare = np.bincount(a[a >= 0], minlength=num_areas) / max(int((a >= 0).sum()), 1)
    diff = share - rshare[None]
    dm: list[Any] = [mean_ci(diff[np.isfinite(diff[:, k]), k], seed=seed + k) if np.isfinite(diff[:, k]).any()
          else {"mean": float("nan"), "ci95": [float("nan")] * 2} for k in range(num_areas)]
    return {"share_runs": share.tolist(), "progress_runs": lp.tolist(), "region_share": rshare.tolist(),
            "share_vs_progress": share_correlation(share, lp, seed=seed),
            "share_vs_regions": share_correlation(share, rshare, seed=seed),
            "share_minus_regions": [{"mean": float(d["mean"]), "ci95": [float(v) for v in d["ci95"]]} for d in dm]}


def _figures(out, res, area_names, regions, world):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"RND": "tab:blue", "IAC": "tab:orange", "RND+learn": "tab:green", "RL-IAC": "tab:red"}
    fig, ax = plt.subplots(figsize=(6, 4))
    for name, r in res.items():
        t = np.asarray(r["time_s"])
        m = np.asarray(r["error_mean"])
        ci = np.asarray(r["error_ci"])
        ax.plot(t, m, label=name, color=colours.get(name, "tab:purple"))
        ax.fill_between(t, ci[:, 0], ci[:, 1], color=colours.get(name, "tab:purple"), alpha=0.2)
    ax.set_xlabel("simulated time (s)")
    ax.set_ylabel("overall error rate (1 - F1)")
    ax.set_title("Overall error vs time (mean, 95% CI over runs)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(os.path.join(out, "error.png"), dpi=120)
    plt.close(fig)

    fig, axes = plt.subplots(1, len(res), figsize=(4 * len(res), 3.4), sharey=True)
    for ax, (name, r) in zip(np.atleast_1d(axes), res.items()):
        t = np.asarray(r["time_s"])
        ys = [np.asarray(r["area_share"][a]) * 100 for a in area_names]
        ax.stackplot(t, *ys, labels=area_names)
        ax.set_title(name)
        ax.set_xlabel("simulated time (s)")
        ax.set_ylim(0, 100)
    np.atleast_1d(axes)[0].set_ylabel("% of frames in window")
    np.atleast_1d(axes)[-1].legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "area_share.png"), dpi=120)
    plt.close(fig)
    plot_regions(os.path.join(out, "regions.png"), world, regions)


def plot_regions(path, world, regions):
    """Figure of the navigation graph: floor coloured by area, base cells outlined, centroids and
    up/down/left/right edges."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cm = np.asarray(regions.cell_map)
    occ = np.asarray(world.occupancy)
    res = world.resolution
    n_o = regions.num_orientations
    area_of_base = {}
    for r in range(regions.num_regions):
        area_of_base[int(regions.base[r])] = int(regions.area[r])
    amap = np.full(cm.shape, np.nan)
    for b_, a in area_of_base.items():
        amap[cm == b_] = a
    h, w = cm.shape
    fig, ax = plt.subplots(figsize=(9, 6))
    ext = (0, w * res, 0, h * res)
    ax.imshow(np.where(occ, 0.2, 1.0), origin="lower", extent=ext, cmap="gray", vmin=0, vmax=1)
    ax.imshow(amap, origin="lower", extent=ext, cmap="Pastel1", alpha=0.8, vmin=0, vmax=8)
    edge = np.zeros(cm.shape, bool)
    edge[:, 1:] |= cm[:, 1:] != cm[:, :-1]
    edge[1:, :] |= cm[1:, :] != cm[:-1, :]
    ax.imshow(np.where(edge & (cm >= 0), 1.0, np.nan), origin="lower", extent=ext, cmap="gray_r", vmin=0, vmax=1)
    cen = np.asarray(regions.centroid)
    nbr = np.asarray(regions.nbr)
    for r in range(0, regions.num_regions, n_o):
        for s in range(1, 5):
            q = nbr[r, s]
            if q >= 0:
                ax.plot([cen[r, 0], cen[q, 0]], [cen[r, 1], cen[q, 1]], "k-", lw=0.8)
    ax.plot(cen[:regions.num_regions:n_o, 0], cen[:regions.num_regions:n_o, 1], "ko", ms=3)
    for k, name in enumerate(regions.area_names):
        ax.plot([], [], "s", color=plt.get_cmap("Pastel1")(k / 8), label=name, ms=10)
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(f"{regions.num_regions // n_o} bases x {n_o} orientations = {regions.num_regions} regions")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(cfg: RliacConfig, out: str | None = None, verbose: bool = True) -> dict:
    """Run the experiment; returns the results dict (and writes DIR/results.json + figures when `out`)."""
    t0 = time.time()
    sim_cfg = cfg.sim
    world, regions = build_world(sim_cfg)
    bank, ev = build_frames(cfg, world, regions)
    t1 = time.time()
    sim = make_simulation(cfg, world, regions, bank, ev)
    errs, counts, learns, moves, learners, lps = jax.block_until_ready(sim(jax.random.PRNGKey(cfg.seed)))
    errs, counts, lps = np.asarray(errs), np.asarray(counts), np.asarray(lps)
    r_area = np.asarray(regions.area)[:regions.num_regions]
    k = errs.shape[0]
    times = (np.arange(k) * cfg.eval_every).tolist()
    wb = max(int(round(cfg.window_s / cfg.eval_every)), 1)
    main = GROUND_TRUTHS.index(sim_cfg.ground_truth)

    def summary(s, errs, counts, learns, moves, lps):
        sh = area_shares(counts[s], wb)
        shr = area_shares(counts[s], wb, per_run=True)
        r = {"time_s": times, "ground_truth": sim_cfg.ground_truth,
             "area_share": {a: sh[:, j].tolist() for j, a in enumerate(regions.area_names)},
             "area_share_runs": {a: shr[:, :, j].tolist() for j, a in enumerate(regions.area_names)},
             "learn_actions_mean": float(np.mean(learns[s])), "move_actions_mean": float(np.mean(moves[s])),
             "allocation": allocation_summary(counts[s], lps[:, s].transpose(1, 0, 2), r_area,
                                              len(regions.area_names), seed=cfg.seed)}
        for g, gname in enumerate(GROUND_TRUTHS):
            e = errs[:, s, :, g]
            cis = [mean_ci(e[i], seed=cfg.seed + i) for i in range(k)]
            sfx = "" if g == main else f"_{gname}"
            r.update({f"error{sfx}_mean": [float(c["mean"]) for c in cis],
                      f"error{sfx}_ci": [[float(c["ci95"][0]), float(c["ci95"][1])] for c in cis],
                      f"error{sfx}_runs_final": e[-1].tolist(), f"error{sfx}_runs": e.T.tolist()})
        return r

    res = {name: summary(s, errs, counts, learns, moves, lps) for s, name in enumerate(STRATEGIES)}
    if cfg.epsilon_compare != "none":
        # the same runs (same key) with RL-IAC's epsilon step read the other way; only RL-IAC's rows kept
        cfg2 = dataclasses.replace(cfg, epsilon_move=cfg.epsilon_compare)
        sim2 = make_simulation(cfg2, world, regions, bank, ev)
        e2, c2, l2, m2, _, p2 = jax.block_until_ready(sim2(jax.random.PRNGKey(cfg.seed)))
        res[f"RL-IAC (epsilon_move={cfg.epsilon_compare})"] = summary(
            STRATEGIES.index("RL-IAC"), np.asarray(e2), np.asarray(c2), l2, m2, np.asarray(p2))
    t2 = time.time()
    extra = {}
    if cfg.proposals:
        interest = sim_cfg.ground_truth == "interest"
        n_gt = world.num_objects + (len(interest_boxes(seg_config(sim_cfg))) if interest else 0)
        ev_gt = {**ev, "label": ev["interest"]} if interest else ev
        extra["proposals"] = run_proposals(learner_config(sim_cfg), ev_gt, learners, list(STRATEGIES), n_gt,
                                           k=cfg.proposals_k, iou=cfg.proposals_iou, seg_threshold=cfg.seg_threshold,
                                           edge_threshold=cfg.edge_threshold, min_gt_px=cfg.proposals_min_gt_px,
                                           edge_method=cfg.edge_method)
    t3 = time.time()
    meta = {"config": dataclasses.asdict(cfg), "num_regions": regions.num_regions,
            "regions_per_area": np.bincount(r_area, minlength=len(regions.area_names)).tolist(),
            "eval_frames": int(len(ev["empty"])), "eval_empty_frames": int(np.sum(ev["empty"])),
            "area_names": list(regions.area_names), "setup_s": t1 - t0, "simulation_s": t2 - t1,
            "proposals_s": t3 - t2, "device": str(jax.devices()[0]), "provenance": provenance()}
    if out is not None:
        write_json(os.path.join(out, "results.json"), {**res, **extra, "meta": meta})
        _figures(out, res, regions.area_names, regions, world)
        if cfg.proposals:
            plot_proposals(os.path.join(out, "proposals.png"), extra["proposals"])
    if verbose:
        print(f"rliac: {regions.num_regions} regions, setup {t1 - t0:.1f} s, simulation (incl. compile) "
              f"{t2 - t1:.1f} s on {meta['device']}")
        for name, r in res.items():
            print(f"  {name:10s} error {r['error_mean'][0]:.3f} -> {r['error_mean'][-1]:.3f} "
                  f"(learn {r['learn_actions_mean']:.0f}, moves {r['move_actions_mean']:.0f}); share vs progress "
                  f"rho {r['allocation']['share_vs_progress']['r']:.2f} {np.round(r['allocation']['share_vs_progress']['ci95'], 2)}")
        if cfg.proposals:
            p = extra["proposals"]
            print(f"  proposals ({t3 - t2:.1f} s): {p['frames']} frames, {p['gt_boxes']} gt boxes; detection rate "
                  "at 10 / 100 proposals:")
            for m, y in p["curves"].items():
                print(f"    {m:34s} {y[min(9, len(y) - 1)]:.3f} / {y[-1]:.3f}")
    return {**res, **extra, "meta": meta}


def main(config_path: str | None, out: str | None, sets: list[str]) -> int:
    """CLI entry: `jaxrobot experiment rliac [--config F] [--out DIR] [--set key=value ...]`."""
    cfg = parse_config(RliacConfig, config_path, sets)
    d = out_dir(out, NAME, cfg)
    run(cfg, d)
    print(f"rliac: results in {d}")
    return 0

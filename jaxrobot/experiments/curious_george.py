"""`jaxrobot experiment curious-george`: Curious George's attentive exploration vs frontier-only
exploration (Meger et al. 2008). The paper reports no such table; this comparison is ours.

Both behaviours run on the same `runs` randomly furnished apartments (`ObjectSearch`: bank of
`runs` worlds from `bank_seed`, three known target objects on furniture or the floor plus
distractors; run i uses world i, the same start pose and the same recognition draws' seed for
both) for the same simulated `time_budget` seconds. A "view" is the env's classify action (the
foveal image of the paper: `classify_time` seconds standing still, then the recognition stand-in).
  attention: `agents.baselines.attention` (spectral saliency + obstacle map -> potential objects
             registered in the map, looked at from new directions chosen by view-angle histograms;
             frontier exploration and coverage-planned gaze in between);
  frontier:  `agents.baselines.frontier` (Yamauchi frontier exploration, camera straight ahead, a
             view every `frontier_view_period` seconds: the same view mechanism without attention);
  attention_no_permanence: attention without object permanence (views_wanted = 1: each potential
             object is viewed once, no view-angle histogram chooses further views, no looking back);
  attention_fovea: attention on the env with a foveal camera (`fovea_hfovs` zoom settings,
             `fovea_width` x `fovea_height` pixels): views are foveal images aimed and zoomed at the
             viewed object (`agents.baselines.fovea`).
`variants` lists the ones run (attention and frontier always first when listed).
Per run and behaviour:
  objects_found_per_run   distinct targets the recognition stand-in identified (0..3);
  views_per_object        views whose classified frame (peripheral, or foveal) shows >=
                          `min_view_pixels` pixels of a target, averaged over the three targets;
  view_angle_spread_deg   per target with >= 1 such view, the shortest arc (degrees) holding all its
                          viewing directions (object -> camera bearings; 0 for one view), averaged
                          over those targets; runs where no target was viewed are left out
                          (if no run viewed any target: 0 with view_angle_spread_defined false).
saliency_ms_per_frame: measured host time of the batched saliency step (`attention.attend`:
opponent channels, spectral residual, obstacle map, bright regions) on the runs' final frames,
per frame (the frontier baseline does not run it; the figure is given for both keys).

DIR/results.json: {"runs", "time_budget_s", "steps", "config", "comparison", "wall_s",
"saliency_ms_per_frame", "attention": {...}, "frontier": {...}}; each behaviour has the three
metrics above, classifications_per_run, potential_objects_per_run (attention), false_positives_per_run,
coverage (each {"mean", "ci95"}), saliency_ms_per_frame and the per-run lists.
Figures: DIR/metrics.png (the metrics with 95 % intervals), DIR/example_run.png (run 0's paths,
targets and view poses of both behaviours).
"""
from __future__ import annotations

import dataclasses
import functools
import math
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ..agents.baselines import attention as A
from ..agents.baselines import coverage as C
from ..agents.baselines import fovea as FV
from ..agents.baselines import frontier as F
from ..agents.baselines.attention import attend
from ..agents.baselines.permanence import angle_spread
from ..agents.baselines.runner import rollout
from ._common import ConfigError, experiment_main, mean_ci, search_env
from ._common import parse_config  # noqa: F401  (re-exported: `curious_george.parse_config`)

COMPARISON = ("Ours, not the paper's (it reports no such table): Curious George's attention behaviour vs a "
              "frontier-only baseline (Yamauchi exploration, camera ahead, a view every frontier_view_period s), "
              "without object permanence and with the foveal camera, on the same apartments, start poses and time "
              "budget.")
VARIANTS = ("attention", "frontier", "attention_no_permanence", "attention_fovea")


@dataclasses.dataclass(frozen=True)
class CuriousGeorgeConfig:
    """Experiment options. env_set: ObjectSearch config overrides as "key=value" strings."""

    runs: int = 16  # apartments, one episode of each behaviour in each
    batch: int = 16  # robots per rollout call
    time_budget: float = 75.0  # simulated seconds per run
    bank_seed: int = 2000
    seed: int = 0
    rollout_mode: str = "loop"  # "loop" (env step compiled once for both behaviours) or "scan"
    env_set: tuple[str, ...] = ()
    plan_every: int = 4  # steps between plans (both behaviours)
    plan_factor: int = 1  # map cells per planning cell
    frontier_view_period: float = 6.0  # seconds between the frontier baseline's views
    views_wanted: int = 3  # attention: views per potential object
    max_objects: int = 10  # attention: potential object slots
    min_view_pixels: int = 4  # target pixels for a view to count as a view of that target
    saliency_reps: int = 5  # timing repetitions of the saliency step
    figures: bool = True
    variants: tuple[str, ...] = VARIANTS  # any of VARIANTS (see the module docstring)
    fovea_hfovs: tuple[float, ...] = (0.6, 0.35, 0.2)  # attention_fovea: zoom settings, radians
    fovea_width: int = 32  # attention_fovea: foveal image, pixels
    fovea_height: int = 24

    def validate(self):
        if self.runs < 1 or self.batch < 1 or self.plan_every < 1 or self.plan_factor < 1:
            raise ConfigError("CuriousGeorgeConfig: runs, batch, plan_every and plan_factor must be >= 1")
        if not self.time_budget > 0 or not self.frontier_view_period > 0:
            raise ConfigError("CuriousGeorgeConfig: time_budget and frontier_view_period must be > 0 seconds")
        if self.rollout_mode not in ("loop", "scan"):
            raise ConfigError(f"CuriousGeorgeConfig.rollout_mode must be 'loop' or 'scan', got {self.rollout_mode!r}")
        if self.views_wanted < 1 or self.max_objects < 1 or self.min_view_pixels < 1 or self.saliency_reps < 1:
            raise ConfigError("CuriousGeorgeConfig: views_wanted, max_objects, min_view_pixels, saliency_reps must be >= 1")
        for item in self.env_set:
            if "=" not in item:
                raise ConfigError(f"CuriousGeorgeConfig.env_set entries must be key=value, got {item!r}")
        bad = [v for v in self.variants if v not in VARIANTS]
        if bad or not self.variants or len(set(self.variants)) != len(self.variants):
            raise ConfigError(f"CuriousGeorgeConfig.variants: need distinct names of {list(VARIANTS)}, got "
                              f"{list(self.variants)}")
        if "attention_fovea" in self.variants and (not self.fovea_hfovs or
                                                   any(not 0 < h < math.pi for h in self.fovea_hfovs)):
            raise ConfigError(f"CuriousGeorgeConfig.fovea_hfovs: zoom settings in (0, pi) radians needed, got "
                              f"{self.fovea_hfovs}")


@functools.lru_cache(maxsize=None)
def _make_record(num_slots: int):
    """The per-step record for worlds with `num_slots` object slots: pose (3,), classifications (),
    pixels of each object slot in the frame the last classification used (M,) int32 (the env's
    view_label: peripheral or foveal; leading batch axes kept: the runner calls it on the batched
    state)."""
    def record(state, memory, action):
        ps = state.pipeline_state
        ids = 2 + jnp.arange(num_slots, dtype=jnp.int32)
        px = jnp.sum((ps.view_label[..., None] == ids).astype(jnp.int32), axis=(-3, -2))
        return {"pose": ps.robot.pose, "classifications": ps.classifications, "obj_px": px}

    return record


def view_metrics(cls, pose, obj_px, obj_xy, min_pixels: int, num_targets: int = 3):
    """Per-run view statistics from rollout records (host, numpy).

    cls: (T,) classifications counter after each step; pose: (T, 3); obj_px: (T, M) object pixels of
    the last classified frame after each step (at the step a view is triggered: that view's frame;
    the robot stands still while classifying); obj_xy: (M, 2) metres (targets first).
    Returns (views per target (num_targets,) int, spread per target (num_targets,) degrees, nan
    where the target was never viewed)."""
    cls = np.asarray(cls)
    prev = np.concatenate([[0], cls[:-1]])
    vs = np.flatnonzero(cls > prev)
    views = np.zeros(num_targets, int)
    spread = np.full(num_targets, np.nan)
    for k in range(num_targets):
        sel = vs[np.asarray(obj_px)[vs, k] >= min_pixels]
        views[k] = len(sel)
        if len(sel):
            d = np.asarray(pose)[sel, :2] - np.asarray(obj_xy)[k][None, :]
            a = np.arctan2(d[:, 1], d[:, 0])
            spread[k] = float(np.degrees(np.asarray(angle_spread(a, np.ones(len(a), bool)))))
    return views, spread


def _summary(final: dict, recs: dict, obj_xy, world_ids, min_pixels: int, potential=None) -> dict:
    found = np.asarray(final["correct"], np.float64)
    n = len(found)
    vpo, spread, per_views = [], [], []
    for r in range(n):
        v, s = view_metrics(recs["classifications"][:, r], recs["pose"][:, r], recs["obj_px"][:, r],
                            obj_xy[world_ids[r]], min_pixels)
        vpo.append(float(v.mean()))
        per_views.append(v.tolist())
        if np.any(np.isfinite(s)):
            spread.append(float(np.nanmean(s)))
    none = {"mean": 0.0, "ci95": [0.0, 0.0]}  # no target viewed in any run: reported as 0 (see flag)
    out = {"objects_found_per_run": mean_ci(found), "views_per_object": mean_ci(vpo),
           "view_angle_spread_deg": mean_ci(spread) if spread else none,
           "view_angle_spread_defined": bool(spread),
           "runs_without_target_views": int(n - len(spread)),
           "classifications_per_run": mean_ci(np.asarray(final["classifications"], np.float64)),
           "false_positives_per_run": mean_ci(np.asarray(final["false_positives"], np.float64)),
           "coverage": mean_ci(np.asarray(final["coverage"], np.float64)),
           "per_run": {"objects_found": found.tolist(), "views_per_object": vpo, "views_per_target": per_views,
                       "view_angle_spread_deg": spread}}
    if potential is not None:
        out["potential_objects_per_run"] = mean_ci(np.asarray(potential, np.float64))
    return out


def saliency_speed(frames_rgb, frames_depth, acfg, reps: int = 5) -> float:
    """Host-measured ms per frame of the batched saliency step (`attention.attend`, jitted, vmapped)
    on frames (B, H, W, 3) uint8 / (B, H, W) metres, after one compile call; mean over `reps`."""
    fn = jax.jit(jax.vmap(lambda rgb, d: attend(rgb, d, acfg)[1].boxes))
    jax.block_until_ready(fn(frames_rgb, frames_depth))
    t0 = time.perf_counter()
    for _ in range(int(reps)):
        jax.block_until_ready(fn(frames_rgb, frames_depth))
    return (time.perf_counter() - t0) / (int(reps) * frames_rgb.shape[0]) * 1e3


def run_experiment(cfg: CuriousGeorgeConfig, log=print) -> tuple[dict, dict]:
    """Run every variant of `cfg.variants`; returns (results dict, extras for the figures)."""
    env, ecfg, steps, budget = search_env("curious-george", cfg, log)
    fenv = None
    if "attention_fovea" in cfg.variants:
        fset = (f"fovea_hfovs={list(cfg.fovea_hfovs)}", f"fovea_width={cfg.fovea_width}",
                f"fovea_height={cfg.fovea_height}")
        fenv, _, _, _ = search_env("curious-george (foveal camera)",
                                   dataclasses.replace(cfg, env_set=tuple(cfg.env_set) + fset), log)
    record = _make_record(int(env.bank.worlds.obj_xy.shape[1]))
    nav = F.FrontierConfig(factor=cfg.plan_factor, view_period=cfg.frontier_view_period)
    covc = C.CoverageConfig(nav=dataclasses.replace(nav, view_period=0.0))
    acfg = A.config_for(env, coverage=covc, views_wanted=cfg.views_wanted, max_objects=cfg.max_objects)
    make = {"attention": lambda: (env, A.behaviour(acfg, cfg.plan_every)),
            "frontier": lambda: (env, F.behaviour(nav, cfg.plan_every)),
            "attention_no_permanence": lambda: (env, A.behaviour(dataclasses.replace(acfg, views_wanted=1),
                                                                 cfg.plan_every, name="attention_no_permanence")),
            "attention_fovea": lambda: (fenv, A.behaviour(
                A.config_for(fenv, coverage=covc, views_wanted=cfg.views_wanted, max_objects=cfg.max_objects),
                cfg.plan_every, name="attention_fovea"))}
    keys_all = jax.random.split(jax.random.PRNGKey(cfg.seed), cfg.runs)
    obj_xy = np.asarray(env.bank.worlds.obj_xy)
    results = {"runs": cfg.runs, "time_budget_s": budget, "steps": steps, "comparison": COMPARISON,
               "config": dataclasses.asdict(cfg), "variants": list(cfg.variants)}
    extra: dict[str, Any] = {"env": env, "paths": {}, "views": {}, "objects": None}
    last_frames = None
    for name in cfg.variants:
        e, beh = make[name]()
        beh = FV.follow_peripheral(beh, e) if not name.startswith("attention") else beh
        t1 = time.time()
        finals, recs, pots = [], [], []
        for lo in range(0, cfg.runs, cfg.batch):
            ids = np.arange(lo, min(lo + cfg.batch, cfg.runs))
            n = len(ids)
            pad = np.concatenate([ids, np.full(cfg.batch - n, ids[-1])])  # one batch shape: one compile
            st, mem, rec = rollout(e, beh, keys_all[pad], steps, record=record, mode=cfg.rollout_mode,
                                   reset_kwargs={"world_id": jnp.asarray(pad, jnp.int32)})
            finals.append({k: np.asarray(v)[:n] for k, v in st.metrics.items()})
            recs.append({k: np.asarray(v)[:, :n] for k, v in rec.items()})
            if name.startswith("attention"):
                pots.append(np.asarray(mem.objects.valid.sum(-1))[:n])
                if extra["objects"] is None:
                    extra["objects"] = (np.asarray(mem.objects.xy[0]), np.asarray(mem.objects.valid[0]))
            if last_frames is None:
                last_frames = (st.pipeline_state.rgb, st.pipeline_state.depth)
        final = {k: np.concatenate([f[k] for f in finals]) for k in finals[0]}
        rec = {k: np.concatenate([r[k] for r in recs], axis=1) for k in recs[0]}
        extra["paths"][name] = rec["pose"]
        extra["views"][name] = rec["classifications"]
        results[name] = _summary(final, rec, obj_xy, np.arange(cfg.runs), cfg.min_view_pixels,
                                 np.concatenate(pots) if pots else None)
        results[name]["wall_s"] = time.time() - t1
        r = results[name]
        log(f"  {name}: found {r['objects_found_per_run']['mean']:.2f}, views/object "
            f"{r['views_per_object']['mean']:.2f}, spread {r['view_angle_spread_deg']['mean']:.1f} deg, "
            f"classifications {r['classifications_per_run']['mean']:.1f}  [{r['wall_s']:.0f} s]")
    assert last_frames is not None  # set by the first batch (finals[0] above exists)
    ms = saliency_speed(last_frames[0], last_frames[1], acfg, cfg.saliency_reps)
    results["saliency_ms_per_frame"] = ms
    for name in cfg.variants:
        results[name]["saliency_ms_per_frame"] = ms
    log(f"  saliency step: {ms:.2f} ms per frame (batch {cfg.batch}, host {jax.default_backend()})")
    return results, extra


def _figures(results: dict, extra: dict, out: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = [("objects_found_per_run", "targets found / run"), ("views_per_object", "views / target"),
            ("view_angle_spread_deg", "view-angle spread (deg)"), ("classifications_per_run", "views taken / run")]
    names = results.get("variants", ["attention", "frontier"])
    colours = {"attention": "tab:orange", "frontier": "tab:gray", "attention_no_permanence": "tab:brown",
               "attention_fovea": "tab:red"}
    fig, axes = plt.subplots(1, 4, figsize=(14, 3.4))
    for ax, (k, title) in zip(axes, keys):
        for x, name in enumerate(names):
            m = results[name][k]
            lo, hi = m["ci95"]
            if np.isfinite(m["mean"]):
                ax.bar(x, m["mean"], color=colours[name], yerr=[[m["mean"] - lo], [hi - m["mean"]]], capsize=4)
        ax.set_xticks(range(len(names)), [n.replace("attention_", "att.\n") for n in names], fontsize=8)
        ax.set_title(title, fontsize=10)
    fig.suptitle(f"{results['runs']} apartments, {results['time_budget_s']:.0f} s each (95 % bootstrap intervals)",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(f"{out}/metrics.png", dpi=110)
    plt.close(fig)

    env = extra["env"]
    world = env.bank.world(0)
    occ = np.asarray(world.occupancy)
    wx, wy = env.extent
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.imshow(occ, origin="lower", extent=(0, wx, 0, wy), cmap="Greys", alpha=0.6)
    xy = np.asarray(world.obj_xy)
    valid = np.asarray(world.obj_valid)
    col = np.asarray(world.obj_color) / 255.0
    for oi in np.flatnonzero(valid):
        ax.scatter(xy[oi, 0], xy[oi, 1], s=110 if oi < 3 else 40, color=col[oi], edgecolor="k",
                   marker="*" if oi < 3 else "o", zorder=3)
    for name, c in (("attention", "tab:orange"), ("frontier", "tab:blue")):
        if name not in extra["paths"]:
            continue
        p = extra["paths"][name][:, 0]
        ax.plot(p[:, 0], p[:, 1], color=c, lw=1.2, label=name)
        cls = extra["views"][name][:, 0]
        v = np.flatnonzero(cls > np.concatenate([[0], cls[:-1]]))
        ax.scatter(p[v, 0], p[v, 1], color=c, marker="x", s=30, zorder=4)
    if extra["objects"] is not None:
        oxy, ov = extra["objects"]
        ax.scatter(oxy[ov, 0], oxy[ov, 1], facecolor="none", edgecolor="tab:orange", s=120, lw=1.5,
                   label="potential objects", zorder=4)
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title("run 0: paths, views (x), targets (stars)", fontsize=10)
    fig.tight_layout()
    fig.savefig(f"{out}/example_run.png", dpi=110)
    plt.close(fig)


def main(config_path: str | None, out: str | None, sets: list[str]) -> int:
    """CLI entry: parse the config, run, write DIR/results.json and figures. Returns 0."""
    return experiment_main("curious-george", CuriousGeorgeConfig, run_experiment, _figures, config_path, out, sets)

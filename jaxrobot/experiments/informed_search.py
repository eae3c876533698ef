"""`jaxrobot experiment informed-search`: informed vs uninformed object search (Ziegler et al. 2010, Sec. 4).

Both behaviours (`agents.baselines.informed`, `agents.baselines.reactive`) search the same
`runs` randomly furnished apartments (`ObjectSearch`, bank of `runs` worlds from `bank_seed`; run i
uses world i and the same start pose and recognition draws' seed for both behaviours) for the same
simulated `time_budget` seconds. Per run: correct identifications (distinct targets correctly
recognised, at most 3), false positives (reports without the real object), viewpoints (classifications
at a new view), viewpoints per simulated second and correct identifications per viewpoint (runs
without a viewpoint are left out of that mean; the pooled ratio is reported too).

DIR/results.json: {"runs", "time_budget_s", "config", "wall_s", "paper", "informed": {...},
"uninformed": {...}, "sweep" (with `sweep`)}; each behaviour has correct_per_run, false_positives_per_run,
viewpoints_per_run, viewpoints_per_s, correct_per_viewpoint, classifications_per_run, coverage
(each {"mean", "ci95"}), correct_per_viewpoint_pooled and the per-run lists. Figures:
DIR/metrics.png (the four metrics with 95 % intervals and the paper's values), DIR/example_run.png
(both behaviours' paths in run 0's apartment).

Learned vs hand-designed: `policies` lists the behaviours to run, any of
  informed       the informed search (`agents.baselines.informed`, plan every `plan_every_s`);
  uninformed     the reactive baseline (`agents.baselines.reactive`, turn-and-classify every
                 `reactive_period` s);
  frontier       Yamauchi frontier exploration with a classification every `frontier_view_period` s
                 (`agents.baselines.frontier`, plan every `frontier_plan_every` steps);
  ppo            the latest checkpoint of the `jaxrobot train` run `ppo_run` (ObjectSearch; see
                 `experiments._ppo`), acting with the Gaussian mean (deterministic);
  ppo_sampled    the same checkpoint, actions sampled from the Gaussian (as in training);
  ppo_untrained  the same networks at that run's initialisation (iteration 0), deterministic.
Targets and fusion: `search_mode` ("sequential": one target at a time, as the paper; "shared":
all three in one set of SeAM layers) and `fusion` (successive classification results fused over
time, as the paper) set the env's (`envs.object_search`); the defaults are the paper's.

Sensitivity of the recognition stand-in (`sweep`, needs search_mode shared and fusion off, where
the robots' paths do not depend on the recognition outcomes): every step records the classified
frame's object statistics (pixels, depth, off-axis angle) and the pose, and for every point of the
grid sweep_p_max x sweep_n_scale x sweep_d_half x sweep_fp_rate (other parameters the env's) the
expected outcome of each run is recomputed exactly from them, all grid points at once by `vmap`
(`recognition_sweep`): E[correct] = sum_t 1 - prod_i (1 - P_t,i), E[false positives] =
sum_i sum_t Q_t,i (1 - P_t,i) over the run's classifications i (episodes run the whole budget, not
stopped at success). results.json's "sweep" has the grid, per point both behaviours' mean expected
correct / run and C/VP with the paired informed - uninformed differences and their 95 % bootstrap
intervals over the runs, and the fraction of grid points where informed > uninformed holds (the
interval of the difference above 0).

Stopping rule (`stop`): "budget" (every run lasts `time_budget` simulated seconds; a run whose
targets are all identified is frozen) or "exhausted" (the paper's "until no further viewpoints are
found": an informed run ends at the first plan that finds no unvisited viewpoint suggestion, no
laser frontier and no visual-exploration goal left, `informed.exhausted`, and is frozen from then
on; every run is capped at `max_time` seconds, and behaviours without such a rule run to the cap).
Each entry then has time_per_run (simulated seconds until the run stopped), stop_reasons (counts of
"exhausted", "cap", "budget", "all_found") and per_run "time" / "stop_reason"; viewpoints_per_s is
per run over its own time under "exhausted" (over the budget under "budget").

Budget sweep (`budgets`, e.g. [90, 300, 600] s): one more rollout per behaviour of max(budgets)
seconds under the budget rule, its per-step metrics read off at each budget's last step (a shorter
budget is a prefix of the longer run: same worlds, starts, keys and plan schedule, so this equals
separate runs); results.json's "budgets" is a list of {"time_budget_s", "steps", name: entry as
above} per budget, viewpoints per run non-decreasing in the budget for every run. With stop
"exhausted" and budgets together, one unstopped rollout of max(max_time, budgets) s per behaviour
serves both: the exhausted outcome of a run is its records at its first stop step (a stopped run is
frozen: `truncate_at_stop`).

A non-empty `ppo_run` adds "ppo" to `policies` if it is not there, and makes the env the run's
(its env section: sensors, recogniser, reward, episode_length; the bank stays the experiment's
`runs` apartments from `bank_seed`, unseen in training when the run used another bank_seed), so every
behaviour runs on the same worlds, starts, keys and budget. Each policy gets the same entry as
`informed` / `uninformed`; the PPO entries add run, iteration, env_steps, deterministic and
episode_s (the training episode in simulated seconds, which the observation's time fraction is
relative to). results.json also has `policies` (the names run, in order).
"""
from __future__ import annotations

import dataclasses
import os
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ..agents.baselines import frontier as F
from ..agents.baselines.informed import InformedConfig, exhausted, make_informed
from ..agents.baselines.reactive import ReactiveConfig, make_reactive
from ..agents.baselines.runner import rollout
from ..perception.recognition import class_probabilities, object_stats, view_factor
from ._common import ConfigError, experiment_main, mean_ci, search_env
from ._ppo import check_obs, load_ppo, ppo_behaviour

STOPS = ("budget", "exhausted")  # values of InformedSearchConfig.stop
STOP_REASONS = ("all_found", "exhausted", "cap", "budget")
POLICIES = ("informed", "uninformed", "frontier", "ppo", "ppo_sampled", "ppo_untrained")
COLOURS = {"informed": "tab:green", "uninformed": "tab:gray", "frontier": "tab:blue", "ppo": "tab:purple",
           "ppo_sampled": "tab:olive", "ppo_untrained": "tab:pink"}

PAPER = {"informed": {"correct_per_run": 1.40, "false_positives_per_run": 1.36, "correct_per_viewpoint": 0.22,
                      "viewpoints_per_s_reported": 0.80, "runs": 15},
         "uninformed": {"correct_per_run": 0.86, "false_positives_per_run": 2.14, "correct_per_viewpoint": 0.06,
                        "viewpoints_per_s_reported": 1.61, "runs": 7}}


@dataclasses.dataclass(frozen=True)
class InformedSearchConfig:
    """Experiment options. env_set: ObjectSearch config overrides as "key=value" strings."""

    runs: int = 30  # apartments, one episode of each behaviour in each
    batch: int = 30  # robots per rollout call
    time_budget: float = 90.0  # simulated seconds per run
    bank_seed: int = 1000
    seed: int = 0
    rollout_mode: str = "loop"  # "loop" (env step compiled once for both behaviours) or "scan"
    env_set: tuple[str, ...] = ()
    plan_every_s: float = 2.0  # informed: seconds between map analyses
    reactive_period: float = 4.0  # uninformed: seconds of wandering between turn-and-classify
    figures: bool = True
    policies: tuple[str, ...] = ("informed", "uninformed")  # any of POLICIES (see the module docstring)
    ppo_run: str = ""  # run directory of `jaxrobot train` on ObjectSearch ("" = none); adds "ppo"
    frontier_view_period: float = 4.0  # frontier: seconds between classifications
    frontier_plan_every: int = 4  # frontier: steps between plans
    search_mode: str = "sequential"  # the env's search_mode: "sequential" (paper) or "shared"
    fusion: bool = True  # the env's fusion of successive classification results (paper)
    sweep: bool = False  # recognition-parameter sensitivity (needs search_mode shared, fusion false)
    sweep_p_max: tuple[float, ...] = (0.5, 0.7, 0.95)
    sweep_n_scale: tuple[float, ...] = (5.0, 10.0, 20.0, 40.0, 80.0)
    sweep_d_half: tuple[float, ...] = (1.0, 1.5, 2.5, 4.0)
    sweep_fp_rate: tuple[float, ...] = (0.0, 0.1, 0.3, 0.6)
    stop: str = "budget"  # one of STOPS: "budget" (time_budget s) or "exhausted" (no viewpoint left; cap max_time)
    max_time: float = 600.0  # simulated seconds: the safety cap of stop=exhausted
    budgets: tuple[float, ...] = ()  # budget sweep: simulated seconds per run, each summarised (empty: none)

    def names(self) -> tuple[str, ...]:
        """The policies run, in order: `policies`, plus "ppo" when `ppo_run` is set and it is missing."""
        if self.ppo_run and "ppo" not in self.policies:
            return tuple(self.policies) + ("ppo",)
        return tuple(self.policies)

    def validate(self):
        if self.runs < 1 or self.batch < 1:
            raise ConfigError("InformedSearchConfig: runs and batch must be >= 1")
        if not self.time_budget > 0 or not self.plan_every_s > 0 or not self.reactive_period > 0:
            raise ConfigError("InformedSearchConfig: time_budget, plan_every_s and reactive_period must be > 0")
        if self.rollout_mode not in ("loop", "scan"):
            raise ConfigError(f"InformedSearchConfig.rollout_mode must be 'loop' or 'scan', got {self.rollout_mode!r}")
        for item in self.env_set:
            if "=" not in item:
                raise ConfigError(f"InformedSearchConfig.env_set entries must be key=value, got {item!r}")
        if not self.policies:
            raise ConfigError("InformedSearchConfig.policies must name at least one policy")
        bad = [p for p in self.policies if p not in POLICIES]
        if bad:
            raise ConfigError(f"InformedSearchConfig.policies: unknown {bad}; known: {list(POLICIES)}")
        if len(set(self.policies)) != len(self.policies):
            raise ConfigError(f"InformedSearchConfig.policies lists a policy twice: {list(self.policies)}")
        if any(p.startswith("ppo") for p in self.policies) and not self.ppo_run:
            raise ConfigError("InformedSearchConfig.policies: 'ppo', 'ppo_sampled', 'ppo_untrained' need ppo_run=DIR "
                              "(a `jaxrobot train` run on ObjectSearch)")
        if self.ppo_run and not os.path.isdir(self.ppo_run):
            raise ConfigError(f"InformedSearchConfig.ppo_run: no such directory: {self.ppo_run}")
        if self.search_mode not in ("sequential", "shared"):
            raise ConfigError(f"InformedSearchConfig.search_mode must be 'sequential' or 'shared', got {self.search_mode!r}")
        if self.sweep and (self.search_mode != "shared" or self.fusion):
            raise ConfigError("InformedSearchConfig.sweep needs search_mode=shared and fusion=false (there the paths do "
                              "not depend on the recognition outcomes, so the replay is exact)")
        if self.sweep and not {"informed", "uninformed"} <= set(self.policies):
            raise ConfigError("InformedSearchConfig.sweep needs both 'informed' and 'uninformed' in policies")
        if self.sweep and not all(len(g) for g in (self.sweep_p_max, self.sweep_n_scale, self.sweep_d_half,
                                                   self.sweep_fp_rate)):
            raise ConfigError("InformedSearchConfig: every sweep_* grid needs at least one value")
        if self.stop not in STOPS:
            raise ConfigError(f"InformedSearchConfig.stop must be one of {list(STOPS)}, got {self.stop!r}")
        if not self.max_time > 0:
            raise ConfigError(f"InformedSearchConfig.max_time must be > 0 s, got {self.max_time}")
        if any(not float(b) > 0 for b in self.budgets):
            raise ConfigError(f"InformedSearchConfig.budgets must all be > 0 s, got {list(self.budgets)}")
        if self.sweep and self.stop != "budget":
            raise ConfigError("InformedSearchConfig.sweep needs stop=budget (the replay assumes whole-budget paths)")
        if not self.frontier_view_period > 0 or self.frontier_plan_every < 1:
            raise ConfigError("InformedSearchConfig: frontier_view_period must be > 0 s and frontier_plan_every >= 1")


def _record(state, memory, action):
    return {"pose": state.pipeline_state.robot.pose}


METRIC_KEYS = ("correct", "false_positives", "viewpoints", "classifications", "coverage", "t", "success")


def _metric_record(state, memory, action):
    """Per-step record of the budget sweep: pose (3,) and the env metrics METRIC_KEYS (() each)."""
    return {"pose": state.pipeline_state.robot.pose, **{k: state.metrics[k] for k in METRIC_KEYS}}


def _sweep_record(env):
    """Per-step record for the sweep: pose (3,), classifications () and viewpoints () counters, and
    the object statistics (n, d, a: (M,) each) of the frame after the step (the next classification's)."""
    hfov = env.config.camera_hfov

    def record(state, memory, action):
        ps = state.pipeline_state

        def stats(p):
            ids, _, _ = env.masks(p)
            return object_stats(p.label, p.depth, ids, hfov)

        n, d, a = jax.vmap(stats)(ps)
        return {"pose": ps.robot.pose, "classifications": state.metrics["classifications"],
                "viewpoints": state.metrics["viewpoints"], "n": n, "d": d, "a": a}

    return record


def recognition_sweep(env, rec: dict, world_ids, grid: dict) -> dict:
    """Expected outcomes of recorded runs for every point of a recognition-parameter grid.

    env: the ObjectSearch env (masks, object positions and characteristic views of its bank); rec:
    records of `_sweep_record` stacked (steps, runs, ...); world_ids: (runs,) int; grid: {field:
    (G,) values} of `RecognitionConfig` fields, all (G,) (one grid point per index; others the
    env's). The classification triggered at step s uses the frame and pose recorded at step s - 1
    (the reset frame, empty, at s = 0). Returns {"correct": (G, runs), "false_positives": (G, runs)}
    float64 expectations (see the module docstring)."""
    cls = np.asarray(rec["classifications"])  # (S, R)
    trig_np = np.diff(np.concatenate([np.zeros((1,) + cls.shape[1:]), cls]), axis=0) > 0
    shift = lambda x: np.concatenate([np.zeros_like(x[:1]), x[:-1]])  # noqa: E731
    n, d, a = (jnp.asarray(shift(np.asarray(rec[k])), jnp.float32) for k in ("n", "d", "a"))  # (S, R, M)
    pose = jnp.asarray(shift(np.asarray(rec["pose"])), jnp.float32)
    wid = np.asarray(world_ids)
    obj_xy = jnp.asarray(env.bank.worlds.obj_xy[wid])  # (R, M, 2)
    vd, vv = env.obj_views[wid], env.obj_views_valid[wid]
    tm = jnp.stack([env.obj_class[wid] == t for t in range(3)], 1)  # (R, T, M)
    sm = jnp.stack([env.obj_like[wid] == t for t in range(3)], 1)
    trig = jnp.asarray(trig_np)
    base = env.default_params()

    def one_point(vals):
        cfg = base.replace(**vals)

        def one_run(n_r, d_r, a_r, pose_r, trig_r, xy, vdr, vvr, tmr, smr):
            def frame(n_s, d_s, a_s, p_s):
                dxy = p_s[None, :2] - xy
                v = view_factor(jnp.arctan2(dxy[:, 1], dxy[:, 0]), vdr, vvr, cfg.view_kappa)
                pt, qt, _, _ = class_probabilities(n_s, d_s, a_s, v, tmr, smr, cfg)
                return pt, qt

            pt, qt = jax.vmap(frame)(n_r, d_r, a_r, pose_r)  # (S, T)
            pt = jnp.where(trig_r[:, None], pt, 0.0)
            qt = jnp.where(trig_r[:, None], qt, 0.0)
            correct = jnp.sum(1.0 - jnp.prod(1.0 - pt, axis=0))
            fp = jnp.sum(qt * (1.0 - pt))
            return correct, fp

        return jax.vmap(one_run, in_axes=(1, 1, 1, 1, 1, 0, 0, 0, 0, 0))(n, d, a, pose, trig, obj_xy, vd, vv, tm, sm)

    vals = {k: jnp.asarray(v, jnp.float32) for k, v in grid.items()}
    c, f = jax.jit(jax.vmap(one_point))(vals)
    return {"correct": np.asarray(c, np.float64), "false_positives": np.asarray(f, np.float64)}


def _sweep_summary(cfg: "InformedSearchConfig", env, recs: dict, vps: dict) -> dict:
    """The "sweep" entry of results.json (see the module docstring)."""
    axes = {"p_max": cfg.sweep_p_max, "n_scale": cfg.sweep_n_scale, "d_half": cfg.sweep_d_half,
            "fp_rate": cfg.sweep_fp_rate}
    mesh = np.meshgrid(*[np.asarray(v, np.float64) for v in axes.values()], indexing="ij")
    grid = {k: m.ravel() for k, m in zip(axes, mesh)}
    ids = np.arange(cfg.runs)
    exp = {name: recognition_sweep(env, recs[name], ids, grid) for name in ("informed", "uninformed")}
    points = []
    for g in range(len(grid["p_max"])):
        row: dict[str, Any] = {k: float(grid[k][g]) for k in grid}
        for name in ("informed", "uninformed"):
            vp = vps[name]
            row[f"{name}_correct"] = float(exp[name]["correct"][g].mean())
            row[f"{name}_fp"] = float(exp[name]["false_positives"][g].mean())
            row[f"{name}_cpv"] = float(np.mean(exp[name]["correct"][g][vp > 0] / vp[vp > 0])) if np.any(vp > 0) else float("nan")
        both = (vps["informed"] > 0) & (vps["uninformed"] > 0)
        dc = exp["informed"]["correct"][g] - exp["uninformed"]["correct"][g]
        dv = (exp["informed"]["correct"][g][both] / vps["informed"][both]
              - exp["uninformed"]["correct"][g][both] / vps["uninformed"][both])
        row["diff_correct"] = mean_ci(dc)
        row["diff_cpv"] = mean_ci(dv)
        points.append(row)
    holds = lambda key: float(np.mean([p[key]["ci95"][0] > 0 for p in points]))  # noqa: E731
    return {"axes": {k: list(map(float, v)) for k, v in axes.items()}, "points": points,
            "fraction_cpv_holds": holds("diff_cpv"), "fraction_correct_holds": holds("diff_correct"),
            "fraction_cpv_reversed": float(np.mean([p["diff_cpv"]["ci95"][1] < 0 for p in points])),
            "note": "expected outcomes replayed from the recorded views (shared layers, no fusion)"}


def stop_reasons(final: dict, stopped, rule: str) -> list[str]:
    """Why each run ended: "all_found" (every target identified), "exhausted" (the stopping rule
    fired), else "cap" (rule "exhausted": max_time reached) or "budget". final: metrics (R,) each;
    stopped: (R,) bool or None (no stopping rule)."""
    success = np.asarray(final["success"]) > 0
    st = np.zeros_like(success) if stopped is None else np.asarray(stopped, bool)
    last = "cap" if rule == "exhausted" else "budget"
    return ["all_found" if a else ("exhausted" if b else last) for a, b in zip(success, st)]


def _summary(final: dict, budget: float, reasons: list[str] | None = None, per_run_time: bool = False) -> dict:
    """One behaviour's entry of results.json from its final metrics (R,) each (see the module docstring).
    budget: seconds; per_run_time: viewpoints_per_s over each run's own time final["t"] (else budget)."""
    correct, fp, vp = (np.asarray(final[k], np.float64) for k in ("correct", "false_positives", "viewpoints"))
    cls, cov = np.asarray(final["classifications"], np.float64), np.asarray(final["coverage"], np.float64)
    t = np.asarray(final["t"], np.float64)
    has = vp > 0
    cpv = correct[has] / vp[has]
    rate = vp / np.maximum(t, 1e-9) if per_run_time else vp / budget
    reasons = reasons if reasons is not None else stop_reasons(final, None, "budget")
    out = {"correct_per_run": mean_ci(correct), "false_positives_per_run": mean_ci(fp),
           "viewpoints_per_run": mean_ci(vp), "viewpoints_per_s": mean_ci(rate),
           "time_per_run": mean_ci(t), "stop_reasons": {r: reasons.count(r) for r in STOP_REASONS},
           "correct_per_viewpoint": mean_ci(cpv) if len(cpv) else {"mean": float("nan"), "ci95": [float("nan")] * 2},
           "correct_per_viewpoint_pooled": float(correct.sum() / max(vp.sum(), 1.0)),
           "classifications_per_run": mean_ci(cls), "coverage": mean_ci(cov),
           "runs_without_viewpoint": int((~has).sum()),
           "per_run": {"correct": correct.tolist(), "false_positives": fp.tolist(), "viewpoints": vp.tolist(),
                       "classifications": cls.tolist(), "time": t.tolist(), "stop_reason": list(reasons)}}
    return out


def make_behaviours(cfg: InformedSearchConfig, log=print) -> tuple:
    """(env, steps, budget s, {name: Behaviour}, {name: extra result fields}, {name: PPOPolicy}) for
    `cfg.names()`: the experiment's ObjectSearch bank (with a PPO run's env section when `cfg.ppo_run`
    is set) and the restored PPO policies (empty without ppo_run)."""
    names = cfg.names()
    pols = {}
    if cfg.ppo_run:
        for name in [n for n in names if n.startswith("ppo")]:
            pols[name] = load_ppo(cfg.ppo_run, untrained=(name == "ppo_untrained"))
    base = dict(next(iter(pols.values())).env_overrides) if pols else {}
    base.update(search_mode=cfg.search_mode, fusion=cfg.fusion)
    env, ecfg, steps, budget = search_env("informed-search", cfg, log, base=base)
    extras = {}
    behaviours = {}
    for name in names:
        if name == "informed":
            behaviours[name] = make_informed(env, InformedConfig(plan_every_s=cfg.plan_every_s))
        elif name == "uninformed":
            behaviours[name] = make_reactive(env, ReactiveConfig(period=cfg.reactive_period))
        elif name == "frontier":
            nav = F.FrontierConfig(view_period=cfg.frontier_view_period)
            behaviours[name] = F.behaviour(nav, cfg.frontier_plan_every)
        else:
            pol = pols[name]
            check_obs(pol, env)
            det = name != "ppo_sampled"
            behaviours[name] = ppo_behaviour(pol, det, name=name)
            episode_s = float(ecfg.episode_length * ecfg.dt)
            extras[name] = {"run": pol.run_dir, "iteration": pol.iteration, "env_steps": pol.env_steps,
                            "deterministic": det, "episode_s": episode_s}
            if abs(episode_s - budget) > 1e-6:
                log(f"  note: {name} was trained on {episode_s:.0f} s episodes; the budget here is {budget:.0f} s")
    return env, steps, budget, behaviours, extras, pols


def _rollouts(env, beh, keys_all, cfg: InformedSearchConfig, steps: int, record, stop=None, freeze_done=True):
    """All cfg.runs runs of `beh` in batches of cfg.batch (the last padded: one shape, one compile).
    Returns (final metrics {k: (R,)}, records {k: (steps, R, ...)}, stopped (R,) bool or None)."""
    finals, recs, stops = [], [], []
    for lo in range(0, cfg.runs, cfg.batch):
        ids = np.arange(lo, min(lo + cfg.batch, cfg.runs))
        n = len(ids)
        pad = np.concatenate([ids, np.full(cfg.batch - n, ids[-1])])
        st, mem, rec = rollout(env, beh, keys_all[pad], steps, record=record, mode=cfg.rollout_mode,
                               reset_kwargs={"world_id": jnp.asarray(pad, jnp.int32)}, freeze_done=freeze_done,
                               stop=stop)
        finals.append({k: np.asarray(v)[:n] for k, v in st.metrics.items()})
        recs.append({k: np.asarray(v)[:, :n] for k, v in rec.items()})
        if stop is not None:
            stops.append(np.asarray(jax.vmap(stop)(st, mem))[:n])
    final = {k: np.concatenate([f[k] for f in finals]) for k in finals[0]}
    rec = {k: np.concatenate([r[k] for r in recs], axis=1) for k in recs[0]}
    return final, rec, (np.concatenate(stops) if stop is not None else None)


def _stop_record(stop):
    """`_metric_record` plus "stop": stop(state, memory) bool (False without a rule); records are taken on
    the batched state, so `stop` must be elementwise over a leading batch axis (as `informed.exhausted`)."""
    def record(state, memory, action):
        flag = jnp.zeros_like(state.metrics["t"], bool) if stop is None else stop(state, memory)
        return {**_metric_record(state, memory, action), "stop": flag}

    return record


_STOP_RECORDS: dict = {}


def truncate_at_stop(rec: dict, cap: int) -> tuple[dict, np.ndarray, np.ndarray]:
    """The stopping rule applied to an unstopped run's records rec {k: (S, R, ...)} with rec["stop"]
    (S, R) bool: each run ends at its first step k where stop is True, or at the cap (step cap - 1).
    A stopped run is frozen, so its final metrics are the records at k. Returns (final {k: (R, ...)},
    stopped (R,) bool, k (R,) int)."""
    st = np.asarray(rec["stop"])[:cap]
    stopped = st.any(axis=0)
    k = np.where(stopped, np.argmax(st, axis=0), cap - 1)
    runs = np.arange(st.shape[1])
    return {key: np.asarray(rec[key])[k, runs] for key in METRIC_KEYS}, np.asarray(stopped), k


def budget_sweep(env, behaviours: dict, keys_all, cfg: InformedSearchConfig, log=print, recs: dict | None = None) -> list[dict]:
    """The "budgets" entry of results.json: per budget b of cfg.budgets (seconds) {"time_budget_s",
    "steps", name: `_summary` entry} from one budget-rule rollout of max(cfg.budgets) s per behaviour,
    metrics read at step round(b / dt) (a shorter budget is a prefix of the longer run). recs: {name:
    records of `_metric_record` of such a rollout} already run (at least max(budgets) s; else run here)."""
    dt = float(env.config.dt)
    nsteps = [max(1, int(round(float(b) / dt))) for b in cfg.budgets]
    out: list[dict[str, Any]] = [{"time_budget_s": n * dt, "steps": n} for n in nsteps]
    for name, beh in behaviours.items():
        t1 = time.time()
        rec = (recs or {}).get(name)
        if rec is None:
            _, rec, _ = _rollouts(env, beh, keys_all, cfg, max(nsteps), _metric_record)
        for entry, n in zip(out, nsteps):
            final = {k: np.asarray(rec[k])[n - 1] for k in METRIC_KEYS}
            entry[name] = _summary(final, n * dt)
        log(f"  budgets {name}: VP/run " + ", ".join(f"{e['time_budget_s']:.0f} s {e[name]['viewpoints_per_run']['mean']:.2f}"
                                                     for e in out) + f"  [{time.time() - t1:.0f} s]")
    return out


def run_experiment(cfg: InformedSearchConfig, log=print) -> tuple[dict, dict]:
    """Run every policy of `cfg.names()` on the same apartments, starts, keys and budget; returns
    (results dict, {"env", "paths", "ppo"}) (paths: name -> (steps, runs, 3) poses x, y metres, theta
    rad after each step; ppo: name -> the restored `_ppo.PPOPolicy`)."""
    env, steps, budget, behaviours, extras, pols = make_behaviours(cfg, log)
    keys_all = jax.random.split(jax.random.PRNGKey(cfg.seed), cfg.runs)
    rule = cfg.stop
    if rule == "exhausted":
        steps = max(1, int(round(cfg.max_time / float(env.config.dt))))
        budget = steps * float(env.config.dt)
    results = {"runs": cfg.runs, "time_budget_s": budget, "steps": steps, "paper": PAPER, "stop": rule,
               "max_time_s": budget if rule == "exhausted" else None,
               "config": dataclasses.asdict(cfg), "policies": list(behaviours)}
    paths = {}
    record = _sweep_record(env) if cfg.sweep else _record
    sweep_recs, sweep_vps = {}, {}
    dt = float(env.config.dt)
    # with the exhausted rule and a budget sweep, one unstopped rollout per behaviour serves both: a
    # stopped run is frozen, so its outcome is the unstopped run's records at its stop step
    one = rule == "exhausted" and bool(cfg.budgets)
    long_steps = max([steps] + [max(1, int(round(float(b) / dt))) for b in cfg.budgets])
    budget_recs = {}
    for name, beh in behaviours.items():
        t1 = time.time()
        stop = exhausted if (rule == "exhausted" and name == "informed") else None
        if one:
            if stop not in _STOP_RECORDS:  # one record function per rule: a stable jit cache key
                _STOP_RECORDS[stop] = _stop_record(stop)
            rec_fn = _STOP_RECORDS[stop]
            _, rec, _ = _rollouts(env, beh, keys_all, cfg, long_steps, rec_fn)
            final, stopped, kstop = truncate_at_stop(rec, steps)
            budget_recs[name] = rec
            idx = np.minimum(np.arange(steps)[:, None], kstop[None, :])
            rec = {"pose": np.asarray(rec["pose"])[idx, np.arange(cfg.runs)[None, :]]}
        else:
            final, rec, stopped = _rollouts(env, beh, keys_all, cfg, steps, record, stop=stop,
                                            freeze_done=not cfg.sweep)
        paths[name] = rec["pose"]
        if cfg.sweep:
            sweep_recs[name], sweep_vps[name] = rec, np.asarray(final["viewpoints"], np.float64)
        reasons = stop_reasons(final, stopped, rule)
        results[name] = {**_summary(final, budget, reasons, per_run_time=(rule == "exhausted")),
                         **extras.get(name, {})}
        results[name]["wall_s"] = time.time() - t1
        r = results[name]
        log(f"  {name}: correct {r['correct_per_run']['mean']:.2f}, FP {r['false_positives_per_run']['mean']:.2f}, "
            f"VP {r['viewpoints_per_run']['mean']:.2f} ({r['viewpoints_per_s']['mean']:.3f}/s), "
            f"C/VP {r['correct_per_viewpoint']['mean']:.3f}, time {r['time_per_run']['mean']:.0f} s, "
            f"stops {r['stop_reasons']}  [{r['wall_s']:.0f} s]")
    if cfg.budgets:
        results["budgets"] = budget_sweep(env, behaviours, keys_all, cfg, log, recs=budget_recs)
    if cfg.sweep:
        t1 = time.time()
        results["sweep"] = sw = _sweep_summary(cfg, env, sweep_recs, sweep_vps)
        log(f"  sweep: {len(sw['points'])} grid points, informed > uninformed C/VP holds at "
            f"{sw['fraction_cpv_holds']:.0%}, correct/run at {sw['fraction_correct_holds']:.0%}  [{time.time() - t1:.0f} s]")
    return results, {"env": env, "paths": paths, "ppo": pols}


def _figures(results: dict, extra: dict, out: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = [("correct_per_run", "correct / run"), ("false_positives_per_run", "false positives / run"),
            ("correct_per_viewpoint", "correct / viewpoint"), ("viewpoints_per_s", "viewpoints / s (sim)")]
    names = results.get("policies", ["informed", "uninformed"])
    fig, axes = plt.subplots(1, 4, figsize=(13 + 1.2 * max(len(names) - 2, 0), 3.2))
    for ax, (k, title) in zip(axes, keys):
        for x, name in enumerate(names):
            m = results[name][k]
            lo, hi = m["ci95"]
            ax.bar(x, m["mean"], color=COLOURS[name], yerr=[[m["mean"] - lo], [hi - m["mean"]]], capsize=4)
            if k in PAPER.get(name, {}):
                ax.plot([x - 0.35, x + 0.35], [PAPER[name][k]] * 2, "k--", lw=1.5)
        ax.set_xticks(range(len(names)), names, fontsize=8)
        ax.set_title(title, fontsize=10)
    fig.suptitle(f"{results['runs']} apartments, {results['time_budget_s']:.0f} s each (dashed: paper)", fontsize=10)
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
    cls = np.asarray(env.obj_class[0])
    like = np.asarray(env.obj_like[0])
    valid = np.asarray(world.obj_valid)
    col = np.asarray(world.obj_color) / 255.0
    for oi in np.flatnonzero(valid):
        ax.scatter(xy[oi, 0], xy[oi, 1], s=90 if cls[oi] >= 0 else 40, color=col[oi], edgecolor="k",
                   marker="*" if cls[oi] >= 0 else ("^" if like[oi] >= 0 else "o"), zorder=3)
    for name in names:
        c = "tab:red" if name == "uninformed" else COLOURS[name]
        p = extra["paths"][name][:, 0]
        ax.plot(p[:, 0], p[:, 1], color=c, lw=1.2, label=name)
    ax.legend(fontsize=8)
    ax.set_title("run 0: paths (stars: targets, triangles: look-alikes)", fontsize=10)
    fig.tight_layout()
    fig.savefig(f"{out}/example_run.png", dpi=110)
    plt.close(fig)


def main(config_path: str | None, out: str | None, sets: list[str]) -> int:
    """CLI entry: parse the config, run, write DIR/results.json and figures. Returns 0."""
    return experiment_main("informed-search", InformedSearchConfig, run_experiment, _figures, config_path, out, sets)

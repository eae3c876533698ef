"""Sweeps by vmap: reward settings × seeds trained as ONE compiled program, evaluated on thousands
of fresh episodes, summarised as the SLAYO-RL paper's three comparisons (reward curve, episode
length, final evaluation) with confidence intervals.

A config with a `sweep` section (see `configs/slayo_ablation.yaml`) makes `jaxrobot train` call
`sweep_run`: for S settings of the reward weights (`jaxrobot.rewards.SlayoWeights`) and N seeds,
the S·N runs are stacked on a leading axis and `jax.vmap` of the PPO iteration trains them all at
once. Outputs in DIR: sweep_metrics.jsonl (one row per iteration and run), sweep_eval.json,
curves_reward.png, curves_episode_length.png, final_eval.png and ablation.md (the table).

Confidence intervals: 95 % percentile bootstrap over the N seed-level values of each setting
(10,000 resamples, fixed seed), so they describe the spread between training runs, not between
evaluation episodes (each seed's value is itself a mean over thousands of episodes).
"""
from __future__ import annotations

import dataclasses
import json
import os
import time

import jax
import jax.numpy as jnp
import numpy as np
import yaml

from ..rewards import SlayoWeights
from . import rundir
from .config import HPARAM_KEYS
from .ppo import make_train
from .ppo.evaluate import fresh_episodes

__all__ = ["sweep_run", "bootstrap_ci"]


def bootstrap_ci(values, level: float = 0.95, resamples: int = 10_000, seed: int = 0):
    """(mean, low, high): the mean of `values` (N,) and its percentile-bootstrap interval."""
    v = np.asarray(values, np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return float("nan"), float("nan"), float("nan")
    if v.size == 1:
        return float(v[0]), float(v[0]), float(v[0])
    rng = np.random.default_rng(seed)
    means = v[rng.integers(0, v.size, (resamples, v.size))].mean(1)
    a = (1 - level) / 2
    return float(v.mean()), float(np.quantile(means, a)), float(np.quantile(means, 1 - a))


def _weights(spec, names):
    env = spec.make_env()
    base = env.default_params() if hasattr(env, "default_params") else SlayoWeights.make()
    rows = []
    for n in names:
        w = spec.sweep["settings"][n]
        rows.append(SlayoWeights.make(**{k: w.get(k, float(getattr(base, k))) for k in ("exp", "yolo", "hit", "step")}))
    return env, rows


def sweep_run(spec, out: str, resume: bool = False, log=print) -> dict:
    """Train every (setting, seed) of `spec.sweep` in one vmapped program into `out`; returns the
    contents of sweep_eval.json."""
    rundir.prepare_dir(out, resume)
    if resume and os.path.exists(os.path.join(out, "config.yaml")):
        spec = rundir.load_run(out)
    t_start = time.perf_counter()
    names = list(spec.sweep["settings"])
    n_seeds = spec.sweep["seeds"]
    env, ws = _weights(spec, names)
    ppo = dataclasses.replace(spec.ppo, episode_length=int(env.config.episode_length))
    trainer = make_train(ppo, env, devices=jax.local_devices()[:1])
    run = spec.run
    with open(os.path.join(out, "config.yaml"), "w") as f:
        yaml.safe_dump(rundir.jsonable(spec.raw), f, sort_keys=False)
    # runs ordered setting-major: run r = s * n_seeds + seed
    weights = jax.tree_util.tree_map(lambda *x: jnp.repeat(jnp.stack(x), n_seeds, 0), *ws)
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.PRNGKey(run["seed"]), i))(jnp.arange(n_seeds))
    keys = jnp.tile(keys, (len(names), 1))
    hparams = {"env_params": weights}
    for k in sorted(HPARAM_KEYS & {k for n in names for k in spec.sweep["settings"][n]}):
        vals = [float(spec.sweep["settings"][n].get(k, getattr(ppo, k))) for n in names]
        hparams[k] = jnp.repeat(jnp.asarray(vals, jnp.float32), n_seeds)
    init = jax.jit(jax.vmap(lambda k, hp: trainer.traced_init(k, hp)))
    state = init(keys, hparams)
    mngr = rundir.checkpointer(out, run["max_checkpoints"])
    rows: list[dict] = []
    prior_wall = 0.0
    if resume:
        got = rundir.restore_checkpoint(mngr, state, out)
        if got is not None:
            state, meta = got
            prior_wall = float(meta.get("wall_s", 0.0))
            rows = [r for r in rundir.read_metrics(out) if r.get("iteration", 0) <= int(meta["iteration"])]
            log(f"resume: continuing the sweep from iteration {int(meta['iteration'])}")
    rundir.write_metrics(out, rows)
    runs = {}

    def chunk_fn(n):
        if n not in runs:
            runs[n] = jax.jit(jax.vmap(lambda s: trainer.traced_run(s, n)), donate_argnums=0)
        return runs[n]

    it = int(np.asarray(state.iteration)[0])
    chunks = 0
    R = len(names) * n_seeds
    prog, task = rundir.progress_bar(run["progress"], ppo.num_iterations, it)
    t_loop = time.perf_counter()
    it0 = it
    with prog:
        while it < ppo.num_iterations:
            n = min(run["chunk_iterations"], ppo.num_iterations - it)
            state, m = chunk_fn(n)(state)
            m = {k: np.asarray(v) for k, v in jax.device_get(m).items()}  # (R, n)
            it = int(np.asarray(state.iteration)[0])
            wall = prior_wall + time.perf_counter() - t_start
            new = []
            for r in range(R):
                for j in range(n):
                    row = {k: rundir.jsonable(v[r, j].item()) for k, v in m.items()}
                    row.update(iteration=it - n + j + 1, setting=names[r // n_seeds], seed=r % n_seeds, wall_s=wall)
                    new.append(row)
            rows.extend(new)
            with open(os.path.join(out, "metrics.jsonl"), "a") as f:
                for row in new:
                    f.write(json.dumps(row) + "\n")
            chunks += 1
            sps = R * (it - it0) * ppo.steps_per_iteration / max(time.perf_counter() - t_loop, 1e-9)
            prog.update(task, completed=it, info=f"{R} runs, {sps:,.0f} env steps/s")
            final = it >= ppo.num_iterations
            if final or (run["checkpoint_every"] and chunks % run["checkpoint_every"] == 0):
                rundir.save_checkpoint(mngr, state, {"iteration": it, "wall_s": wall})
            if run["stop_after_chunks"] and chunks >= run["stop_after_chunks"] and not final:
                mngr.wait_until_finished()
                return {"stopped_at_iteration": it}
    mngr.wait_until_finished()
    train_wall = prior_wall + time.perf_counter() - t_start
    # evaluation: every run on the same fresh episodes (same key), deterministic policy
    n_ep = run["eval_episodes"]
    bs = min(n_ep, 1024)
    ev_fn = jax.jit(jax.vmap(lambda st, k: fresh_episodes(trainer, st, k, n_ep, bs, True), in_axes=(0, None)))
    ep = jax.device_get(ev_fn(state, jax.random.PRNGKey(run["eval_seed"])))
    per_run = {"success_rate": ep["success"].mean(1), "mean_return": ep["return"].mean(1),
               "mean_episode_length": ep["length"].mean(1)}
    for k, v in ep["sum"].items():
        per_run[f"sum_{k}"] = v.mean(1)
    result = {"settings": names, "seeds": n_seeds, "eval_episodes_per_run": n_ep,
              "episode_length": ppo.episode_length, "env_steps_per_run": it * ppo.steps_per_iteration,
              "env_steps_total": R * it * ppo.steps_per_iteration, "train_wall_s": train_wall,
              "env_steps_per_s": R * (it - it0) * ppo.steps_per_iteration / max(time.perf_counter() - t_loop, 1e-9),
              "per_run": {k: rundir.jsonable(np.asarray(v).tolist()) for k, v in per_run.items()},
              "summary": {}}
    for si, name in enumerate(names):
        sl = slice(si * n_seeds, (si + 1) * n_seeds)
        result["summary"][name] = {k: dict(zip(("mean", "ci_low", "ci_high"), bootstrap_ci(np.asarray(v)[sl])))
                                   for k, v in per_run.items()}
    result["wall_s"] = prior_wall + time.perf_counter() - t_start
    with open(os.path.join(out, "sweep_eval.json"), "w") as f:
        json.dump(rundir.jsonable(result), f, indent=2)
    _plots(rows, result, names, n_seeds, out)
    _table(result, names, out, spec)
    log(f"sweep: {R} runs x {it} iterations in {result['wall_s']:.0f} s; "
        + "; ".join(f"{n}: success {result['summary'][n]['success_rate']['mean']:.3f}" for n in names))
    return result


def _curve(rows, names, n_seeds, key):
    """{setting: (x (T,), seeds (N, T))} of metric `key` from the sweep's rows."""
    out = {}
    for n in names:
        sel = [r for r in rows if r["setting"] == n]
        its = sorted({r["iteration"] for r in sel})
        arr = np.full((n_seeds, len(its)), np.nan)
        x = np.zeros(len(its))
        idx = {t: i for i, t in enumerate(its)}
        for r in sel:
            v = r.get(key)
            arr[r["seed"], idx[r["iteration"]]] = np.nan if v is None else v
            x[idx[r["iteration"]]] = r.get("env_steps", r["iteration"])
        out[n] = (x, arr)
    return out


def _smooth(a, w=5):
    """Moving average along the last axis that ignores NaNs (iterations without finished episodes)."""
    w = max(1, min(w, a.shape[-1]))
    k = np.ones(w)
    v = np.where(np.isfinite(a), a, 0.0)
    c = np.where(np.isfinite(a), 1.0, 0.0)
    num = np.apply_along_axis(lambda r: np.convolve(r, k, "same"), -1, v)
    den = np.apply_along_axis(lambda r: np.convolve(r, k, "same"), -1, c)
    return np.where(den > 0, num / np.maximum(den, 1), np.nan)


def _plots(rows, result, names, n_seeds, out):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for key, fname, lab in (("mean_return", "curves_reward.png", "episode return"),
                            ("mean_episode_length", "curves_episode_length.png", "episode length (steps)")):
        fig, ax = plt.subplots(figsize=(6.4, 4))
        for n, (x, arr) in _curve(rows, names, n_seeds, key).items():
            s = _smooth(arr)
            with np.errstate(all="ignore"):
                m = np.nanmean(s, 0)
                se = np.nanstd(s, 0) / np.sqrt(np.maximum(np.sum(np.isfinite(s), 0), 1))
            ax.plot(x, m, label=n)
            ax.fill_between(x, m - 1.96 * se, m + 1.96 * se, alpha=0.2)
        ax.set_xlabel("env steps per run")
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(os.path.join(out, fname), dpi=110)
        plt.close(fig)
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8))
    for ax, key, lab in zip(axes, ("mean_return", "success_rate", "mean_episode_length"),
                            ("mean return", "success rate", "episode length (steps)")):
        s = result["summary"]
        m = np.array([s[n][key]["mean"] for n in names])
        lo = np.array([s[n][key]["ci_low"] for n in names])
        hi = np.array([s[n][key]["ci_high"] for n in names])
        ax.bar(names, m, yerr=np.stack([m - lo, hi - m]), capsize=5, color=["C0", "C1", "C2", "C3"][:len(names)])
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle(f"final evaluation: {result['eval_episodes_per_run']} fresh episodes per run, "
                 f"{n_seeds} seeds, 95 % bootstrap CI over seeds")
    fig.tight_layout()
    fig.savefig(os.path.join(out, "final_eval.png"), dpi=110)
    plt.close(fig)


def _table(result, names, out, spec):
    s = result["summary"]
    lines = ["| setting | success rate | mean return | episode length (steps) |", "|---|---|---|---|"]
    for n in names:
        cells = [f"{s[n][k]['mean']:.3f} [{s[n][k]['ci_low']:.3f}, {s[n][k]['ci_high']:.3f}]"
                 for k in ("success_rate", "mean_return")]
        k = "mean_episode_length"
        cells.append(f"{s[n][k]['mean']:.1f} [{s[n][k]['ci_low']:.1f}, {s[n][k]['ci_high']:.1f}]")
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    text = (f"{result['seeds']} seeds per setting, {result['env_steps_per_run']:,} env steps per run, "
            f"{result['eval_episodes_per_run']} fresh evaluation episodes per run (deterministic policy); "
            "means over seeds with 95 % bootstrap intervals over seeds.\n\n" + "\n".join(lines) + "\n")
    with open(os.path.join(out, "ablation.md"), "w") as f:
        f.write(text)
    return text

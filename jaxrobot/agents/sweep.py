"""Sweeps by vmap: reward settings × seeds trained as ONE compiled program, evaluated on thousands
of fresh episodes, summarised as the SLAYO-RL paper's three comparisons (reward curve, episode
length, final evaluation) with confidence intervals.

A config with a `sweep` section (see `configs/slayo_ablation.yaml`) makes `jaxrobot train` call
`sweep_run`: for S settings of the env's dynamic params (`env.default_params()`, e.g. TMazeSearch's reward weights,
`jaxrobot.rewards.SlayoWeights`) and/or PPO hyperparameters and N seeds,
the S·N runs are stacked on a leading axis and `jax.vmap` of the PPO iteration trains them all at
once. Outputs in DIR: sweep_metrics.jsonl (one row per iteration and run), sweep_eval.json,
curves_reward.png, curves_episode_length.png, final_eval.png and ablation.md (the table).

Evaluation: every run's deterministic policy on `run.eval_episodes` fresh episodes (the same for all
runs); its first `PAPER_EVAL_EPISODES` (20) episodes are also summarised on their own
(`*_20` entries), as the paper's 20-episode evaluation with SB3's `evaluate_policy`.

Setting names of the form "label@group" (e.g. "r_exp@0.95") are plotted with one panel per group
(the curves of a group's labels side by side) and grouped bars in final_eval.png.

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

from .._provenance import provenance
from ..config import dump_yaml
from ..envs.registry import fields_of, with_params
from . import loop
from .config import HPARAM_KEYS
from .logging import MetricsLog, ProgressBar, jsonable, metric_rows, progress_callback
from .ppo import make_train
from .ppo.evaluate import episodes

__all__ = ["sweep_run", "bootstrap_ci", "setting_groups", "PAPER_EVAL_EPISODES"]

PAPER_EVAL_EPISODES = 20  # SLAYO-RL's evaluation: "evaluate the agents trained during twenty episodes"


def setting_groups(names) -> dict:
    """{group: [(name, label), ...]} in order of first appearance: "label@group" names are split at
    their last "@"; names without one form the single group "" with label = name."""
    out: dict = {}
    for n in names:
        label, group = (n.rsplit("@", 1) + [""])[:2] if "@" in n else (n, "")
        out.setdefault(group, []).append((n, label))
    return out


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
    """(env, [params per setting]): each setting's values of the env's dynamic params (the fields of
    `env.default_params()`, e.g. TMazeSearch's reward weights exp / yolo / hit / step) over the env's
    defaults; a setting's PPO hyperparameter keys are left to the trainer. None per setting when the
    env has no dynamic params."""
    env = spec.make_env()
    base = env.default_params()
    own = set(fields_of(base))
    rows = []
    for n in names:
        w = spec.sweep["settings"][n]
        rows.append(None if base is None else with_params(base, {k: v for k, v in w.items() if k in own}))
    return env, rows


def sweep_run(spec, out: str, resume: bool = False, log=print, progress_fn=None) -> dict:
    """Train every (setting, seed) of `spec.sweep` in one vmapped program into `out`; returns the
    contents of sweep_eval.json. `progress_fn(env_steps_per_run, metrics)` (Brax style), if given,
    is called after every chunk (each metric a list over the runs)."""
    loop.prepare_dir(out, resume)
    if resume and os.path.exists(os.path.join(out, "config.yaml")):
        spec = loop.load_run(out)
    t_start = time.perf_counter()
    loop.prepare_compilation(spec.run)
    names = list(spec.sweep["settings"])
    n_seeds = spec.sweep["seeds"]
    env, ws = _weights(spec, names)
    ppo = dataclasses.replace(spec.ppo, episode_length=int(env.config.episode_length))
    trainer = make_train(ppo, env, devices=jax.local_devices()[:1])
    run = spec.run
    dump_yaml(jsonable(spec.raw), os.path.join(out, "config.yaml"))
    # runs ordered setting-major: run r = s * n_seeds + seed
    weights = jax.tree_util.tree_map(lambda *x: jnp.repeat(jnp.stack(x), n_seeds, 0), *ws)
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.PRNGKey(run["seed"]), i))(jnp.arange(n_seeds))
    keys = jnp.tile(keys, (len(names), 1))
    hparams = {"env_params": weights}
    for k in sorted(HPARAM_KEYS & {k for n in names for k in spec.sweep["settings"][n]}):
        vals = [float(spec.sweep["settings"][n].get(k, getattr(ppo, k))) for n in names]
        hparams[k] = jnp.repeat(jnp.asarray(vals, jnp.float32), n_seeds)
    state = trainer.init_batch(keys, hparams)
    ck = loop.checkpointer(out, run["max_checkpoints"])
    prior_wall = 0.0
    done_it = None
    if resume:
        got = loop.restore_checkpoint(ck, state, out)
        if got is not None:
            state, meta = got
            prior_wall = float(meta.get("wall_s", 0.0))
            done_it = int(meta["iteration"])
            log(f"resume: continuing the sweep from iteration {done_it}")
    mlog = MetricsLog(os.path.join(out, "metrics.jsonl"))
    rows = mlog.resume(done_it)
    it = int(np.asarray(state.iteration)[0])
    R = len(names) * n_seeds
    prog = ProgressBar(run["progress"], ppo.num_iterations, it)
    t_loop = time.perf_counter()
    it0 = it

    def on_chunk(c) -> None:
        new = []
        for r in range(R):
            for row in metric_rows({k: v[r] for k, v in c.metrics.items()}, c.wall_s, c.iteration - c.n + 1):
                row.update(setting=names[r // n_seeds], seed=r % n_seeds)
                new.append(row)
        rows.extend(new)
        mlog.append(new)
        sps = R * (c.iteration - it0) * ppo.steps_per_iteration / max(time.perf_counter() - t_loop, 1e-9)
        prog.update(c.iteration, f"{R} runs, {sps:,.0f} env steps/s")

    callbacks = [on_chunk] + ([progress_callback(progress_fn, ppo.steps_per_iteration)] if progress_fn else [])
    with prog:
        state, it, finished = loop.train_loop(
            trainer.run_batch, state, it, ppo.num_iterations, run["chunk_iterations"], callbacks, ck,
            run["checkpoint_every"], run["stop_after_chunks"], wall_s=prior_wall + time.perf_counter() - t_start)
    if not finished:
        return {"stopped_at_iteration": it}
    train_wall = prior_wall + time.perf_counter() - t_start
    # evaluation: every run on the same fresh episodes (same key), deterministic policy
    n_ep = run["eval_episodes"]
    bs = min(n_ep, 1024)
    ev_fn = jax.jit(jax.vmap(lambda st, k: episodes(trainer, st, k, n_ep, bs, True), in_axes=(0, None)))
    ep = jax.device_get(ev_fn(state, jax.random.PRNGKey(run["eval_seed"])))
    per_run = {"success_rate": ep["success"].mean(1), "mean_return": ep["return"].mean(1),
               "mean_episode_length": ep["length"].mean(1)}
    n20 = min(n_ep, PAPER_EVAL_EPISODES)
    per_run.update({f"success_rate_{PAPER_EVAL_EPISODES}": ep["success"][:, :n20].mean(1),
                    f"mean_return_{PAPER_EVAL_EPISODES}": ep["return"][:, :n20].mean(1),
                    f"mean_episode_length_{PAPER_EVAL_EPISODES}": ep["length"][:, :n20].mean(1)})
    for k, v in ep["sum"].items():
        per_run[f"sum_{k}"] = v.mean(1)
    result = {"settings": names, "seeds": n_seeds, "eval_episodes_per_run": n_ep,
              "episode_length": ppo.episode_length, "env_steps_per_run": it * ppo.steps_per_iteration,
              "env_steps_total": R * it * ppo.steps_per_iteration, "train_wall_s": train_wall,
              "env_steps_per_s": R * (it - it0) * ppo.steps_per_iteration / max(time.perf_counter() - t_loop, 1e-9),
              "per_run": {k: jsonable(np.asarray(v).tolist()) for k, v in per_run.items()},
              "summary": {}}
    for si, name in enumerate(names):
        sl = slice(si * n_seeds, (si + 1) * n_seeds)
        result["summary"][name] = {k: dict(zip(("mean", "ci_low", "ci_high"), bootstrap_ci(np.asarray(v)[sl])))
                                   for k, v in per_run.items()}
    result["wall_s"] = prior_wall + time.perf_counter() - t_start
    result["provenance"] = provenance()  # commit, device, versions, command, date
    with open(os.path.join(out, "sweep_eval.json"), "w") as f:
        json.dump(jsonable(result), f, indent=2)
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

    groups = setting_groups(names)
    labels = list(dict.fromkeys(lab for g in groups.values() for _, lab in g))
    colour = {lab: f"C{i % 10}" for i, lab in enumerate(labels)}
    for key, fname, lab in (("mean_return", "curves_reward.png", "episode return"),
                            ("mean_episode_length", "curves_episode_length.png", "episode length (steps)")):
        curves = _curve(rows, names, n_seeds, key)
        fig, axes = plt.subplots(1, len(groups), figsize=(6.4 * len(groups) if len(groups) > 1 else 6.4, 4),
                                 squeeze=False, sharey=True)
        for ax, (g, members) in zip(axes[0], groups.items()):
            for n, label in members:
                x, arr = curves[n]
                s = _smooth(arr)
                with np.errstate(all="ignore"):
                    m = np.nanmean(s, 0)
                    se = np.nanstd(s, 0) / np.sqrt(np.maximum(np.sum(np.isfinite(s), 0), 1))
                ax.plot(x, m, label=label, color=colour[label])
                ax.fill_between(x, m - 1.96 * se, m + 1.96 * se, alpha=0.2, color=colour[label])
            ax.set_xlabel("env steps per run")
            if g:
                ax.set_title(f"gamma = {g}" if _is_number(g) else g)
            ax.grid(alpha=0.3)
            ax.legend()
        axes[0][0].set_ylabel(lab)
        fig.suptitle(f"mean over {n_seeds} seeds, band: 95 % (1.96 standard errors)", fontsize=9)
        fig.tight_layout()
        fig.savefig(os.path.join(out, fname), dpi=110)
        plt.close(fig)
    n_ep = result["eval_episodes_per_run"]
    panels = [(f"mean_return_{PAPER_EVAL_EPISODES}", f"mean return ({min(n_ep, PAPER_EVAL_EPISODES)} episodes)"),
              ("mean_return", f"mean return ({n_ep} episodes)"), ("success_rate", f"success rate ({n_ep} episodes)"),
              ("mean_episode_length", "episode length (steps)")]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.8))
    s = result["summary"]
    width = 0.8 / max(len(labels), 1)
    for ax, (key, lab) in zip(axes, panels):
        for li, label in enumerate(labels):
            xs, m, lo, hi = [], [], [], []
            for gi, members in enumerate(groups.values()):
                for n, lb in members:
                    if lb == label:
                        xs.append(gi + (li - (len(labels) - 1) / 2) * width)
                        m.append(s[n][key]["mean"])
                        lo.append(s[n][key]["ci_low"])
                        hi.append(s[n][key]["ci_high"])
            m, lo, hi = np.array(m), np.array(lo), np.array(hi)
            ax.bar(xs, m, width, yerr=np.stack([m - lo, hi - m]), capsize=4, color=colour[label], label=label)
        ax.set_xticks(range(len(groups)))
        ax.set_xticklabels([f"gamma {g}" if _is_number(g) else g for g in groups])
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3, axis="y")
    axes[0].legend(fontsize=8)
    fig.suptitle(f"final evaluation (deterministic policy, fresh episodes), {n_seeds} seeds, "
                 f"95 % bootstrap CI over seeds")
    fig.tight_layout()
    fig.savefig(os.path.join(out, "final_eval.png"), dpi=110)
    plt.close(fig)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _table(result, names, out, spec):
    s = result["summary"]
    k20 = f"mean_return_{PAPER_EVAL_EPISODES}"
    lines = [f"| setting | success rate | mean return | mean return ({min(result['eval_episodes_per_run'], PAPER_EVAL_EPISODES)} "
             "episodes) | episode length (steps) |", "|---|---|---|---|---|"]
    for n in names:
        cells = [f"{s[n][k]['mean']:.3f} [{s[n][k]['ci_low']:.3f}, {s[n][k]['ci_high']:.3f}]"
                 for k in ("success_rate", "mean_return", k20)]
        k = "mean_episode_length"
        cells.append(f"{s[n][k]['mean']:.1f} [{s[n][k]['ci_low']:.1f}, {s[n][k]['ci_high']:.1f}]")
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    text = (f"{result['seeds']} seeds per setting, {result['env_steps_per_run']:,} env steps per run, "
            f"{result['eval_episodes_per_run']} fresh evaluation episodes per run (deterministic policy); "
            "means over seeds with 95 % bootstrap intervals over seeds.\n\n" + "\n".join(lines) + "\n")
    with open(os.path.join(out, "ablation.md"), "w") as f:
        f.write(text)
    return text

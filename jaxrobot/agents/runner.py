"""The training experience around `jaxrobot.agents.ppo`: a run directory with its config, a progress
bar, `metrics.jsonl`, TensorBoard logs, orbax checkpoints, `--resume`, evaluation on fresh episodes
(`eval.json`), learning-curve plots and a GIF of the trained policy.

    DIR/config.yaml      the fully resolved config of the run, every field (what `--resume` and
                         `jaxrobot eval` read; `load_run` gives back an equal TrainSpec)
    DIR/metrics.jsonl    one JSON object per PPO iteration (env steps, wall seconds, losses, env metrics,
                         training-episode means over `train_episodes` (= `episodes`) episodes; every
                         `run.eval_every` iterations also eval_success_rate, eval_mean_return,
                         eval_mean_episode_length, eval_episodes, eval_wall_s of fresh episodes)
    DIR/tb/              TensorBoard event files (tensorboardX)
    DIR/checkpoints/     orbax checkpoints of the whole TrainState, numbered by iteration
    DIR/provenance.json  commit, device, library versions, command line and date of the run
    DIR/eval.json        success_rate, mean_return, mean_episode_length, episode_length, env_steps
                         (+ every env metric), on fresh episodes; wall_s (with the evaluation),
                         train_wall_s (to the end of training), init_s (env build and batched reset),
                         compile_s (the training program's compile, estimated from the chunk times;
                         null with a single chunk), precompile_s (seconds of each program compiled
                         in the background, `agents.precompile`), env_steps_per_s (env_steps / train_wall_s),
                         eval_curve_s (seconds of the evaluations during training, outside
                         train_wall_s, inside wall_s)
    DIR/curves.png       success, return and episode length against env steps: fresh-episode
                         evaluations (the headline) and training episodes (>= 64 a point)
    DIR/policy.gif       one fresh episode of the deterministic trained policy

Training runs in chunks of `run.chunk_iterations` PPO iterations, each one compiled call; chunking
does not change the result (the TrainState carries every key), so a run resumed from a checkpoint
ends with the same parameters as an uninterrupted one with the same seed. `train_loop` is that
chunked loop (callbacks after each chunk, checkpoints, early stop); `train_run` and
`agents.sweep.sweep_run` both use it, with `agents.checkpoint` and `agents.logging`.

Every `run.eval_every` iterations (at the end of the chunk that reaches a multiple; not after the
last, which eval.json covers) `train_run` evaluates the deterministic policy on
`run.eval_every_episodes` fresh whole episodes (the same episodes each time: key
fold_in(eval_seed, 1)), outside the timed region. Those evaluations and the final one run in batches
of min(eval_every_episodes, eval_episodes) episodes through one compiled program.
"""
from __future__ import annotations

import dataclasses
import json
import os
import sys
import time
from typing import Any, NamedTuple

import jax
import numpy as np

from .. import config as _cfg
from .._provenance import provenance
from .. import viz
from .config import ConfigError, TrainSpec, load
from .logging import (MIN_EPISODES, MetricsLog, ProgressBar, TensorBoardLog, jsonable, metric_rows,
                      pool_episode_stats, progress_callback)
from .loop import (Chunk, RunError, compile_estimate, prepare_compilation, checkpointer, load_run, prepare_dir, restore_checkpoint, save_checkpoint,
                   train_loop)
from .ppo import evaluate, make_train
from .precompile import precompile_run
from .sweep import sweep_run

__all__ = ["train_run", "eval_run", "load_run", "load_trained", "TrainedRun", "RunError", "train_loop", "Chunk",
           "prepare_dir", "build", "checkpointer", "restore_checkpoint", "save_checkpoint", "jsonable", "plot_curves",
           "eval_row"]


def eval_row(ev: dict, wall_s: float | None = None) -> dict:
    """The metrics-row keys of a fresh-episode evaluation `ev` (`ppo.evaluate`'s dict):
    eval_success_rate, eval_mean_return, eval_mean_episode_length, eval_episodes (and eval_wall_s,
    its seconds, when given)."""
    out = {"eval_success_rate": ev["success_rate"], "eval_mean_return": ev["mean_return"],
           "eval_mean_episode_length": ev["mean_episode_length"], "eval_episodes": ev["num_episodes"]}
    if wall_s is not None:
        out["eval_wall_s"] = wall_s
    return out


def plot_curves(rows: list[dict], path: str, title: str = "", final: dict | None = None) -> str:
    """Learning curves against env steps as a PNG: success rate, episode return and episode length
    of the fresh-episode evaluations in `rows` (`eval_*` keys; `final`, an eval.json dict with
    `env_steps`, adds the last point) as the headline, the training-episode statistics pooled to
    >= 64 episodes a point (`logging.pool_episode_stats`) beside them, and a fourth panel with the
    number of episodes behind every point."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ev = [(r.get("env_steps", 0), r["eval_success_rate"], r["eval_mean_return"], r["eval_mean_episode_length"],
           r["eval_episodes"]) for r in rows if r.get("eval_success_rate") is not None]
    if final is not None and final.get("env_steps") is not None:
        ev.append((final["env_steps"], final["success_rate"], final["mean_return"], final["mean_episode_length"],
                   final.get("num_episodes", np.nan)))
    e = np.array(ev, float).reshape(-1, 5)
    fig, axes = plt.subplots(1, 4, figsize=(17, 3.8))
    for ax, key, col, lab in zip(axes, ("success_rate", "mean_return", "mean_episode_length"), (1, 2, 3),
                                 ("success rate", "episode return", "episode length (steps)")):
        x, y, n = pool_episode_stats(rows, key)
        if len(x):
            ax.plot(x, y, lw=0.9, color="0.6", label=f"training episodes (>= {MIN_EPISODES} per point)")
        if len(e):
            ax.plot(e[:, 0], e[:, col], "o-", lw=1.8, ms=4, color="C0", label="fresh-episode evaluation")
        ax.set_xlabel("env steps")
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, loc="best")
    x, _, n = pool_episode_stats(rows, "mean_return")
    axes[3].plot(x, n, lw=0.9, color="0.6", label="training episodes per pooled point")
    raw = np.array([(r.get("env_steps", 0), r.get("episodes") or 0) for r in rows], float).reshape(-1, 2)
    axes[3].plot(raw[:, 0], raw[:, 1], lw=0.6, color="C1", alpha=0.7, label="training episodes ended per iteration")
    if len(e):
        axes[3].plot(e[:, 0], e[:, 4], "o", ms=4, color="C0", label="episodes per evaluation")
    axes[3].set_xlabel("env steps")
    axes[3].set_ylabel("episodes behind a point")
    axes[3].legend(fontsize=7, loc="best")
    axes[3].grid(alpha=0.3)
    fig.suptitle((title + ": " if title else "") + "headline = fresh-episode evaluations; grey = training episodes",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _policy_video(trainer, state, env, path: str, steps: int, seed: int) -> dict:
    pp = jax.device_get(state.policy_params)

    def policy(obs, k):
        return trainer.policy(pp, obs, k, deterministic=True)

    frames, summary = viz.episode_frames(env, jax.random.PRNGKey(seed), steps, policy=policy, scale=50.0)
    viz.save_video(frames, path, fps=15)
    return summary


def build(spec: TrainSpec):
    """(env, PPOConfig with the env's episode length, Trainer) of a TrainSpec."""
    env = spec.make_env()
    ppo = dataclasses.replace(spec.ppo, episode_length=int(env.config.episode_length))
    return env, ppo, make_train(ppo, env)


def train_run(spec: TrainSpec, out: str, resume: bool = False, log=print, progress_fn=None) -> dict:
    """Train one PPO run described by `spec` into directory `out` (see module docstring).
    Returns the contents of eval.json. With `resume`, continues from the latest checkpoint in `out`
    (the config saved there wins; `spec` must then be that config). `progress_fn(env_steps,
    metrics)` (Brax style), if given, is called after every chunk with the last iteration's metrics."""
    if spec.sweep is not None:
        return sweep_run(spec, out, resume=resume, log=log, progress_fn=progress_fn)
    prepare_dir(out, resume)
    if resume and os.path.exists(os.path.join(out, "config.yaml")):
        spec = load_run(out)
    t_start = time.perf_counter()
    run = spec.run
    prepare_compilation(run)  # compilation cache, XLA GPU flags
    env, ppo, trainer = build(spec)
    eval_batch = _eval_batch(run, trainer)  # one evaluation program for the curve and eval.json
    pre = precompile_run(trainer, ppo, run, eval_batch=eval_batch)  # compiles the training chunk and evaluation meanwhile
    _cfg.dump_yaml(jsonable(spec.raw), os.path.join(out, "config.yaml"))
    with open(os.path.join(out, "provenance.json"), "w") as f:  # commit, device, versions, command
        json.dump(provenance(), f, indent=2)
    ck = checkpointer(out, run["max_checkpoints"])
    state = trainer.init(jax.random.PRNGKey(run["seed"]))
    prior_wall = 0.0
    done_it = None
    if resume:
        got = restore_checkpoint(ck, state, out)
        if got is None:
            log(f"resume: no checkpoint in {out}/checkpoints; starting from scratch")
        else:
            state, meta = got
            prior_wall = float(meta.get("wall_s", 0.0))
            done_it = int(meta["iteration"])
            log(f"resume: continuing from iteration {done_it} of {ppo.num_iterations}")
    mlog = MetricsLog(os.path.join(out, "metrics.jsonl"))
    rows = mlog.resume(done_it)
    tb = TensorBoardLog(os.path.join(out, "tb")) if run["tensorboard"] else None
    it = int(state.iteration)
    prog = ProgressBar(run["progress"], ppo.num_iterations, it)
    t_loop = time.perf_counter()
    wall_at_loop = prior_wall + t_loop - t_start
    steps_at_loop = it * ppo.steps_per_iteration
    eval_key = jax.random.fold_in(jax.random.PRNGKey(run["eval_seed"]), 1)  # the same episodes every time
    eval_s = [0.0]

    def curve_eval(st, iteration: int) -> dict | None:
        if iteration >= ppo.num_iterations:
            return None  # the final evaluation (eval.json) is the last point
        t = time.perf_counter()
        ev = evaluate(trainer, st, eval_key, num_episodes=run["eval_every_episodes"], batch_size=eval_batch)
        dt = time.perf_counter() - t
        eval_s[0] += dt
        return eval_row(ev, dt)

    chunk_times: list[tuple[int, float]] = []  # (iterations, seconds) of this call's chunks
    last_wall = [wall_at_loop]
    last_eval: list[Any] = [None]

    def on_chunk(c) -> None:
        chunk_times.append((c.n, c.wall_s - last_wall[0]))
        last_wall[0] = c.wall_s
        new = metric_rows(c.metrics, c.wall_s, c.iteration - c.n + 1)
        for r in new:
            r["train_episodes"] = r.get("episodes")
        if c.eval is not None:
            new[-1].update(c.eval)
            last_eval[0] = c.eval["eval_success_rate"]
        rows.extend(new)
        mlog.append(new)
        if tb is not None:
            tb.write(new)
        sps = (c.iteration * ppo.steps_per_iteration - steps_at_loop) / max(c.wall_s - wall_at_loop, 1e-9)
        last = new[-1]
        ev = "" if last_eval[0] is None else f"  eval success {last_eval[0]:.3f}"
        prog.update(c.iteration, f"{sps:,.0f} env steps/s  train return {last.get('mean_return')}  "
                                 f"train success {last.get('success_rate')}{ev}")

    callbacks = [on_chunk] + ([progress_callback(progress_fn, ppo.steps_per_iteration)] if progress_fn else [])
    with prog:
        state, it, finished = train_loop(
            pre.run, state, it, ppo.num_iterations, run["chunk_iterations"], callbacks, ck,
            run["checkpoint_every"], run["stop_after_chunks"],
            meta=lambda i, wall: {"iteration": i, "wall_s": wall, "env_steps": i * ppo.steps_per_iteration},
            wall_s=wall_at_loop, evaluate_fn=curve_eval, eval_every=run["eval_every"])
    if not finished:
        log(f"stopped after {run['stop_after_chunks']} chunk(s) at iteration {it} (run.stop_after_chunks)")
        if tb is not None:
            tb.close()
        return {"stopped_at_iteration": it}
    train_wall = prior_wall + time.perf_counter() - t_start - eval_s[0]
    pre.wait()  # the evaluation program, compiled beside training
    timing = {"init_s": t_loop - t_start, "compile_s": compile_estimate(chunk_times), "eval_curve_s": eval_s[0],
              "precompile_s": dict(pre.seconds)}
    result = _evaluate(trainer, state, env, ppo, run, out, train_wall, t_start, prior_wall, rows, log, timing,
                       eval_batch)
    if tb is not None:
        tb.write([{"env_steps": result["env_steps"], **eval_row(result)}])
        tb.close()
    return result


def _eval_batch(run: dict, trainer) -> int:
    """Episodes per call of the evaluation program shared by the curve and the final evaluation."""
    b = min(int(run["eval_every_episodes"]), int(run["eval_episodes"]))
    nd = len(trainer.devices)
    if b % nd:
        raise RunError(f"run.eval_episodes / run.eval_every_episodes: evaluation batches of {b} episodes must be a "
                       f"multiple of the {nd} devices")
    return b


def _fmt_s(x) -> str:
    return "n/a" if x is None else f"{x:.1f} s"


def _evaluate(trainer, state, env, ppo, run, out, train_wall, t_start, prior_wall, rows, log, timing=None,
              batch_size=None) -> dict:
    ev = evaluate(trainer, state, jax.random.PRNGKey(run["eval_seed"]), num_episodes=run["eval_episodes"],
                  batch_size=batch_size)
    env_steps = int(state.iteration) * ppo.steps_per_iteration
    wall = prior_wall + time.perf_counter() - t_start
    result = {**ev, "env_steps": env_steps, "wall_s": wall, "train_wall_s": train_wall,
              "env_steps_per_s": env_steps / max(train_wall, 1e-9), **(timing or {})}
    with open(os.path.join(out, "eval.json"), "w") as f:
        json.dump(jsonable(result), f, indent=2)
    if run["plots"] and rows:
        plot_curves(rows, os.path.join(out, "curves.png"), title=f"{type(env).__name__} PPO", final=result)
    if run["video"]:
        summ = _policy_video(trainer, state, env, os.path.join(out, "policy.gif"), run["video_steps"],
                             run["eval_seed"])
        result["video"] = {"file": "policy.gif", **summ}
    log(f"eval on {run['eval_episodes']} fresh episodes: success_rate {result['success_rate']:.3f}, "
        f"mean_return {result['mean_return']:.3f}, mean_episode_length {result['mean_episode_length']:.1f}; "
        f"{env_steps} env steps in {train_wall:.1f} s of training ({result['env_steps_per_s']:,.0f} env steps/s; "
        f"compile {_fmt_s(result.get('compile_s'))}), {wall:.1f} s with the evaluation")
    return result


class TrainedRun(NamedTuple):
    """A restored `jaxrobot train` run: spec (TrainSpec of its config.yaml), env, ppo (PPOConfig with
    the env's episode length), trainer (`agents.ppo.Trainer`), state (the full TrainState),
    iteration and env_steps (training behind `state`)."""

    spec: TrainSpec
    env: Any
    ppo: Any
    trainer: Any
    state: Any
    iteration: int
    env_steps: int


def load_trained(out: str, untrained: bool = False) -> TrainedRun:
    """Restore the latest checkpoint of the (single, not sweep) run directory `out`; with
    `untrained`, the run's initial state instead (`trainer.init(PRNGKey(run.seed))`, iteration 0).
    RunError naming the problem when `out` is not a run, is a sweep, or has no checkpoint."""
    spec = load_run(out)
    if spec.sweep is not None:
        raise RunError(f"{out} is a sweep; its evaluation is in {out}/sweep_eval.json")
    env, ppo, trainer = build(spec)
    state = trainer.init(jax.random.PRNGKey(spec.run["seed"]))
    if untrained:
        return TrainedRun(spec, env, ppo, trainer, state, 0, 0)
    got = restore_checkpoint(checkpointer(out, spec.run["max_checkpoints"]), state, out)
    if got is None:
        raise RunError(f"no checkpoint in {out}/checkpoints")
    state, meta = got
    return TrainedRun(spec, env, ppo, trainer, state, int(meta["iteration"]), int(meta["env_steps"]))


def eval_run(out: str, episodes: int | None = None, seed: int | None = None, log=print) -> dict:
    """Evaluate the latest checkpoint of run directory `out` on fresh episodes; writes
    DIR/eval_<seed>.json and returns its contents."""
    run = load_trained(out)
    spec, trainer, state = run.spec, run.trainer, run.state
    episodes = int(episodes or spec.run["eval_episodes"])
    if episodes < 1:
        raise RunError(f"--episodes must be >= 1, got {episodes}")
    seed = spec.run["eval_seed"] + 1 if seed is None else int(seed)
    t0 = time.perf_counter()
    ev = evaluate(trainer, state, jax.random.PRNGKey(seed), num_episodes=episodes)
    result = {**ev, "iteration": run.iteration, "env_steps": run.env_steps,
              "eval_wall_s": time.perf_counter() - t0, "seed": seed}
    path = os.path.join(out, f"eval_{seed}.json")
    with open(path, "w") as f:
        json.dump(jsonable(result), f, indent=2)
    log(f"{out}: iteration {result['iteration']}, {episodes} fresh episodes: success_rate "
        f"{result['success_rate']:.3f}, mean_return {result['mean_return']:.3f}, mean_episode_length "
        f"{result['mean_episode_length']:.1f}; wrote {path}")
    return result


def main_train(config: str | None, out: str | None, sets: list[str], resume: bool) -> int:
    """`jaxrobot train` (errors become one-line messages naming the problem)."""
    try:
        if resume and out and os.path.isfile(os.path.join(out, "config.yaml")):
            if config is not None or sets:
                raise ConfigError("--resume continues the run in --out with its saved config; "
                                  "do not pass --config or --set with it")
            spec = load_run(out)
        else:
            spec = load(config, sets)
        out = out or time.strftime("runs/%Y%m%d-%H%M%S")
        print(f"run directory: {out}", file=sys.stderr)
        train_run(spec, out, resume=resume)
    except (ConfigError, RunError) as e:
        raise SystemExit(f"error: {e}")
    return 0

"""Logs of a training run: `metrics.jsonl` (one JSON object per PPO iteration and run), TensorBoard
event files, a progress bar, and progress callbacks in Brax's `progress_fn(step, metrics)` style
(`step`: env steps so far; `metrics`: the last iteration's scalars), called once per chunk.

    log = MetricsLog("runs/x/metrics.jsonl")
    rows = log.resume(done_iteration)   # rows up to a checkpoint (a line cut by a kill is dropped)
    log.append(metric_rows(metrics, wall_s, first_iteration))
    tb = TensorBoardLog("runs/x/tb"); tb.write(rows); tb.close()
    cb = progress_callback(lambda step, m: print(step, m["mean_return"]))   # a loop callback
    x, y, n = pool_episode_stats(rows, "success_rate")   # training rates over >= 64 episodes each

Two kinds of statistics sit in a row. Training-episode statistics (`success_rate`, `mean_return`,
`mean_episode_length`, `truncated_fraction`) are means over the episodes that ended in that
iteration's rollout (`episodes`, also `train_episodes`): a biased sample early on (only short
episodes have ended) and a noisy one when few end, so plots and TensorBoard pool consecutive
iterations until at least `MIN_EPISODES` (64) episodes stand behind each point. Fresh-episode
evaluations (`eval_success_rate`, `eval_mean_return`, `eval_mean_episode_length` over `eval_episodes`
whole episodes from step 0) are the headline curve.
"""
from __future__ import annotations

import json
import math
import os
from typing import Any, Callable

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

__all__ = ["jsonable", "metric_rows", "MetricsLog", "TensorBoardLog", "ProgressBar", "progress_callback",
           "pool_episode_stats", "EpisodePool", "TRAIN_RATE_KEYS", "EVAL_KEYS", "MIN_EPISODES"]

MIN_EPISODES = 64  # no rate is plotted over fewer episodes
# per-iteration means over the training episodes that ended in the rollout (weights: `episodes`)
TRAIN_RATE_KEYS = ("success_rate", "mean_return", "mean_episode_length", "truncated_fraction")
# fresh-episode evaluation keys of a metrics row (eval_<key of `ppo.evaluate`>) and their count
EVAL_KEYS = ("eval_success_rate", "eval_mean_return", "eval_mean_episode_length")


class EpisodePool:
    """Pools training-episode means over consecutive metric rows until at least `min_episodes`
    episodes stand behind them: `add(row)` returns None, or the pooled point {"env_steps" (of the
    row that completed it), "episodes" (the count), key: the episode-weighted mean of each of
    TRAIN_RATE_KEYS present} and starts a new pool. Rows without `episodes` are ignored."""

    def __init__(self, min_episodes: int = MIN_EPISODES):
        if min_episodes < 1:
            raise ValueError(f"EpisodePool: min_episodes must be >= 1, got {min_episodes}")
        self.min_episodes = int(min_episodes)
        self._n: float = 0.0
        self._sums: dict[str, float] = {}

    def add(self, row: dict) -> dict | None:
        n = row.get("episodes")
        if not isinstance(n, (int, float)) or not n > 0:
            return None
        self._n += float(n)
        for k in TRAIN_RATE_KEYS:
            v = row.get(k)
            if isinstance(v, (int, float)) and math.isfinite(v):
                self._sums[k] = self._sums.get(k, 0.0) + float(n) * float(v)
        if self._n < self.min_episodes:
            return None
        out = {"env_steps": row.get("env_steps", row.get("iteration", 0)), "episodes": self._n,
               **{k: v / self._n for k, v in self._sums.items()}}
        self._n, self._sums = 0.0, {}
        return out


def pool_episode_stats(rows: list[dict], key: str, min_episodes: int = MIN_EPISODES):
    """Training-episode statistic `key` (one of TRAIN_RATE_KEYS) of metric rows, pooled
    (`EpisodePool`) so that each point rests on >= `min_episodes` episodes: numpy (x env steps,
    y episode-weighted means, n episodes per point); episodes after the last full pool are left out."""
    pool, pts = EpisodePool(min_episodes), []
    for r in rows:
        p = pool.add(r)
        if p is not None and key in p:
            pts.append((p["env_steps"], p[key], p["episodes"]))
    a = np.array(pts, float).reshape(-1, 3)
    return a[:, 0], a[:, 1], a[:, 2]


def jsonable(x):
    """`x` with numpy scalars as Python numbers, tuples as lists, keys as strings and non-finite floats
    as None."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return None if not math.isfinite(float(x)) else float(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def metric_rows(metrics: dict, wall_s: float, first_iteration: int | None = None) -> list[dict]:
    """One row per iteration of a chunk's `metrics` (dict of (n,) arrays): the metrics as JSON-safe
    scalars, `wall_s`, and (when `first_iteration` is given) `iteration` numbered from it."""
    m = {k: np.asarray(v) for k, v in metrics.items()}
    n = len(next(iter(m.values())))
    rows = []
    for i in range(n):
        r = {k: jsonable(v[i].item()) for k, v in m.items()}
        r["wall_s"] = wall_s
        if first_iteration is not None:
            r["iteration"] = first_iteration + i
        rows.append(r)
    return rows


class MetricsLog:
    """`metrics.jsonl`: one JSON object per line, appended chunk by chunk."""

    def __init__(self, path: str):
        self.path = path

    def read(self) -> list[dict]:
        """Every complete row (a line cut by a kill, and what follows it, is dropped)."""
        if not os.path.exists(self.path):
            return []
        rows = []
        with open(self.path) as f:
            for line in f:
                line = line.strip()
                if line:
                    try:
                        rows.append(json.loads(line))
                    except json.JSONDecodeError:
                        break
        return rows

    def write(self, rows: list[dict]) -> None:
        """Replace the file by `rows` (atomically: a temporary file renamed over it)."""
        tmp = self.path + ".tmp"
        with open(tmp, "w") as f:
            for r in rows:
                f.write(json.dumps(r) + "\n")
        os.replace(tmp, self.path)

    def resume(self, done_iteration: int | None) -> list[dict]:
        """Rewrite the file with the rows of iterations <= `done_iteration` (none when None: a fresh
        run) and return them."""
        rows = [] if done_iteration is None else [r for r in self.read() if r.get("iteration", 0) <= done_iteration]
        self.write(rows)
        return rows

    def append(self, rows: list[dict]) -> None:
        """Append `rows`."""
        with open(self.path, "a") as f:
            for r in rows:
                f.write(json.dumps(r) + "\n")


class TensorBoardLog:
    """TensorBoard scalars (tensorboardX) of metric rows, against `env_steps` (else `iteration`).

    Fresh-episode evaluations (`eval_*` keys) are written as `eval/<name>` (the headline). In rows
    with an `episodes` count the training-episode rates (TRAIN_RATE_KEYS) are pooled over
    consecutive rows (`EpisodePool`, >= 64 episodes a point) and written as `train/<name>` with
    `train/episodes` (the count behind each point); every other numeric entry as its own key."""

    def __init__(self, logdir: str, min_episodes: int = MIN_EPISODES):
        from tensorboardX import SummaryWriter

        self._w = SummaryWriter(logdir)
        self._pool = EpisodePool(min_episodes)

    def write(self, rows: list[dict]) -> None:
        """Add the rows' numeric entries (but `iteration`; see the class docstring) and flush."""
        for r in rows:
            step = int(r.get("env_steps", r.get("iteration", 0)))
            pooled = "episodes" in r
            for k, v in r.items():
                if not isinstance(v, (int, float)) or isinstance(v, bool) or k == "iteration":
                    continue
                if pooled and k in TRAIN_RATE_KEYS:
                    continue
                tag = "eval/" + k[len("eval_"):] if k.startswith("eval_") else k
                self._w.add_scalar(tag, v, step)
            p = self._pool.add(r) if pooled else None
            if p is not None:
                for k, v in p.items():
                    if k != "env_steps":
                        self._w.add_scalar(f"train/{k}", v, step)
        self._w.flush()

    def close(self) -> None:
        self._w.close()


class ProgressBar:
    """A rich progress bar of iterations on stderr (does nothing when `enabled` is False); a context
    manager with `update(completed, info)`."""

    def __init__(self, enabled: bool, total: int, done: int = 0, label: str = "train"):
        self._prog = self._task = None
        if enabled:
            self._prog = Progress(TextColumn(label), BarColumn(), MofNCompleteColumn(),
                                  TextColumn("{task.fields[info]}"), TimeElapsedColumn(),
                                  console=Console(stderr=True), transient=False)
            self._task = self._prog.add_task(label, total=total, completed=done, info="compiling")

    def __enter__(self):
        if self._prog is not None:
            self._prog.__enter__()
        return self

    def __exit__(self, *exc):
        if self._prog is not None:
            return self._prog.__exit__(*exc)
        return False

    def update(self, completed: int, info: str = "") -> None:
        """Show `completed` iterations and the text `info`."""
        if self._prog is not None:
            assert self._task is not None  # set together with _prog
            self._prog.update(self._task, completed=completed, info=info)


def progress_callback(progress_fn: Callable[[int, dict], Any], steps_per_iteration: int) -> Callable:
    """A training-loop callback (see `runner.train_loop`) calling Brax-style `progress_fn(step,
    metrics)` once per chunk: `step` the env steps done (per run), `metrics` the chunk's last
    iteration as floats (for a batch of runs, each value is the (R,) list of the runs' values)."""
    def cb(chunk) -> None:
        last = {k: np.asarray(v)[..., -1] for k, v in chunk.metrics.items()}
        progress_fn(int(chunk.iteration) * int(steps_per_iteration),
                    {k: (float(v) if v.ndim == 0 else v.astype(float).tolist()) for k, v in last.items()})

    return cb

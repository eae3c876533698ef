"""Logs of a training run: `metrics.jsonl` (one JSON object per PPO iteration and run), TensorBoard
event files, a progress bar, and progress callbacks in Brax's `progress_fn(step, metrics)` style
(`step`: env steps so far; `metrics`: the last iteration's scalars), called once per chunk.

    log = MetricsLog("runs/x/metrics.jsonl")
    rows = log.resume(done_iteration)   # rows up to a checkpoint (a line cut by a kill is dropped)
    log.append(metric_rows(metrics, wall_s, first_iteration))
    tb = TensorBoardLog("runs/x/tb"); tb.write(rows); tb.close()
    cb = progress_callback(lambda step, m: print(step, m["mean_return"]))   # a loop callback
"""
from __future__ import annotations

import json
import math
import os
from typing import Any, Callable

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

__all__ = ["jsonable", "metric_rows", "MetricsLog", "TensorBoardLog", "ProgressBar", "progress_callback"]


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
    """TensorBoard scalars (tensorboardX) of metric rows, against `env_steps` (else `iteration`)."""

    def __init__(self, logdir: str):
        from tensorboardX import SummaryWriter

        self._w = SummaryWriter(logdir)

    def write(self, rows: list[dict]) -> None:
        """Add every numeric entry of every row (but `iteration`) and flush."""
        for r in rows:
            step = int(r.get("env_steps", r.get("iteration", 0)))
            for k, v in r.items():
                if isinstance(v, (int, float)) and not isinstance(v, bool) and k != "iteration":
                    self._w.add_scalar(k, v, step)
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

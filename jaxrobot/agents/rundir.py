"""The run directory of `jaxrobot train` and sweeps: its creation, config, `metrics.jsonl`, orbax
checkpoints and progress bar (orbax is imported when a checkpoint is made or read)."""
from __future__ import annotations

import json
import math
import os

import jax
import numpy as np
import yaml
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from .config import TrainSpec, validate

__all__ = ["RunError", "jsonable", "prepare_dir", "checkpointer", "save_checkpoint", "restore_checkpoint",
           "progress_bar", "read_metrics", "write_metrics", "load_run"]


class RunError(RuntimeError):
    """A run directory cannot be used (not empty, no checkpoint, corrupt checkpoint, ...)."""


def jsonable(x):
    """`x` with numpy scalars as Python numbers, tuples as lists and non-finite floats as None (JSON-safe)."""
    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return None if not math.isfinite(float(x)) else float(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    return x


def prepare_dir(out: str, resume: bool) -> None:
    """Create the run directory `out`; RunError if it is a file, or is not empty and not `resume`."""
    if os.path.exists(out) and not os.path.isdir(out):
        raise RunError(f"--out {out} exists and is not a directory")
    os.makedirs(out, exist_ok=True)
    if not resume and os.listdir(out):
        raise RunError(f"--out {out} is not empty; pass --resume to continue the run there, or name a "
                       "new or empty directory")


def checkpointer(out: str, max_to_keep: int):
    """An orbax CheckpointManager of DIR/checkpoints keeping the last `max_to_keep`."""
    import orbax.checkpoint as ocp

    opts = ocp.CheckpointManagerOptions(max_to_keep=max_to_keep, create=True)
    return ocp.CheckpointManager(os.path.abspath(os.path.join(out, "checkpoints")), options=opts)


def save_checkpoint(mngr, state, meta: dict) -> None:
    """Save `state` and the JSON `meta` (with its "iteration", the step number) through `mngr`."""
    import orbax.checkpoint as ocp

    step = int(meta["iteration"])
    mngr.save(step, args=ocp.args.Composite(state=ocp.args.StandardSave(state),
                                            meta=ocp.args.JsonSave(jsonable(meta))), force=True)


def restore_checkpoint(mngr, template, where: str):
    """(state, meta) of the latest checkpoint, or None when there is none; RunError if unreadable."""
    import orbax.checkpoint as ocp

    step = mngr.latest_step()
    if step is None:
        return None
    abstract = jax.tree_util.tree_map(ocp.utils.to_shape_dtype_struct, template)
    try:
        got = mngr.restore(step, args=ocp.args.Composite(state=ocp.args.StandardRestore(abstract),
                                                         meta=ocp.args.JsonRestore()))
    except Exception as e:  # orbax raises many kinds; all mean the same to a user
        raise RunError(f"checkpoint {where}/checkpoints/{step} is unreadable or does not match this "
                       f"config ({type(e).__name__}: {str(e)[:300]}); it was left untouched") from e
    return got["state"], dict(got["meta"])


def progress_bar(enabled: bool, total: int, done: int):
    """A rich progress bar on stderr (a no-op object when disabled)."""
    if not enabled:
        class _Null:
            def __enter__(self):
                return self

            def __exit__(self, *a):
                return False

            def update(self, *a, **k):
                pass
        return _Null(), None
    prog = Progress(TextColumn("train"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[info]}"),
                    TimeElapsedColumn(), console=Console(stderr=True), transient=False)
    task = prog.add_task("train", total=total, completed=done, info="compiling")
    return prog, task


def read_metrics(out: str) -> list[dict]:
    """The rows of DIR/metrics.jsonl (a line cut by a kill ends the list; [] if there is no file)."""
    path = os.path.join(out, "metrics.jsonl")
    if not os.path.exists(path):
        return []
    rows = []
    with open(path) as f:
        for line in f:
            line = line.strip()
            if line:
                try:
                    rows.append(json.loads(line))
                except json.JSONDecodeError:
                    break  # a line cut by a kill: drop it and what follows
    return rows


def write_metrics(out: str, rows: list[dict]) -> None:
    """Write DIR/metrics.jsonl atomically with `rows`, one JSON object per line."""
    tmp = os.path.join(out, "metrics.jsonl.tmp")
    with open(tmp, "w") as f:
        for r in rows:
            f.write(json.dumps(r) + "\n")
    os.replace(tmp, os.path.join(out, "metrics.jsonl"))


def load_run(out: str) -> TrainSpec:
    """The TrainSpec of an existing run directory (its config.yaml)."""
    path = os.path.join(out, "config.yaml")
    if not os.path.isfile(path):
        raise RunError(f"{out} is not a run directory (no config.yaml)")
    with open(path) as f:
        try:
            cfg = yaml.safe_load(f)
        except yaml.YAMLError as e:
            raise RunError(f"{path} is not valid YAML: {e}")
    cfg = dict(cfg or {})
    cfg.get("ppo", {}).pop("episode_length", None)  # written by the run; it is the env's limit
    return validate(cfg)

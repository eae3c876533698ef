"""Figures for the GPU ledger: a benchmark calls `emit(...)` once per figure it prints.

When the environment variable `JR_FIGURES` names a file (eval/gpu.py sets it for each part it runs),
each call appends one JSON line to it at once, so a part that is killed at its timeout still leaves
every figure it measured before. Without `JR_FIGURES` the call does nothing, and the benchmark's
printed output is unchanged. `JR_FIGURES_LABEL`, when set, is appended to every row's variant (the
runner labels two runs of one script apart, e.g. an empty and a warm compilation cache).
"""
from __future__ import annotations

import json
import math
import os
from typing import Any


def _plain(v: Any) -> Any:
    """A JSON-safe copy of `v` (numpy / jax scalars to Python numbers, NaN and inf to None)."""
    if hasattr(v, "item") and getattr(v, "ndim", 1) == 0:
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    return v


def emit(figure: str, value: Any, unit: str, *, batch: int | None = None, variant: str = "",
         compile_s: float | None = None, **extra: Any) -> dict:
    """Record one figure (name, value, unit; batch size, variant, compile seconds and any extra
    fields) and return the row; appended as one JSON line to `$JR_FIGURES` when that is set."""
    label = os.environ.get("JR_FIGURES_LABEL")  # the runner's label of the command (e.g. "warm cache")
    variant = f"{variant}, {label}" if label and variant else (label or variant)
    row = {"figure": figure, "variant": variant, "batch": batch, "value": _plain(value), "unit": unit,
           "compile_s": _plain(compile_s), **{k: _plain(v) for k, v in extra.items()}}
    path = os.environ.get("JR_FIGURES")
    if path:
        with open(path, "a") as f:
            f.write(json.dumps(row) + "\n")
    return row

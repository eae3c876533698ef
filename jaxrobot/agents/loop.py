"""Run directories and the chunked training loop shared by `agents.runner` (one run) and
`agents.sweep` (many runs in one program): directory checks, checkpoints (`agents.checkpoint`),
`train_loop` with per-chunk callbacks, and reading a run's resolved config back."""
from __future__ import annotations

import os
import time
from typing import Any, Callable, NamedTuple, Sequence

import jax
import numpy as np
from jax.experimental.compilation_cache import compilation_cache as cc

from .. import config as _cfg
from .checkpoint import Checkpointer, CheckpointError
from .config import ConfigError, TrainSpec, validate

__all__ = ["RunError", "prepare_dir", "checkpointer", "restore_checkpoint", "save_checkpoint", "Chunk",
           "train_loop", "load_run", "compile_cache_dir", "enable_compile_cache", "compile_estimate", "CACHE_ENV",
           "apply_xla_gpu_flags", "prepare_compilation"]


class RunError(RuntimeError):
    """A run directory cannot be used (not empty, no checkpoint, corrupt checkpoint, ...)."""


def prepare_dir(out: str, resume: bool) -> None:
    """Create run directory `out`; RunError when it is a file, or (without `resume`) not empty."""
    if os.path.exists(out) and not os.path.isdir(out):
        raise RunError(f"--out {out} exists and is not a directory")
    os.makedirs(out, exist_ok=True)
    if not resume and os.listdir(out):
        raise RunError(f"--out {out} is not empty; pass --resume to continue the run there, or name a "
                       "new or empty directory")


def checkpointer(out: str, max_to_keep: int) -> Checkpointer:
    """The Checkpointer of run directory `out` (DIR/checkpoints)."""
    return Checkpointer(os.path.join(out, "checkpoints"), max_to_keep)


def restore_checkpoint(ck: Checkpointer, template, where: str):
    """(state, meta) of the latest checkpoint, or None when there is none; RunError naming the
    checkpoint when it is unreadable (it is left untouched)."""
    try:
        return ck.restore(template)
    except CheckpointError as e:
        raise RunError(f"{e} (run {where})") from e


def save_checkpoint(ck: Checkpointer, state, meta: dict) -> None:
    """Checkpoint `state` as step `meta["iteration"]` with `meta` (JSON) beside it."""
    ck.save(int(meta["iteration"]), state, meta)


class Chunk(NamedTuple):
    """What a `train_loop` callback receives after each chunk: iteration (iterations done after
    it), n (iterations in it), metrics (host numpy dict, leaves (..., n): (n,) for one run, (R, n)
    for a batch), wall_s (seconds since the run started, resumed time included), index (chunks
    done in this call, from 1), eval (the result of `train_loop`'s `evaluate_fn` after this chunk,
    or None)."""

    iteration: int
    n: int
    metrics: dict
    wall_s: float
    index: int  # type: ignore[assignment]  # a field named like tuple.index (public name, kept)
    eval: dict | None = None  # what `evaluate_fn` returned after this chunk (None: no evaluation)


def train_loop(run_chunk: Callable, state, iteration: int, total_iterations: int, chunk_iterations: int,
               callbacks: Sequence[Callable[[Chunk], Any]] = (), ckpt: Checkpointer | None = None,
               checkpoint_every: int = 1, stop_after_chunks: int = 0,
               meta: Callable[[int, float], dict] | None = None, wall_s: float = 0.0,
               evaluate_fn: Callable[[Any, int], dict | None] | None = None, eval_every: int = 0):
    """The chunked training loop: `run_chunk(state, n) -> (state, metrics)` (one compiled call of n
    iterations, e.g. `trainer.run` or `trainer.run_batch`) until `total_iterations` are done, from
    `iteration`. After each chunk: the metrics are fetched to the host, every callback gets a
    `Chunk`, and the state is checkpointed as step `iteration` with `meta(iteration, wall_s)` (default
    {"iteration", "wall_s"}) after every `checkpoint_every` chunks (0: only the last) and after the
    last one. With `stop_after_chunks` > 0 the loop stops early after that many chunks (as if
    killed; for tests of resuming). `wall_s`: seconds already spent (a resumed run).
    `evaluate_fn(state, iteration) -> dict | None` (e.g. fresh-episode evaluations), with
    `eval_every` > 0, runs after each chunk that reaches a multiple of `eval_every` iterations,
    before the callbacks (its result is `Chunk.eval`); its seconds are left out of every `wall_s`.
    Returns (state, iteration, finished: bool)."""
    meta = meta or (lambda it, wall: {"iteration": it, "wall_s": wall})
    t0 = time.perf_counter() - wall_s
    chunks = 0
    while iteration < total_iterations:
        n = min(chunk_iterations, total_iterations - iteration)
        state, metrics = run_chunk(state, n)
        metrics = {k: np.asarray(v) for k, v in jax.device_get(metrics).items()}
        iteration += n
        chunks += 1
        chunk = Chunk(iteration, n, metrics, time.perf_counter() - t0, chunks)
        if evaluate_fn is not None and eval_every > 0 and iteration // eval_every > (iteration - n) // eval_every:
            t_eval = time.perf_counter()
            chunk = chunk._replace(eval=evaluate_fn(state, iteration))
            t0 += time.perf_counter() - t_eval  # not training time
        for cb in callbacks:
            cb(chunk)
        final = iteration >= total_iterations
        if ckpt is not None and (final or (checkpoint_every and chunks % checkpoint_every == 0)):
            ckpt.save(iteration, state, meta(iteration, chunk.wall_s))
        if stop_after_chunks and chunks >= stop_after_chunks and not final:
            if ckpt is not None:
                ckpt.wait()
            return state, iteration, False
    if ckpt is not None:
        ckpt.wait()
    return state, iteration, True


def load_run(out: str) -> TrainSpec:
    """The TrainSpec of an existing run directory (its config.yaml)."""
    path = os.path.join(out, "config.yaml")
    if not os.path.isfile(path):
        raise RunError(f"{out} is not a run directory (no config.yaml)")
    try:
        cfg = _cfg.load_yaml(path)
    except ConfigError as e:
        raise RunError(str(e)) from e
    cfg.get("ppo", {}).pop("episode_length", None)  # written by older runs; it is the env's limit
    return validate(cfg)


CACHE_ENV = "JAXROBOT_COMPILE_CACHE"  # "off" (or "0", "false", "none", "") disables the "auto" cache; a path moves it
CACHE_OFF = ("", "off", "0", "false", "no", "none")
CACHE_MIN_COMPILE_S = 0.2  # programs that compile faster than this are not written to the cache


def compile_cache_dir(setting: str | bool = "auto") -> str | None:
    """The folder of JAX's persistent compilation cache for `run.compile_cache` = `setting`:
    "auto" (the default): $JAXROBOT_COMPILE_CACHE if set ("off" there disables it), else
    $XDG_CACHE_HOME/jaxrobot/xla, else ~/.cache/jaxrobot/xla; "off" / "" / false: None (no cache);
    any other string: that folder (`~` expanded)."""
    if setting is True:
        setting = "auto"
    if setting is False or str(setting).strip().lower() in CACHE_OFF:
        return None
    if setting == "auto":
        env = os.environ.get(CACHE_ENV)
        if env is not None:
            return None if env.strip().lower() in CACHE_OFF else os.path.abspath(os.path.expanduser(env))
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        return os.path.join(base, "jaxrobot", "xla")
    return os.path.abspath(os.path.expanduser(str(setting)))


def enable_compile_cache(path: str | bool = "auto") -> str | None:
    """Turn on JAX's persistent compilation cache in the folder `compile_cache_dir(path)` (created
    if missing), so that a repeated run with the same programs loads them instead of compiling
    (XLA's own GPU caches, e.g. autotuning results, go there too); "off" / "" leaves it as it is.
    Every program that compiles in more than CACHE_MIN_COMPILE_S seconds is cached, whatever its
    size. Returns the folder used, or None."""
    d = compile_cache_dir(path)
    if d is None:
        return None
    try:
        os.makedirs(d, exist_ok=True)
    except OSError as e:
        raise RunError(f"run.compile_cache: cannot create {d!r}: {e}") from None
    if getattr(jax.config, "jax_compilation_cache_dir", None) != d:
        jax.config.update("jax_compilation_cache_dir", d)
        cc.reset_cache()  # a cache already opened in another folder is re-opened in this one
    jax.config.update("jax_persistent_cache_min_compile_time_secs", CACHE_MIN_COMPILE_S)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return d


def apply_xla_gpu_flags(autotune_level: int = -1) -> str:
    """Add `--xla_gpu_autotune_level=<autotune_level>` to $XLA_FLAGS (unless it names a level
    already; -1 adds nothing) and return $XLA_FLAGS. The flag concerns only XLA's GPU compiler (the
    CPU ignores it) and takes effect only if set before JAX starts its backend (`jaxrobot train`
    sets it first): 0 skips autotuning (faster compiles, kernels chosen by heuristics), 4 is XLA's
    default (every candidate kernel timed)."""
    flags = os.environ.get("XLA_FLAGS", "")
    if autotune_level >= 0 and "--xla_gpu_autotune_level" not in flags:
        flags = f"{flags} --xla_gpu_autotune_level={int(autotune_level)}".strip()
        os.environ["XLA_FLAGS"] = flags
    return flags


def prepare_compilation(run: dict) -> str | None:
    """What a run sets up before it builds anything: the compilation cache of `run["compile_cache"]`
    (`enable_compile_cache`) and the XLA GPU flags of `run["xla_gpu_autotune_level"]`. Returns the
    cache folder, or None."""
    apply_xla_gpu_flags(int(run.get("xla_gpu_autotune_level", -1)))
    return enable_compile_cache(run.get("compile_cache", "auto"))


def compile_estimate(chunks: Sequence[tuple[int, float]]) -> float | None:
    """Seconds of compilation in a chunked run, estimated from its chunks' (iterations, seconds):
    the first chunk's time minus its iterations at the median per-iteration time of the later
    chunks of the same length (which reuse the compiled program); None without such a chunk."""
    if not chunks:
        return None
    n0, d0 = chunks[0]
    rest = [d / n for n, d in chunks[1:] if n == n0 and n > 0]
    if not rest:
        return None
    return max(d0 - n0 * float(np.median(rest)), 0.0)


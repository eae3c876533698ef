"""Compiling a run's programs ahead of time, in a background thread, so that compilation overlaps
the env build, the init program and training instead of adding to them.

    pre = Precompiler(trainer, chunks=(10,), eval_sigs=[(1024, 1024, True)])  # starts compiling now
    state = trainer.init(key)                  # runs while the training chunk compiles
    state, metrics = pre.run(state, 10)        # the compiled chunk (waits for it if still compiling)
    evaluate(trainer, state, key, 1024)        # the evaluation program was compiled meanwhile

The programs are exactly those `Trainer.run` and `ppo.evaluate` would compile (the same jitted
functions, lowered for the TrainState's shapes with `jax.eval_shape`), so results are unchanged;
XLA releases the GIL while it compiles, so a compile thread runs beside Python. The compiled
evaluation programs go into `trainer.eval_cache`, where `evaluate` looks first. With several
devices (a sharded TrainState) nothing is precompiled and `run` is `trainer.run`.
`seconds` holds each program's lowering + compile seconds (keys "train/<n>", "eval/<episodes>").
"""
from __future__ import annotations

import threading
import time
from typing import Any, Sequence

import jax
import jax.numpy as jnp

from .ppo.evaluate import episode_batch, eval_batch_size

__all__ = ["Precompiler", "eval_signature", "precompile_run"]


def eval_signature(trainer, num_episodes: int, batch_size: int | None = None,
                   deterministic: bool = True) -> tuple[int, bool]:
    """The key of `trainer.eval_cache` that `evaluate(trainer, ..., num_episodes, batch_size,
    deterministic)` uses: (batch size, deterministic); the batch defaults as in `evaluate`."""
    return eval_batch_size(trainer, num_episodes, batch_size), bool(deterministic)


class Precompiler:
    """Compiles `trainer.run(state, n)` for every n in `chunks` and the evaluation programs of
    `eval_sigs` ((batch size, deterministic) keys, see `eval_signature`) in one
    background thread, started at construction (see the module docstring)."""

    def __init__(self, trainer, chunks: Sequence[int] = (), eval_sigs: Sequence[tuple[int, bool]] = (),
                 hparams: Any = None):
        self.trainer = trainer
        self.seconds: dict[str, float] = {}
        self.error: BaseException | None = None
        self._compiled: dict[int, Any] = {}
        self._ready: dict[int, threading.Event] = {int(n): threading.Event() for n in dict.fromkeys(chunks)}
        self._eval_sigs = [tuple(s) for s in eval_sigs]
        self.enabled = getattr(trainer, "mesh", None) is None
        self._thread = None
        if self.enabled:
            self._hparams = hparams
            self._thread = threading.Thread(target=self._work, name="jaxrobot-precompile", daemon=True)
            self._thread.start()
        else:
            for ev in self._ready.values():
                ev.set()

    def _work(self) -> None:
        tr = self.trainer
        try:
            key = jax.ShapeDtypeStruct((2,), jnp.uint32)
            state = jax.eval_shape(tr.traced_init, key, self._hparams)
            run = jax.jit(tr.traced_run, static_argnums=1, donate_argnums=0)
            for n, ready in self._ready.items():
                t0 = time.perf_counter()
                try:
                    self._compiled[n] = run.lower(state, n).compile()
                finally:
                    self.seconds[f"train/{n}"] = time.perf_counter() - t0
                    ready.set()
            for sig in self._eval_sigs:
                if sig in tr.eval_cache:
                    continue
                t0 = time.perf_counter()
                fn = jax.jit(lambda st, k, sig=sig: episode_batch(tr, st, k, *sig))
                tr.eval_cache[sig] = fn.lower(state, key).compile()
                self.seconds[f"eval/{sig[0]}"] = time.perf_counter() - t0  # by batch size
        except Exception as e:  # noqa: BLE001  # a failed precompile falls back to the ordinary jit path
            self.error = e
        finally:
            for ready in self._ready.values():
                ready.set()

    def run(self, state, num_iterations: int):
        """`trainer.run(state, num_iterations)` through the precompiled program when there is one
        (waiting for it while it compiles); the ordinary jitted call otherwise."""
        ready = self._ready.get(int(num_iterations))
        if ready is not None:
            ready.wait()
            fn = self._compiled.get(int(num_iterations))
            if fn is not None:
                return fn(state)
        return self.trainer.run(state, num_iterations)

    def wait(self) -> None:
        """Block until every program is compiled (or the thread failed)."""
        if self._thread is not None:
            self._thread.join()


def precompile_run(trainer, ppo, run: dict, iteration: int = 0, eval_batch: int | None = None) -> Precompiler:
    """The Precompiler of a `jaxrobot train` run: its chunk lengths (`run["chunk_iterations"]` and
    the last, shorter chunk, from `iteration` to `ppo.num_iterations`) and its evaluation program
    (deterministic, `eval_batch` episodes per call; default as `evaluate` picks for
    `run["eval_episodes"]`)."""
    left = max(int(ppo.num_iterations) - int(iteration), 0)
    chunk = int(run["chunk_iterations"])
    chunks = [n for n in dict.fromkeys((min(chunk, left), left % chunk)) if n > 0]
    return Precompiler(trainer, chunks, [eval_signature(trainer, int(run["eval_episodes"]), eval_batch)])

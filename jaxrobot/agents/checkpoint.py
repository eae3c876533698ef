"""Checkpoints of a training run: the whole TrainState pytree (arrays, any batch of runs) plus a
small JSON `meta` mapping, numbered by step (PPO iteration), in an orbax CheckpointManager folder.
Brax's `training/agents/ppo/checkpoint.py` (save / load by step) is the model.

    ck = Checkpointer("runs/x/checkpoints", max_to_keep=2)
    ck.save(10, state, {"iteration": 10, "wall_s": 3.2})
    ck.latest_step()                  -> 10 (None when there is none)
    ck.restore(template)              -> (state, meta), or None when there is no checkpoint
    ck.wait()                         saves are asynchronous; wait before reading them elsewhere

`template` is any pytree of the same structure, shapes and dtypes (e.g. `trainer.init(key)`); only
its shapes and dtypes are used. Zero-size leaves (an MJX `Data`'s `act` when the model has no
activations, say) hold no data and orbax refuses them: they are stored as a one-element placeholder
and restored as zeros of the template's shape. An unreadable or mismatching checkpoint raises `CheckpointError`
naming its folder, and nothing on disk is changed (no checkpoint is removed or rewritten).
"""
from __future__ import annotations

import os
from typing import Any

import jax

from .logging import jsonable

__all__ = ["Checkpointer", "CheckpointError", "save", "restore", "latest"]


def _empty(x) -> bool:
    return getattr(x, "size", 1) == 0 and hasattr(x, "shape")


def _fill_empty(tree):
    """`tree` with every zero-size array leaf replaced by a one-element array of its dtype."""
    return jax.tree_util.tree_map(lambda x: jax.numpy.zeros((1,), x.dtype) if _empty(x) else x, tree)


class CheckpointError(RuntimeError):
    """A checkpoint cannot be read or does not match the state it should restore."""


class Checkpointer:
    """Numbered checkpoints of (state pytree, meta dict) in `directory` (created on first save);
    keeps the `max_to_keep` newest (see module docstring)."""

    def __init__(self, directory: str, max_to_keep: int = 2):
        import orbax.checkpoint as ocp

        if isinstance(max_to_keep, bool) or not isinstance(max_to_keep, int) or max_to_keep < 1:
            raise ValueError(f"Checkpointer: max_to_keep must be an integer >= 1, got {max_to_keep!r}")
        self.directory = os.path.abspath(directory)
        opts = ocp.CheckpointManagerOptions(max_to_keep=max_to_keep, create=True)
        self._mngr = ocp.CheckpointManager(self.directory, options=opts)

    def latest_step(self) -> int | None:
        """The newest saved step, or None."""
        return self._mngr.latest_step()

    def all_steps(self) -> list[int]:
        """Every saved step, ascending."""
        return sorted(self._mngr.all_steps())

    def save(self, step: int, state, meta: dict | None = None) -> None:
        """Save `state` (a pytree of arrays) and `meta` (JSON-able) as checkpoint `step` (asynchronous;
        an existing checkpoint of the same step is replaced)."""
        import orbax.checkpoint as ocp

        self._mngr.save(int(step), args=ocp.args.Composite(state=ocp.args.StandardSave(_fill_empty(state)),
                                                           meta=ocp.args.JsonSave(jsonable(dict(meta or {})))),
                        force=True)

    def restore(self, template, step: int | None = None) -> tuple[Any, dict] | None:
        """(state, meta) of checkpoint `step` (default: the latest), shaped like `template`; None when
        there is no checkpoint. CheckpointError naming the folder when it is unreadable or does not
        match `template`; the checkpoint is left untouched."""
        import orbax.checkpoint as ocp

        step = self.latest_step() if step is None else int(step)
        if step is None:
            return None
        abstract = jax.tree_util.tree_map(ocp.utils.to_shape_dtype_struct, _fill_empty(template))
        try:
            got = self._mngr.restore(step, args=ocp.args.Composite(state=ocp.args.StandardRestore(abstract),
                                                                   meta=ocp.args.JsonRestore()))
        except Exception as e:  # orbax raises many kinds; all mean the same to a user
            raise CheckpointError(f"checkpoint {os.path.join(self.directory, str(step))} is unreadable or does "
                                  f"not match this config ({type(e).__name__}: {str(e)[:300]}); it was left "
                                  "untouched") from e
        state = jax.tree_util.tree_map(lambda t, g: jax.numpy.zeros(t.shape, t.dtype) if _empty(t) else g,
                                       template, got["state"])
        return state, dict(got["meta"] or {})

    def wait(self) -> None:
        """Block until every pending save is on disk."""
        self._mngr.wait_until_finished()

    wait_until_finished = wait  # orbax's CheckpointManager spelling

    def close(self) -> None:
        """Wait for pending saves and release the manager."""
        self._mngr.wait_until_finished()
        self._mngr.close()


def save(directory: str, step: int, state, meta: dict | None = None, max_to_keep: int = 2) -> None:
    """Save one checkpoint and wait for it (`Checkpointer(directory, max_to_keep).save`)."""
    ck = Checkpointer(directory, max_to_keep)
    ck.save(step, state, meta)
    ck.close()


def restore(directory: str, template, step: int | None = None) -> tuple[Any, dict] | None:
    """(state, meta) of checkpoint `step` (default: latest) in `directory`, or None when there is none."""
    if not os.path.isdir(directory):
        return None
    return Checkpointer(directory).restore(template, step)


def latest(directory: str) -> int | None:
    """The newest checkpoint step in `directory`, or None."""
    if not os.path.isdir(directory):
        return None
    return Checkpointer(directory).latest_step()

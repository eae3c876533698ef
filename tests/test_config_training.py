"""The training layer from public parts: `agents.checkpoint` (save / restore / latest, a corrupt
checkpoint is a named error and nothing is lost), `agents.logging` (metrics.jsonl, TensorBoard,
Brax-style progress callbacks), the chunked `runner.train_loop`, and `Trainer.init_batch /
run_batch` (each run equals its solo run)."""
from __future__ import annotations

import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from _tiny_env import PointGoal
from jaxrobot.agents import checkpoint as CK
from jaxrobot.agents import logging as LG
from jaxrobot.agents import runner
from jaxrobot.agents.ppo import PPOConfig, make_train


# ------------------------------------------------------------------------------- train_loop
class FakeCkpt:
    def __init__(self):
        self.saved, self.waits = [], 0

    def save(self, step, state, meta):
        self.saved.append((step, state, meta))

    def wait(self):
        self.waits += 1


def _count_chunk(state, n):
    """A stand-in for trainer.run: the state counts iterations; metric x is the iteration number."""
    return state + n, {"x": np.arange(state + 1, state + n + 1, dtype=np.float32)}


@pytest.mark.parametrize("start, total, chunk, every, want_sizes, want_saves", [
    (0, 7, 3, 1, [3, 3, 1], [3, 6, 7]),
    (0, 7, 3, 2, [3, 3, 1], [6, 7]),
    (0, 7, 3, 0, [3, 3, 1], [7]),
    (4, 7, 2, 1, [2, 1], [6, 7]),
    (7, 7, 2, 1, [], []),
])
def test_train_loop_chunks_callbacks_and_checkpoints(start, total, chunk, every, want_sizes, want_saves):
    seen = []
    ck = FakeCkpt()
    state, it, finished = runner.train_loop(_count_chunk, start, start, total, chunk, [seen.append], ck, every,
                                            meta=lambda i, w: {"iteration": i})
    assert finished and it == total and state == total
    assert [c.n for c in seen] == want_sizes and [c.index for c in seen] == list(range(1, len(seen) + 1))
    # each chunk's metrics are exactly the iterations it ran
    assert np.concatenate([c.metrics["x"] for c in seen] or [np.zeros(0)]).tolist() == list(range(start + 1, total + 1))
    assert [s for s, _, _ in ck.saved] == want_saves and [m["iteration"] for _, _, m in ck.saved] == want_saves
    assert [st for _, st, _ in ck.saved] == want_saves  # the state saved is the state after that chunk
    assert ck.waits == 1
    assert all(b.wall_s >= a.wall_s >= 0 for a, b in zip(seen, seen[1:]))


def test_train_loop_stops_early_and_resumes_to_the_same_end():
    ck = FakeCkpt()
    state, it, finished = runner.train_loop(_count_chunk, 0, 0, 10, 2, (), ck, 1, stop_after_chunks=2)
    assert (state, it, finished) == (4, 4, False) and [s for s, _, _ in ck.saved] == [2, 4] and ck.waits == 1
    assert ck.saved[0][2]["iteration"] == 2 and "wall_s" in ck.saved[0][2]  # the default meta
    state, it, finished = runner.train_loop(_count_chunk, state, it, 10, 2, (), ck, 1, wall_s=100.0)
    assert (state, it, finished) == (10, 10, True) and ck.saved[-1][2]["wall_s"] >= 100.0


def test_train_loop_evaluates_at_multiples_of_eval_every_outside_the_wall_clock():
    """evaluate_fn runs after the chunks that reach a multiple of eval_every (chunks of 3: at 6, 9 ->
    multiples 4 (in 4..6) and 8 (in 7..9)), gets the state after the chunk, its result rides on the
    Chunk, and its (slow) seconds are left out of wall_s."""
    import time as _time

    calls, seen = [], []

    def slow_eval(state, it):
        calls.append((state, it))
        _time.sleep(0.3)
        return {"it": it}

    runner.train_loop(_count_chunk, 0, 0, 10, 3, [seen.append], None, evaluate_fn=slow_eval, eval_every=4)
    assert calls == [(6, 6), (9, 9)]
    assert [c.eval for c in seen] == [None, {"it": 6}, {"it": 9}, None]
    assert seen[-1].wall_s < 0.3  # two 0.3 s evaluations, none of it on the clock
    calls.clear()
    runner.train_loop(_count_chunk, 0, 0, 4, 1, (), None, evaluate_fn=slow_eval, eval_every=0)  # 0: never
    assert calls == []


def test_episode_pool_weights_by_episodes_and_needs_64():
    """Training rates pooled over consecutive rows until >= 64 episodes (hand-computed means); rows
    with no ended episode (rate null) add nothing; a row alone with >= 64 episodes is its own point."""
    rows = [{"env_steps": 1, "episodes": 0, "success_rate": None, "mean_return": None},
            {"env_steps": 2, "episodes": 10, "success_rate": 1.0, "mean_return": 2.0},
            {"env_steps": 3, "episodes": 50, "success_rate": 0.5, "mean_return": 1.0},
            {"env_steps": 4, "episodes": 30, "success_rate": 0.0, "mean_return": -1.0},
            {"env_steps": 5, "episodes": 100, "success_rate": 0.25, "mean_return": 4.0},
            {"env_steps": 6, "episodes": 63, "success_rate": 1.0, "mean_return": 1.0}]
    x, y, n = LG.pool_episode_stats(rows, "success_rate")
    np.testing.assert_array_equal(x, [4, 5])
    np.testing.assert_array_equal(n, [90, 100])
    np.testing.assert_allclose(y, [(10 * 1.0 + 50 * 0.5 + 30 * 0.0) / 90, 0.25])
    _, r, _ = LG.pool_episode_stats(rows, "mean_return")
    np.testing.assert_allclose(r, [(10 * 2.0 + 50 * 1.0 - 30 * 1.0) / 90, 4.0])
    assert all(k >= LG.MIN_EPISODES for k in n)
    with pytest.raises(ValueError, match="min_episodes"):
        LG.EpisodePool(0)


def test_plot_curves_writes_a_png_with_eval_headline_and_pooled_training(tmp_path):
    rows = [{"env_steps": 100 * i, "iteration": i, "episodes": 20.0 * (i % 3), "success_rate": 0.1 * (i % 5),
             "mean_return": float(i), "mean_episode_length": 50.0} for i in range(1, 21)]
    rows[9].update(runner.eval_row({"success_rate": 0.5, "mean_return": 1.0, "mean_episode_length": 70.0,
                                    "num_episodes": 256.0}, 0.1))
    path = runner.plot_curves(rows, str(tmp_path / "c.png"), "t",
                              final={"env_steps": 2000, "success_rate": 0.9, "mean_return": 2.0,
                                     "mean_episode_length": 40.0, "num_episodes": 1024.0})
    from PIL import Image

    with Image.open(path) as im:
        assert im.size[0] > 1000 and im.size[1] > 300


def test_progress_callback_is_brax_style():
    calls = []
    cb = LG.progress_callback(lambda step, m: calls.append((step, m)), steps_per_iteration=32)
    cb(runner.Chunk(5, 2, {"mean_return": np.array([1.0, 2.5]), "loss": np.array([0.5, 0.25])}, 1.0, 1))
    cb(runner.Chunk(5, 2, {"mean_return": np.array([[1.0, 2.0], [3.0, 4.0]])}, 1.0, 1))  # a batch of 2 runs
    assert calls == [(160, {"mean_return": 2.5, "loss": 0.25}), (160, {"mean_return": [2.0, 4.0]})]


# ---------------------------------------------------------------------------------- logging
def test_metrics_log_rows_resume_and_cut_lines(tmp_path):
    rows = LG.metric_rows({"a": np.array([1.0, np.nan]), "b": np.array([3, 4], np.int32)}, 2.5, first_iteration=7)
    assert rows == [{"a": 1.0, "b": 3, "wall_s": 2.5, "iteration": 7}, {"a": None, "b": 4, "wall_s": 2.5, "iteration": 8}]
    log = LG.MetricsLog(str(tmp_path / "metrics.jsonl"))
    assert log.read() == [] and log.resume(None) == []
    log.append(rows)
    log.append([{"iteration": 9, "a": 0.0}])
    with open(log.path, "a") as f:
        f.write('{"iteration": 10, "a"')  # a line cut by a kill
    assert [r["iteration"] for r in log.read()] == [7, 8, 9]
    assert [r["iteration"] for r in log.resume(8)] == [7, 8]
    assert [json.loads(x)["iteration"] for x in open(log.path).read().splitlines()] == [7, 8]
    assert LG.jsonable({"x": (np.float32(1.5), np.int64(2), float("inf"), np.bool_(True))}) == {"x": [1.5, 2, None, True]}


def test_tensorboard_log_writes_events(tmp_path):
    tb = LG.TensorBoardLog(str(tmp_path / "tb"))
    tb.write([{"iteration": 1, "env_steps": 64, "mean_return": 1.0, "flag": True, "name": "x"}])
    tb.close()
    import struct

    from tensorboardX.proto import event_pb2

    (path,) = (tmp_path / "tb").iterdir()
    data, scalars = path.read_bytes(), {}
    while data:  # TFRecord: u64 length, u32 crc, payload, u32 crc
        (n,) = struct.unpack("<Q", data[:8])
        ev = event_pb2.Event.FromString(data[12:12 + n])
        data = data[12 + n + 4:]
        for v in ev.summary.value:
            scalars[v.tag] = (ev.step, v.simple_value)
    assert scalars == {"env_steps": (64, 64.0), "mean_return": (64, 1.0)}


def _scalars(d):
    import struct

    from tensorboardX.proto import event_pb2

    out: dict = {}
    for path in sorted(d.iterdir()):
        data = path.read_bytes()
        while data:  # TFRecord: u64 length, u32 crc, payload, u32 crc
            (n,) = struct.unpack("<Q", data[:8])
            ev = event_pb2.Event.FromString(data[12:12 + n])
            data = data[12 + n + 4:]
            for v in ev.summary.value:
                out.setdefault(v.tag, []).append((ev.step, v.simple_value))
    return out


def test_tensorboard_eval_headline_and_pooled_training_rates(tmp_path):
    """eval_* keys become eval/<name>; training rates of rows with an episode count are written only
    pooled to >= 64 episodes, as train/<name> with train/episodes."""
    tb = LG.TensorBoardLog(str(tmp_path / "tb"))
    tb.write([{"iteration": 1, "env_steps": 10, "episodes": 40.0, "success_rate": 1.0, "loss": 0.5},
              {"iteration": 2, "env_steps": 20, "episodes": 40.0, "success_rate": 0.0, "loss": 0.25,
               "eval_success_rate": 0.75, "eval_episodes": 256.0}])
    tb.close()
    sc = _scalars(tmp_path / "tb")
    assert "success_rate" not in sc and sc["loss"] == [(10, 0.5), (20, 0.25)]
    assert sc["train/success_rate"] == [(20, 0.5)] and sc["train/episodes"] == [(20, 80.0)]
    assert sc["eval/success_rate"] == [(20, 0.75)] and sc["eval/episodes"] == [(20, 256.0)]


# ------------------------------------------------------------------------------- checkpoints
def _tree(x):
    return {"a": jnp.arange(3, dtype=jnp.int32) + x, "b": {"c": jnp.full((2, 2), 0.5 * x, jnp.float32)}}


def _files(d):
    return {os.path.relpath(os.path.join(r, f), d): open(os.path.join(r, f), "rb").read()
            for r, _, fs in os.walk(d) for f in fs}


def test_checkpoint_save_restore_latest(tmp_path):
    d = str(tmp_path / "ck")
    assert CK.latest(d) is None and CK.restore(d, _tree(0)) is None
    ck = CK.Checkpointer(d, max_to_keep=2)
    for step in (1, 2, 3):
        ck.save(step, _tree(step), {"iteration": step, "wall_s": np.float32(0.5), "bad": float("nan")})
    ck.wait()
    assert ck.all_steps() == [2, 3] and CK.latest(d) == 3  # max_to_keep
    state, meta = CK.restore(d, _tree(0))
    assert meta == {"iteration": 3, "wall_s": 0.5, "bad": None}
    for x, y in zip(jax.tree_util.tree_leaves(state), jax.tree_util.tree_leaves(_tree(3))):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    state, _ = ck.restore(_tree(0), step=2)
    np.testing.assert_array_equal(np.asarray(state["a"]), [2, 3, 4])
    CK.save(str(tmp_path / "one"), 5, _tree(5))
    assert CK.latest(str(tmp_path / "one")) == 5
    with pytest.raises(ValueError, match="max_to_keep"):
        CK.Checkpointer(d, max_to_keep=0)


def test_checkpoint_keeps_zero_size_leaves(tmp_path):
    """An MJX state holds zero-size arrays (`Data.act` without activations); orbax refuses them alone."""
    tree = {"act": jnp.zeros((4, 0), jnp.float32), "q": jnp.arange(6.0).reshape(3, 2), "e": jnp.zeros((0,), jnp.int32)}
    d = str(tmp_path / "ck")
    CK.save(d, 7, tree, {"iteration": 7})
    template = jax.tree_util.tree_map(jnp.zeros_like, tree)
    state, meta = CK.restore(d, template)
    assert meta == {"iteration": 7}
    assert state["act"].shape == (4, 0) and state["act"].dtype == jnp.float32
    assert state["e"].shape == (0,) and state["e"].dtype == jnp.int32
    np.testing.assert_array_equal(np.asarray(state["q"]), np.arange(6.0).reshape(3, 2))


def test_corrupt_or_mismatched_checkpoint_is_a_named_error_and_nothing_is_lost(tmp_path):
    d = str(tmp_path / "ck")
    CK.save(d, 4, _tree(4), {"iteration": 4})
    with pytest.raises(CK.CheckpointError, match=r"ck/4 is unreadable or does not match"):
        CK.restore(d, {"a": jnp.zeros((5,), jnp.int32), "b": {"c": jnp.zeros((2, 2))}})
    for p, data in _files(d).items():
        if "meta" not in p and len(data) > 0 and os.path.basename(p) != "_CHECKPOINT_METADATA":
            with open(os.path.join(d, p), "wb") as f:
                f.write(b"garbage")
    before = _files(d)
    with pytest.raises(CK.CheckpointError, match="left untouched"):
        CK.restore(d, _tree(0))
    with pytest.raises(runner.RunError, match="unreadable"):
        runner.restore_checkpoint(CK.Checkpointer(d), _tree(0), "run-x")
    assert _files(d) == before  # nothing removed or rewritten
    assert CK.latest(d) == 4


# --------------------------------------------------------------------------- batched trainer
TINY = PPOConfig(num_envs=4, rollout_length=4, num_minibatches=2, update_epochs=1, hidden_sizes=(8,),
                 num_iterations=2, episode_length=6)


@pytest.mark.slow
def test_init_batch_and_run_batch_equal_solo_runs():
    tr = make_train(TINY, PointGoal())
    keys = jnp.stack([jax.random.PRNGKey(1), jax.random.PRNGKey(2)])
    hp = {"learning_rate": jnp.asarray([3e-4, 1e-2], jnp.float32)}
    batch = tr.init_batch(keys, hp)
    solo = [tr.init(keys[r], {"learning_rate": hp["learning_rate"][r]}) for r in range(2)]
    for r in range(2):
        for x, y in zip(jax.tree_util.tree_leaves(batch), jax.tree_util.tree_leaves(solo[r])):
            np.testing.assert_array_equal(np.asarray(x)[r], np.asarray(y))
    batch, mb = tr.run_batch(batch, 2)
    assert int(np.asarray(batch.iteration)[0]) == 2 and mb["mean_reward"].shape == (2, 2)
    for r in range(2):
        s, m = tr.run(solo[r], 2)
        np.testing.assert_allclose(np.asarray(mb["mean_reward"])[r], np.asarray(m["mean_reward"]), rtol=1e-5)
        for x, y in zip(jax.tree_util.tree_leaves(batch.params), jax.tree_util.tree_leaves(s.params)):
            np.testing.assert_allclose(np.asarray(x)[r], np.asarray(y), rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="num_iterations"):
        tr.run_batch(batch, 0)

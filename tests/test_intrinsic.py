"""Tests of jaxrobot.curiosity.intrinsic against independent float64 numpy references."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from _hyp import examples

from jaxrobot.curiosity.intrinsic import (DistillConfig, learning_progress_reward, novelty_reward,
                                          novelty_update, distill_error, distill_init, distill_reward, distill_update)
from jaxrobot.curiosity.progress import learning_progress

H, W, M = 5, 7, 12


# ----------------------------------------------------------------------------- learning progress

def test_lp_reward_hand_values():
    lp = jnp.array([0.1, -0.2, 0.3, 0.0])
    assert float(learning_progress_reward(lp, jnp.int32(2))) == pytest.approx(0.3)
    assert float(learning_progress_reward(lp, jnp.int32(1), scale=2.0)) == pytest.approx(-0.4)
    assert float(learning_progress_reward(lp, jnp.int32(-1))) == 0.0
    assert float(learning_progress_reward(lp, jnp.int32(4))) == 0.0  # out of range
    assert float(learning_progress_reward(lp, jnp.int32(2), learn=False)) == 0.0  # Eq. 5: a move
    # batched over robots under jit + vmap
    f = jax.jit(jax.vmap(learning_progress_reward, in_axes=(None, 0, None)))
    got = np.asarray(f(lp, jnp.array([0, 3, -1, 2, 1]), 10.0))
    np.testing.assert_allclose(got, [1.0, 0.0, 0.0, 3.0, -2.0], rtol=1e-6)


def test_lp_reward_from_error_history():
    # Errors falling by 0.05 per sample in region 0, flat in region 1, rising 0.02 in region 2:
    # Eq. 3-4 give LP = 0.05, 0, -0.02 and Eq. 5 rewards learning there with exactly that.
    t = np.arange(6.0)
    errs = np.stack([0.9 - 0.05 * t, 0.4 + 0 * t, 0.1 + 0.02 * t])
    lp = learning_progress(jnp.asarray(errs))
    for r, want in enumerate([0.05, 0.0, -0.02]):
        assert float(learning_progress_reward(lp, jnp.int32(r))) == pytest.approx(want, abs=1e-6)


def test_lp_reward_bad_input():
    with pytest.raises(ValueError, match="progress"):
        learning_progress_reward(jnp.zeros((2, 3)), jnp.int32(0))
    with pytest.raises(ValueError, match="region"):
        learning_progress_reward(jnp.zeros(3), jnp.float32(0.0))


# ----------------------------------------------------------------------------- novelty

def _np_novelty(counts, cells, beta):
    seen, tot = set(), 0.0
    flat = counts.reshape(-1).astype(np.float64)
    for c in cells:
        c = int(c)
        if c < 0 or c >= flat.size or c in seen:
            continue
        seen.add(c)
        tot += 1.0 / np.sqrt(1.0 + flat[c])
    return beta * tot


def _np_update(counts, cells):
    out = counts.copy().reshape(-1)
    top = np.iinfo(counts.dtype).max
    for c in set(int(c) for c in cells if 0 <= int(c) < out.size):
        if out[c] < top:
            out[c] += 1
    return out.reshape(counts.shape)


_nov = jax.jit(novelty_reward)
_upd = jax.jit(novelty_update)


def test_novelty_duplicates_and_padding():
    counts = np.zeros((H, W), np.uint8)
    counts[0, 1] = 3
    counts[2, 2] = 255
    cells = np.array([1, 1, 1, 16, H * W, H * W, 0, 16, 34, H * W, 1, 0], np.int32)
    want = 1 / 2 + 1 / 16 + 1 + 1  # cell 1 (n=3), 16 (n=255), 0, 34
    assert float(_nov(counts, cells, 2.0)) == pytest.approx(2 * want, rel=1e-6)
    new = np.asarray(_upd(counts, cells))
    assert new.dtype == np.uint8
    assert new[0, 1] == 4 and new[2, 2] == 255 and new[0, 0] == 1 and new[4, 6] == 1
    assert new.sum() == counts.astype(int).sum() + 3  # cell 16 saturated


@settings(max_examples=examples(40), deadline=None)
@given(st.lists(st.integers(0, 255), min_size=H * W, max_size=H * W),
       st.lists(st.integers(0, H * W), min_size=M, max_size=M),
       st.floats(0.1, 3.0))
def test_novelty_matches_numpy_loop(cvals, cells, beta):
    counts = np.array(cvals, np.uint8).reshape(H, W)
    cells = np.array(cells, np.int32)
    got = float(_nov(counts, cells, beta))
    assert got == pytest.approx(_np_novelty(counts, cells, beta), rel=1e-5, abs=1e-6)
    np.testing.assert_array_equal(np.asarray(_upd(counts, cells)), _np_update(counts, cells))
    # a second visit to the same cells is less novel (or equal when nothing valid was visited)
    assert float(_nov(_upd(counts, cells), cells, beta)) <= got + 1e-6


def test_novelty_vmap_int32():
    rng = np.random.default_rng(0)
    counts = rng.integers(0, 50, (3, H, W)).astype(np.int32)
    cells = rng.integers(0, H * W + 1, (3, M)).astype(np.int32)
    got = np.asarray(jax.vmap(novelty_reward, in_axes=(0, 0, None))(counts, cells, 0.5))
    want = [_np_novelty(counts[i], cells[i], 0.5) for i in range(3)]
    np.testing.assert_allclose(got, want, rtol=1e-5)
    upd = np.asarray(jax.vmap(novelty_update)(counts, cells))
    for i in range(3):
        np.testing.assert_array_equal(upd[i], _np_update(counts[i], cells[i]))


def test_novelty_bad_input():
    with pytest.raises(ValueError, match="counts"):
        novelty_reward(jnp.zeros((H * W,), jnp.int32), jnp.zeros((3,), jnp.int32))
    with pytest.raises(ValueError, match="counts"):
        novelty_reward(jnp.zeros((H, W), jnp.float32), jnp.zeros((3,), jnp.int32))
    with pytest.raises(ValueError, match="cells"):
        novelty_update(jnp.zeros((H, W), jnp.int32), jnp.zeros((3,), jnp.float32))


# ----------------------------------------------------------------------------- random network distillation

CFG = DistillConfig(obs_size=6, features=16, hidden=(32, 32), lr=3e-3)
B = 64


def _np_mlp(params, x):
    x = np.asarray(x, np.float64)
    names = sorted(params, key=lambda k: int(k.split("_")[-1]))
    for i, k in enumerate(names):
        x = x @ np.asarray(params[k]["kernel"], np.float64) + np.asarray(params[k]["bias"], np.float64)
        if i < len(names) - 1:
            x = np.maximum(x, 0.0)
    return x


_distill_upd = jax.jit(lambda s, o: distill_update(CFG, s, o))
_distill_rew = jax.jit(lambda s, o: distill_reward(CFG, s, o))
_distill_err = jax.jit(lambda s, o: distill_error(CFG, s, o))
_distill_init = jax.jit(lambda k: distill_init(CFG, k))


def _train(state, obs, steps):
    def body(s, _):
        s, loss = distill_update(CFG, s, obs)
        return s, loss
    return jax.jit(lambda s: jax.lax.scan(body, s, None, length=steps))(state)


def test_distill_error_reward_against_numpy():
    st0 = _distill_init(jax.random.PRNGKey(0))
    obs = np.random.default_rng(1).normal(size=(B, CFG.obs_size)).astype(np.float32)
    want = np.mean((_np_mlp(st0.predictor, obs) - _np_mlp(st0.target, obs)) ** 2, axis=-1)
    np.testing.assert_allclose(np.asarray(_distill_err(st0, obs)), want, rtol=2e-4, atol=1e-7)
    # before any update the running variance is 1: the reward is the raw error
    np.testing.assert_allclose(np.asarray(_distill_rew(st0, obs)), want, rtol=2e-4, atol=1e-7)
    # after updates on three batches, the stats are the mean / variance of all their pre-step errors
    rng = np.random.default_rng(2)
    s, all_err = st0, []
    for _ in range(3):
        o = rng.normal(size=(B, CFG.obs_size)).astype(np.float32)
        all_err.append(np.mean((_np_mlp(s.predictor, o) - _np_mlp(s.target, o)) ** 2, axis=-1))
        s, loss = _distill_upd(s, o)
        assert float(loss) == pytest.approx(all_err[-1].mean(), rel=2e-4)
    all_err = np.concatenate(all_err)
    assert float(s.err_count) == 3 * B
    assert float(s.err_mean) == pytest.approx(all_err.mean(), rel=1e-4)
    assert float(s.err_var) == pytest.approx(all_err.var(), rel=1e-3)
    raw = np.mean((_np_mlp(s.predictor, obs) - _np_mlp(s.target, obs)) ** 2, axis=-1)
    np.testing.assert_allclose(np.asarray(_distill_rew(s, obs)), raw / np.sqrt(all_err.var()),
                               rtol=2e-3)


def test_distill_learns_seen_not_unseen():
    rng = np.random.default_rng(3)
    seen = rng.normal(size=(B, CFG.obs_size)).astype(np.float32)
    unseen = (rng.uniform(-1, 1, size=(B, CFG.obs_size)) * 0.5 + 3.0).astype(np.float32)
    st0 = _distill_init(jax.random.PRNGKey(4))
    e_seen0 = float(jnp.mean(_distill_err(st0, seen)))
    s, losses = _train(st0, seen, 50)
    losses = np.asarray(losses)
    assert losses[-1] < 0.3 * losses[0]
    e_seen = float(jnp.mean(_distill_err(s, seen)))
    e_unseen = float(jnp.mean(_distill_err(s, unseen)))
    assert e_seen < 0.3 * e_seen0
    assert e_unseen > 3.0 * e_seen
    r_seen, r_unseen = np.asarray(_distill_rew(s, seen)), np.asarray(_distill_rew(s, unseen))
    assert r_unseen.mean() > 3.0 * r_seen.mean()
    # the target network never changes
    jax.tree_util.tree_map(lambda a, b: np.testing.assert_array_equal(np.asarray(a), np.asarray(b)),
                           st0.target, s.target)


@pytest.mark.slow
def test_distill_vmap_equals_separate():
    keys = jax.random.split(jax.random.PRNGKey(7), 2)
    states = jax.jit(jax.vmap(_distill_init))(keys)
    rng = np.random.default_rng(8)
    obs = rng.normal(size=(2, B, CFG.obs_size)).astype(np.float32)
    vs, vloss = jax.jit(jax.vmap(lambda s, o: distill_update(CFG, s, o)))(states, obs)
    vr = jax.jit(jax.vmap(_distill_rew))(vs, obs)
    for i in range(2):
        si = _distill_init(keys[i])
        jax.tree_util.tree_map(lambda a, b: np.testing.assert_array_equal(np.asarray(a[i]), np.asarray(b)),
                               states, si)
        si, li = _distill_upd(si, obs[i])
        assert float(vloss[i]) == pytest.approx(float(li), rel=1e-5)
        jax.tree_util.tree_map(lambda a, b: np.testing.assert_allclose(np.asarray(a[i]), np.asarray(b),
                                                                       rtol=1e-5, atol=1e-6), vs, si)
        np.testing.assert_allclose(np.asarray(vr[i]), np.asarray(_distill_rew(si, obs[i])), rtol=1e-5)


def test_distill_bad_input():
    with pytest.raises(ValueError, match="obs_size"):
        DistillConfig(obs_size=0)
    with pytest.raises(ValueError, match="lr"):
        DistillConfig(obs_size=3, lr=-1.0)
    with pytest.raises(ValueError, match="obs"):
        distill_reward(CFG, _distill_init(jax.random.PRNGKey(0)), jnp.zeros((4, CFG.obs_size + 1)))


def test_old_rnd_names_are_gone():
    """The distillation reward is `distill_*`; the names `rnd_*` / `RND*` (which clashed with
    RL-IAC's random strategy RND) are no longer part of the public API."""
    import jaxrobot.curiosity as cur
    import jaxrobot.rewards as rw
    from jaxrobot.envs.saliency_exploration import REWARDS, SaliencyExplorationConfig
    for mod in (cur, rw, cur.intrinsic):
        for old in ("RNDConfig", "RNDState", "rnd_init", "rnd_error", "rnd_reward", "rnd_update"):
            assert not hasattr(mod, old), (mod.__name__, old)
        assert "distill_reward" in mod.__all__
    assert REWARDS == ("lp", "distill", "novelty")
    with pytest.raises(ValueError, match="reward must be one of"):
        SaliencyExplorationConfig(reward="rnd")

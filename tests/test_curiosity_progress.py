"""Learning progress (RL-IAC Eq. 3-4) against numpy.polyfit, and the meta-learner (ring buffers per
region, window tau + 1, R-MAX, moving-average smoothing) against a plain-Python list reference."""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from _hyp import examples

from jaxrobot.curiosity.progress import learning_progress, meta_init, meta_record, region_progress

PROP = settings(max_examples=examples(25), deadline=None)


def lp_ref(e):
    """-slope of a float64 least-squares line through (t, e_t), t = 0 .. T-1."""
    e = np.asarray(e, np.float64)
    return -np.polyfit(np.arange(e.shape[-1]), e, 1)[0]


def test_learning_progress_vs_polyfit_random():
    rng = np.random.default_rng(0)
    for t in (2, 3, 11, 15, 40):
        e = rng.uniform(0, 1, (4, 3, t)).astype(np.float32)
        got = np.asarray(learning_progress(e))
        assert got.shape == (4, 3) and got.dtype == np.float32
        want = np.array([[lp_ref(e[i, j]) for j in range(3)] for i in range(4)])
        np.testing.assert_allclose(got, want, atol=2e-6)


def test_learning_progress_hand_made():
    # error falling by 0.1 per sample: progress +0.1; rising by 0.05: -0.05; flat: 0
    np.testing.assert_allclose(learning_progress(np.linspace(1.0, 0.0, 11)), 0.1, atol=1e-6)
    np.testing.assert_allclose(learning_progress([0.2, 0.25, 0.3, 0.35]), -0.05, atol=1e-6)
    np.testing.assert_allclose(learning_progress([0.7] * 6), 0.0, atol=1e-7)
    np.testing.assert_allclose(learning_progress([1.0, 0.0]), 1.0, atol=1e-7)
    # [1, 0, 1, 0]: slope of the LS line = -0.2 (sxy = -1, sxx = 5)
    np.testing.assert_allclose(learning_progress([1.0, 0.0, 1.0, 0.0]), 0.2, atol=1e-6)


def test_learning_progress_jit_vmap_and_errors():
    e = np.random.default_rng(1).uniform(size=(6, 11)).astype(np.float32)
    np.testing.assert_allclose(jax.jit(jax.vmap(learning_progress))(e), [lp_ref(r) for r in e], atol=2e-6)
    with pytest.raises(ValueError, match="T >= 2"):
        learning_progress(np.ones((3, 1)))


@PROP
@given(st.lists(st.floats(0, 1), min_size=2, max_size=30), st.floats(-5, 5), st.floats(-1, 1), st.floats(-3, 3))
def test_learning_progress_properties(e, c, a, b):
    e = np.asarray(e, np.float32)
    t = np.arange(len(e), dtype=np.float32)
    base = float(learning_progress(e))
    assert abs(float(learning_progress(e + c)) - base) < 1e-4  # a constant shift changes nothing
    assert abs(float(learning_progress(a * t + b)) + a) < 1e-4  # a line a t + b has progress -a
    assert abs(float(learning_progress(e + a * t)) - (base - a)) < 1e-4  # linear in the errors
    assert abs(float(learning_progress(e[::-1])) + base) < 1e-5  # time reversal flips the sign


class MetaRef:
    """Plain-Python meta-learner: a list of every error per region."""

    def __init__(self, r):
        self.h = [[] for _ in range(r)]

    def record(self, region, err):
        if 0 <= region < len(self.h):
            self.h[region].append(err)

    def progress(self, tau=10, rmax_samples=3, rmax_value=1.0, smooth=0, fit=None):
        fit = tau + 1 if fit is None else fit
        out = []
        for h in self.h:
            if len(h) < rmax_samples:
                out.append(rmax_value)
                continue
            if smooth > 1:
                h = [np.mean(h[max(0, k - smooth + 1):k + 1]) for k in range(len(h))]
            w = h[-fit:]
            out.append(lp_ref(w) if len(w) >= 2 else 0.0)
        return np.array(out)


def _run(seed, r, n, hist):
    rng = np.random.default_rng(seed)
    regions = rng.integers(-1, r + 1, n)  # includes out-of-range ids that must be ignored
    errs = np.clip(np.linspace(1, 0.2, n) + rng.normal(0, 0.1, n), 0, 1).astype(np.float32)
    ref = MetaRef(r)
    s = meta_init(r, hist)
    rec = jax.jit(meta_record)
    for g, e in zip(regions, errs):
        s = rec(s, int(g), float(e))
        ref.record(int(g), float(e))
    return s, ref


@pytest.mark.parametrize("seed", [0, 1])
def test_meta_window_and_rmax(seed):
    s, ref = _run(seed, r=4, n=90, hist=16)  # ~20 samples per region: the ring buffer wraps
    np.testing.assert_array_equal(np.asarray(s.count), [len(h) for h in ref.h])
    np.testing.assert_allclose(region_progress(s), ref.progress(), atol=1e-5)
    np.testing.assert_allclose(region_progress(s, tau=4), ref.progress(tau=4), atol=1e-5)
    np.testing.assert_allclose(region_progress(s, tau=5, smooth=6, fit=8), ref.progress(tau=5, smooth=6, fit=8),
                               atol=1e-5)


def test_meta_rmax_rule_and_early_samples():
    s = meta_init(3, 12)
    ref = MetaRef(3)
    seq = [(0, 0.9), (0, 0.8), (1, 0.5), (0, 0.6), (1, 0.55), (0, 0.65)]
    for k, (g, e) in enumerate(seq):
        s = meta_record(s, g, e)
        ref.record(g, e)
        got = np.asarray(region_progress(s, rmax_value=7.0))
        np.testing.assert_allclose(got, ref.progress(rmax_value=7.0), atol=1e-6)
    got = np.asarray(region_progress(s, rmax_value=7.0))
    assert got[1] == 7.0 and got[2] == 7.0  # 2 and 0 samples: R-MAX
    np.testing.assert_allclose(got[0], lp_ref([0.9, 0.8, 0.6, 0.65]), atol=1e-6)  # 4 samples < tau + 1: all used
    assert np.all(np.asarray(region_progress(s, rmax_samples=0))[2] == 0.0)  # no samples, no R-MAX: flat


def test_meta_smoothing_hand_made():
    # errors 1, 0, 1, 0, ... smoothed over 2 samples: 1, 0.5, 0.5, ... -> zero progress
    s = meta_init(1, 20)
    for k in range(12):
        s = meta_record(s, 0, float(k % 2 == 0))
    np.testing.assert_allclose(region_progress(s, smooth=2, fit=6), [0.0], atol=1e-6)
    assert abs(float(region_progress(s, fit=6)[0])) > 0.05  # unsmoothed, the zig-zag has a slope


def test_meta_valid_flag_vmap_and_validation():
    s, ref = _run(3, r=3, n=40, hist=24)
    s2 = meta_record(s, 1, 0.0, valid=False)
    np.testing.assert_array_equal(s2.errors, s.errors)
    np.testing.assert_array_equal(s2.count, s.count)
    # a batch of 5 robots recording different regions in one vmapped call
    b = jax.tree.map(lambda a: jnp.stack([a] * 5), s)
    regs = jnp.array([0, 1, 2, -1, 1])
    errs = jnp.array([0.1, 0.2, 0.3, 0.4, 0.5])
    nb = jax.jit(jax.vmap(meta_record))(b, regs, errs)
    lp = jax.vmap(region_progress)(nb)
    for i in range(5):
        one = meta_record(s, int(regs[i]), float(errs[i]))
        np.testing.assert_allclose(lp[i], region_progress(one), atol=1e-6)
    with pytest.raises(ValueError, match="history"):
        region_progress(meta_init(3, 8))  # tau 10 needs 11 samples
    with pytest.raises(ValueError, match="history"):
        region_progress(meta_init(3, 20), smooth=30, fit=15)
    with pytest.raises(ValueError, match="num_regions"):
        meta_init(0, 16)

"""Recognition stand-in: image statistics vs numpy, probabilities vs the documented formula (float64),
sampling frequencies, false positives only from look-alikes, determinism, monotonicity, errors."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from _hyp import examples

from jaxrobot.perception.recognition import (RecognitionConfig, characteristic_views, class_probabilities, classify,
                                             object_stats, recognition_probability, view_factor)

H, W = 24, 32
HFOV = math.radians(60.0)


def _np_p(n, d, a, cfg):
    """float64 reference of p_m."""
    n, d, a = (np.asarray(v, np.float64) for v in (n, d, a))
    p = cfg.p_max * (1 - np.exp(-n / cfg.n_scale)) / (1 + np.exp(-(cfg.d_half - d) / cfg.d_width)) \
        * np.cos(a) ** cfg.angle_power
    return np.where(n >= cfg.min_pixels, p, 0.0)


def _scene(rng):
    label = rng.integers(-1, 6, (H, W)).astype(np.int32)
    depth = rng.uniform(0.5, 4.0, (H, W)).astype(np.float32)
    return label, depth


def test_object_stats_match_numpy():
    rng = np.random.default_rng(0)
    label, depth = _scene(rng)
    ids = np.array([2, 3, 4, 5, 9], np.int32)
    n, d, a = object_stats(label, depth, ids, HFOV)
    f = (W / 2) / math.tan(HFOV / 2)
    for k, lab in enumerate(ids):
        rr, cc = np.nonzero(label == lab)
        assert n[k] == len(rr)
        if len(rr):
            assert d[k] == pytest.approx(depth[rr, cc].astype(np.float64).mean(), rel=1e-5)
            assert a[k] == pytest.approx(math.atan(abs(cc.mean() + 0.5 - W / 2) / f), abs=1e-5)
        else:
            assert d[k] == 0 and a[k] == 0


@pytest.mark.slow
def test_probabilities_match_formula():
    cfg = RecognitionConfig(hfov=HFOV, fp_rate=0.4, fp_base=0.05)
    rng = np.random.default_rng(1)
    label, depth = _scene(rng)
    ids = np.array([2, 3, 4, 5], np.int32)
    # class 0: objects 0 and 1 (two instances), class 1: object 2, class 2: none; object 3 looks like class 2
    tmask = np.array([[1, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 0]], bool)
    smask = np.array([[0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1]], bool)
    rec = classify(label, depth, ids, tmask, smask, cfg, jax.random.PRNGKey(0))
    n, d, a = (np.asarray(v, np.float64) for v in object_stats(label, depth, ids, HFOV))
    p = _np_p(n, d, a, cfg)
    np.testing.assert_allclose(rec.p_target, [1 - (1 - p[0]) * (1 - p[1]), p[2], 0.0], rtol=1e-5, atol=1e-7)
    q3 = cfg.fp_rate * (1 - math.exp(-n[3] / cfg.n_scale))
    np.testing.assert_allclose(rec.p_false, [cfg.fp_base, cfg.fp_base, 1 - (1 - cfg.fp_base) * (1 - q3)], rtol=1e-5)


@pytest.mark.slow
def test_sampling_frequencies_and_determinism():
    cfg = RecognitionConfig(hfov=HFOV, fp_rate=0.5, fp_base=0.0)
    label = np.full((H, W), 0, np.int32)
    label[8:14, 10:14] = 2  # target class 0: 24 pixels
    label[8:12, 20:23] = 3  # look-alike of class 1: 12 pixels
    depth = np.full((H, W), 1.5, np.float32)
    ids = np.array([2, 3], np.int32)
    tmask = np.array([[1, 0], [0, 0]], bool)
    smask = np.array([[0, 0], [0, 1]], bool)
    keys = jax.random.split(jax.random.PRNGKey(3), 4000)
    run = jax.jit(jax.vmap(lambda k: classify(label, depth, ids, tmask, smask, cfg, k)))
    rec = run(keys)
    n, d, a = object_stats(label, depth, ids, HFOV)
    p0 = _np_p(n, d, a, cfg)[0]
    q1 = 0.5 * (1 - math.exp(-12 / cfg.n_scale))
    se = lambda p: 4 * math.sqrt(p * (1 - p) / 4000)
    assert np.mean(rec.correct[:, 0]) == pytest.approx(p0, abs=se(p0))
    assert np.mean(rec.false_classes[:, 1]) == pytest.approx(q1, abs=se(q1))
    assert not np.any(rec.correct[:, 1]) and not np.any(rec.false_classes[:, 0])  # no look-alike of class 0
    assert rec.present.shape == (4000, 2)
    np.testing.assert_array_equal(rec.false_positive, np.any(rec.false_classes, axis=1))
    np.testing.assert_array_equal(rec.present, rec.correct | rec.false_classes)
    again = run(keys)
    np.testing.assert_array_equal(again.present, rec.present)


def test_gates():
    cfg = RecognitionConfig(hfov=HFOV, min_pixels=10.0, fp_rate=1.0, fp_base=0.0)
    label = np.zeros((H, W), np.int32)
    label[0:3, 0:3] = 2  # 9 pixels < min_pixels
    label[5:8, 5:8] = 3  # look-alike, also below the gate
    depth = np.ones((H, W), np.float32)
    rec = classify(label, depth, np.array([2, 3]), np.array([[1, 0]], bool), np.array([[0, 1]], bool), cfg,
                   jax.random.PRNGKey(0))
    assert float(rec.p_target[0]) == 0.0 and float(rec.p_false[0]) == 0.0
    assert not bool(rec.present[0]) and not bool(rec.false_positive)


@settings(max_examples=examples(30), deadline=None)
@given(n=st.floats(0, 500), d=st.floats(0.1, 6.0), a=st.floats(0, 1.0), dn=st.floats(0, 100), dd=st.floats(0, 2))
def test_monotone(n, d, a, dn, dd):
    cfg = RecognitionConfig(hfov=HFOV)
    p = lambda n_, d_, a_: float(recognition_probability(jnp.float32(n_), jnp.float32(d_), jnp.float32(a_), cfg))
    assert 0.0 <= p(n, d, a) <= cfg.p_max
    assert p(n + dn, d, a) >= p(n, d, a) - 1e-6  # more pixels never hurt
    assert p(n, d + dd, a) <= p(n, d, a) + 1e-6  # farther never helps
    assert p(n, d, min(a + 0.2, 1.4)) <= p(n, d, a) + 1e-6  # grazing never helps


def test_errors():
    cfg = RecognitionConfig()
    with pytest.raises(ValueError, match="target_mask"):
        classify(np.zeros((4, 4), np.int32), np.zeros((4, 4)), np.array([2, 3]), np.zeros((3, 3), bool),
                 np.zeros((3, 3), bool), cfg, jax.random.PRNGKey(0))
    with pytest.raises(ValueError, match="label and depth"):
        classify(np.zeros((4, 4), np.int32), np.zeros((4, 5)), np.array([2]), np.zeros((1, 1), bool),
                 np.zeros((1, 1), bool), cfg, jax.random.PRNGKey(0))


def test_view_factor_hand_values_and_classify_with_views():
    """v = max_k exp(kappa (cos(theta - c_k) - 1)): 1 at a characteristic view, exp(-kappa) at 90 deg
    from both sides of a two-view object, exp(-2 kappa) opposite a one-view object, 1 without views."""
    k = 2.0
    theta = np.array([0.0, math.pi / 2, math.pi, 1.0], np.float32)
    dirs = np.array([[0.0, math.pi], [0.0, math.pi], [0.0, 0.0], [0.0, 0.0]], np.float32)
    valid = np.array([[1, 1], [1, 1], [1, 0], [0, 0]], bool)
    v = np.asarray(view_factor(theta, dirs, valid, k))
    np.testing.assert_allclose(v, [1.0, math.exp(-k), math.exp(-2 * k), 1.0], rtol=1e-5)
    # in classify: an object seen from its characteristic view vs from 90 degrees off
    label = np.full((H, W), -1, np.int32)
    label[8:16, 12:20] = 2
    depth = np.full((H, W), 1.5, np.float32)
    cfg = RecognitionConfig(hfov=HFOV, view_kappa=k)
    ids, tm, sm = np.array([2], np.int32), np.array([[True]]), np.array([[False]])
    obj = np.array([[0.0, 0.0]], np.float32)
    front = classify(label, depth, ids, tm, sm, cfg, jax.random.PRNGKey(0),
                     views=(np.array([1.5, 0.0]), obj, np.array([[0.0]]), np.array([[True]])))
    side = classify(label, depth, ids, tm, sm, cfg, jax.random.PRNGKey(0),
                    views=(np.array([0.0, 1.5]), obj, np.array([[0.0]]), np.array([[True]])))
    none = classify(label, depth, ids, tm, sm, cfg, jax.random.PRNGKey(0))
    assert float(front.p_object[0]) == pytest.approx(float(none.p_object[0]), rel=1e-6)
    assert float(side.p_object[0]) == pytest.approx(float(none.p_object[0]) * math.exp(-k), rel=1e-5)
    n, d, a = object_stats(label, depth, ids, HFOV)
    pt, qt, _, _ = class_probabilities(n, d, a, jnp.ones(1), tm, sm, cfg)
    assert float(pt[0]) == pytest.approx(float(none.p_target[0]), rel=1e-6)
    c = characteristic_views(np.random.default_rng(0), 5, 3)
    assert c.shape == (5, 3) and np.all((c >= 0) & (c < 2 * math.pi))
    np.testing.assert_allclose(np.mod(c[:, 1] - c[:, 0], 2 * math.pi), 2 * math.pi / 3, atol=1e-5)

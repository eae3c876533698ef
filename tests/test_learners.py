"""Online saliency learners and their metrics: replay memory against a numpy bookkeeping of the
labelled pixels, running normalisation against numpy mean / variance, F1 against numpy counts, the
learners on a separable synthetic problem, vmap equivalence, and F1 rising on a stream of frames
rendered from one office world (64 x 48 camera)."""
from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from _hyp import examples

from jaxrobot.curiosity.learners import (LearnerConfig, learner_init, learner_learn, learner_predict,
                                         reservoir_slots, saliency_map)
from jaxrobot.curiosity.metrics import f1, frame_errors, overall_error
from jaxrobot.perception.features import rgb_features
from jaxrobot.perception.segmentation import INVALID, NOT_SALIENT, SALIENT, UNDETERMINED

learn_j = jax.jit(learner_learn, static_argnums=0)
feats_j = jax.jit(rgb_features)
# one small config for the bookkeeping tests (few compiles)
SMALL = LearnerConfig(num_features=6, normalize="none", memory=100, samples_per_learn=40, steps_per_learn=2,
                      batch_size=32, random_features=8, memory_kind="ring")


def f1_ref(pred, target, mask):
    pred, target, mask = (np.asarray(a, bool).ravel() for a in (pred, target, mask))
    tp = fp = fn = 0
    for p, t, m in zip(pred, target, mask):
        if m:
            tp += p and t
            fp += p and not t
            fn += t and not p
    return 1.0 if tp + fp + fn == 0 else 2 * tp / (2 * tp + fp + fn)


# ---------------------------------------------------------------------------------------------
# metrics

def test_f1_vs_counts():
    rng = np.random.default_rng(0)
    pred, target, mask = (rng.random((5, 7, 40)) < q for q in (0.3, 0.2, 0.8))
    got = np.asarray(f1(pred, target, mask))
    assert got.shape == (5, 7)
    want = np.array([[f1_ref(pred[i, j], target[i, j], mask[i, j]) for j in range(7)] for i in range(5)])
    np.testing.assert_allclose(got, want, atol=1e-6)
    z = np.zeros(10, bool)
    assert float(f1(z, z, ~z)) == 1.0  # nothing to find, nothing predicted
    assert float(f1(~z, z, ~z)) == 0.0  # nothing to find, everything predicted
    assert float(f1(~z, ~z, z)) == 1.0  # empty mask
    assert float(f1(~z, ~z, ~z)) == 1.0


@settings(max_examples=examples(20), deadline=None)
@given(st.lists(st.tuples(st.booleans(), st.booleans(), st.booleans()), min_size=1, max_size=40))
def test_f1_property(rows):
    p, t, m = (np.array(c) for c in zip(*rows))
    assert abs(float(f1(p, t, m)) - f1_ref(p, t, m)) < 1e-6
    assert abs(float(f1(t, p, m)) - float(f1(p, t, m))) < 1e-6  # symmetric in pred / target


@pytest.mark.slow
def test_frame_errors_vs_numpy():
    cfg = LearnerConfig(kind="logistic", random_features=16, steps_per_learn=8, samples_per_learn=64, memory=256)
    rng = np.random.default_rng(1)
    rgb = rng.integers(0, 256, (2, 12, 16, 3), dtype=np.uint8)
    cls = rng.integers(0, 4, (2, 12, 16)).astype(np.int32)
    label = rng.integers(-1, 4, (2, 12, 16)).astype(np.int32)
    s = learner_init(cfg, jax.random.PRNGKey(0))
    feats = feats_j(rgb)
    s = learn_j(cfg, s, feats[0], cls[0], jax.random.PRNGKey(1))
    fe, sm = jax.jit(frame_errors, static_argnums=0), jax.jit(saliency_map, static_argnums=0)
    es, eg = fe(cfg, s, rgb, cls, label, 0.5)
    sal = np.asarray(sm(cfg, s, rgb))
    for i in range(2):
        pr = sal[i] > 0.5
        want_s = 1 - f1_ref(pr, cls[i] == SALIENT, (cls[i] == SALIENT) | (cls[i] == NOT_SALIENT))
        want_g = 1 - f1_ref(pr, label[i] >= 2, label[i] >= 0)
        assert abs(float(es[i]) - want_s) < 1e-6 and abs(float(eg[i]) - want_g) < 1e-6
    np.testing.assert_allclose(jax.jit(overall_error, static_argnums=0)(cfg, s, feats, label), np.mean(np.asarray(eg)), atol=1e-6)
    # an untrained learner predicts 0.5 everywhere: nothing is above the threshold
    s0 = learner_init(cfg, jax.random.PRNGKey(0))
    np.testing.assert_allclose(sm(cfg, s0, rgb), 0.5)
    es0, _ = fe(cfg, s0, rgb, cls, label)
    np.testing.assert_allclose(es0, 1.0)  # every frame here has salient pixels: F1 = 0


# ---------------------------------------------------------------------------------------------
# memory and normalisation

def _frame(rng, h=10, w=12, d=6):
    feats = rng.normal(size=(h, w, d)).astype(np.float32)
    feats[..., 0] = np.arange(h * w).reshape(h, w)  # feature 0 = pixel index: identifies samples
    cls = rng.choice([INVALID, NOT_SALIENT, SALIENT, UNDETERMINED], size=(h, w), p=[0.2, 0.5, 0.1, 0.2])
    return feats, cls.astype(np.int32)


@pytest.mark.parametrize("balance", [False, True])
def test_memory_holds_only_labelled_pixels(balance):
    cfg = dataclasses.replace(SMALL, balance=balance)
    rng = np.random.default_rng(2)
    s = learner_init(cfg, jax.random.PRNGKey(0))
    written = []
    for k in range(4):  # 4 x 40 > 100: the ring buffer wraps
        feats, cls = _frame(rng)
        n_sal, n_non = int((cls == SALIENT).sum()), int((cls == NOT_SALIENT).sum())
        ptr0 = int(s.ptr)
        s = learn_j(cfg, s, feats, cls, jax.random.PRNGKey(k))
        n = int(s.seen) - sum(len(w) for w in written)
        if balance:
            assert n == min(n_sal, 20) + min(n_non, 20)
        else:
            assert n == min(n_sal + n_non, 40)
        slots = (ptr0 + np.arange(n)) % cfg.memory
        idx = np.asarray(s.mem_x)[slots, 0].astype(int)
        assert len(set(idx.tolist())) == n  # distinct pixels
        c = cls.ravel()[idx]
        assert np.all((c == SALIENT) | (c == NOT_SALIENT))
        np.testing.assert_array_equal(np.asarray(s.mem_y)[slots], (c == SALIENT).astype(np.float32))
        np.testing.assert_allclose(np.asarray(s.mem_x)[slots], feats.reshape(-1, 6)[idx], atol=0)
        if balance:
            assert int((c == SALIENT).sum()) == min(n_sal, 20)
        written.append(feats.reshape(-1, 6)[idx])
    assert int(s.ptr) == int(s.seen) % cfg.memory and bool(np.all(s.mem_valid)) == (int(s.seen) >= cfg.memory)
    allx = np.concatenate(written).astype(np.float64)
    np.testing.assert_allclose(s.feat_mean, allx.mean(0), rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(np.asarray(s.feat_m2) / int(s.seen), allx.var(0), rtol=1e-3, atol=1e-3)
    assert int(s.updates) == 4


def test_no_training_on_empty_memory_and_validation():
    cfg = SMALL
    s = learner_init(cfg, jax.random.PRNGKey(0))
    feats = np.ones((10, 12, 6), np.float32)
    s2 = learn_j(cfg, s, feats, np.full((10, 12), UNDETERMINED, np.int32), jax.random.PRNGKey(1))
    assert int(s2.seen) == 0
    for a, b in zip(jax.tree.leaves(s.params), jax.tree.leaves(s2.params)):
        np.testing.assert_array_equal(a, b)
    for bad in (dict(kind="forest"), dict(samples_per_learn=100, memory=50), dict(lr=0.0), dict(normalize="z"),
                dict(num_features=7, normalize="lab"), dict(hidden=0), dict(l2=-1.0),
                dict(random="sigmoid"), dict(memory_kind="fifo"), dict(kind="ferns", depth=17),
                dict(kind="ferns", memory=100, samples_per_learn=40, warmup=3), dict(num_trees=0)):
        with pytest.raises(ValueError, match="LearnerConfig"):
            LearnerConfig(**bad)
    with pytest.raises(ValueError, match="feats"):
        learner_learn(cfg, s, np.ones((4, 4, 5), np.float32), np.ones((4, 4), np.int32), jax.random.PRNGKey(0))


def algorithm_r(batches, memory):
    """Sequential reservoir sampling (Vitter's algorithm R) in plain Python: batches of (items,
    written mask, uniforms); returns the memory (list of items, None for empty slots)."""
    mem, n = [None] * memory, 0
    for items, ok, u in batches:
        for it, o, uu in zip(items, ok, u):
            if not o:
                continue
            if n < memory:
                mem[n] = it
            else:
                j = int(np.floor(np.float32(uu) * np.float32(n + 1)))
                j = min(j, n)
                if j < memory:
                    mem[j] = it
            n += 1
    return mem


_slots = jax.jit(reservoir_slots, static_argnums=3)


@settings(max_examples=examples(25), deadline=None)
@given(st.integers(1, 30), st.integers(1, 12), st.integers(1, 8), st.integers(0, 2 ** 31 - 1))
def test_reservoir_slots_equal_algorithm_r(memory, size, batches, seed):
    """Scattering each batch at `reservoir_slots` gives exactly the sequential algorithm's memory."""
    rng = np.random.default_rng(seed)
    mem = np.full(memory, -1)
    seen, ref = 0, []
    for b in range(batches):
        items = np.arange(size) + 1000 * b
        ok = rng.random(size) < 0.7
        u = rng.random(size).astype(np.float32)
        ref.append((items, ok, u))
        slot = np.asarray(_slots(jnp.int32(seen), jnp.asarray(ok), jnp.asarray(u), memory))
        keep = slot < memory
        assert len(set(slot[keep].tolist())) == int(keep.sum())  # no two writes to one slot
        mem[slot[keep]] = items[keep]
        seen += int(ok.sum())
    want = [-1 if v is None else v for v in algorithm_r(ref, memory)]
    np.testing.assert_array_equal(mem, want)


@pytest.mark.slow
def test_reservoir_keeps_a_uniform_sample_of_the_whole_run():
    """2000 samples (50 frames x 40) into a memory of 100: every sample is kept with probability
    100 / 2000 = 0.05, the first frames as often as the last (a ring buffer keeps the last 100)."""
    memory, frames, size, trials = 100, 50, 40, 400

    def one(key):
        mem = jnp.full((memory,), -1, jnp.int32)
        for f in range(frames):
            slot = reservoir_slots(jnp.int32(f * size), jnp.ones(size, bool),
                                   jax.random.uniform(jax.random.fold_in(key, f), (size,)), memory)
            mem = mem.at[slot].set(jnp.arange(size, dtype=jnp.int32) + f * size, mode="drop")
        return mem

    mems = np.asarray(jax.jit(jax.vmap(one))(jax.random.split(jax.random.PRNGKey(0), trials)))
    assert (mems >= 0).all() and all(len(set(m.tolist())) == memory for m in mems)
    freq = np.bincount(mems.ravel(), minlength=frames * size).reshape(frames, size).mean(1) / trials
    # per frame: 40 samples x 400 trials, p = 0.05: sd of the frame mean = sqrt(p (1 - p) / 16000)
    sd = math.sqrt(0.05 * 0.95 / (size * trials))
    assert np.abs(freq - 0.05).max() < 5 * sd, freq
    assert abs(freq[:10].mean() - freq[-10:].mean()) < 5 * sd


def test_learner_reservoir_memory_and_running_stats():
    """The learner's memory after 5 frames (5 x <= 40 labelled samples > 100): filled in order while
    there is room, then a uniform subset of every sample written (distinct samples, early frames
    still present)."""
    cfg = dataclasses.replace(SMALL, memory_kind="reservoir")
    rng = np.random.default_rng(5)
    s = learner_init(cfg, jax.random.PRNGKey(0))
    for k in range(5):
        feats, cls = _frame(rng)
        feats[..., 1] = k  # feature 1 = frame index
        seen0 = int(s.seen)
        s = learn_j(cfg, s, feats, cls, jax.random.PRNGKey(k))
        n = int(s.seen) - seen0
        assert n == min(int(((cls == SALIENT) | (cls == NOT_SALIENT)).sum()), 40)
        if seen0 + n <= cfg.memory:  # still filling: slots seen0 .. seen0 + n - 1, in order
            idx = np.asarray(s.mem_x)[seen0:seen0 + n, 0].astype(int)
            np.testing.assert_array_equal(np.asarray(s.mem_y)[seen0:seen0 + n],
                                          (cls.ravel()[idx] == SALIENT).astype(np.float32))
    mx = np.asarray(s.mem_x)
    assert bool(np.all(s.mem_valid)) and int(s.ptr) == cfg.memory
    assert len({(int(a), int(b)) for a, b in mx[:, [1, 0]]}) == cfg.memory  # distinct samples
    assert len(set(mx[:, 1].astype(int).tolist())) >= 4  # early frames are still represented
    assert int(s.updates) == 5


@pytest.mark.slow
@pytest.mark.parametrize("depth", [1, 3])
def test_ferns_count_every_sample_since_the_start(depth):
    """Ferns: the tests' thresholds are values of labelled samples of the first `warmup` frames and
    the leaf counts are exactly those of every labelled sample learnt (numpy counts over all
    frames, far more than the memory holds); P = mean over ferns of (n1 + 1) / (n + 2)."""
    cfg = LearnerConfig(kind="ferns", num_features=6, num_trees=4, depth=depth, warmup=2, memory=240,
                        samples_per_learn=120, normalize="none")
    rng = np.random.default_rng(6)
    s = learner_init(cfg, jax.random.PRNGKey(1))
    p0 = np.asarray(learner_predict(cfg, s, rng.normal(size=(5, 6)).astype(np.float32)))
    np.testing.assert_allclose(p0, 0.5)  # untrained: 0.5 everywhere (nothing predicted at > 0.5)
    xs, ys = [], []
    for k in range(6):  # 6 frames x <= 120 labelled pixels > memory 240
        feats, cls = _frame(rng)
        s = learn_j(cfg, s, feats, cls, jax.random.PRNGKey(20 + k))
        lab = (cls == SALIENT) | (cls == NOT_SALIENT)
        xs.append(feats[lab])
        ys.append(cls[lab] == SALIENT)
    x, y = np.concatenate(xs), np.concatenate(ys)
    assert int(s.seen) == len(x)
    feat, thr = np.asarray(s.fern_feat), np.asarray(s.fern_thr)
    warm = np.concatenate(xs[:2])
    for t in range(4):
        for lv in range(depth):
            assert thr[t, lv] in set(warm[:, feat[t, lv]].tolist())
    leaf = ((x[:, feat] > thr).astype(int) * (2 ** np.arange(depth))).sum(-1)  # (N, T)
    want = np.zeros((4, 2 ** depth, 2))
    for t in range(4):
        np.add.at(want[t], (leaf[:, t], y.astype(int)), 1.0)
    np.testing.assert_array_equal(np.asarray(s.fern_counts), want)
    q = rng.normal(size=(50, 6)).astype(np.float32)
    ql = ((q[:, feat] > thr).astype(int) * (2 ** np.arange(depth))).sum(-1)
    c = want[np.arange(4), ql]  # (50, 4, 2)
    np.testing.assert_allclose(np.asarray(learner_predict(cfg, s, q)),
                               ((c[..., 1] + 1) / (c.sum(-1) + 2)).mean(-1), rtol=1e-6)


# ---------------------------------------------------------------------------------------------
# learning

@pytest.mark.slow
@pytest.mark.parametrize("kind,random", [("logistic", "fourier"), ("logistic", "relu"), ("mlp", "fourier"),
                                         ("ferns", "relu")])
def test_learns_separable_problem(kind, random):
    """Salient pixels have features around +1 on the first 3 dims and on a ring, not salient ones
    around -1: both learners must reach F1 > 0.9 on fresh samples."""
    cfg = LearnerConfig(kind=kind, num_features=6, memory=2048, samples_per_learn=256, steps_per_learn=40,
                        random_features=64, bandwidth=2.0, random=random, depth=4)
    rng = np.random.default_rng(3)

    def frame():
        cls = rng.choice([NOT_SALIENT, SALIENT, UNDETERMINED], size=(16, 16), p=[0.6, 0.3, 0.1]).astype(np.int32)
        mu = np.where((cls == SALIENT)[..., None], 1.0, -1.0) * np.array([1, 1, 1, 0, 0, 0])
        return (mu + rng.normal(0, 0.5, (16, 16, 6))).astype(np.float32), cls

    s = learner_init(cfg, jax.random.PRNGKey(0))
    for k in range(6):
        feats, cls = frame()
        s = learn_j(cfg, s, feats, cls, jax.random.PRNGKey(10 + k))
    feats, cls = frame()
    p = np.asarray(learner_predict(cfg, s, feats))
    assert p.shape == (16, 16) and np.all((p >= 0) & (p <= 1))
    lab = (cls == SALIENT) | (cls == NOT_SALIENT)
    assert f1_ref(p > 0.5, cls == SALIENT, lab) > 0.9


@pytest.mark.slow
def test_vmap_over_robots_matches_single():
    cfg = LearnerConfig(kind="mlp", num_features=6, memory=128, samples_per_learn=32, steps_per_learn=4,
                        batch_size=32, hidden=8)
    rng = np.random.default_rng(4)
    frames = [_frame(rng, d=6) for _ in range(3)]
    feats = np.stack([f for f, _ in frames])
    cls = np.stack([c for _, c in frames])
    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    lk = jax.random.split(jax.random.PRNGKey(1), 3)
    sb = jax.vmap(lambda k: learner_init(cfg, k))(keys)
    sb = jax.jit(jax.vmap(lambda s, f, c, k: learner_learn(cfg, s, f, c, k)))(sb, feats, cls, lk)
    pb = jax.vmap(lambda s, f: learner_predict(cfg, s, f))(sb, feats)
    for i in range(3):
        s = learn_j(cfg, learner_init(cfg, keys[i]), feats[i], cls[i], lk[i])
        np.testing.assert_allclose(pb[i], learner_predict(cfg, s, feats[i]), atol=1e-5)


@pytest.fixture(scope="module")
def office_stream():
    from jaxrobot.perception.segmentation import segment_depth
    from jaxrobot.sensors.camera import Camera, render
    from jaxrobot.worlds.bank import free_starts
    from jaxrobot.worlds.generators import Office

    world, _ = Office().make(0)
    poses = free_starts(world, 0.3, 64, np.random.default_rng(1))  # poses in the free space
    cam = Camera(width=64, height=48, hfov=math.radians(60.0), z=1.0, pitch=-0.3)
    fr = render(world, jnp.asarray(poses), cam)
    cls = np.asarray(jax.jit(segment_depth, static_argnums=1)(fr.depth, cam).classes)
    has = np.flatnonzero((cls == SALIENT).any((1, 2)))
    assert len(has) >= 28, len(has)
    feats = feats_j(fr.rgb)
    return feats, cls, np.asarray(fr.label), has[:20], has[20:]


@pytest.mark.slow
@pytest.mark.parametrize("kind,extra,bound", [("logistic", {}, 0.895), ("logistic", {"memory_kind": "ring"}, 0.86),
                                              ("mlp", {}, 0.86), ("ferns", {"depth": 12, "balance": True}, 0.86)])
def test_f1_rises_on_office_stream(office_stream, kind, extra, bound):
    """Learning 20 frames one by one: the region error (1 - F1 against the segmentation) on held-out
    frames of the same world falls from 1 (untrained: nothing predicted) and keeps falling."""
    feats, cls, label, train, held = office_stream
    cfg = LearnerConfig(kind=kind, **extra)
    fe = jax.jit(lambda s: frame_errors(cfg, s, None, cls[held], label[held], feats=feats[held])[0].mean())
    s = learner_init(cfg, jax.random.PRNGKey(0))
    errs = [float(fe(s))]
    key = jax.random.PRNGKey(1)
    for j, i in enumerate(train):
        key, k = jax.random.split(key)
        s = learn_j(cfg, s, feats[i], cls[i], k)
        if j in (1, 19):
            errs.append(float(fe(s)))
    print(kind, extra, errs)
    assert errs[0] == 1.0
    # logistic + reservoir: after 20 frames the memory holds a uniform 40 % of all samples, the
    # recent frames weigh less than in a ring buffer and the error falls slower here (it ends lower
    # over 40 frames: docs/curiosity.md)
    assert errs[2] < errs[1] - 0.005 and errs[2] < bound, errs

"""Online saliency learners for RL-IAC (Craye, Filliat, Goudou, IROS 2016, Sec. II-A.3).

A learner predicts P(salient | 39-d RGB features of a pixel) and is trained on the fly from the
labels of depth segmentation: after every *learn* action, up to `samples_per_learn` pixels labelled
SALIENT or NOT_SALIENT (the other classes are ignored, as in the paper) are drawn from the frame and
written into a bounded memory of `memory` samples, and the model is updated.

The paper retrains an online random forest on every sample seen since the start. Memory
(`memory_kind`):

* ``"reservoir"`` (default): reservoir sampling (Vitter's algorithm R) over every sample ever
  written: the n-th sample (0-based) takes slot n while n < memory, afterwards it replaces slot
  j ~ U{0, ..., n} when j < memory and is dropped otherwise. At any time the memory is a uniform
  random subset of all samples seen since the start of the run (each kept with probability
  memory / seen), so nothing is forgotten first; within one frame a later sample drawing the same
  slot as an earlier one wins, exactly as the sequential algorithm (`reservoir_slots`).
* ``"ring"``: a ring buffer, the oldest samples are forgotten first (a sliding window of about
  memory / samples_per_learn frames).

Learners (`kind`):

* ``"ferns"``: an ensemble of `num_trees` random ferns (completely random trees whose `depth` levels
  share one test each; Ozuysal et al. 2010), the tree-ensemble family of the paper's learner, with
  the forest's averaging: leaf posteriors (n_salient + 1) / (n + 2) averaged over the trees. Each
  test is x[f] > t with a random feature f and a threshold t drawn from the labelled samples of the
  first `warmup` learn calls (the split values of extremely randomised trees come from the data
  too); until then the tests are redrawn and the leaf counts rebuilt from the memory at every call
  (the memory holds every sample while memory >= warmup * samples_per_learn), afterwards every new
  sample adds to its leaves' counts. The counts are sufficient statistics of every sample since the
  start: the fern learner retrains on the whole run exactly, without a gradient step;
* ``"logistic"``: logistic regression on [x, sqrt(2/M) cos(x W + b)] -- the normalised features and
  M = `random_features` random Fourier features of an RBF kernel of length scale `bandwidth`
  (W ~ N(0, 1/bandwidth^2), b ~ U[0, 2 pi), fixed per learner) with ``random="fourier"``; with
  ``random="relu"`` (default) the random features are sqrt(2/M) relu(x W + b), b ~ N(0, 1) instead
  (no transcendental per feature: about 10x faster on CPU, where cos is the cost of this learner,
  at a similar F1);
* ``kind="mlp"``: a multilayer perceptron with `layers` hidden layers of `hidden` ReLU units.

The logistic and MLP learners minimise the binary cross-entropy plus l2 * ||weights||^2 with Adam
(learning rate `lr`), `steps_per_learn` steps on minibatches of `batch_size` samples drawn uniformly
from the memory. Features are standardised (`normalize`; the ferns use raw features): 'running'
(default) by the mean and standard deviation of all samples written to the memory so far (per
feature, updated with Chan's parallel formula: the rendered colours have small a*/b* spread, so a
fixed scale would flatten them); 'lab' by a fixed affine map for CIE L*a*b* features,
(x - (50, 0, 0)) / 25 per channel; 'rgb' for features in [0, 1], (x - 0.5) / 0.25; 'none'. With
`balance` the samples of a frame are drawn half salient, half not salient (as many as the frame
has, up to samples_per_learn / 2 each); by default (False) they are drawn uniformly among the
labelled pixels, which measured slightly better F1 at the 0.5 threshold on office frames
(docs/curiosity.md).

Everything is a pure function of a `LearnerState` pytree with static shapes: jit it with the
config static and vmap it over robots (each robot its own state and key).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any
import dataclasses
import math

import jax
import jax.numpy as jnp
import optax
from flax import struct

from ..perception.features import NUM_FEATURES, rgb_features
from ..perception.segmentation import NOT_SALIENT, SALIENT

__all__ = ["LearnerConfig", "LearnerState", "learner_init", "learner_learn", "learner_predict",
           "saliency_map", "reservoir_slots"]

_KINDS = ("logistic", "mlp", "ferns")
_MEMORIES = ("reservoir", "ring")
_NORMS = ("running", "lab", "rgb", "none")


@dataclasses.dataclass(frozen=True)
class LearnerConfig:
    """Static, hashable configuration of an online saliency learner (a jit static argument).

    kind: 'logistic' (random features), 'mlp' or 'ferns' (random-fern ensemble). num_features: D,
    input dimension (39). num_trees, depth, warmup: ferns, their depth (2^depth leaves each) and
    the learn calls whose samples draw the tests' thresholds (memory >= warmup * samples_per_learn).
    memory_kind: 'reservoir' (uniform over every sample since the start) or 'ring' (the newest).
    random_features: M random features (logistic; 0 = plain logistic regression on x).
    random: 'fourier' (cos, an RBF kernel) or 'relu' random features.
    bandwidth: RBF length scale of the random features, in normalised feature units.
    hidden, layers: width and number of hidden layers of the MLP.
    memory: replay-memory capacity in samples (pixels). samples_per_learn: pixels drawn from a frame
    per learn call (<= memory). steps_per_learn: optimiser steps per learn call. batch_size:
    minibatch size in samples. lr: Adam learning rate. l2: weight penalty. balance: draw the
    frame's samples half salient / half not salient. normalize: 'running' | 'lab' | 'rgb' | 'none'
    (see the module docstring).
    space: colour space given to `rgb_features` by `saliency_map` ('lab' or 'rgb').
    """

    kind: str = "logistic"
    num_features: int = NUM_FEATURES
    num_trees: int = 32
    depth: int = 8
    warmup: int = 3
    memory_kind: str = "reservoir"
    random_features: int = 256
    random: str = "relu"
    bandwidth: float = 6.0
    hidden: int = 32
    layers: int = 2
    memory: int = 4096
    samples_per_learn: int = 512
    steps_per_learn: int = 16
    batch_size: int = 256
    lr: float = 0.01
    l2: float = 1e-4
    balance: bool = False
    normalize: str = "running"
    space: str = "lab"

    def __post_init__(self):
        if self.kind not in _KINDS:
            raise ValueError(f"LearnerConfig: kind must be one of {_KINDS}, got {self.kind!r}")
        if self.memory_kind not in _MEMORIES:
            raise ValueError(f"LearnerConfig: memory_kind must be one of {_MEMORIES}, got {self.memory_kind!r}")
        if self.normalize not in _NORMS:
            raise ValueError(f"LearnerConfig: normalize must be one of {_NORMS}, got {self.normalize!r}")
        if self.random not in ("fourier", "relu"):
            raise ValueError(f"LearnerConfig: random must be 'fourier' or 'relu', got {self.random!r}")
        if self.space not in ("lab", "rgb"):
            raise ValueError(f"LearnerConfig: space must be 'lab' or 'rgb', got {self.space!r}")
        for name, lo in (("num_features", 1), ("random_features", 0), ("hidden", 1), ("layers", 1),
                         ("memory", 1), ("samples_per_learn", 1), ("steps_per_learn", 0), ("batch_size", 1),
                         ("num_trees", 1), ("depth", 1), ("warmup", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise ValueError(f"LearnerConfig: {name} must be an integer >= {lo}, got {v!r}")
        if self.samples_per_learn > self.memory:
            raise ValueError(f"LearnerConfig: samples_per_learn ({self.samples_per_learn}) must be <= memory "
                             f"({self.memory})")
        if self.depth > 16:
            raise ValueError(f"LearnerConfig: depth must be <= 16 (2^depth leaves per fern), got {self.depth}")
        if self.kind == "ferns" and self.memory < self.warmup * self.samples_per_learn:
            raise ValueError(f"LearnerConfig: ferns need memory ({self.memory}) >= warmup x samples_per_learn "
                             f"({self.warmup * self.samples_per_learn}) to draw their tests")
        if self.normalize in ("lab", "rgb") and self.num_features % 3:
            raise ValueError("LearnerConfig: normalize 'lab'/'rgb' needs num_features to be a multiple of 3 "
                             f"(colour channels), got {self.num_features}; use normalize='none'")
        for name in ("bandwidth", "lr"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not (math.isfinite(v) and v > 0):
                raise ValueError(f"LearnerConfig: {name} must be a finite number > 0, got {v!r}")
        if not isinstance(self.l2, (int, float)) or isinstance(self.l2, bool) or not (math.isfinite(self.l2)
                                                                                     and self.l2 >= 0):
            raise ValueError(f"LearnerConfig: l2 must be a finite number >= 0, got {self.l2!r}")
        if not isinstance(self.balance, bool):
            raise ValueError(f"LearnerConfig: balance must be a bool, got {self.balance!r}")


@struct.dataclass
class LearnerState:
    """One learner (add leading dims by vmapping). D = num_features, M = random_features.

    params: model parameters (dict of arrays; empty for ferns). opt_state: Adam state. rf_w (D, M),
    rf_b (M,): fixed random projection (logistic; (D, 1) / (1,) placeholders for the other kinds). mem_x (memory, D) float32,
    mem_y (memory,) float32 in {0, 1} (1 = salient), mem_valid (memory,) bool: the replay memory;
    ptr: int32 next write slot (ring) or slots filled (reservoir); seen: int32 samples ever written; updates: int32 learn calls so far.
    feat_mean, feat_m2 (D,) float32: running mean and sum of squared deviations of every sample ever
    written (the 'running' normalisation; std = sqrt(feat_m2 / seen)).
    fern_feat (T, depth) int32, fern_thr (T, depth) float32: the tests x[f] > t of the T ferns;
    fern_counts (T, 2^depth, 2) float32: (not salient, salient) samples per leaf ((1, depth) /
    (1, 1, 2) placeholders unless kind='ferns').
    """
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> LearnerState: ...

    params: dict
    opt_state: optax.OptState
    rf_w: jax.Array
    rf_b: jax.Array
    mem_x: jax.Array
    mem_y: jax.Array
    mem_valid: jax.Array
    ptr: jax.Array
    seen: jax.Array
    updates: jax.Array
    feat_mean: jax.Array
    feat_m2: jax.Array
    fern_feat: jax.Array
    fern_thr: jax.Array
    fern_counts: jax.Array


def _check_cfg(cfg, fn):
    if not isinstance(cfg, LearnerConfig):
        raise ValueError(f"{fn}: cfg must be a LearnerConfig, got {type(cfg).__name__}")


def _optimizer(cfg: LearnerConfig):
    return optax.adam(cfg.lr)


def _norm(cfg: LearnerConfig, state: LearnerState, x):
    x = x.astype(jnp.float32)
    if cfg.normalize == "none":
        return x
    if cfg.normalize == "running":
        var = state.feat_m2 / jnp.maximum(state.seen, 1).astype(jnp.float32)
        return (x - state.feat_mean) / jnp.sqrt(var + 1e-6)
    reps = cfg.num_features // 3
    if cfg.normalize == "lab":
        c, s = jnp.array([50.0, 0.0, 0.0]), 25.0
    else:
        c, s = jnp.array([0.5, 0.5, 0.5]), 0.25
    return (x - jnp.tile(c, reps)) / s


def _init_params(cfg: LearnerConfig, key):
    d = cfg.num_features
    if cfg.kind == "ferns":
        return {}
    if cfg.kind == "logistic":
        return {"w": jnp.zeros((d + cfg.random_features,), jnp.float32), "b": jnp.zeros((), jnp.float32)}
    params = {}
    sizes = [d] + [cfg.hidden] * cfg.layers
    keys = jax.random.split(key, cfg.layers)
    for i in range(cfg.layers):
        params[f"w{i}"] = jax.nn.initializers.he_normal()(keys[i], (sizes[i], sizes[i + 1]), jnp.float32)
        params[f"b{i}"] = jnp.zeros((sizes[i + 1],), jnp.float32)
    params["w_out"] = jnp.zeros((cfg.hidden,), jnp.float32)
    params["b_out"] = jnp.zeros((), jnp.float32)
    return params


def _logits(cfg: LearnerConfig, params, rf_w, rf_b, x):
    """Logits (...,) of normalised features x (..., D)."""
    if cfg.kind == "logistic":
        if cfg.random_features:
            u = x @ rf_w + rf_b
            z = math.sqrt(2.0 / cfg.random_features) * (jnp.cos(u) if cfg.random == "fourier" else jax.nn.relu(u))
            x = jnp.concatenate([x, z], -1)
        return x @ params["w"] + params["b"]
    h = x
    for i in range(cfg.layers):
        h = jax.nn.relu(h @ params[f"w{i}"] + params[f"b{i}"])
    return h @ params["w_out"] + params["b_out"]


def learner_init(cfg: LearnerConfig, key) -> LearnerState:
    """A fresh learner: zero output weights (P(salient) = 0.5 everywhere), random projection / hidden
    weights from `key` (a PRNG key), an empty memory. vmap over keys for a batch of robots."""
    _check_cfg(cfg, "learner_init")
    k_rf, k_b, k_p = jax.random.split(key, 3)
    # arrays a learner kind does not use get size 1, never 0 (checkpointers refuse empty arrays)
    d, m = cfg.num_features, (max(cfg.random_features, 1) if cfg.kind == "logistic" else 1)
    rf_w = jax.random.normal(k_rf, (d, m), jnp.float32) / cfg.bandwidth
    if cfg.random == "fourier":
        rf_b = jax.random.uniform(k_b, (m,), jnp.float32, 0.0, 2 * math.pi)
    else:
        rf_b = jax.random.normal(k_b, (m,), jnp.float32)
    params = _init_params(cfg, k_p)
    t, leaves = (cfg.num_trees, 2 ** cfg.depth) if cfg.kind == "ferns" else (1, 1)
    return LearnerState(params=params, opt_state=_optimizer(cfg).init(params), rf_w=rf_w, rf_b=rf_b,
                        mem_x=jnp.zeros((cfg.memory, d), jnp.float32), mem_y=jnp.zeros((cfg.memory,), jnp.float32),
                        mem_valid=jnp.zeros((cfg.memory,), bool), ptr=jnp.zeros((), jnp.int32),
                        seen=jnp.zeros((), jnp.int32), updates=jnp.zeros((), jnp.int32),
                        feat_mean=jnp.zeros((d,), jnp.float32), feat_m2=jnp.zeros((d,), jnp.float32),
                        fern_feat=jax.random.randint(k_p, (t, cfg.depth), 0, d, jnp.int32),
                        fern_thr=jnp.zeros((t, cfg.depth), jnp.float32),
                        fern_counts=jnp.zeros((t, leaves, 2), jnp.float32))


def _pick(key, mask, k):
    """Up to k distinct random indices where `mask` (N,) holds: (k,) indices and (k,) validity."""
    n = mask.shape[0]
    k = min(k, n)
    score = jnp.where(mask, jax.random.uniform(key, (n,)), -1.0)
    val, idx = jax.lax.top_k(score, k)
    return idx, val >= 0


def _sample_frame(cfg: LearnerConfig, key, cls):
    """Indices (S,) of labelled pixels of a flattened frame and their validity (S,)."""
    sal, non = cls == SALIENT, cls == NOT_SALIENT
    s = cfg.samples_per_learn
    if cfg.balance:
        k1, k2 = jax.random.split(key)
        i1, v1 = _pick(k1, sal, s // 2)
        i0, v0 = _pick(k2, non, s - s // 2)
        return jnp.concatenate([i1, i0]), jnp.concatenate([v1, v0])
    return _pick(key, sal | non, s)


def reservoir_slots(seen, ok, u, memory: int) -> jax.Array:
    """Memory slots of a batch of new samples under reservoir sampling (Vitter's algorithm R).

    seen: () int32 samples written before this batch; ok: (S,) bool which of the S new samples are
    written (in order); u: (S,) float32 uniforms in [0, 1); memory: capacity. The k-th written
    sample of the batch has global index n = seen + k: slot n while n < memory, else
    j = floor(u * (n + 1)), kept (slot j) when j < memory. Returns (S,) int32 slots, `memory` for a
    sample that is not written or not kept, or that a later sample of the batch overwrites (so a
    scatter of the batch equals the sequential algorithm).
    """
    ok = jnp.asarray(ok, bool)
    n = jnp.asarray(seen, jnp.int32) + jnp.cumsum(ok.astype(jnp.int32)) - 1
    j = jnp.floor(jnp.asarray(u, jnp.float32) * (n + 1).astype(jnp.float32)).astype(jnp.int32)
    j = jnp.minimum(j, n)  # float rounding of u * (n + 1) never reaches n + 1
    slot = jnp.where(n < memory, n, j)
    slot = jnp.where(ok & (slot < memory), slot, memory)
    s_ = slot.shape[0]
    later = jnp.triu(jnp.ones((s_, s_), bool), 1)  # later[a, b]: b comes after a
    hit = later & (slot[:, None] == slot[None, :]) & (slot[None, :] < memory)
    return jnp.where(jnp.any(hit, 1), memory, slot).astype(jnp.int32)


def _write(cfg: LearnerConfig, state: LearnerState, x, y, ok, key):
    """Write the valid rows of x (S, D) / y (S,) into the memory (reservoir or ring buffer)."""
    mem = cfg.memory
    okc = jnp.cumsum(ok.astype(jnp.int32))
    if cfg.memory_kind == "ring":
        slot = jnp.where(ok, (state.ptr + okc - 1) % mem, mem)  # `mem` is out of range: dropped
    else:
        slot = reservoir_slots(state.seen, ok, jax.random.uniform(key, ok.shape), mem)
    n = okc[-1] if ok.shape[0] else jnp.zeros((), jnp.int32)
    # running mean / M2 of all samples written (Chan et al.'s combination of two sample sets)
    w = ok.astype(jnp.float32)[:, None]
    nb = n.astype(jnp.float32)
    mb = jnp.sum(w * x, 0) / jnp.maximum(nb, 1.0)
    m2b = jnp.sum(w * (x - mb) ** 2, 0)
    na = state.seen.astype(jnp.float32)
    tot = jnp.maximum(na + nb, 1.0)
    delta = mb - state.feat_mean
    mean = state.feat_mean + delta * nb / tot
    m2 = state.feat_m2 + m2b + delta ** 2 * na * nb / tot
    ptr = (state.ptr + n) % mem if cfg.memory_kind == "ring" else jnp.minimum(state.seen + n, mem)
    return state.replace(feat_mean=mean, feat_m2=m2, mem_x=state.mem_x.at[slot].set(x, mode="drop"),
                         mem_y=state.mem_y.at[slot].set(y, mode="drop"),
                         mem_valid=state.mem_valid.at[slot].set(True, mode="drop"),
                         ptr=ptr, seen=state.seen + n)


def _leaves(feat, thr, x):
    """Leaf index (..., T) int32 of features x (..., D) in ferns with tests feat / thr (T, depth)
    (one level at a time: no (..., T, depth) intermediate)."""
    lf = jnp.zeros(x.shape[:-1] + feat.shape[:1], jnp.int32)
    for lv in range(feat.shape[-1]):
        lf = lf | ((x[..., feat[:, lv]] > thr[:, lv]).astype(jnp.int32) << lv)
    return lf


def _fern_counts(feat, thr, x, y, w, leaves: int):
    """(T, leaves, 2) sums of weights w (N,) of samples x (N, D) with labels y (N,) in {0, 1}."""
    lf = _leaves(feat, thr, x)  # (N, T)
    t = feat.shape[0]
    idx = (jnp.arange(t, dtype=jnp.int32)[None, :] * leaves + lf) * 2 + y.astype(jnp.int32)[:, None]
    out = jnp.zeros((t * leaves * 2,), jnp.float32).at[idx.reshape(-1)].add(jnp.repeat(w, t))
    return out.reshape(t, leaves, 2)


def _fern_update(cfg: LearnerConfig, state: LearnerState, x, y, ok, key) -> LearnerState:
    """Ferns after one learn call: during the first `warmup` calls the tests' thresholds are drawn
    from the labelled samples in memory and all leaf counts rebuilt from it; afterwards the new
    samples x (S, D), y (S,), ok (S,) add to the counts."""
    t, d = cfg.num_trees, cfg.depth
    leaves = 2 ** d
    n_w = cfg.warmup * cfg.samples_per_learn  # slots filled in the warm-up (memory >= n_w)
    mx, my, mv = state.mem_x[:n_w], state.mem_y[:n_w], state.mem_valid[:n_w]
    pick = jax.random.randint(key, (t, d), 0, jnp.maximum(jnp.minimum(state.seen, n_w), 1))
    thr_new = mx[pick, state.fern_feat]  # a labelled sample's value of the test's feature
    warm = state.updates < cfg.warmup  # this call is one of the first `warmup`
    thr = jnp.where(warm, thr_new, state.fern_thr)
    rebuilt = _fern_counts(state.fern_feat, thr, mx, my, mv.astype(jnp.float32), leaves)
    added = state.fern_counts + _fern_counts(state.fern_feat, thr, x, y, ok.astype(jnp.float32), leaves)
    return state.replace(fern_thr=thr, fern_counts=jnp.where(warm, rebuilt, added))


def _loss(cfg: LearnerConfig, state: LearnerState, params, x, y, w):
    logit = _logits(cfg, params, state.rf_w, state.rf_b, _norm(cfg, state, x))
    ce = optax.sigmoid_binary_cross_entropy(logit, y)
    data = jnp.sum(w * ce) / jnp.maximum(jnp.sum(w), 1.0)
    reg = sum(jnp.sum(v ** 2) for k, v in params.items() if k.startswith("w"))
    return data + cfg.l2 * reg


def learner_learn(cfg: LearnerConfig, state: LearnerState, feats, seg_classes, key) -> LearnerState:
    """One *learn* action: sample the frame's labelled pixels into memory, then train.

    feats: (H, W, D) float32 per-pixel features (`rgb_features`). seg_classes: (H, W) int32 classes
    of `segment_depth` (only SALIENT / NOT_SALIENT pixels are used). key: PRNG key.
    Returns the updated LearnerState (memory written; logistic / MLP: `steps_per_learn` Adam steps on
    minibatches of `batch_size` drawn uniformly with replacement from the filled memory, no step
    changes the model while the memory is empty; ferns: leaf counts). Unbatched: vmap over robots.
    """
    _check_cfg(cfg, "learner_learn")
    feats = jnp.asarray(feats)
    seg_classes = jnp.asarray(seg_classes)
    if feats.ndim != 3 or feats.shape[-1] != cfg.num_features:
        raise ValueError(f"learner_learn: feats must be (H, W, {cfg.num_features}), got shape {feats.shape}")
    if seg_classes.shape != feats.shape[:2]:
        raise ValueError(f"learner_learn: seg_classes must be (H, W) = {feats.shape[:2]}, got {seg_classes.shape}")
    k_s, k_t, k_w, k_f = jax.random.split(key, 4)
    x = feats.reshape(-1, cfg.num_features).astype(jnp.float32)
    cls = seg_classes.reshape(-1)
    idx, ok = _sample_frame(cfg, k_s, cls)
    xs, ys = x[idx], (cls[idx] == SALIENT).astype(jnp.float32)
    state = _write(cfg, state, xs, ys, ok, k_w)
    if cfg.kind == "ferns":
        state = _fern_update(cfg, state, xs, ys, ok, k_f)
        return state.replace(updates=state.updates + 1)
    filled = jnp.minimum(state.seen, cfg.memory)
    opt = _optimizer(cfg)
    grad_fn = jax.grad(lambda p, xb, yb, wb: _loss(cfg, state, p, xb, yb, wb))
    wb = jnp.full((cfg.batch_size,), (filled > 0).astype(jnp.float32))

    def step(carry, k):
        params, opt_state = carry
        bi = jax.random.randint(k, (cfg.batch_size,), 0, jnp.maximum(filled, 1))
        g = grad_fn(params, state.mem_x[bi], state.mem_y[bi], wb)
        upd, new_opt = opt.update(g, opt_state, params)
        new_params = optax.apply_updates(params, upd)
        keep = filled > 0
        params = jax.tree.map(lambda a, b: jnp.where(keep, a, b), new_params, params)
        opt_state = jax.tree.map(lambda a, b: jnp.where(keep, a, b), new_opt, opt_state)
        return (params, opt_state), None

    (params, opt_state), _ = jax.lax.scan(step, (state.params, state.opt_state),
                                          jax.random.split(k_t, cfg.steps_per_learn))
    return state.replace(params=params, opt_state=opt_state, updates=state.updates + 1)


def learner_predict(cfg: LearnerConfig, state: LearnerState, feats) -> jax.Array:
    """P(salient) in [0, 1] of features feats (..., D) float32; returns (...,) float32.
    Unbatched state (vmap over robots); feats may have any leading dims."""
    _check_cfg(cfg, "learner_predict")
    feats = jnp.asarray(feats)
    if feats.ndim < 1 or feats.shape[-1] != cfg.num_features:
        raise ValueError(f"learner_predict: feats must be (..., {cfg.num_features}), got shape {feats.shape}")
    if cfg.kind == "ferns":
        c = state.fern_counts[jnp.arange(cfg.num_trees), _leaves(state.fern_feat, state.fern_thr,
                                                                  feats.astype(jnp.float32))]  # (..., T, 2)
        return jnp.mean((c[..., 1] + 1.0) / (c[..., 0] + c[..., 1] + 2.0), -1)
    return jax.nn.sigmoid(_logits(cfg, state.params, state.rf_w, state.rf_b, _norm(cfg, state, feats)))


def saliency_map(cfg: LearnerConfig, state: LearnerState, rgb) -> jax.Array:
    """Saliency map of an RGB image: rgb (H, W, 3) uint8 -> (H, W) float32 P(salient) in [0, 1]
    (`rgb_features` in cfg.space, then `learner_predict`). Leading dims on rgb are allowed."""
    _check_cfg(cfg, "saliency_map")
    if cfg.num_features != NUM_FEATURES:
        raise ValueError(f"saliency_map: rgb_features gives {NUM_FEATURES} features but cfg.num_features is "
                         f"{cfg.num_features}")
    return learner_predict(cfg, state, rgb_features(rgb, space=cfg.space))

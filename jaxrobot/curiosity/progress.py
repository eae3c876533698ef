"""Learning progress and the RL-IAC meta-learner (Craye, Filliat, Goudou, IROS 2016, Sec. III-C).

Per region R_i the meta-learner keeps the history of the region error Err_i(t_i) = 1 - F1 (Eq. 2),
one value per frame learnt in that region, and estimates the learning progress as minus the slope of
a least-squares line fitted to the last tau + 1 errors against their sample index (Eq. 3-4):

    Err_i(t - tau .. t) = beta_i(t) * (t - tau .. t) + eps,        LP_i(t) = -beta_i(t).

While a region has fewer than `rmax_samples` (3) samples its progress is forced to `rmax_value`
(the R-MAX rule of Sec. III-D). Optionally, as in the authors' C++ code (`MetaM.cpp`), the errors are
first smoothed by a trailing moving average over `smooth` samples (30 there) and the slope is fitted
over the last `fit` smoothed values (15 there). Two deliberate differences from that code: it fits an
orthogonal (total least squares, `cv::fitLine`) line and seeds each history with an error of 1; here
the fit is the ordinary least squares of Eq. 3 and a history starts empty.

`MetaState` is a pytree of fixed shape (regions padded to a static R, a ring buffer of `history`
samples per region): `meta_record` and `region_progress` work under jit and vmap over robots.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any
import jax
import jax.numpy as jnp
from flax import struct

__all__ = ["learning_progress", "MetaState", "meta_init", "meta_record", "region_progress"]


def learning_progress(errors) -> jax.Array:
    """Minus the least-squares slope of `errors` against 0, 1, ..., T - 1 (Eq. 3-4).

    errors: (..., T) float, the last T error values of a region, oldest first (T >= 2).
    Returns (...,) float32 LP = -beta, beta = sum_t (t - tbar)(e_t - ebar) / sum_t (t - tbar)^2,
    using all T values (no window, smoothing or R-MAX rule here). Units: error per sample.
    """
    e = jnp.asarray(errors, jnp.float32)
    if e.ndim < 1:
        raise ValueError("learning_progress: errors must be (..., T), got a scalar")
    t = e.shape[-1]
    if t < 2:
        raise ValueError(f"learning_progress: need T >= 2 error values for a slope, got T = {t}")
    x = jnp.arange(t, dtype=jnp.float32) - (t - 1) / 2.0  # centred sample index
    sxx = float(t * (t * t - 1) / 12.0)  # sum of x^2 for the centred index
    ec = e - jnp.mean(e, axis=-1, keepdims=True)
    return -jnp.sum(ec * x, axis=-1) / sxx


@struct.dataclass
class MetaState:
    """Error histories of one robot's regions (add leading dims by vmapping `meta_init`'s users).

    errors: (R, history) float32 ring buffer; sample n of region r sits at errors[r, n % history].
    count: (R,) int32 number of samples ever recorded per region.
    """
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> MetaState: ...

    errors: jax.Array
    count: jax.Array

    @property
    def num_regions(self) -> int:
        return self.errors.shape[-2]

    @property
    def history(self) -> int:
        return self.errors.shape[-1]


def meta_init(num_regions: int, history: int = 64) -> MetaState:
    """Empty meta-learner: `num_regions` regions (pad to a static maximum), ring buffers of `history`
    samples each (must cover the fit: >= tau + 1, or smooth + fit - 1 with smoothing)."""
    if isinstance(num_regions, bool) or int(num_regions) != num_regions or num_regions < 1:
        raise ValueError(f"meta_init: num_regions must be an integer >= 1, got {num_regions!r}")
    if isinstance(history, bool) or int(history) != history or history < 2:
        raise ValueError(f"meta_init: history must be an integer >= 2 samples, got {history!r}")
    return MetaState(errors=jnp.zeros((int(num_regions), int(history)), jnp.float32),
                     count=jnp.zeros((int(num_regions),), jnp.int32))


def meta_record(state: MetaState, region, error, valid=True) -> MetaState:
    """Append one error sample to `region`'s history.

    region: int scalar (may be traced) in [0, R); outside that range (e.g. -1) nothing is recorded.
    error: float scalar, Err = 1 - F1 (Eq. 2). valid: bool scalar; False records nothing (for
    masked, vmapped updates). Returns the new MetaState. jit / vmap safe.
    """
    if not isinstance(state, MetaState):
        raise ValueError(f"meta_record: state must be a MetaState, got {type(state).__name__}")
    if state.errors.ndim != 2:
        raise ValueError("meta_record: state must be unbatched (vmap over robots)")
    r_n, hist = state.errors.shape
    region = jnp.asarray(region, jnp.int32)
    ok = jnp.asarray(valid, bool) & (region >= 0) & (region < r_n)
    rr = jnp.clip(region, 0, r_n - 1)
    slot = state.count[rr] % hist
    old = state.errors[rr, slot]
    new = jnp.where(ok, jnp.asarray(error, jnp.float32), old)
    return MetaState(errors=state.errors.at[rr, slot].set(new),
                     count=state.count.at[rr].add(ok.astype(jnp.int32)))


def _chronological(state: MetaState):
    """(R, history) errors oldest first and a (R, history) mask of positions holding a sample."""
    _, hist = state.errors.shape
    p = jnp.arange(hist, dtype=jnp.int32)
    n = state.count[:, None] - hist + p[None, :]  # sample index at each position
    idx = jnp.mod(n, hist)
    return jnp.take_along_axis(state.errors, idx, axis=1), n >= 0


def _masked_slope(y, w):
    """Least-squares slope of y against its position index with 0/1 weights w, along the last axis;
    0 where fewer than two points are weighted."""
    x = jnp.arange(y.shape[-1], dtype=jnp.float32)
    sw = jnp.sum(w, -1, keepdims=True)
    safe = jnp.maximum(sw, 1.0)
    xm = jnp.sum(w * x, -1, keepdims=True) / safe
    ym = jnp.sum(w * y, -1, keepdims=True) / safe
    sxy = jnp.sum(w * (x - xm) * (y - ym), -1)
    sxx = jnp.sum(w * (x - xm) ** 2, -1)
    return jnp.where(sw[..., 0] >= 2, sxy / jnp.where(sxx > 0, sxx, 1.0), 0.0)


def region_progress(state: MetaState, tau: int = 10, rmax_samples: int = 3, rmax_value: float = 1.0,
                    smooth: int = 0, fit: int | None = None) -> jax.Array:
    """Learning progress per region, (R,) float32 (error decrease per sample).

    Without smoothing (smooth <= 1): LP = -slope of the last min(count, fit) errors against their
    sample index, fit = tau + 1 by default (Eq. 3-4, the samples t - tau .. t). With smoothing
    (smooth > 1, the authors' C++: smooth = 30, fit = 15): each error is replaced by the mean of the
    last min(smooth, available) errors up to it, then the slope of the last `fit` smoothed values.
    Regions with count < rmax_samples get rmax_value (R-MAX). Needs history >= fit + max(smooth, 1) - 1.
    jit / vmap safe (tau, rmax_samples, smooth, fit are static ints; rmax_value may be traced).
    """
    if not isinstance(state, MetaState):
        raise ValueError(f"region_progress: state must be a MetaState, got {type(state).__name__}")
    if state.errors.ndim != 2:
        raise ValueError("region_progress: state must be unbatched (vmap over robots)")
    tau, smooth, rmax_samples = int(tau), int(smooth), int(rmax_samples)
    if tau < 1:
        raise ValueError(f"region_progress: tau must be >= 1 sample, got {tau}")
    if smooth < 0 or rmax_samples < 0:
        raise ValueError("region_progress: smooth and rmax_samples must be >= 0")
    fit = tau + 1 if fit is None else int(fit)
    if fit < 2:
        raise ValueError(f"region_progress: fit must be >= 2 samples, got {fit}")
    hist = state.history
    need = fit + max(smooth, 1) - 1
    if hist < need:
        raise ValueError(f"region_progress: history {hist} is shorter than the {need} samples the fit "
                         f"needs (fit {fit} + smooth {smooth} - 1); raise meta_init's history")
    e, have = _chronological(state)
    if smooth > 1:
        w0 = have.astype(jnp.float32)
        cs = jnp.cumsum(jnp.pad(e * w0, ((0, 0), (1, 0))), -1)
        cn = jnp.cumsum(jnp.pad(w0, ((0, 0), (1, 0))), -1)
        lo = jnp.maximum(jnp.arange(hist) + 1 - smooth, 0)
        s = cs[:, 1:] - cs[:, lo]
        c = cn[:, 1:] - cn[:, lo]
        e = s / jnp.maximum(c, 1.0)
    in_fit = (jnp.arange(hist) >= hist - fit)[None, :] & have
    lp = -_masked_slope(e, in_fit.astype(jnp.float32))
    return jnp.where(state.count < rmax_samples, jnp.asarray(rmax_value, jnp.float32), lp).astype(jnp.float32)

"""Specs of what an env's `reset` / `step` return and what `step` takes: array specs (shape, dtype,
elementwise bounds) and dict specs for dict observations, with `validate`, `zeros` and `sample`.

    spec = BoundedArray((2,), jnp.float32, -1.0, 1.0, name="action")
    validate(spec, jnp.zeros(2))        # returns the value; raises SpecError naming the mismatch
    zeros(spec), sample(spec, key)      # a conforming value (sample: uniform in the bounds)

Specs are plain host-side Python objects (frozen dataclasses): build them once in an env's
`__init__` or property; nothing here runs inside `jit`.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping, Union

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["SpecError", "Array", "BoundedArray", "DictSpec", "Spec", "validate", "zeros", "sample", "flat_size",
           "brax_size"]


class SpecError(ValueError):
    """A value does not match its spec; the message names the spec, the field and the problem."""


def _shape(shape) -> tuple[int, ...]:
    shape = tuple(int(s) for s in shape)
    if any(s < 0 for s in shape):
        raise ValueError(f"spec shape must have non-negative sizes, got {shape}")
    return shape


@dataclasses.dataclass(frozen=True)
class Array:
    """An array of fixed `shape` and `dtype` (no bounds)."""

    shape: tuple
    dtype: Any
    name: str = dataclasses.field(default="", kw_only=True)

    def __post_init__(self):
        object.__setattr__(self, "shape", _shape(self.shape))
        object.__setattr__(self, "dtype", np.dtype(self.dtype))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(minimum, maximum) broadcast to `shape` as float64 numpy arrays (-inf / inf: unbounded)."""
        return np.full(self.shape, -np.inf), np.full(self.shape, np.inf)

    def replace(self, **kw) -> "Array":
        return dataclasses.replace(self, **kw)


@dataclasses.dataclass(frozen=True)
class BoundedArray(Array):
    """An array of fixed `shape` and `dtype` whose elements lie in [minimum, maximum] (scalars or
    arrays broadcastable to `shape`; -inf / inf leave a side open)."""

    minimum: Any = -np.inf
    maximum: Any = np.inf

    def __post_init__(self):
        super().__post_init__()
        lo = np.broadcast_to(np.asarray(self.minimum, np.float64), self.shape)
        hi = np.broadcast_to(np.asarray(self.maximum, np.float64), self.shape)
        if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or np.any(lo > hi):
            raise ValueError(f"spec {self.name or '?'}: need minimum <= maximum elementwise, got "
                             f"{self.minimum} and {self.maximum}")
        object.__setattr__(self, "minimum", lo.copy() if lo.ndim else float(lo))
        object.__setattr__(self, "maximum", hi.copy() if hi.ndim else float(hi))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return (np.broadcast_to(np.asarray(self.minimum, np.float64), self.shape).copy(),
                np.broadcast_to(np.asarray(self.maximum, np.float64), self.shape).copy())

    def __eq__(self, other):
        if type(other) is not type(self):
            return NotImplemented
        return (self.shape == other.shape and self.dtype == other.dtype and self.name == other.name
                and all(np.array_equal(a, b) for a, b in zip(self.bounds(), other.bounds())))

    __hash__ = None  # type: ignore[assignment]  # arrays inside: not hashable


@dataclasses.dataclass(frozen=True)
class DictSpec:
    """A dict observation: `specs` maps each key to its spec (keys in insertion order)."""

    specs: Mapping[str, "Spec"]
    name: str = dataclasses.field(default="", kw_only=True)

    def __post_init__(self):
        object.__setattr__(self, "specs", dict(self.specs))

    def __getitem__(self, k) -> "Spec":
        return self.specs[k]

    def keys(self):
        return self.specs.keys()

    def items(self):
        return self.specs.items()


Spec = Union[Array, BoundedArray, DictSpec]


def _label(spec, path) -> str:
    return f"{spec.name or 'value'}{path}"


def validate(spec: Spec, value, *, rtol: float = 1e-5, path: str = ""):
    """Check `value` (a concrete array, or a dict of them for a DictSpec) against `spec`: keys, shape,
    dtype, and (BoundedArray) every element within [minimum, maximum] up to `rtol` relative slack
    (float32 rounding); NaN is outside any bounds. A `jax.ShapeDtypeStruct` (from `jax.eval_shape`)
    is checked for keys, shape and dtype only. Returns `value`; raises SpecError
    naming the field and the problem otherwise."""
    if isinstance(spec, DictSpec):
        if not isinstance(value, Mapping):
            raise SpecError(f"{_label(spec, path)}: expected a dict with keys {list(spec.keys())}, "
                            f"got {type(value).__name__}")
        if set(value) != set(spec.keys()):
            raise SpecError(f"{_label(spec, path)}: expected keys {sorted(spec.keys())}, got {sorted(value)}")
        for k, s in spec.items():
            validate(s, value[k], rtol=rtol, path=f"{path}[{k!r}]")
        return value
    shape = tuple(np.shape(value))
    if shape != spec.shape:
        raise SpecError(f"{_label(spec, path)}: expected shape {spec.shape}, got {shape}")
    dtype = np.dtype(getattr(value, "dtype", np.asarray(value).dtype))
    if dtype != spec.dtype:
        raise SpecError(f"{_label(spec, path)}: expected dtype {spec.dtype}, got {dtype}")
    if isinstance(spec, BoundedArray) and not isinstance(value, jax.ShapeDtypeStruct):
        v = np.asarray(value, np.float64)
        lo, hi = spec.bounds()
        slack_lo = rtol * np.maximum(1.0, np.where(np.isfinite(lo), np.abs(lo), 0.0))
        slack_hi = rtol * np.maximum(1.0, np.where(np.isfinite(hi), np.abs(hi), 0.0))
        bad = ~((v >= lo - slack_lo) & (v <= hi + slack_hi))
        if np.any(bad):
            i = tuple(int(j) for j in np.argwhere(bad)[0])
            raise SpecError(f"{_label(spec, path)}: element {i} = {v[i]} is outside [{lo[i]}, {hi[i]}] "
                            f"({int(bad.sum())} of {v.size} elements out of bounds)")
    return value


def zeros(spec: Spec):
    """A value of `spec` filled with zeros, clipped into the bounds (jax arrays; dicts for DictSpec)."""
    if isinstance(spec, DictSpec):
        return {k: zeros(s) for k, s in spec.items()}
    lo, hi = spec.bounds()
    return jnp.asarray(np.clip(np.zeros(spec.shape), lo, hi), spec.dtype)


def sample(spec: Spec, key):
    """A random value of `spec`: uniform in [minimum, maximum] where both are finite, standard normal
    (shifted into a half-open side) elsewhere; integer and bool dtypes draw whole numbers in the bounds."""
    if isinstance(spec, DictSpec):
        keys = jax.random.split(key, max(len(spec.specs), 1))
        return {k: sample(s, kk) for (k, s), kk in zip(spec.items(), keys)}
    lo, hi = spec.bounds()
    k1, k2 = jax.random.split(key)
    if spec.dtype == np.bool_:
        return jax.random.bernoulli(k1, 0.5, spec.shape)
    u = jax.random.uniform(k1, spec.shape, jnp.float32)
    n = jax.random.normal(k2, spec.shape, jnp.float32)
    flo, fhi = np.isfinite(lo), np.isfinite(hi)
    both = jnp.asarray(np.where(flo & fhi, lo, 0.0), jnp.float32) + u * jnp.asarray(np.where(flo & fhi, hi - lo, 0.0),
                                                                                   jnp.float32)
    low_only = jnp.asarray(np.where(flo, lo, 0.0), jnp.float32) + jnp.abs(n)
    high_only = jnp.asarray(np.where(fhi, hi, 0.0), jnp.float32) - jnp.abs(n)
    v = jnp.where(jnp.asarray(flo & fhi), both, jnp.where(jnp.asarray(flo), low_only,
                                                          jnp.where(jnp.asarray(fhi), high_only, n)))
    if np.issubdtype(spec.dtype, np.integer):
        v = jnp.clip(jnp.floor(v), jnp.asarray(np.maximum(lo, -2.0 ** 31)), jnp.asarray(np.minimum(hi, 2.0 ** 31 - 1)))
    return v.astype(spec.dtype)


def flat_size(spec: Spec) -> int:
    """Number of elements of one value of `spec` (summed over a DictSpec's entries)."""
    if isinstance(spec, DictSpec):
        return sum(flat_size(s) for s in spec.specs.values())
    return int(math.prod(spec.shape))


def brax_size(spec: Spec):
    """Brax's `observation_size` of `spec`: the length of a 1-d array, or for a DictSpec the mapping
    key -> shape (a 1-d entry as its length)."""
    if isinstance(spec, DictSpec):
        return {k: (s.shape[0] if len(s.shape) == 1 else s.shape) for k, s in spec.items()}
    if len(spec.shape) != 1:
        raise ValueError(f"spec {spec.name or '?'}: Brax sizes need a 1-d array, got shape {spec.shape}")
    return spec.shape[0]

"""PPO networks (flax linen), the action distribution and the observation normaliser.

Actor: an MLP maps the (normalised) observation to the mean of a diagonal Gaussian over a *raw*
action ``u`` in R^A; the log standard deviation is a learned, state-independent vector. The action
sent to the env is ``squash(u)`` in [-1, 1]^A, with two documented choices:

- ``"tanh"``: ``a = tanh(u)``. The density of ``a`` is the Gaussian density of ``u = atanh(a)``
  divided by the Jacobian ``prod(1 - a^2)`` (`log_prob`). PPO ratios use the Gaussian log-prob
  of the stored ``u``: the Jacobian term does not depend on the parameters and cancels in ratios.
  Entropy is reported (and regularised) as the entropy of the Gaussian of ``u``.
- ``"clip"``: ``a = clip(u, -1, 1)``. ``u`` is what the policy sampled; its Gaussian log-prob and
  closed-form entropy are exact for ``u`` (the env sees the clipped value).

Critic: an MLP to a scalar value. When the observation is a dict ``{"vector": (D,), "image":
(H, W, C)}`` both get their own small CNN (3 convs, 16/32/32 channels, 3x3, stride 2, then a
dense layer of 64) whose output is concatenated with the normalised vector part.

Observation normaliser: running mean / variance over every observation seen (Chan et al.'s
parallel merge of batch moments), applied to the vector part only (images pass unchanged), then
clipped to [-clip, clip]. It is part of the policy parameters.
"""
from __future__ import annotations

import math
from typing import Any, Callable, Sequence, TYPE_CHECKING

import flax.linen as nn
import jax
import jax.numpy as jnp
from flax import struct

__all__ = ["MLP", "CNNEncoder", "PatchConv", "conv_impl", "Actor", "Critic", "NormalizerState", "normalizer_init", "normalizer_update",
           "normalize", "gaussian_log_prob", "gaussian_entropy", "squash", "log_prob", "ACTIVATIONS",
           "DISTRIBUTIONS"]

ACTIVATIONS: dict[str, Callable] = {"tanh": jnp.tanh, "relu": nn.relu, "elu": nn.elu, "swish": nn.swish,
                                    "silu": nn.silu, "gelu": nn.gelu}
DISTRIBUTIONS = ("tanh", "clip")
_LOG_2PI = math.log(2.0 * math.pi)


def _orth(scale: float):
    return nn.initializers.orthogonal(scale)


class MLP(nn.Module):
    """Dense layers `hidden_sizes` with `activation`, then a linear layer of `out` units."""

    hidden_sizes: Sequence[int]
    out: int
    activation: str = "tanh"
    out_scale: float = 1.0

    @nn.compact
    def __call__(self, x):
        act = ACTIVATIONS[self.activation]
        for h in self.hidden_sizes:
            x = act(nn.Dense(h, kernel_init=_orth(math.sqrt(2.0)), bias_init=nn.initializers.zeros)(x))
        return nn.Dense(self.out, kernel_init=_orth(self.out_scale), bias_init=nn.initializers.zeros)(x)


class PatchConv(nn.Module):
    """A 2D convolution (NHWC, "SAME" padding) with nn.Conv's parameters (kernel (kh, kw, C_in,
    C_out), bias (C_out,)) computed as image patches times the kernel matrix. It equals nn.Conv up to
    float rounding; on XLA:CPU its gradient inside `lax.scan` (PPO's minibatch loop) runs ~15x
    faster than the convolution's."""

    features: int
    kernel_size: tuple = (3, 3)
    strides: tuple = (2, 2)
    kernel_init: Callable = nn.initializers.lecun_normal()

    @nn.compact
    def __call__(self, x):
        kh, kw = self.kernel_size
        cin = x.shape[-1]
        kernel = self.param("kernel", self.kernel_init, (kh, kw, cin, self.features))
        bias = self.param("bias", nn.initializers.zeros, (self.features,))
        lead = x.shape[:-3]
        x2 = x.reshape((-1,) + x.shape[-3:])
        # patches' feature axis is ordered (C_in, kh, kw)
        p = jax.lax.conv_general_dilated_patches(x2, (kh, kw), self.strides, "SAME",
                                                 dimension_numbers=("NHWC", "HWIO", "NHWC"))
        k = jnp.transpose(kernel, (2, 0, 1, 3)).reshape(cin * kh * kw, self.features)
        y = p @ k + bias
        return y.reshape(lead + y.shape[-3:])


def conv_impl(impl: str = "auto") -> str:
    """The convolution used by `CNNEncoder`: "patches" (`PatchConv`) or "xla" (nn.Conv); "auto" is
    "patches" on the CPU backend, "xla" on GPU / TPU."""
    if impl not in ("auto", "patches", "xla"):
        raise ValueError(f"conv impl must be 'auto', 'patches' or 'xla', got {impl!r}")
    if impl == "auto":
        return "patches" if jax.default_backend() == "cpu" else "xla"
    return impl


class CNNEncoder(nn.Module):
    """Image (..., H, W, C) float -> features (..., 64): 3 convs (16/32/32 channels, 3x3, stride 2,
    ReLU), flatten, dense 64 + ReLU. `impl` picks the convolution (`conv_impl`); both have the same
    parameters and outputs."""

    impl: str = "auto"

    @nn.compact
    def __call__(self, img):
        x = img.astype(jnp.float32)
        patches = conv_impl(self.impl) == "patches"
        for k, c in enumerate((16, 32, 32)):
            init = _orth(math.sqrt(2.0))
            if patches:
                conv = PatchConv(c, (3, 3), (2, 2), kernel_init=init, name=f"Conv_{k}")
            else:
                conv = nn.Conv(c, (3, 3), strides=(2, 2), padding="SAME", kernel_init=init, name=f"Conv_{k}")
            x = nn.relu(conv(x))
        x = x.reshape(x.shape[:-3] + (-1,))
        return nn.relu(nn.Dense(64, kernel_init=_orth(math.sqrt(2.0)))(x))


class _Trunk(nn.Module):
    hidden_sizes: Sequence[int]
    out: int
    activation: str
    out_scale: float

    @nn.compact
    def __call__(self, obs):
        if isinstance(obs, dict):
            x = obs["vector"]
            if "image" in obs:
                x = jnp.concatenate([x, CNNEncoder()(obs["image"])], -1)
        else:
            x = obs
        return MLP(self.hidden_sizes, self.out, self.activation, self.out_scale)(x)


class Actor(nn.Module):
    """Normalised obs (..., D) or dict -> (mean (..., A), log_std (..., A)) of the raw action u."""

    action_size: int
    hidden_sizes: Sequence[int] = (64, 64)
    activation: str = "tanh"
    init_log_std: float = 0.0

    @nn.compact
    def __call__(self, obs):
        mean = _Trunk(self.hidden_sizes, self.action_size, self.activation, 0.01)(obs)
        log_std = self.param("log_std", nn.initializers.constant(self.init_log_std), (self.action_size,))
        return mean, jnp.broadcast_to(log_std, mean.shape)


class Critic(nn.Module):
    """Normalised obs (..., D) or dict -> value (...,)."""

    hidden_sizes: Sequence[int] = (64, 64)
    activation: str = "tanh"

    @nn.compact
    def __call__(self, obs):
        return _Trunk(self.hidden_sizes, 1, self.activation, 1.0)(obs)[..., 0]


# --------------------------------------------------------------------------------------- distribution
def gaussian_log_prob(u, mean, log_std):
    """Log density of u (..., A) under the diagonal Gaussian (mean, exp(log_std)), summed -> (...,)."""
    z = (u - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z * z - log_std - 0.5 * _LOG_2PI, axis=-1)


def gaussian_entropy(log_std):
    """Entropy (nats) of the diagonal Gaussian with log std (..., A) -> (...,)."""
    return jnp.sum(log_std + 0.5 * (1.0 + _LOG_2PI), axis=-1)


def squash(u, distribution: str = "tanh"):
    """Raw action u (..., A) -> env action in [-1, 1]: tanh(u) or clip(u, -1, 1)."""
    if distribution == "tanh":
        return jnp.tanh(u)
    if distribution == "clip":
        return jnp.clip(u, -1.0, 1.0)
    raise ValueError(f"PPO: distribution must be one of {DISTRIBUTIONS}, got {distribution!r}")


def log_prob(action, mean, log_std, distribution: str = "tanh"):
    """Log density of an env action (..., A). "tanh": density of a = tanh(u) (change of variables,
    a must lie in (-1, 1)); "clip": the Gaussian log-prob of the action taken as the raw sample u."""
    if distribution == "tanh":
        a = jnp.clip(action, -1.0 + 1e-6, 1.0 - 1e-6)
        return gaussian_log_prob(jnp.arctanh(a), mean, log_std) - jnp.sum(jnp.log1p(-a * a), axis=-1)
    if distribution == "clip":
        return gaussian_log_prob(action, mean, log_std)
    raise ValueError(f"PPO: distribution must be one of {DISTRIBUTIONS}, got {distribution!r}")


# --------------------------------------------------------------------------------------- normaliser
@struct.dataclass
class NormalizerState:
    """Running moments of the vector observation: mean (D,), var (D,) (population), count ()."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> NormalizerState: ...

    mean: jax.Array
    var: jax.Array
    count: jax.Array


def normalizer_init(size: int) -> NormalizerState:
    """Empty statistics for vector observations of `size` (mean 0, var 1, count 0)."""
    return NormalizerState(mean=jnp.zeros((size,), jnp.float32), var=jnp.ones((size,), jnp.float32),
                           count=jnp.zeros((), jnp.float32))


def normalizer_update(state: NormalizerState, x) -> NormalizerState:
    """Merge a batch x (N, D) (or (..., D), all leading axes are samples) into the running moments
    with the parallel (Chan) formula: exact mean / population variance of all samples seen."""
    x = jnp.asarray(x, jnp.float32).reshape(-1, state.mean.shape[0])
    n = jnp.float32(x.shape[0])
    b_mean = jnp.mean(x, 0)
    b_var = jnp.mean(jnp.square(x - b_mean), 0)
    tot = state.count + n
    delta = b_mean - state.mean
    mean = state.mean + delta * (n / tot)
    m2 = state.var * state.count + b_var * n + jnp.square(delta) * (state.count * n / tot)
    return NormalizerState(mean=mean, var=m2 / tot, count=tot)


def normalize(state: NormalizerState, obs, clip: float = 10.0, enabled: bool = True) -> Any:
    """(obs - mean) / sqrt(var + 1e-8), clipped to [-clip, clip]; for dict obs only "vector".
    With `enabled` False (or before any update: var 1, mean 0) it is the identity on the vector."""
    def f(x):
        if not enabled:
            return x
        return jnp.clip((x - state.mean) / jnp.sqrt(state.var + 1e-8), -clip, clip)

    if isinstance(obs, dict):
        return {**obs, "vector": f(obs["vector"])}
    return f(obs)

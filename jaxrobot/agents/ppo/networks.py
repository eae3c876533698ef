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
(H, W, C)}`` both get their own small CNN (by default 3 convs, 16/32/32 channels, 3x3, stride 2,
then a dense layer of 64; `EncoderConfig` changes the channels, the dense width, the convolutions'
compute dtype (bfloat16) and the layout they are computed in) whose output is concatenated with the
normalised vector part.

Observation normaliser: running mean / variance over every observation seen (Chan et al.'s
parallel merge of batch moments), applied to the vector part only (images pass unchanged), then
clipped to [-clip, clip]. It is part of the policy parameters.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, Sequence, TYPE_CHECKING

import flax.linen as nn
import jax
import jax.numpy as jnp
from flax import struct

__all__ = ["EncoderConfig", "MLP", "CNNEncoder", "PatchConv", "XlaConv", "conv_impl", "Actor", "Critic", "NormalizerState", "normalizer_init", "normalizer_update",
           "normalize", "gaussian_log_prob", "gaussian_entropy", "squash", "log_prob", "ACTIVATIONS",
           "DISTRIBUTIONS"]

ACTIVATIONS: dict[str, Callable] = {"tanh": jnp.tanh, "relu": nn.relu, "elu": nn.elu, "swish": nn.swish,
                                    "silu": nn.silu, "gelu": nn.gelu}
DISTRIBUTIONS = ("tanh", "clip")
ENCODER_DTYPES = {"float32": jnp.float32, "bfloat16": jnp.bfloat16}
ENCODER_LAYOUTS = ("NHWC", "NCHW")
_LOG_2PI = math.log(2.0 * math.pi)


def _orth(scale: float):
    return nn.initializers.orthogonal(scale)


@dataclasses.dataclass(frozen=True)
class EncoderConfig:
    """The image encoder of dict observations (`CNNEncoder`); the defaults are the original CNN.

    channels: output channels of the 3x3 stride-2 ReLU convolutions, one entry per layer.
    features: width of the dense ReLU layer after them.
    dtype: "float32" or "bfloat16": the convolutions' and the dense layer's input / compute dtype
      (parameters stay float32; products accumulate in float32; the features are float32).
    layout: "NHWC" (channels last, the observation's own) or "NCHW": the layout the convolutions are
      expressed in (the image is transposed once; parameters and results are the same).
    impl: "auto" | "patches" | "xla" (see `conv_impl`).
    """

    channels: tuple = (16, 32, 32)
    features: int = 64
    dtype: str = "float32"
    layout: str = "NHWC"
    impl: str = "auto"

    def __post_init__(self):
        object.__setattr__(self, "channels", tuple(int(c) for c in self.channels))
        if not self.channels or any(c < 1 for c in self.channels):
            raise ValueError(f"EncoderConfig: channels must be a non-empty list of positive integers, "
                             f"got {self.channels}")
        if isinstance(self.features, bool) or not isinstance(self.features, int) or self.features < 1:
            raise ValueError(f"EncoderConfig: features must be an integer >= 1, got {self.features!r}")
        if self.dtype not in ENCODER_DTYPES:
            raise ValueError(f"EncoderConfig: dtype must be one of {sorted(ENCODER_DTYPES)}, got {self.dtype!r}")
        if self.layout not in ENCODER_LAYOUTS:
            raise ValueError(f"EncoderConfig: layout must be one of {ENCODER_LAYOUTS}, got {self.layout!r}")
        if self.impl not in ("auto", "patches", "xla"):
            raise ValueError(f"EncoderConfig: impl must be 'auto', 'patches' or 'xla', got {self.impl!r}")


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
    dtype: Any = jnp.float32  # input / product dtype (accumulation and output float32)

    @nn.compact
    def __call__(self, x):
        kh, kw = self.kernel_size
        cin = x.shape[-1]
        kernel = self.param("kernel", self.kernel_init, (kh, kw, cin, self.features))
        bias = self.param("bias", nn.initializers.zeros, (self.features,))
        lead = x.shape[:-3]
        x2 = x.reshape((-1,) + x.shape[-3:]).astype(self.dtype)
        # patches' feature axis is ordered (C_in, kh, kw)
        p = jax.lax.conv_general_dilated_patches(x2, (kh, kw), self.strides, "SAME",
                                                 dimension_numbers=("NHWC", "HWIO", "NHWC"))
        k = jnp.transpose(kernel, (2, 0, 1, 3)).reshape(cin * kh * kw, self.features).astype(self.dtype)
        y = jnp.matmul(p, k, preferred_element_type=jnp.float32) + bias
        return y.reshape(lead + y.shape[-3:])


class XlaConv(nn.Module):
    """A 2D convolution ("SAME" padding) with nn.Conv's parameters (kernel (kh, kw, C_in, C_out),
    bias (C_out,)) as one `lax.conv_general_dilated`, in `layout` "NHWC" or "NCHW" (x and the
    result in that layout), inputs in `dtype`, accumulated and returned in float32."""

    features: int
    kernel_size: tuple = (3, 3)
    strides: tuple = (2, 2)
    kernel_init: Callable = nn.initializers.lecun_normal()
    dtype: Any = jnp.float32
    layout: str = "NHWC"

    @nn.compact
    def __call__(self, x):
        kh, kw = self.kernel_size
        cin = x.shape[-1] if self.layout == "NHWC" else x.shape[-3]
        kernel = self.param("kernel", self.kernel_init, (kh, kw, cin, self.features))
        bias = self.param("bias", nn.initializers.zeros, (self.features,))
        lead = x.shape[:-3]
        x2 = x.reshape((-1,) + x.shape[-3:]).astype(self.dtype)
        dn = ("NHWC", "HWIO", "NHWC") if self.layout == "NHWC" else ("NCHW", "HWIO", "NCHW")
        y = jax.lax.conv_general_dilated(x2, kernel.astype(self.dtype), self.strides, "SAME",
                                         dimension_numbers=dn, preferred_element_type=jnp.float32)
        y = y + (bias if self.layout == "NHWC" else bias[:, None, None])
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
    """Image (..., H, W, C) float -> features (..., features) float32: convs of `channels` (3x3,
    stride 2, ReLU), flatten, dense `features` + ReLU (defaults: 16/32/32 channels, 64 features).
    `impl` picks the convolution (`conv_impl`); `dtype` the compute dtype, `layout` the layout of
    the convolutions (see `EncoderConfig`). With the default dtype and layout both impls have the
    same parameters and outputs; the flattened features are in (H, W, C) order in every layout, so
    parameters are interchangeable between layouts and dtypes."""

    impl: str = "auto"
    channels: Sequence[int] = (16, 32, 32)
    features: int = 64
    dtype: str = "float32"
    layout: str = "NHWC"

    @nn.compact
    def __call__(self, img):
        dt = ENCODER_DTYPES[self.dtype]
        x = img.astype(jnp.float32)
        patches = conv_impl(self.impl) == "patches"
        nchw = self.layout == "NCHW" and not patches
        if nchw:
            x = jnp.swapaxes(jnp.swapaxes(x, -1, -2), -2, -3)  # (..., C, H, W)
        for k, c in enumerate(self.channels):
            init = _orth(math.sqrt(2.0))
            if patches:
                conv = PatchConv(c, (3, 3), (2, 2), kernel_init=init, dtype=dt, name=f"Conv_{k}")
            elif self.dtype == "float32" and self.layout == "NHWC":
                conv = nn.Conv(c, (3, 3), strides=(2, 2), padding="SAME", kernel_init=init, name=f"Conv_{k}")
            else:
                conv = XlaConv(c, (3, 3), (2, 2), kernel_init=init, dtype=dt, layout=self.layout, name=f"Conv_{k}")
            x = nn.relu(conv(x))
        if nchw:
            x = jnp.swapaxes(jnp.swapaxes(x, -3, -2), -2, -1)  # back to (..., H, W, C)
        x = x.reshape(x.shape[:-3] + (-1,))
        dense = nn.Dense(self.features, kernel_init=_orth(math.sqrt(2.0)), dtype=dt, param_dtype=jnp.float32)
        return nn.relu(dense(x.astype(dt))).astype(jnp.float32)


class _Trunk(nn.Module):
    hidden_sizes: Sequence[int]
    out: int
    activation: str
    out_scale: float
    encoder: EncoderConfig = EncoderConfig()

    @nn.compact
    def __call__(self, obs):
        if isinstance(obs, dict):
            x = obs["vector"]
            if "image" in obs:
                e = self.encoder
                enc = CNNEncoder(e.impl, e.channels, e.features, e.dtype, e.layout, name="CNNEncoder_0")
                x = jnp.concatenate([x, enc(obs["image"])], -1)
        else:
            x = obs
        return MLP(self.hidden_sizes, self.out, self.activation, self.out_scale)(x)


class Actor(nn.Module):
    """Normalised obs (..., D) or dict -> (mean (..., A), log_std (..., A)) of the raw action u."""

    action_size: int
    hidden_sizes: Sequence[int] = (64, 64)
    activation: str = "tanh"
    init_log_std: float = 0.0
    encoder: EncoderConfig = EncoderConfig()  # the image encoder of dict observations

    @nn.compact
    def __call__(self, obs):
        mean = _Trunk(self.hidden_sizes, self.action_size, self.activation, 0.01, self.encoder)(obs)
        log_std = self.param("log_std", nn.initializers.constant(self.init_log_std), (self.action_size,))
        return mean, jnp.broadcast_to(log_std, mean.shape)


class Critic(nn.Module):
    """Normalised obs (..., D) or dict -> value (...,)."""

    hidden_sizes: Sequence[int] = (64, 64)
    activation: str = "tanh"
    encoder: EncoderConfig = EncoderConfig()  # the image encoder of dict observations

    @nn.compact
    def __call__(self, obs):
        return _Trunk(self.hidden_sizes, 1, self.activation, 1.0, self.encoder)(obs)[..., 0]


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

"""ppo.encoder (networks.EncoderConfig): validation, the default equals the original CNN, and the
bf16 / NCHW / smaller variants compute the same function (up to bf16 rounding) or the stated size."""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrobot.agents import config as C
from jaxrobot.agents.ppo import networks as nets


@pytest.mark.parametrize("bad, match", [({"channels": ()}, "channels"), ({"channels": (8, 0)}, "channels"),
                                        ({"features": 0}, "features"), ({"dtype": "float16"}, "dtype"),
                                        ({"layout": "HWCN"}, "layout"), ({"impl": "fft"}, "impl")])
def test_bad_encoder_options_name_the_field(bad, match):
    with pytest.raises(ValueError, match=match):
        nets.EncoderConfig(**bad)


def test_encoder_section_of_a_training_config():
    spec = C.load(None, ["ppo.encoder.channels=[8,16]", "ppo.encoder.dtype=bfloat16"])
    assert spec.ppo.encoder == nets.EncoderConfig(channels=(8, 16), dtype="bfloat16")
    assert C.load(None).ppo.encoder == nets.EncoderConfig()
    with pytest.raises(C.ConfigError, match="layout"):
        C.load(None, ["ppo.encoder.layout=CHW"])


def _img():
    return jax.random.uniform(jax.random.PRNGKey(2), (3, 12, 16, 2))


def _np_cnn(p, img, channels):
    """The encoder in float64 numpy: SAME 3x3 stride-2 convs + ReLU, flatten (H, W, C), dense + ReLU."""
    x = np.asarray(img, np.float64)
    for k in range(len(channels)):
        w = np.asarray(p[f"Conv_{k}"]["kernel"], np.float64)
        b = np.asarray(p[f"Conv_{k}"]["bias"], np.float64)
        n, h, wd, _ = x.shape
        ho, wo = -(-h // 2), -(-wd // 2)
        ph, pw = max((ho - 1) * 2 + 3 - h, 0) // 2, max((wo - 1) * 2 + 3 - wd, 0) // 2
        out = np.zeros((n, ho, wo, w.shape[-1]))
        for i in range(ho):
            for j in range(wo):
                for a in range(3):
                    for c in range(3):
                        y, xx = i * 2 + a - ph, j * 2 + c - pw
                        if 0 <= y < h and 0 <= xx < wd:
                            out[:, i, j] += x[:, y, xx] @ w[a, c]
        x = np.maximum(out + b, 0.0)
    x = x.reshape(x.shape[0], -1)
    d = p["Dense_0"]
    return np.maximum(x @ np.asarray(d["kernel"], np.float64) + np.asarray(d["bias"], np.float64), 0.0)


@pytest.mark.parametrize("impl", [pytest.param("xla", marks=pytest.mark.slow), "patches"])
def test_variants_compute_the_reference_cnn(impl):
    img = _img()
    mods = {v: nets.CNNEncoder(impl=impl, channels=(6, 8), **kw) for v, kw in
            (("base", {}), ("nchw", {"layout": "NCHW"}), ("bf16", {"dtype": "bfloat16"}))}
    p = jax.jit(mods["base"].init)(jax.random.PRNGKey(0), img)
    for m in mods.values():  # one parameter layout for every variant
        assert jax.tree_util.tree_structure(jax.eval_shape(m.init, jax.random.PRNGKey(0), img)) == \
            jax.tree_util.tree_structure(p)
    out = jax.jit(lambda q, x: {v: m.apply(q, x) for v, m in mods.items()})(p, img)
    ref = _np_cnn(p["params"], img, (6, 8))
    np.testing.assert_allclose(np.asarray(out["base"]), ref, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(np.asarray(out["nchw"]), ref, rtol=1e-4, atol=1e-5)
    assert out["bf16"].dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(out["bf16"]), ref, rtol=5e-2, atol=5e-2 * float(np.abs(ref).max()))
    assert not np.allclose(np.asarray(out["bf16"]), ref, rtol=1e-6, atol=0)  # it did round to bf16
    n = sum(x.size for x in jax.tree_util.tree_leaves(p))
    assert n == (9 * 2 * 6 + 6) + (9 * 6 * 8 + 8) + (3 * 4 * 8 * 64 + 64)  # 12x16 -> 6x8 -> 3x4 cells, 64 features
    default = jax.eval_shape(nets.CNNEncoder(impl=impl).init, jax.random.PRNGKey(0), img)["params"]
    assert default["Conv_2"]["kernel"].shape == (3, 3, 32, 32) and default["Dense_0"]["kernel"].shape == (2 * 2 * 32, 64)


def test_actor_and_critic_take_the_encoder_and_default_params_are_unchanged():
    obs = {"vector": jnp.ones((5,)), "image": _img()[0]}
    p0 = jax.eval_shape(nets.Actor(2).init, jax.random.PRNGKey(0), obs)
    assert "CNNEncoder_0" in p0["params"]["_Trunk_0"]
    enc = nets.EncoderConfig(channels=(8,), features=16)
    p1 = jax.eval_shape(nets.Critic(encoder=enc).init, jax.random.PRNGKey(0), obs)
    assert p1["params"]["_Trunk_0"]["CNNEncoder_0"]["Dense_0"]["kernel"].shape == (6 * 8 * 8, 16)


def test_fast_pixel_config_differs_from_the_pixel_config_only_in_its_encoder():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "configs"
    fast = C.load(str(root / "slayo_pixels_fast_gpu.yaml"))
    base = C.load(str(root / "slayo_pixels_gpu.yaml"))
    assert fast.ppo.encoder == nets.EncoderConfig(channels=(8, 16, 16), dtype="bfloat16")
    assert base.ppo.encoder == nets.EncoderConfig()
    fr, br = dict(fast.raw["ppo"]), dict(base.raw["ppo"])
    fr.pop("encoder"), br.pop("encoder")
    assert fr == br and fast.raw["env"] == base.raw["env"] and fast.raw["run"] == base.raw["run"]

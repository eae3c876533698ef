"""The persistent compilation cache (on by default in the user cache folder) and the background
precompiler of training runs."""
from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrobot.agents import config as C
from jaxrobot.agents.loop import CACHE_ENV, compile_cache_dir, enable_compile_cache


def test_cache_folder_rules(monkeypatch, tmp_path):
    monkeypatch.delenv(CACHE_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert compile_cache_dir("auto") == str(tmp_path / "xdg" / "jaxrobot" / "xla")
    assert compile_cache_dir(True) == compile_cache_dir("auto")
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert compile_cache_dir("auto") == os.path.join(os.path.expanduser("~"), ".cache", "jaxrobot", "xla")
    for off in ("off", "", "OFF", "none", "0", False):
        assert compile_cache_dir(off) is None
    assert compile_cache_dir(str(tmp_path / "mine")) == str(tmp_path / "mine")
    monkeypatch.setenv(CACHE_ENV, "off")  # the environment variable turns the default off ...
    assert compile_cache_dir("auto") is None
    assert compile_cache_dir(str(tmp_path / "mine")) == str(tmp_path / "mine")  # ... not an explicit folder
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "env"))
    assert compile_cache_dir("auto") == str(tmp_path / "env")


def test_run_config_default_is_on_and_yaml_booleans_are_read():
    assert C.load(None).run["compile_cache"] == "auto"
    assert C.load(None, ["run.compile_cache=off"]).run["compile_cache"] == "off"  # YAML reads `off` as false
    assert C.load(None, ["run.compile_cache=on"]).run["compile_cache"] == "auto"
    assert C.load(None, ["run.compile_cache=/tmp/x"]).run["compile_cache"] == "/tmp/x"
    with pytest.raises(C.ConfigError, match="compile_cache"):
        C.load(None, ["run.compile_cache=3"])


def test_enabled_cache_writes_and_reuses_a_program(tmp_path):
    old = (jax.config.jax_compilation_cache_dir, jax.config.jax_persistent_cache_min_compile_time_secs,
           jax.config.jax_persistent_cache_min_entry_size_bytes)
    d = tmp_path / "xla"
    try:
        assert enable_compile_cache(str(d)) == str(d)
        assert jax.config.jax_persistent_cache_min_entry_size_bytes == 0
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)  # cache even this tiny program
        f = jax.jit(lambda x: jnp.cumsum(jnp.sin(x) * 3.25))
        np.testing.assert_allclose(np.asarray(f(jnp.arange(5.0))), np.cumsum(np.sin(np.arange(5.0)) * 3.25),
                                   rtol=1e-6)
        files = os.listdir(d)
        assert any(n.startswith("jit__lambda") for n in files), files
    finally:
        from jax.experimental.compilation_cache import compilation_cache as cc

        jax.config.update("jax_compilation_cache_dir", old[0])
        jax.config.update("jax_persistent_cache_min_compile_time_secs", old[1])
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", old[2])
        cc.reset_cache()


@pytest.mark.slow
def test_precompiled_run_and_evaluation_equal_the_jitted_ones():
    from _tiny_env import PointGoal
    from jaxrobot.agents.ppo import PPOConfig, evaluate, make_train
    from jaxrobot.agents.precompile import Precompiler, eval_signature

    cfg = PPOConfig(num_envs=8, rollout_length=8, num_minibatches=2, update_epochs=1, num_iterations=4,
                    hidden_sizes=(8,), episode_length=10)
    tr = make_train(cfg, PointGoal())
    sig = eval_signature(tr, 16)
    assert sig == (16, True)
    pre = Precompiler(tr, chunks=[2], eval_sigs=[sig])
    s_pre, m_pre = pre.run(tr.init(jax.random.PRNGKey(0)), 2)
    pre.wait()
    assert pre.error is None and set(pre.seconds) == {"train/2", "eval/16"}
    assert isinstance(tr.eval_cache[sig], jax.stages.Compiled)
    ev_pre = evaluate(tr, s_pre, jax.random.PRNGKey(5), num_episodes=16)
    s_jit, m_jit = tr.run(tr.init(jax.random.PRNGKey(0)), 2)
    for k in m_jit:
        np.testing.assert_array_equal(np.asarray(m_pre[k]), np.asarray(m_jit[k]), err_msg=k)
    tr.eval_cache.clear()
    assert evaluate(tr, s_jit, jax.random.PRNGKey(5), num_episodes=16) == ev_pre
    s3, _ = pre.run(s_pre, 1)  # a chunk length that was not precompiled: the ordinary jitted call
    assert int(s3.iteration) == 3


def test_xla_gpu_autotune_flag(monkeypatch):
    from jaxrobot.agents.loop import apply_xla_gpu_flags

    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_enable_fast_math=false")
    assert apply_xla_gpu_flags(-1) == "--xla_cpu_enable_fast_math=false"  # -1: untouched
    assert apply_xla_gpu_flags(0) == "--xla_cpu_enable_fast_math=false --xla_gpu_autotune_level=0"
    assert os.environ["XLA_FLAGS"].endswith("--xla_gpu_autotune_level=0")
    assert apply_xla_gpu_flags(2).count("autotune_level") == 1  # a level already named wins
    monkeypatch.delenv("XLA_FLAGS")
    assert apply_xla_gpu_flags(3) == "--xla_gpu_autotune_level=3"
    with pytest.raises(C.ConfigError, match="xla_gpu_autotune_level"):
        C.load(None, ["run.xla_gpu_autotune_level=7"])

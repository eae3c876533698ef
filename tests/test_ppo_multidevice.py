"""PPO on 4 (forced host) devices: the env batch is really sharded, training learns, and the result
matches a 1-device run of the same seed (same shuffle blocks) up to float reduction order."""
import json
import os
import subprocess
import sys
import textwrap

import pytest

_SCRIPT = textwrap.dedent(r"""
    import json, os, sys
    sys.path.insert(0, sys.argv[1])
    import jax, numpy as np
    from _tiny_env import PointGoal
    from jaxrobot.agents.ppo import PPOConfig, make_train, evaluate

    out = {"n_devices": jax.device_count()}
    cfg = PPOConfig(num_envs=32, rollout_length=32, num_minibatches=4, update_epochs=4, learning_rate=2e-3,
                    num_iterations=12, episode_length=40, hidden_sizes=(32, 32), shuffle_blocks=4)
    env = PointGoal()
    tr4 = make_train(cfg, env)                     # all 4 local devices
    tr1 = make_train(cfg, env, devices=jax.devices()[:1])
    key = jax.random.PRNGKey(0)
    s4 = tr4.init(key)
    leaf = s4.env_state.pipeline_state.pos
    out["env_devices"] = len(leaf.sharding.device_set)
    out["env_shard_shape"] = list(leaf.addressable_shards[0].data.shape)
    out["params_replicated"] = bool(jax.tree_util.tree_leaves(s4.params)[0].sharding.is_fully_replicated)
    s1 = tr1.init(key)
    s4, m4 = tr4.run(s4, 12)
    s1, m1 = tr1.run(s1, 12)
    leaf = s4.env_state.pipeline_state.pos
    out["env_devices_after"] = len(leaf.sharding.device_set)
    out["ret4"] = np.asarray(m4["mean_return"]).tolist()
    out["ret1"] = np.asarray(m1["mean_return"]).tolist()
    out["loss4"] = np.asarray(m4["policy_loss"]).tolist()
    out["loss1"] = np.asarray(m1["policy_loss"]).tolist()
    p4 = [np.asarray(x) for x in jax.tree_util.tree_leaves(s4.params)]
    p1 = [np.asarray(x) for x in jax.tree_util.tree_leaves(s1.params)]
    out["param_maxdiff"] = float(max(np.max(np.abs(a - b)) for a, b in zip(p4, p1)))
    out["param_scale"] = float(max(np.max(np.abs(a)) for a in p1))
    out["eval4"] = evaluate(tr4, s4, jax.random.PRNGKey(3), num_episodes=64)["mean_return"]
    out["eval1"] = evaluate(tr1, s1, jax.random.PRNGKey(3), num_episodes=64)["mean_return"]
    print("RESULT" + json.dumps(out))
""")


@pytest.mark.slow
def test_sharded_training_on_four_devices_learns_and_matches_one_device():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4", JAX_PLATFORMS="cpu")
    here = os.path.dirname(os.path.abspath(__file__))
    proc = subprocess.run([sys.executable, "-c", _SCRIPT, here], env=env, capture_output=True, text=True,
                          timeout=900, cwd=os.path.dirname(here))
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT")]
    assert proc.returncode == 0 and lines, proc.stderr[-3000:]
    r = json.loads(lines[-1][len("RESULT"):])
    assert r["n_devices"] == 4
    assert r["env_devices"] == 4 and r["env_devices_after"] == 4 and r["env_shard_shape"] == [8, 2]
    assert r["params_replicated"]
    import numpy as np
    ret4, ret1 = np.asarray(r["ret4"], float), np.asarray(r["ret1"], float)
    assert np.nanmean(ret4[-3:]) > np.nanmean(ret4[1:3]) + 2.0, ret4  # learns on 4 devices
    # same algorithm (same shuffle blocks): only float reduction order differs (measured ~3e-7 on CPU)
    assert r["param_maxdiff"] < 1e-4 * r["param_scale"], r["param_maxdiff"]
    np.testing.assert_allclose(r["loss4"], r["loss1"], rtol=1e-3, atol=1e-5)
    np.testing.assert_allclose(ret4, ret1, rtol=1e-4, atol=1e-4)
    assert abs(r["eval4"] - r["eval1"]) < 1e-3 * max(abs(r["eval1"]), 1.0), (r["eval4"], r["eval1"])

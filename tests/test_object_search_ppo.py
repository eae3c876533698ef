"""Learned vs hand-designed search: the ObjectSearch PPO configs, loading a PPO run's
checkpoint into `jaxrobot experiment informed-search` (`ppo_run`), and the PPO entry's metrics against
an independent count from the raw per-step env outputs of the same episodes."""
import os
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml

from jaxrobot.agents import config as C
from jaxrobot.agents import runner
from jaxrobot.agents.config import ConfigError
from jaxrobot.experiments import informed_search as IS
from jaxrobot.experiments._common import mean_ci, parse_config

ROOT = Path(__file__).resolve().parents[1]

# a small ObjectSearch (coarse sensors: short compiles) for the run written by the test
TINY_ENV = {"name": "ObjectSearch", "bank_size": 2, "bank_seed": 5, "episode_length": 16, "camera_width": 16,
            "camera_height": 12, "seam_rays": 8, "coverage_rays": 4, "lidar_beams": 16, "obs_lidar": 8,
            "camera_max_boxes": 6, "camera_max_objects": 4, "w_fp": 0.1}
TINY_PPO = {"num_envs": 2, "rollout_length": 4, "num_minibatches": 1, "update_epochs": 1, "num_iterations": 3,
            "hidden_sizes": [16, 16]}


def _write_run(path: str, env: dict = TINY_ENV):
    """A `jaxrobot train` run directory (config.yaml + one checkpoint at iteration 3) whose actor is the
    initial one plus N(0, 0.5) noise (a deterministic policy that moves and classifies); returns
    (spec, saved TrainState, initial TrainState)."""
    spec = C.validate({"env": dict(env), "ppo": dict(TINY_PPO),
                       "run": {"progress": False, "tensorboard": False, "video": False, "plots": False}})
    os.makedirs(path)
    with open(os.path.join(path, "config.yaml"), "w") as f:
        yaml.safe_dump(runner.jsonable(spec.raw), f, sort_keys=False)
    _, _, trainer = runner.build(spec)
    init = jax.device_get(trainer.init(jax.random.PRNGKey(spec.run["seed"])))
    leaves, tree = jax.tree_util.tree_flatten(init.params["actor"])
    keys = jax.random.split(jax.random.PRNGKey(7), len(leaves))
    noisy = [x + 0.5 * jax.random.normal(k, x.shape, x.dtype) for x, k in zip(leaves, keys)]
    saved = init.replace(params={**init.params, "actor": jax.tree_util.tree_unflatten(tree, noisy)},
                         iteration=jnp.int32(3))
    mngr = runner.checkpointer(path, 2)
    runner.save_checkpoint(mngr, saved, {"iteration": 3, "wall_s": 0.0, "env_steps": 24})
    mngr.wait_until_finished()
    return spec, saved, init


def _same(a, b):
    fa, fb = jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)
    return len(fa) == len(fb) and all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in zip(fa, fb))


def _independent_counts(env, pol, keys, world_ids, steps: int) -> dict:
    """Per-run counts (runs,) from the raw step outputs, not from the env's counters: correct and false
    positives decoded from the reward (w_correct 1, w_fp 0.1: r = new - 0.1 fp, new, fp in 0..3),
    classifications = steps with the trigger > 0 while not busy, viewpoints recomputed from the
    poses / pans before each such step (moved > vp_min_move or gaze turned > vp_min_turn)."""
    from jaxrobot.agents.baselines.runner import env_fns

    c = env.config
    assert (c.w_correct, c.w_fp, c.step_penalty) == (1.0, 0.1, 0.0)
    reset, step = env_fns(env, True)  # the experiment's own compiled env (same results, no recompile)
    act = jax.jit(jax.vmap(lambda o: pol.trainer.policy(pol.policy_params, o, None, deterministic=True)))
    k_reset = jax.vmap(lambda k: jax.random.split(k, 3))(keys)[:, 0]
    st = reset(k_reset, {"world_id": jnp.asarray(world_ids, jnp.int32)})
    start = np.asarray(st.pipeline_state.robot.pose)
    n = len(world_ids)
    correct, fp, cls, vp = (np.zeros(n) for _ in range(4))
    last = np.full((n, 3), 1e6)
    for _ in range(steps):
        ps = st.pipeline_state
        pose, pan, busy = np.asarray(ps.robot.pose, np.float64), np.asarray(ps.pan, np.float64), np.asarray(ps.busy)
        done = np.asarray(st.done) > 0
        a = act(st.obs)
        st = step(st, a)
        trig = (np.asarray(a)[:, 3] > 0) & (busy == 0) & ~done
        r = np.where(done, 0.0, np.asarray(st.reward, np.float64))
        new = np.round(r + 0.15)
        correct += new
        fp += np.round((new - r) / 0.1)
        gaze = pose[:, 2] + pan
        moved = np.hypot(pose[:, 0] - last[:, 0], pose[:, 1] - last[:, 1])
        turned = np.abs((gaze - last[:, 2] + np.pi) % (2 * np.pi) - np.pi)
        vp += trig & ((moved > c.vp_min_move) | (turned > c.vp_min_turn))
        cls += trig
        last = np.where(trig[:, None], np.stack([pose[:, 0], pose[:, 1], gaze], -1), last)
    return {"correct": correct, "false_positives": fp, "classifications": cls, "viewpoints": vp, "start": start}


@pytest.mark.slow
def test_ppo_entry_matches_an_independent_count(tmp_path):
    run_dir = str(tmp_path / "run")
    spec, saved, init = _write_run(run_dir)
    cfg = parse_config(IS.InformedSearchConfig, None,
                       ["runs=3", "batch=2", "time_budget=6", "bank_seed=1000", "figures=false",
                        f"ppo_run={run_dir}", "policies=[uninformed]", "reactive_period=1.0"])
    assert cfg.names() == ("uninformed", "ppo")
    res, extra = IS.run_experiment(cfg, log=lambda *a: None)
    env = extra["env"]
    # the env is the run's (sensors, reward) on the experiment's bank
    assert env.config.camera_width == 16 and env.config.w_fp == 0.1 and env.config.episode_length == 16
    assert env.config.bank_size == 3 and env.config.bank_seed == 1000
    assert res["policies"] == ["uninformed", "ppo"]
    # the checkpoint restored bit for bit (not the initialisation)
    pol = extra["ppo"]["ppo"]
    assert _same(pol.policy_params, jax.device_get(saved.policy_params)) and pol.iteration == 3
    assert not _same(pol.policy_params, jax.device_get(init.policy_params))
    r = res["ppo"]
    assert (r["iteration"], r["env_steps"], r["deterministic"], r["episode_s"]) == (3, 24, True, 4.0)
    steps, budget = res["steps"], res["time_budget_s"]
    assert steps == 24 and budget == pytest.approx(6.0)
    keys = jax.random.split(jax.random.PRNGKey(cfg.seed), cfg.runs)
    # in the experiment's batches of 2 (the last padded with run 2) so the compiled env is reused
    parts = [_independent_counts(env, pol, keys[np.asarray(ids)], ids, steps) for ids in ([0, 1], [2, 2])]
    ind = {k: np.concatenate([parts[0][k], parts[1][k][:1]]) for k in parts[0]}
    per = r["per_run"]
    for k in ("correct", "false_positives", "classifications", "viewpoints"):
        np.testing.assert_array_equal(per[k], ind[k], err_msg=k)
    assert ind["classifications"].sum() >= 2  # the policy does classify: the counts are not all trivially 0
    assert r["correct_per_run"] == mean_ci(ind["correct"])
    assert r["false_positives_per_run"] == mean_ci(ind["false_positives"])
    assert r["viewpoints_per_s"] == mean_ci(ind["viewpoints"] / budget)
    has = ind["viewpoints"] > 0
    assert r["correct_per_viewpoint"] == mean_ci(ind["correct"][has] / ind["viewpoints"][has])
    assert r["correct_per_viewpoint_pooled"] == pytest.approx(ind["correct"].sum() / max(ind["viewpoints"].sum(), 1))
    # same worlds and starts for every policy: the paths of all policies start in the same poses
    p0 = {name: extra["paths"][name][0] for name in res["policies"]}
    starts = ind["start"]
    assert len({tuple(np.round(s[:2], 3)) for s in starts}) == cfg.runs  # three different apartments / starts
    for name, p in p0.items():
        assert np.all(np.hypot(*(p[:, :2] - starts[:, :2]).T) <= env.config.max_speed * env.config.dt + 1e-5), name
    # the figures accept the PPO entries
    IS._figures(res, extra, str(tmp_path))
    assert os.path.getsize(tmp_path / "metrics.png") > 1000


@pytest.mark.slow
def test_ppo_run_errors_name_the_problem(tmp_path):
    with pytest.raises(ConfigError, match="ppo_run"):
        parse_config(IS.InformedSearchConfig, None, ["policies=[informed, ppo]"])
    with pytest.raises(ConfigError, match="walk"):
        parse_config(IS.InformedSearchConfig, None, ["policies=[informed, walk]"])
    with pytest.raises(ConfigError, match="twice"):
        parse_config(IS.InformedSearchConfig, None, ["policies=[informed, informed]"])
    with pytest.raises(ConfigError, match="no/such/run"):
        parse_config(IS.InformedSearchConfig, None, ["ppo_run=no/such/run"])
    from jaxrobot.experiments._ppo import load_ppo

    (tmp_path / "empty").mkdir()
    with pytest.raises(ConfigError, match="config.yaml"):
        load_ppo(str(tmp_path / "empty"))
    tm = tmp_path / "tmaze"
    tm.mkdir()
    (tm / "config.yaml").write_text(yaml.safe_dump({"env": {"name": "TMazeSearch"}}))
    with pytest.raises(ConfigError, match="TMazeSearch"):
        load_ppo(str(tm))
    nock = tmp_path / "nock"
    nock.mkdir()
    (nock / "config.yaml").write_text(yaml.safe_dump({"env": dict(TINY_ENV), "ppo": dict(TINY_PPO)}))
    with pytest.raises(ConfigError, match="no checkpoint"):
        load_ppo(str(nock))


def test_obs_mismatch_is_an_error(tmp_path):
    """An env_set that changes the observation layout cannot feed the trained policy."""
    from jaxrobot.envs import make
    from jaxrobot.experiments._ppo import PPOPolicy, check_obs

    env = make("ObjectSearch", bank_size=1, obs_lidar=8, lidar_beams=16)
    pol = PPOPolicy(None, None, {}, 0, 0, "DIR", env.observation_size + 1)
    with pytest.raises(ConfigError, match="observation"):
        check_obs(pol, env)
    check_obs(pol._replace(obs_size=env.observation_size), env)


@pytest.mark.parametrize("name", ["object_search", "object_search_gpu"])
def test_shipped_configs(name):
    path = ROOT / "configs" / f"{name}.yaml"
    assert path.read_text() == C.packaged_config(name)
    spec = C.load(str(path))
    assert spec.env_name == "ObjectSearch"
    from jaxrobot.envs.registry import coerce_overrides, default_config
    from jaxrobot.envs.base import apply_overrides

    ecfg = apply_overrides(default_config("ObjectSearch"), coerce_overrides(spec.env_overrides), "test")
    # an episode is the informed-search budget of the matching experiment config
    budget = IS.InformedSearchConfig().time_budget if name == "object_search" else parse_config(
        IS.InformedSearchConfig, str(ROOT / "configs" / "informed_search_gpu.yaml"), []).time_budget
    assert ecfg.episode_length * ecfg.dt == pytest.approx(budget)
    # training worlds are not the experiment's apartments
    assert ecfg.bank_seed != IS.InformedSearchConfig().bank_seed
    if name == "object_search_gpu":
        assert spec.ppo.num_envs >= 1024
    else:
        assert spec.ppo.num_envs * spec.ppo.rollout_length * spec.ppo.num_iterations <= 100_000
    with pytest.raises(ConfigError, match="bogus"):
        C.load(str(path), ["env.bogus=1"])
    with pytest.raises(ConfigError, match="w_fp"):
        C.load(str(path), ["env.w_fp=-1"])
    with pytest.raises(ConfigError, match="num_envz"):
        C.load(str(path), ["ppo.num_envz=4"])

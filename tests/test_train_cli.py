"""`jaxrobot train` / `jaxrobot eval`: config schema errors, the run directory, eval.json, resume
after a kill, corrupt checkpoints, and sweeps."""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from jaxrobot.agents import config as C
from jaxrobot.agents import runner

TINY = ["env.episode_length=40", "ppo.num_envs=16", "ppo.rollout_length=8", "ppo.num_minibatches=2",
        "ppo.update_epochs=1", "ppo.hidden_sizes=[16,16]", "run.eval_episodes=16", "run.video=false",
        "run.tensorboard=false", "run.progress=false", "run.plots=false"]


# ---------------------------------------------------------------------------------------- schema
def test_packaged_default_validates():
    spec = C.load(None)
    assert spec.env_name == "TMazeSearch"
    assert spec.ppo.num_envs >= 1 and spec.sweep is None


@pytest.mark.parametrize("sets, needle", [
    (["bogus.x=1"], "unknown section"),
    (["ppo.learning_rat=1e-3"], "learning_rat"),
    (["run.sed=3"], "sed"),
    (["env.episode_lenght=10"], "episode_lenght"),
    (["env.name=NoSuchEnv"], "NoSuchEnv"),
    (["ppo.num_envs=abc"], "num_envs"),
    (["ppo.num_envs=0"], "num_envs"),
    (["ppo.learning_rate=-1"], "learning_rate"),
    (["ppo.optimizer=sgd"], "optimizer"),
    (["run.eval_episodes=0"], "eval_episodes"),
    (["run.video=3"], "run.video"),
    (["env.lidar_max_range=-2"], "lidar_max_range"),
    (["ppo.episode_length=10"], "env.episode_length"),
    (["ppo.out_of_step=3"], "ppo.out_of_step"),
    (["run.eval_every=-1"], "run.eval_every"),
    (["run.eval_every_episodes=63"], "run.eval_every_episodes"),
])
def test_bad_config_errors_name_the_key(sets, needle):
    with pytest.raises(C.ConfigError, match=needle):
        C.load(None, sets)


def test_set_parses_dotted_yaml_values():
    spec = C.load(None, ["ppo.learning_rate=1e-3", "ppo.hidden_sizes=[8, 4]", "env.episode_length=77",
                         "run.video=false"])
    assert spec.ppo.learning_rate == pytest.approx(1e-3)
    assert spec.ppo.hidden_sizes == (8, 4)
    assert spec.env_overrides["episode_length"] == 77 and spec.run["video"] is False
    assert C.load(None).ppo.out_of_step is True  # training starts its episodes out of step by default
    assert C.load(None, ["ppo.out_of_step=false"]).raw["ppo"]["out_of_step"] is False
    with pytest.raises(C.ConfigError, match="key=value"):
        C.apply_sets({}, ["novalue"])


def test_missing_and_broken_config_files(tmp_path):
    with pytest.raises(C.ConfigError, match="not found"):
        C.load(str(tmp_path / "nope.yaml"))
    bad = tmp_path / "bad.yaml"
    bad.write_text("ppo: [unclosed\n")
    with pytest.raises(C.ConfigError, match="not valid YAML"):
        C.load(str(bad))


# ---------------------------------------------------------------------------------------- runs
def _final_params(out):
    import jax

    spec = runner.load_run(str(out))
    env, ppo, trainer = runner.build(spec)
    ck = runner.checkpointer(str(out), 2)
    state, meta = runner.restore_checkpoint(ck, trainer.init(jax.random.PRNGKey(0)), str(out))
    return meta, jax.tree_util.tree_leaves(jax.device_get(state.params))


@pytest.mark.slow
def test_train_writes_run_dir_and_resume_matches_uninterrupted(tmp_path):
    sets = TINY + ["ppo.num_iterations=4", "run.chunk_iterations=1", "run.eval_every=2", "run.eval_every_episodes=64"]
    a = tmp_path / "a"
    os.makedirs(a)  # an existing empty directory is accepted
    progress = []
    res = runner.train_run(C.load(None, sets), str(a), log=lambda *x: None,
                           progress_fn=lambda step, m: progress.append((step, m)))
    # Brax-style progress_fn(env steps, last metrics) once per chunk
    assert [s for s, _ in progress] == [i * 16 * 8 for i in (1, 2, 3, 4)]
    assert all(isinstance(m["mean_reward"], float) for _, m in progress)
    for k in ("success_rate", "mean_return", "mean_episode_length", "episode_length", "env_steps", "wall_s",
              "env_steps_per_s"):
        assert k in res
    on_disk = json.loads((a / "eval.json").read_text())
    assert on_disk["env_steps"] == 4 * 16 * 8 and on_disk["episode_length"] == 40
    rows = [json.loads(x) for x in (a / "metrics.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in rows] == [1, 2, 3, 4]
    assert [r["mean_reward"] for r in rows] == [m["mean_reward"] for _, m in progress]
    # a fresh-episode evaluation at iteration 2 (not at 4: eval.json is the last point), every row
    # says how many training episodes its rates rest on
    assert [r.get("eval_episodes") for r in rows] == [None, 64, None, None]
    assert 0 <= rows[1]["eval_success_rate"] <= 1 and rows[1]["eval_mean_episode_length"] <= 40
    assert all(r["train_episodes"] == r["episodes"] for r in rows)
    assert on_disk["eval_curve_s"] > 0 and on_disk["train_wall_s"] + on_disk["eval_curve_s"] <= on_disk["wall_s"]
    # the recorded config is the fully resolved one and reads back equal
    again = runner.load_run(str(a))
    spec = C.load(None, sets)
    assert again.raw == spec.raw and again.env_config == spec.env_config and again.ppo == spec.ppo
    # interrupted after 2 chunks, then resumed
    b = tmp_path / "b"
    out = runner.train_run(C.load(None, sets + ["run.stop_after_chunks=2"]), str(b), log=lambda *x: None)
    assert out == {"stopped_at_iteration": 2}
    assert not (b / "eval.json").exists()
    runner.train_run(runner.load_run(str(b)), str(b), resume=True, log=lambda *x: None)
    ma, pa = _final_params(a)
    mb, pb = _final_params(b)
    assert ma["iteration"] == mb["iteration"] == 4
    for x, y in zip(pa, pb):
        np.testing.assert_array_equal(x, y)
    rows_b = [json.loads(x) for x in (b / "metrics.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in rows_b] == [1, 2, 3, 4]
    # a non-empty --out without --resume is refused; nothing is touched
    with pytest.raises(runner.RunError, match="not empty"):
        runner.train_run(C.load(None, sets), str(a), log=lambda *x: None)
    assert (a / "eval.json").exists()
    # jaxrobot eval --run DIR on fresh episodes
    ev = runner.eval_run(str(a), episodes=8, seed=3, log=lambda *x: None)
    assert ev["iteration"] == 4 and 0 <= ev["success_rate"] <= 1 and (a / "eval_3.json").exists()


@pytest.mark.slow
def test_corrupt_checkpoint_is_a_clear_error(tmp_path):
    d = tmp_path / "c"
    runner.train_run(C.load(None, TINY + ["ppo.num_iterations=1"]), str(d), log=lambda *x: None)
    ck = d / "checkpoints"
    steps = [p for p in ck.iterdir() if p.name.isdigit()]
    assert steps
    for p in steps[0].rglob("*"):
        if p.is_file() and p.stat().st_size > 0 and "meta" not in str(p):
            p.write_bytes(b"garbage")
    with pytest.raises(runner.RunError, match="unreadable"):
        runner.eval_run(str(d), episodes=4, log=lambda *x: None)
    assert steps[0].exists()  # left untouched


@pytest.mark.slow
def test_cli_kill_and_resume_subprocess(tmp_path):
    """A real SIGKILL in the middle of `jaxrobot train`, then `--resume`, from another directory."""
    out = tmp_path / "run"
    args = [sys.executable, "-m", "jaxrobot.cli", "train", "--out", str(out)]
    sets = sum((["--set", s] for s in TINY + ["ppo.num_iterations=12", "run.chunk_iterations=1"]), [])
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    p = subprocess.Popen(args + sets, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    t0 = time.time()
    while time.time() - t0 < 240:
        ck = out / "checkpoints"
        if ck.exists() and any(x.name.isdigit() and int(x.name) >= 2 for x in ck.iterdir()):
            break
        if p.poll() is not None:
            break
        time.sleep(0.2)
    killed = p.poll() is None
    if killed:
        p.send_signal(signal.SIGKILL)
    p.wait()
    assert killed, "training finished before it could be killed; make the run longer"
    assert not (out / "eval.json").exists()
    r = subprocess.run(args + ["--resume"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    ev = json.loads((out / "eval.json").read_text())
    assert ev["env_steps"] == 12 * 16 * 8
    rows = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in rows] == list(range(1, 13))


def test_cli_errors_exit_cleanly(tmp_path):
    from jaxrobot import cli

    with pytest.raises(SystemExit, match="learning_rat"):
        cli.main(["train", "--out", str(tmp_path / "x"), "--set", "ppo.learning_rat=1"])
    with pytest.raises(SystemExit, match="not a run directory"):
        cli.main(["eval", "--run", str(tmp_path)])


@pytest.mark.slow
def test_sweep_trains_settings_x_seeds_in_one_program(tmp_path):
    """The ablation path: 2 settings x 2 seeds vmapped; outputs, and each run equals its solo run."""

    from jaxrobot.agents import sweep as S

    sets = TINY + ["ppo.num_iterations=2", "run.chunk_iterations=1", "run.eval_episodes=8",
                   "sweep.seeds=2", "sweep.settings={a: {exp: 1.0, yolo: 0.0}, b: {exp: 0.0, yolo: 1.0, learning_rate: 1.0e-9}}"]
    spec = C.load(None, sets)
    res = runner.train_run(spec, str(tmp_path / "sw"), log=lambda *x: None)
    assert res["settings"] == ["a", "b"] and res["seeds"] == 2
    for f in ("curves_reward.png", "curves_episode_length.png", "final_eval.png", "ablation.md", "sweep_eval.json"):
        assert (tmp_path / "sw" / f).is_file(), f
    assert len(res["per_run"]["success_rate"]) == 4
    prov = json.loads((tmp_path / "sw" / "sweep_eval.json").read_text())["provenance"]  # commit, device, command, date
    assert prov["device"].startswith(("cpu", "TFRT_CPU", "cuda")) and prov["date"].endswith("Z")
    assert runner.load_run(str(tmp_path / "sw")).raw == spec.raw  # the recorded config reads back equal
    s = res["summary"]["a"]["mean_return"]
    assert s["ci_low"] <= s["mean"] <= s["ci_high"]
    # setting b's learning rate (a vmapped hyperparameter) is ~0: its policy never moves, a's does
    import json as _json

    rows = [_json.loads(x) for x in (tmp_path / "sw" / "metrics.jsonl").read_text().splitlines()]
    kl = {n: max(abs(r["approx_kl"]) for r in rows if r["setting"] == n and r["iteration"] == 2) for n in "ab"}
    assert kl["a"] > 0 and kl["b"] < 1e-3 * kl["a"], kl
    table = (tmp_path / "sw" / "ablation.md").read_text()
    assert "| a |" in table and "| b |" in table
    # bootstrap interval sanity against a known case
    m, lo, hi = S.bootstrap_ci(np.array([1.0, 2.0, 3.0, 4.0]))
    assert m == 2.5 and 1.0 <= lo < 2.5 < hi <= 4.0
    with pytest.raises(C.ConfigError, match="sweep.settings.a"):
        C.load(None, TINY + ["sweep.settings={a: {bogus: 1}}"])
    with pytest.raises(C.ConfigError, match="sweep.settings.a.gamma"):
        C.load(None, TINY + ["sweep.settings={a: {gamma: 1.5}}"])


@pytest.mark.parametrize("name", ["slayo_tmaze", "slayo_gpu", "slayo_paper", "slayo_ablation", "slayo_pixels",
                                  "slayo_pixels_gpu"])
def test_shipped_configs_validate_and_match_the_packaged_copies(name):
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    spec = C.load(str(root / "configs" / f"{name}.yaml"))
    assert spec.env_name == "TMazeSearch"
    assert (root / "configs" / f"{name}.yaml").read_text() == C.packaged_config(name)
    if name == "slayo_ablation":
        assert spec.sweep["seeds"] >= 16
        assert {n.split("@")[0] for n in spec.sweep["settings"]} == {"r_exp", "r_yolo", "r_yolo+r_exp"}


def test_compile_estimate_and_compile_cache(tmp_path):
    import jax

    from jaxrobot.agents.loop import RunError, compile_estimate, enable_compile_cache
    # first chunk 10 it. in 25 s, later ones a median 2 s / 10 it.: 23 s of compiling; a short last chunk is ignored
    assert compile_estimate([(10, 25.0), (10, 2.0), (10, 2.2), (10, 2.0), (3, 9.0)]) == pytest.approx(25.0 - 2.0)
    assert compile_estimate([(10, 25.0)]) is None and compile_estimate([]) is None
    assert compile_estimate([(10, 1.0), (10, 2.0)]) == 0.0  # never negative
    old = jax.config.jax_compilation_cache_dir
    try:
        assert enable_compile_cache("") is None
        d = enable_compile_cache(str(tmp_path / "xla"))
        assert d == str(tmp_path / "xla") and (tmp_path / "xla").is_dir()
        assert jax.config.jax_compilation_cache_dir == d
        (tmp_path / "file").write_text("x")
        with pytest.raises(RunError, match="run.compile_cache"):
            enable_compile_cache(str(tmp_path / "file" / "sub"))
    finally:
        jax.config.update("jax_compilation_cache_dir", old)

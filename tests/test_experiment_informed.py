"""`jaxrobot experiment informed-search` with a tiny config: the contract keys of results.json, their
consistency with the per-run counts, the figures, the packaged GPU config and config errors."""
import json
import os

import numpy as np
import pytest

from jaxrobot.agents.config import ConfigError
from jaxrobot.experiments import run
from jaxrobot.experiments._common import parse_config
from jaxrobot.envs.object_search import ObjectSearch
from jaxrobot.experiments.informed_search import InformedSearchConfig, recognition_sweep
from test_object_search import CFG, room_world

KEYS = ("correct_per_run", "false_positives_per_run", "viewpoints_per_s", "correct_per_viewpoint")


@pytest.mark.slow
def test_tiny_experiment(tmp_path):
    out = str(tmp_path / "out")
    rc = run("informed-search", None, out, ["runs=2", "batch=2", "time_budget=6", "reactive_period=1.0"])
    assert rc == 0
    res = json.load(open(os.path.join(out, "results.json")))
    assert res["runs"] == 2 and isinstance(res["runs"], int)
    budget = res["time_budget_s"]
    assert budget == pytest.approx(6.0)
    for name in ("informed", "uninformed"):
        r = res[name]
        for k in KEYS + ("viewpoints_per_run",):
            assert set(r[k]) == {"mean", "ci95"} and len(r[k]["ci95"]) == 2
        per = r["per_run"]
        vp = np.asarray(per["viewpoints"], float)
        assert len(vp) == 2
        assert r["correct_per_run"]["mean"] == pytest.approx(np.mean(per["correct"]))
        assert r["false_positives_per_run"]["mean"] == pytest.approx(np.mean(per["false_positives"]))
        assert r["viewpoints_per_s"]["mean"] == pytest.approx(np.mean(vp) / budget)
        lo, hi = r["correct_per_run"]["ci95"]
        assert lo <= r["correct_per_run"]["mean"] <= hi
        assert all(0 <= c <= 3 for c in per["correct"])
        assert all(v <= c for v, c in zip(per["viewpoints"], per["classifications"]))
    # the reactive baseline classifies every ~1 s of wandering + turn + 2 s classification: > 0 in 6 s
    assert sum(res["uninformed"]["per_run"]["classifications"]) >= 1
    for f in ("metrics.png", "example_run.png"):
        assert os.path.getsize(os.path.join(out, f)) > 1000


def test_gpu_config_loads_and_errors():
    here = os.path.dirname(os.path.dirname(__file__))
    cfg = parse_config(InformedSearchConfig, os.path.join(here, "configs", "informed_search_gpu.yaml"), [])
    assert cfg.runs >= 1000 and cfg.rollout_mode == "scan"
    with pytest.raises(ConfigError, match="rollout_mode"):
        parse_config(InformedSearchConfig, None, ["rollout_mode=fast"])
    with pytest.raises(ConfigError, match="unknown"):
        parse_config(InformedSearchConfig, None, ["runz=3"])
    with pytest.raises(ConfigError, match="runs"):
        parse_config(InformedSearchConfig, None, ["runs=0"])


@pytest.mark.slow
def test_recognition_sweep_expected_outcomes_hand_computed():
    """Replay of recorded views: two classifications of the target (p = p_max, n >> n_scale, d << d_half)
    give E[correct] = 1 - (1 - p_max)^2, one of the look-alike E[false positives] = fp_rate."""
    env = ObjectSearch.from_world(CFG, room_world(), [[1.5, 1.5, 0.0]], obj_class=[0, -1, -1, -1],
                                  obj_like=[-1, 0, -1, -1])
    m = 4
    n = np.zeros((4, 1, m), np.float32)
    n[0, 0, 0] = n[1, 0, 0] = 30.0  # frames after steps 0 and 1 show the target, after step 2 the look-alike
    n[2, 0, 1] = 30.0
    rec = {"classifications": np.array([[0], [1], [2], [3]], np.float32), "n": n,
           "d": np.where(n > 0, 2.0, 0.0).astype(np.float32), "a": np.zeros((4, 1, m), np.float32),
           "pose": np.tile(np.array([1.5, 1.5, 0.0], np.float32), (4, 1, 1)),
           "viewpoints": np.zeros((4, 1), np.float32)}
    grid = {"p_max": np.array([0.5, 0.8]), "fp_rate": np.array([0.3, 0.6])}
    out = recognition_sweep(env, rec, np.array([0]), grid)
    np.testing.assert_allclose(out["correct"][:, 0], [1 - 0.5 ** 2, 1 - 0.2 ** 2], rtol=1e-5)
    np.testing.assert_allclose(out["false_positives"][:, 0], [0.3, 0.6], rtol=1e-5)


def test_sweep_config_errors():
    with pytest.raises(ConfigError, match="sweep needs search_mode=shared"):
        parse_config(InformedSearchConfig, None, ["sweep=true"])
    with pytest.raises(ConfigError, match="search_mode"):
        parse_config(InformedSearchConfig, None, ["search_mode=all"])
    cfg = parse_config(InformedSearchConfig, None, ["sweep=true", "search_mode=shared", "fusion=false"])
    assert cfg.sweep and cfg.runs == 30

"""`jaxrobot experiment curious-george` with a tiny config: the contract keys, the view metrics."""
import json
import math
import os

import numpy as np
import pytest

from jaxrobot.agents.config import ConfigError
from jaxrobot.experiments import curious_george as cg


def test_view_metrics_from_records():
    # 6 steps; views at steps 1 and 4 (counter increments); object 0 in both frames, object 1 in one
    cls = np.array([0, 1, 1, 1, 2, 2])
    pose = np.array([[1, 0, 0], [2, 0, 0], [2, 0, 0], [0, 1, 0], [0, 2, 0], [0, 2, 0]], np.float64)
    px = np.zeros((6, 4), int)
    px[1] = [10, 0, 3, 50]
    px[4] = [6, 9, 0, 0]
    obj = np.array([[0.0, 0.0], [0.0, 0.0], [5.0, 5.0], [1.0, 1.0]])
    views, spread = cg.view_metrics(cls, pose, px, obj, min_pixels=4)
    np.testing.assert_array_equal(views, [2, 1, 0])  # object 2 had 3 < 4 pixels; slot 3 is no target
    assert spread[0] == pytest.approx(90.0, abs=1e-3)  # seen from the east (step 1) and north (step 4)
    assert spread[1] == 0.0 and math.isnan(spread[2])


def test_config_errors():
    with pytest.raises(ConfigError, match="unknown key"):
        cg.main(None, None, ["nope=1"])
    with pytest.raises(ConfigError, match="time_budget"):
        cg.main(None, None, ["time_budget=0"])
    with pytest.raises(ConfigError, match="variants"):
        cg.main(None, None, ["variants=[attention, nope]"])
    with pytest.raises(ConfigError, match="fovea_hfovs"):
        cg.main(None, None, ["fovea_hfovs=[4.0]"])


def test_gpu_config_loads():
    path = os.path.join(os.path.dirname(cg.__file__), "..", "..", "configs", "curious_george_gpu.yaml")
    cfg = cg.parse_config(cg.CuriousGeorgeConfig, path, [])
    assert cfg.runs >= 1000 and cfg.runs % cfg.batch == 0


@pytest.mark.slow
def test_tiny_experiment_writes_contract(tmp_path):
    out = tmp_path / "cg"
    rc = cg.main(None, str(out), ["runs=2", "batch=2", "time_budget=3.0", "saliency_reps=1",
                                  "frontier_view_period=1.0", "plan_every=4"])
    assert rc == 0
    r = json.loads((out / "results.json").read_text())
    assert r["runs"] == 2 and r["steps"] == 12
    assert r["variants"] == list(cg.VARIANTS)
    for name in cg.VARIANTS:
        for k in ("objects_found_per_run", "views_per_object", "view_angle_spread_deg"):
            m = r[name][k]
            assert set(m) == {"mean", "ci95"} and len(m["ci95"]) == 2
            assert m["ci95"][0] <= m["mean"] + 1e-9 <= m["ci95"][1] + 2e-9
        assert 0 <= r[name]["objects_found_per_run"]["mean"] <= 3
        assert r[name]["saliency_ms_per_frame"] > 0
        # the per-run numbers are the ones summarised
        assert r[name]["objects_found_per_run"]["mean"] == pytest.approx(np.mean(r[name]["per_run"]["objects_found"]))
        assert r[name]["views_per_object"]["mean"] == pytest.approx(np.mean(r[name]["per_run"]["views_per_object"]))
    assert r["saliency_ms_per_frame"] > 0
    # the frontier baseline views every second: 3 s budget, 2 s per classification -> 2 views each run
    assert r["frontier"]["classifications_per_run"]["mean"] == pytest.approx(2.0)
    assert sorted(p.name for p in out.glob("*.png")) == ["example_run.png", "metrics.png"]

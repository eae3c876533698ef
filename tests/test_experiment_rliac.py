"""`jaxrobot experiment rliac` end to end with a tiny config (rooms graph, small camera, few runs):
the results.json contract, the untrained learner's error (1 on an evaluation set where every frame
shows objects and nothing is predicted), the error falling for every strategy, area shares, figures;
the Fig. 3 proposals entry; the sliding-window shares against a hand count; config errors."""
from __future__ import annotations

import json
import os

import numpy as np
import pytest

from jaxrobot.agents.config import ConfigError
from jaxrobot.config import UnknownKeyError, build
from jaxrobot.experiments import rliac as X
from jaxrobot.experiments._common import parse_config

TINY = ["runs=2", "duration_s=240", "eval_every=40", "sim.regions=rooms", "sim.num_orientations=2", "eval_set=objects",
        "sim.frames_per_region=3", "eval_frames=6", "sim.camera_width=32", "sim.camera_height=24",
        "eval_min_object_px=8", "sim.random_features=64", "sim.memory=1024", "sim.samples_per_learn=128",
        "sim.steps_per_learn=8", "sim.batch_size=64", "sim.lr=0.03"]
STRATS = ("RND", "IAC", "RND+learn", "RL-IAC")


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("rliac") / "run")
    assert X.main(None, out, TINY) == 0
    with open(os.path.join(out, "results.json")) as f:
        return out, json.load(f)


@pytest.mark.slow
def test_contract_keys_and_shapes(result):
    out, res = result
    for s in STRATS:
        r = res[s]
        t = r["time_s"]
        assert t[0] == 0 and np.allclose(np.diff(t), 40.0) and len(t) == 240 // 40 + 1
        assert len(r["error_mean"]) == len(t) and len(r["error_ci"]) == len(t)
        for m, (lo, hi) in zip(r["error_mean"], r["error_ci"]):
            assert lo - 1e-9 <= m <= hi + 1e-9 and 0.0 <= lo and hi <= 1.0
        assert set(r["area_share"]) == {"lab", "office", "corridor", "hall"}
        sh = np.array([r["area_share"][a] for a in ("lab", "office", "corridor", "hall")])  # (4, T)
        assert sh.shape == (4, len(t)) and (sh >= 0).all() and (sh <= 1 + 1e-9).all()
        tot = sh.sum(0)
        assert tot[0] == 0.0  # no frame before t = 0
        # a window's shares sum to the fraction of runs with a frame in it (a run may spend a whole
        # window travelling); the last windows (240 s, 500 s wide) hold frames of every run
        runs = 2
        assert np.allclose(tot * runs, np.round(tot * runs), atol=1e-6) and np.isclose(tot[-1], 1.0)
        al = r["allocation"]  # whole-run shares (runs, areas) sum to 1; correlations with an interval
        assert np.allclose(np.sum(al["share_runs"], 1), 1.0) and np.shape(al["progress_runs"]) == (runs, 4)
        assert set(al["share_vs_progress"]) == {"r", "ci95", "pairs", "runs", "method"}
    for png in ("error.png", "area_share.png", "regions.png"):
        assert os.path.getsize(os.path.join(out, png)) > 1000
    # the fully resolved config, the embedded simulation config included, in results.json and config.yaml
    cfg = parse_config(X.RliacConfig, None, TINY)
    assert build(X.RliacConfig, res["meta"]["config"], "meta") == cfg
    assert parse_config(X.RliacConfig, os.path.join(out, "config.yaml"), []) == cfg
    assert res["meta"]["config"]["sim"]["lr"] == 0.03 and len(res["meta"]["config"]["sim"]) == 36


@pytest.mark.slow
def test_proposals_entry(result):
    out, res = result
    p = res["proposals"]
    k = len(p["n"])
    assert p["n"] == list(range(1, 101)) and p["iou"] == 0.7
    assert p["seg_threshold"] == 0.2 and p["edge_threshold"] == 0.01
    assert p["frames"] == 6 and p["gt_boxes"] >= 1
    for group in ("curves", "oracle", "untrained"):
        for m, y in p[group].items():
            y = np.asarray(y)
            assert y.shape == (k,) and (y >= 0).all() and (y <= 1).all(), (group, m)
            assert (np.diff(y) >= -1e-7).all(), (group, m)  # more proposals never detect less
            # pooled rate over gt boxes: a multiple of 1 / (sources x gt boxes)
    # the saliency-free curves do not depend on the saliency source
    for m in ("EdgeBoxes", "SegBoxes (all)"):
        assert p["curves"][m] == p["oracle"][m] == p["untrained"][m]
    # untrained learner: 0.5 everywhere, so every SegBox passes SCscore >= 0.2: same as all SegBoxes
    assert p["untrained"]["SegBoxes+SCscore"] == p["untrained"]["SegBoxes (all)"]
    assert set(p["per_strategy"]) == set(STRATS)
    assert p["per_strategy"]["RL-IAC"] == p["curves"]["EB+SegBoxes+SCscore"]
    assert os.path.getsize(os.path.join(out, "proposals.png")) > 1000


@pytest.mark.slow
def test_error_starts_at_one_and_falls(result):
    _, res = result
    for s in STRATS:
        e = res[s]["error_mean"]
        # untrained: saliency 0.5 everywhere, nothing above the 0.5 threshold, and every evaluation
        # frame shows objects, so F1 = 0 on each frame
        assert e[0] == pytest.approx(1.0)
        assert min(e[1:]) < 0.97, (s, e)
        assert e[-1] < e[0], (s, e)
    # RL-IAC spends its time learning, RND mostly travelling
    assert res["RL-IAC"]["learn_actions_mean"] > res["RND"]["learn_actions_mean"]


def test_area_shares_by_hand():
    counts = np.zeros((2, 4, 2))  # runs, bins, areas
    counts[0, 1] = [2, 0]
    counts[0, 2] = [1, 1]
    counts[0, 3] = [0, 3]
    counts[1, 1] = [0, 1]
    counts[1, 3] = [1, 1]
    sh = X.area_shares(counts, window_bins=2)
    # run 0: bins (0,1) -> [2,0]; (1,2) -> [3,1]; (2,3) -> [1,4]; run 1: [0,1]; [0,1]; [1,1]
    expect0 = np.array([[0, 0], [1, 0], [0.75, 0.25], [0.2, 0.8]])
    expect1 = np.array([[0, 0], [0, 1], [0, 1], [0.5, 0.5]])
    assert np.allclose(sh, (expect0 + expect1) / 2)


def test_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="unknown"):
        X.main(None, str(tmp_path / "a"), ["no_such_key=1"])
    with pytest.raises(ConfigError, match="planner"):
        X.main(None, str(tmp_path / "b"), ["planner=astar"])
    with pytest.raises(ConfigError, match="history"):
        X.main(None, str(tmp_path / "c"), ["sim.history=4"])


def test_flat_sim_keys_are_unknown(tmp_path):
    """The simulation's settings live only under `sim`: a flat key (the old spelling) is an unknown
    key whose error lists the known ones, at the top level and inside `sim` alike."""
    with pytest.raises(UnknownKeyError, match=r"unknown key\(s\) \['lr'\] in RliacConfig; known keys: .*'runs'.*'sim'"):
        X.main(None, str(tmp_path / "a"), ["lr=0.03"])
    f = tmp_path / "flat.yaml"
    f.write_text("runs: 2\ncamera_width: 32\n")
    with pytest.raises(UnknownKeyError, match=r"\['camera_width'\] in RliacConfig; known keys"):
        X.main(str(f), str(tmp_path / "b"), [])
    with pytest.raises(UnknownKeyError, match=r"\['runs'\] in RliacConfig\.sim; known keys: .*'camera_width'.*'lr'"):
        X.main(None, str(tmp_path / "c"), ["sim.runs=2"])
    assert not any((tmp_path / d).exists() for d in "abc")  # nothing written for a rejected config


def test_gpu_config_loads():
    path = os.path.join(os.path.dirname(X.__file__), "..", "..", "configs", "rliac_gpu.yaml")
    cfg = parse_config(X.RliacConfig, path, [])
    assert cfg.runs >= 32 and cfg.planner == "qlearning" and cfg.episodes == 1000
    assert cfg.sim.frames_per_region >= 50 and cfg.sim.bank_poses == "spread"  # >= 50 frames per region, spread
    assert cfg.sim.memory_kind == "reservoir" and cfg.sim.learner == "ferns" and cfg.edge_method == "edgeboxes"
    assert cfg.epsilon_move == "region" and not cfg.sim.seg_remove_supports and cfg.sim.ground_truth == "interest"
    assert cfg.sim.regions == "graph" and cfg.sim.bases_per_area == 4 and cfg.eval_frames == 100
    assert cfg.eval_set == "paper" and cfg.epsilon_compare == "action" and cfg.duration_s >= cfg.horizon_s
    cpu = X.RliacConfig()
    assert cpu.sim.frames_per_region == 50 and cpu.runs >= 10

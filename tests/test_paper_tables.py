"""The paper pages' generated tables (`eval/paper_tables.py`): the committed pages equal what the
committed result files give, bad result files stop the generator with the file's name, and the
numbers the generator derives agree with independent computations from the files' raw values."""
from __future__ import annotations

import json
import math
import os
import shutil
import sys

import numpy as np
import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(REPO, "eval"))
import paper_tables as P  # noqa: E402


def test_committed_pages_equal_their_result_files():
    assert P.check(os.path.join(REPO, "docs")) == []


def test_every_table_has_its_markers_once():
    for t in P.TABLES:
        text = open(os.path.join(REPO, "docs", t.doc)).read()
        assert text.count(P.end_marker(t.name)) == 1, t.name
        assert text.count(f"<!-- table:{t.name}:start") == 1, t.name


@pytest.fixture
def tree(tmp_path):
    """A copy of docs/ (pages and result files) to break."""
    shutil.copytree(os.path.join(REPO, "docs"), tmp_path / "docs", ignore=shutil.ignore_patterns("img"))
    return tmp_path / "docs"


def test_missing_result_file_names_it(tree, capsys):
    os.remove(tree / "results" / "rliac" / "results.json")
    with pytest.raises(P.ResultFileError, match=r"docs/results/rliac/results\.json: missing"):
        P.generate(str(tree), str(tree / "results"))
    assert P.main(["--check", "--docs", str(tree), "--results", str(tree / "results")]) == 2
    assert "results/rliac/results.json: missing" in capsys.readouterr().err


def test_corrupt_result_file_names_it(tree):
    p = tree / "results" / "curious_george" / "results.json"
    p.write_text(p.read_text()[:200])
    with pytest.raises(P.ResultFileError, match=r"results/curious_george/results\.json: not valid JSON"):
        P.generate(str(tree), str(tree / "results"))


def test_result_file_without_a_needed_key_names_file_and_key(tree):
    p = tree / "results" / "informed_search" / "results.json"
    d = json.loads(p.read_text())
    del d["uninformed"]["false_positives_per_run"]
    p.write_text(json.dumps(d))
    with pytest.raises(P.ResultFileError, match=r"informed_search/results\.json: no \['uninformed'\]\['false_positives_per_run'\]"):
        P.generate(str(tree), str(tree / "results"))


def test_check_names_a_hand_edited_table(tree):
    page = tree / "slayo.md"
    text = page.read_text()
    a = text.index("<!-- table:slayo_ablation_cpu:start")
    b = text.index("| r_exp@0.095 |", a)
    page.write_text(text[:b] + "| r_exp@0.095 | 0.500 [0.000, 1.000] | | | |\n" + text[b:])
    assert P.check(str(tree), str(tree / "results")) == ["slayo_ablation_cpu"]


def test_replace_between_markers():
    body = "| a |\n|---|\n| 1 |"
    text = "x\n<!-- table:t:start old -->\nold\n<!-- table:t:end -->\ny\n"
    out = P.replace_between(text, "t", body, ["`f`"], "page")
    assert out == f"x\n{P.start_marker('t', ['`f`'])}\n{body}\n<!-- table:t:end -->\ny\n"
    assert P.replace_between(out, "t", body, ["`f`"], "page") == out
    # inside a list item: every line keeps the marker's indent, blank lines stay empty
    ind = "- item\n\n  <!-- table:t:start -->\n  <!-- table:t:end -->\n"
    got = P.replace_between(ind, "t", "cap\n\n| a |", ["`f`"], "page")
    assert got == f"- item\n\n  {P.start_marker('t', ['`f`'])}\n  cap\n\n  | a |\n  <!-- table:t:end -->\n"
    with pytest.raises(ValueError, match="page: no markers for table 't'"):
        P.replace_between("x", "t", body, [], "page")
    with pytest.raises(ValueError, match="exactly one start and one end"):
        P.replace_between("<!-- table:t:start -->\n<!-- table:t:end -->\n<!-- table:t:end -->", "t", body, [], "page")
    with pytest.raises(ValueError, match="before its start"):
        P.replace_between("<!-- table:t:end -->\n<!-- table:t:start -->", "t", body, [], "page")


def test_verdict_rule_by_hand():
    a = {"mean": 1.0, "ci95": [0.8, 1.2]}
    assert P.verdict(a, {"mean": 0.5, "ci95": [0.3, 0.7]}) == "holds (intervals disjoint)"
    assert P.verdict(a, {"mean": 0.9, "ci95": [0.7, 1.1]}).startswith("holds in the mean")
    assert P.verdict({"mean": 0.5, "ci95": [0.3, 0.7]}, a) == "reversed (intervals disjoint)"
    assert P.verdict({"mean": 0.9, "ci95": [0.7, 1.1]}, a).startswith("reversed in the mean")
    # lower is better: 0.5 [0.3, 0.7] < 1.0 [0.8, 1.2]
    assert P.verdict({"mean": 0.5, "ci95": [0.3, 0.7]}, a, higher=False) == "holds (intervals disjoint)"


def test_wilson_interval_by_hand():
    # p = 0.5, n = 100, z = 1.96: centre 0.5, half width 1.96 sqrt(0.0025 + 0.000096) / 1.038416
    lo, hi = P._wilson(0.5, 100)
    h = 1.96 * math.sqrt(0.25 / 100 + 1.96 ** 2 / 40000) / (1 + 1.96 ** 2 / 100)
    assert (lo, hi) == pytest.approx((0.5 - h, 0.5 + h), abs=1e-12)
    assert abs(h - 0.0962) < 1e-4
    lo, hi = P._wilson(1.0, 1024)  # all successes: upper bound 1, lower bound 1 - z^2 / (n + z^2)
    assert hi == 1.0 and lo == pytest.approx(1024 / (1024 + 1.96 ** 2), abs=1e-12)


def test_random_reach_fractions_equal_the_episodes_first_steps():
    d = P.load("slayo_random_reach")
    for c in d["cells"]:
        for key in ("seen", "success", "crossbar"):
            fs = np.asarray(c["first_step"][key])
            assert fs.shape == (d["episodes"],)
            for T in d["lengths"]:
                want = float(np.mean((fs >= 1) & (fs <= T)))
                assert c["reach"][str(T)][key]["mean"] == pytest.approx(want, abs=1e-12)
        # more steps never reach less
        for key in ("seen", "success", "crossbar"):
            r = [c["reach"][str(T)][key]["mean"] for T in sorted(d["lengths"])]
            assert r == sorted(r)


def test_rliac_mean_over_time_equals_numpy_from_the_per_run_errors():
    d = P.load("rliac")
    table = P.rliac_error_interest(d)
    for s in P.STRATS:
        runs = np.asarray(d[s]["error_runs"], np.float64)
        want = runs[:, 1:].mean(1).mean()
        row = next(ln for ln in table.splitlines() if ln.startswith(f"| {s} |"))
        assert row.split(" | ")[len(P.RLIAC_TIMES) + 1].split(" [")[0] == f"{want:.3f}"
        assert np.asarray(d[s]["error_mean"]) == pytest.approx(runs.mean(0), abs=1e-9)


@pytest.mark.slow
def test_first_reach_agrees_with_the_per_episode_rollout():
    """eval/random_policy.py's first-step record, cut at T, gives the same seen / success / crossbar
    episodes as the plain T-step rollout (`random_rollouts`, max y against the stem's end) on the
    same keys (a 1 m stem, so that all three happen)."""
    import jaxrobot as jr
    import random_policy as R

    env = jr.make("TMazeSearch", world_options=(("stem", 1.0),), episode_length=80)
    seen, done, maxy = (np.asarray(x) for x in R.random_rollouts(env, 48, seed=3))
    fs, fd, fc = (np.asarray(x) for x in R.first_reach(env, 48, 80, seed=3))
    assert np.array_equal(seen, fs > 0) and np.array_equal(done, fd > 0)
    assert np.array_equal(maxy > R._stem_end(env), fc > 0)
    assert 0 < (fc > 0).sum() and 0 < (fs > 0).sum()


def test_rliac_verdict_quotes_only_numbers_of_the_generated_tables():
    """Every 'mean [lo, hi]' quoted in docs/rliac.md's verdict table appears in one of its generated
    tables (the quoted figures follow the result file)."""
    import re

    text = open(os.path.join(REPO, "docs", "rliac.md")).read()
    gen = "".join(P._block(text, t.name) for t in P.TABLES if t.doc == "rliac.md")
    a = text.index("## Verdict on the paper's claims")
    verdicts = text[a:text.index("\n\n", text.index("| GPU-sized runs", a))]
    quoted = re.findall(r"\d+\.?\d* \[\d+\.?\d*, \d+\.?\d*\]", verdicts)
    assert len(quoted) > 10
    missing = [q for q in quoted if q not in gen]
    assert missing == []


def test_provenance_names_the_checked_out_commit_and_this_machine():
    import re
    import subprocess

    from jaxrobot._provenance import provenance

    p = provenance()
    head = subprocess.run(["git", "-C", REPO, "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    if head:
        assert p["commit"] == head and isinstance(p["dirty"], list)
    assert p["cpu_count"] == os.cpu_count() and p["backend"] in ("cpu", "gpu", "tpu")
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", p["date"])
    assert p["versions"]["jax"] and p["device"]
    json.dumps(p)  # JSON-ready

"""eval/gpu.py, the GPU runner: part order, budget, timeouts with partial figures, the ledger round trip
(--record and the generated tables of docs/benchmarks.md), and the CPU dry run."""
from __future__ import annotations

import argparse
import json
import os
import sys

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(REPO, "eval"))

import gpu  # noqa: E402


def _rec(part, date, commit_date=None, status="ok", figures=None, commit="abcdef1"):
    return {"schema": 1, "part": part, "status": status, "error": None, "dry_run": False,
            "card": {"name": "NVIDIA H100 80GB HBM3", "memory": "81559 MiB", "count": 1},
            "versions": {"jax": "0.11.2", "jaxlib": "0.11.2", "mujoco": None}, "commit": commit,
            "commit_date": commit_date, "date": date, "command": "python3 eval/gpu.py --budget 540",
            "figures": figures if figures is not None else
            [{"figure": "map update", "variant": "dense soft", "batch": 16384, "value": 12.1, "unit": "ms",
              "compile_s": 3.5, "bytes_per_robot": 196608}], "wall_s": 10.0}


def _write(d, name, rec):
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "w") as f:
        json.dump(rec, f)


def test_order_never_measured_first_then_oldest_commit(tmp_path):
    led = str(tmp_path / "ledger")
    _write(led, "a.json", _rec("mapping", "2026-12-20T00:00:00", "2026-12-20T00:00:00+00:00"))
    _write(led, "b.json", _rec("ppo", "2026-12-21T00:00:00", "2026-12-19T00:00:00+00:00"))
    _write(led, "c.json", _rec("lidar", "2026-12-22T00:00:00", "2026-12-22T00:00:00+00:00", status="failed"))
    names = [p.name for p in gpu.order(None, led)]
    measured = ["ppo", "mapping"]  # by commit date, oldest first (ppo's commit is older)
    never = [p.name for p in gpu.PARTS if p.name not in measured]  # a failed record does not count
    assert names == never + measured
    assert [p.name for p in gpu.order(["ppo", "mapping"], led)] == ["ppo", "mapping"]
    with pytest.raises(SystemExit, match="unknown part"):
        gpu.order(["mapping", "nope"], led)


def test_every_part_listed_with_its_last_record(tmp_path, capsys):
    led = str(tmp_path / "ledger")
    _write(led, "m.json", _rec("mapping", "2026-12-20T00:00:00"))
    gpu.list_parts(led)
    out = capsys.readouterr().out
    for p in gpu.PARTS:
        assert p.name in out
    assert out.count("never") == len(gpu.PARTS) - 1
    assert "m.json" in out and "NVIDIA H100" in out


def _args(tmp_path, **kw):
    a = argparse.Namespace(dry_run=False, work=str(tmp_path / "work"), card={"name": "test"}, versions={},
                           commit="abc1234", command="test", resume=None)
    for k, v in kw.items():
        setattr(a, k, v)
    return a


def test_timeout_keeps_partial_figures_and_error(tmp_path):
    code = ("import sys; sys.path.insert(0, 'eval'); from record import emit; import time; "
            "emit('x', 1.5, 's', batch=4); time.sleep(60)")
    part = gpu.Part("mapping", (gpu.Step(("{py}", "-c", code), ("{py}", "-c", code)),), timeout_s=6, estimate_s=1,
                    figures="test")
    rec = gpu.run_part(part, str(tmp_path), _args(tmp_path), budget_left=100)
    assert rec["status"] == "timeout" and "ran past" in rec["error"]
    assert rec["figures"] == [{"figure": "x", "variant": "", "batch": 4, "value": 1.5, "unit": "s", "compile_s": None}]
    assert rec["wall_s"] < 30 and rec["batch_sizes"] == [4]
    on_disk = json.load(open(tmp_path / "mapping.json"))
    assert on_disk["status"] == "timeout" and on_disk["figures"] == rec["figures"]


def test_failed_command_names_its_exit_and_next_part_runs(tmp_path):
    boom = ("{py}", "-c", "raise SystemExit('boom 17')")
    bad = gpu.Part("ppo", (gpu.Step(boom, boom),), timeout_s=30, estimate_s=1, figures="t")
    rec = gpu.run_part(bad, str(tmp_path), _args(tmp_path), budget_left=100)
    assert rec["status"] == "failed" and "exited 1" in rec["error"] and "boom 17" in rec["error"]
    ok = ("{py}", "-c", "print('ok')")
    good = gpu.Part("lidar", (gpu.Step(ok, ok),), timeout_s=30, estimate_s=1, figures="t")
    assert gpu.run_part(good, str(tmp_path), _args(tmp_path), budget_left=100)["status"] == "ok"


def test_resume_continues_from_the_packed_checkpoint(tmp_path):
    code = ("import os, sys; d = sys.argv[1]; r = '--resume' in sys.argv; os.makedirs(d, exist_ok=r); "
            "p = os.path.join(d, 'n'); n = int(open(p).read()) if r else 0; open(p, 'w').write(str(n + 1)); "
            "sys.path.insert(0, 'eval'); from record import emit; emit('chunks', n + 1, '')")
    argv = ("{py}", "-c", code, "{out}/run", "{resume}")
    part = gpu.Part("slayo-ablation", (gpu.Step(argv, argv),), timeout_s=30, estimate_s=1, figures="t",
                    resumable=True, checkpoint_dir="run")
    first = gpu.run_part(part, str(tmp_path / "call1"), _args(tmp_path), budget_left=100)
    assert first["status"] == "ok" and first["checkpoint"] == "slayo-ablation.ckpt.tar.gz"
    carried = tmp_path / "carried"
    carried.mkdir()
    os.replace(tmp_path / "call1" / "slayo-ablation.ckpt.tar.gz", carried / "slayo-ablation.ckpt.tar.gz")
    second = gpu.run_part(part, str(tmp_path / "call2"), _args(tmp_path, resume=str(carried)), budget_left=100)
    assert [f["value"] for f in second["figures"]] == [2]  # continued from the first call's state
    fresh = gpu.run_part(part, str(tmp_path / "call3"), _args(tmp_path), budget_left=100)
    assert [f["value"] for f in fresh["figures"]] == [1]


def test_budget_starts_no_part_that_does_not_fit(tmp_path, capsys):
    rc = gpu.main(["--dry-run", "--budget", "1", "--parts", "mapping", "ppo", "--out", str(tmp_path / "o")])
    out = capsys.readouterr().out
    assert rc == 0 and out.count("not started: estimate") == 2
    assert not (tmp_path / "o" / "mapping.json").exists()


def test_record_round_trip_and_generated_tables(tmp_path):
    src, led, docs = tmp_path / "files" / "gpu", str(tmp_path / "ledger"), str(tmp_path / "bench.md")
    _write(str(src), "mapping.json", _rec("mapping", "2026-12-23T10:00:00+00:00"))
    dry = _rec("ppo", "2026-12-23T10:00:00+00:00")
    dry["dry_run"] = True
    _write(str(src), "ppo.json", dry)
    with open(docs, "w") as f:
        f.write(f"# Benchmarks\n\nintro\n\n{gpu.START}\nHAND EDITED 99.9\n{gpu.END}\n\n## after\ntail text\n")
    written = gpu.record(str(tmp_path / "files"), led, docs)
    assert written == ["mapping__20261223T100000__abcdef1.json"]  # the dry-run record is not recorded
    text = open(docs).read()
    assert "HAND EDITED" not in text and "intro" in text and "tail text" in text
    row = [ln for ln in text.splitlines() if ln.startswith("| map update")]
    assert row == ["| map update | dense soft | 16,384 | 12.1 | ms | 3.5 | bytes_per_robot 196,608 | "
                   "NVIDIA H100 80GB HBM3 (81559 MiB) | 2026-12-23 | abcdef1 | jax 0.11.2 |"]
    assert "never recorded" in text  # every other part
    gpu.write_tables(led, docs)
    assert open(docs).read() == text  # idempotent: the tables are a function of the ledger's files
    rec = json.load(open(os.path.join(led, written[0])))
    assert rec["figures"][0]["value"] == 12.1


def test_record_rejects_bad_files(tmp_path):
    d = tmp_path / "f"
    d.mkdir()
    (d / "mapping.json").write_text("{not json")
    with pytest.raises(SystemExit, match="mapping.json is not valid JSON"):
        gpu.record(str(d), str(tmp_path / "l"), str(tmp_path / "b.md"))
    (d / "mapping.json").write_text(json.dumps({"part": "mapping"}))
    with pytest.raises(ValueError, match="missing status, figures, card"):
        gpu.record(str(d), str(tmp_path / "l"), str(tmp_path / "b.md"))
    (d / "mapping.json").write_text(json.dumps({**_rec("mapping", "x"), "part": "nope"}))
    with pytest.raises(ValueError, match="unknown part 'nope'"):
        gpu.record(str(d), str(tmp_path / "l"), str(tmp_path / "b.md"))
    with pytest.raises(SystemExit, match="not a folder"):
        gpu.record(str(tmp_path / "missing"), str(tmp_path / "l"), str(tmp_path / "b.md"))
    one = tmp_path / "one.md"
    one.write_text(f"{gpu.START}\nno end marker\n")
    with pytest.raises(SystemExit, match="only one of the gpu-ledger markers"):
        gpu.write_tables(str(tmp_path / "l"), str(one))


def test_committed_docs_tables_match_the_ledger():
    text = open(gpu.DOCS).read()
    assert gpu.START in text and gpu.END in text
    body = text[text.index(gpu.START) + len(gpu.START) + 1:text.index(gpu.END)]
    assert body == gpu.tables(gpu.LEDGER), "docs/benchmarks.md's GPU tables differ from eval/results/gpu/: " \
                                            "run `python3 eval/gpu.py --record` instead of editing them"
    for r in gpu.ledger_records():
        gpu.validate(r, r["_file"])
        assert not r.get("dry_run")


def test_dry_run_two_cheap_parts(tmp_path):
    out = tmp_path / "dry"
    rc = gpu.main(["--dry-run", "--parts", "lidar", "render", "--out", str(out)])
    assert rc == 0
    for name in ("lidar", "render"):
        rec = json.load(open(out / f"{name}.json"))
        assert rec["status"] == "ok" and rec["dry_run"] is True, rec.get("error")
        for k in gpu.REQUIRED + ("commit", "wall_s", "batch_sizes"):
            assert k in rec
        assert rec["versions"]["jax"] and rec["figures"]
        assert all(isinstance(f["value"], (int, float)) for f in rec["figures"])
    lid = json.load(open(out / "lidar.json"))
    assert {f["figure"] for f in lid["figures"]} == {"lidar rays/s in a loop"} and lid["batch_sizes"] == [8]
    assert all(f["value"] > 0 and f["compile_s"] > 0 for f in lid["figures"])
    ren = json.load(open(out / "render.json"))
    assert {f["variant"] for f in ren["figures"]} >= {"ours/full/apartment 64x48", "ours/full/peer 64x48"}
    tables = open(out / "benchmarks.md").read()
    assert "#### `lidar`" in tables and "| lidar rays/s in a loop |" in tables


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_dry_run_every_part(tmp_path):
    out = tmp_path / "dry"
    rc = gpu.main(["--dry-run", "--parts", *gpu.BY_NAME, "--out", str(out)])
    recs = {p: json.load(open(out / f"{p}.json")) for p in gpu.BY_NAME if (out / f"{p}.json").exists()}
    assert set(recs) == set(gpu.BY_NAME)
    bad = {p: r["error"] for p, r in recs.items() if r["status"] not in ("ok", "skipped")}
    assert rc == 0 and not bad, bad
    dry_parts = [p for p in gpu.PARTS if any(st.dry for st in p.steps)]  # tts-large repeats tts-small's path
    assert all(recs[p.name]["figures"] for p in dry_parts if recs[p.name]["status"] == "ok")

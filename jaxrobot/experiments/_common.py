"""Shared plumbing of the experiments: config parsing (`jaxrobot.config`) with clear errors, output
folders that record the resolved config, intervals."""
from __future__ import annotations

import dataclasses
import json
import os
import time

import numpy as np

from .._provenance import provenance
from ..agents.sweep import bootstrap_ci
from ..config import ConfigError, apply_sets, build, dump_yaml, read_mapping
from ..envs.base import apply_overrides
from ..envs.object_search import ObjectSearch, ObjectSearchConfig


def parse_config(cls, path: str | None, sets: list[str], default: str | None = None):
    """An instance of the frozen dataclass `cls` from YAML file `path` (or packaged config `default`,
    or the class defaults when both are None) with `key=value` overrides `sets` applied (dotted keys
    reach into nested dataclass fields).

    Loading, `--set` and the type rules are `jaxrobot.config`'s: unknown keys, wrong types, empty or
    unreadable files and values the class's `validate()` (if any) rejects raise ConfigError naming
    the key or the file."""
    cfg, _ = read_mapping(path, default)
    return build(cls, apply_sets(cfg, list(sets)), cls.__name__)


def out_dir(out: str | None, name: str, config=None) -> str:
    """The output folder (created; `runs/<name>-<time>` when `out` is None); it must be empty or new.
    With `config` (a dataclass), its fully resolved fields are written to DIR/config.yaml, which
    `parse_config(type(config), "DIR/config.yaml", [])` reads back as an equal config."""
    if out is None:
        out = os.path.join("runs", f"{name}-{time.strftime('%Y%m%d-%H%M%S')}")
    if os.path.exists(out) and (not os.path.isdir(out) or os.listdir(out)):
        raise ConfigError(f"--out {out} exists and is not an empty directory")
    os.makedirs(out, exist_ok=True)
    if config is not None:
        dump_yaml(config, os.path.join(out, "config.yaml"))
    return out


def mean_ci(values, level: float = 0.95, resamples: int = 10_000, seed: int = 0) -> dict:
    """{"mean": m, "ci95": [lo, hi]} of `values` (N,): mean and percentile-bootstrap interval."""
    m, lo, hi = bootstrap_ci(np.asarray(values, np.float64).ravel(), level, resamples, seed)
    return {"mean": m, "ci95": [lo, hi]}


def write_json(path: str, obj) -> None:
    """Write `obj` as indented JSON (numpy scalars and arrays converted)."""
    def conv(o):
        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, (np.floating, np.integer, np.bool_)):
            return o.item()
        raise TypeError(f"not JSON serialisable: {type(o)}")

    with open(path, "w") as f:
        json.dump(obj, f, indent=1, default=conv)


def experiment_main(name: str, cls, run_experiment, figures, config_path: str | None, out: str | None,
                    sets: list[str]) -> int:
    """The CLI body shared by the behaviour experiments: parse `cls` from `config_path` + `sets`, make
    the output folder, `run_experiment(cfg) -> (results dict, extra)`, write DIR/results.json (with
    `wall_s` and `provenance`: commit, device, versions, command, date) and, if `cfg.figures`, `figures(results, extra, out)`. Returns 0."""
    cfg = parse_config(cls, config_path, list(sets))
    out = out_dir(out, name, cfg)
    t0 = time.time()
    results, extra = run_experiment(cfg)
    results["wall_s"] = time.time() - t0
    results["provenance"] = {**provenance(), "wall_s": results["wall_s"]}
    write_json(f"{out}/results.json", results)
    if getattr(cfg, "figures", True):
        figures(results, extra, out)
    print(f"{name}: wrote {out}/results.json ({results['wall_s']:.0f} s)")
    return 0


def search_env(name: str, cfg, log=print, base: dict | None = None):
    """(ObjectSearch env, its config, steps, budget s) for the behaviour experiments: `base` (a dict of
    ObjectSearchConfig overrides, e.g. a trained PPO run's env section; applied first) and then
    `cfg.env_set` ("key=value" strings, YAML values) applied to ObjectSearchConfig, a bank of
    `cfg.runs` apartments from `cfg.bank_seed`, and the step count of `cfg.time_budget` simulated seconds."""
    over = apply_sets(base, cfg.env_set)  # the configs' validate() checked the form
    ecfg = apply_overrides(ObjectSearchConfig(), over, where="ObjectSearch (env_set)")
    ecfg = dataclasses.replace(ecfg, bank_size=cfg.runs, bank_seed=cfg.bank_seed)
    t0 = time.time()
    env = ObjectSearch(ecfg)
    log(f"{name}: {cfg.runs} apartments built in {time.time() - t0:.1f} s")
    steps = max(1, int(round(cfg.time_budget / ecfg.dt)))
    return env, ecfg, steps, steps * ecfg.dt

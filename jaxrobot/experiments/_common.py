"""Shared plumbing of the experiments: config parsing with clear errors, output folders, intervals."""
from __future__ import annotations

import dataclasses
import json
import os
import time
import typing

import numpy as np
import yaml

from ..agents.config import ConfigError, packaged_config
from ..agents.sweep import bootstrap_ci
from ..envs.base import apply_overrides
from ..envs.object_search import ObjectSearch, ObjectSearchConfig


def _check_type(cls_name: str, key: str, value, typ):
    """`value` converted to the field type `typ` (int, float, bool, str, tuple[...]); ConfigError if it is not one."""
    origin = typing.get_origin(typ)
    if typ is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{cls_name}.{key} must be true/false, got {value!r}")
        return value
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{cls_name}.{key} must be an integer, got {value!r}")
        return value
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{cls_name}.{key} must be a number, got {value!r}")
        return float(value)
    if typ is str:
        if not isinstance(value, str):
            raise ConfigError(f"{cls_name}.{key} must be a string, got {value!r}")
        return value
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{cls_name}.{key} must be a list, got {value!r}")
        args = typing.get_args(typ)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_check_type(cls_name, key, v, args[0]) for v in value)
        if len(args) != len(value):
            raise ConfigError(f"{cls_name}.{key} must have {len(args)} entries, got {value!r}")
        return tuple(_check_type(cls_name, key, v, a) for v, a in zip(value, args))
    return value


def parse_config(cls, path: str | None, sets: list[str], default: str | None = None):
    """An instance of the frozen dataclass `cls` from YAML file `path` (or packaged config `default`,
    or the class defaults when both are None) with `key=value` overrides `sets` applied.

    Unknown keys, wrong types and values the class's `validate()` (if any) rejects raise ConfigError
    naming the key. Field annotations must be plain types (int, float, bool, str, tuple[...])."""
    cfg: dict = {}
    src = "defaults"
    if path is not None:
        if not os.path.isfile(path):
            raise ConfigError(f"config file not found: {path}")
        with open(path) as f:
            text, src = f.read(), path
    elif default is not None:
        text, src = packaged_config(default), f"<packaged {default}.yaml>"
    else:
        text = ""
    try:
        cfg = yaml.safe_load(text) or {} if text else {}
    except yaml.YAMLError as e:
        raise ConfigError(f"config {src} is not valid YAML: {e}")
    if not isinstance(cfg, dict):
        raise ConfigError(f"config {src} must be a mapping of key: value")
    for item in sets:
        if "=" not in item:
            raise ConfigError(f"--set expects key=value, got {item!r}")
        k, v = item.split("=", 1)
        try:
            cfg[k.strip()] = yaml.safe_load(v)
        except yaml.YAMLError as e:
            raise ConfigError(f"--set {k}: value {v!r} is not valid YAML: {e}")
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(cfg) - set(names))
    if unknown:
        raise ConfigError(f"unknown key(s) {unknown} for {cls.__name__} (from {src}); known: {names}")
    kw = {k: _check_type(cls.__name__, k, v, hints[k]) for k, v in cfg.items()}
    obj = cls(**kw)
    if hasattr(obj, "validate"):
        obj.validate()
    return obj


def out_dir(out: str | None, name: str) -> str:
    """The output folder (created; `runs/<name>-<time>` when `out` is None); it must be empty or new."""
    if out is None:
        out = os.path.join("runs", f"{name}-{time.strftime('%Y%m%d-%H%M%S')}")
    if os.path.exists(out) and (not os.path.isdir(out) or os.listdir(out)):
        raise ConfigError(f"--out {out} exists and is not an empty directory")
    os.makedirs(out, exist_ok=True)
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
    `wall_s`) and, if `cfg.figures`, `figures(results, extra, out)`. Returns 0."""
    cfg = parse_config(cls, config_path, list(sets))
    out = out_dir(out, name)
    t0 = time.time()
    results, extra = run_experiment(cfg)
    results["wall_s"] = time.time() - t0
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
    over = dict(base or {})
    for item in cfg.env_set:
        k, v = item.split("=", 1)  # the configs' validate() checked the form
        over[k.strip()] = yaml.safe_load(v)
    ecfg = apply_overrides(ObjectSearchConfig(), over, where="ObjectSearch (env_set)")
    ecfg = dataclasses.replace(ecfg, bank_size=cfg.runs, bank_seed=cfg.bank_seed)
    t0 = time.time()
    env = ObjectSearch(ecfg)
    log(f"{name}: {cfg.runs} apartments built in {time.time() - t0:.1f} s")
    steps = max(1, int(round(cfg.time_budget / ecfg.dt)))
    return env, ecfg, steps, steps * ecfg.dt

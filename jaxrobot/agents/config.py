"""Training configs: YAML files with sections `env`, `ppo`, `run` (and `sweep` for ablations),
validated against a schema so that an unknown key, a wrong type or an impossible value is an error
that names it. `--set a.b=value` overrides use dotted keys; values are parsed as YAML scalars.

    env:   name: TMazeSearch, then any keyword of `jr.make(name, ...)` (the env config's fields)
    ppo:   any field of `jaxrobot.agents.ppo.PPOConfig`
    run:   see `RUN_DEFAULTS` (seed, chunking, checkpoints, evaluation, video, logs)
    sweep: settings: {name: {exp: .., yolo: .., hit: .., step: .., learning_rate: .., ...}}, seeds: N
           (optional; a setting holds reward weights and/or dynamic PPO hyperparameters, HPARAM_KEYS)
"""
from __future__ import annotations

import copy
import dataclasses
import os
from importlib import resources
from typing import Any

import yaml

from .. import envs
from .._errors import ConfigError
from .ppo import PPOConfig

SECTIONS = ("env", "ppo", "run", "sweep")

# run: section. Types are those of the defaults (ints stay ints, bools stay bools).
RUN_DEFAULTS: dict[str, Any] = {
    "seed": 0,  # PRNG seed of the training run
    "chunk_iterations": 10,  # PPO iterations per compiled call (progress, logs, checkpoints between)
    "checkpoint_every": 1,  # chunks between checkpoints (0: only the final one)
    "max_checkpoints": 2,  # checkpoints kept on disk
    "eval_episodes": 1024,  # fresh episodes for DIR/eval.json
    "eval_seed": 12345,
    "video": True,  # GIF of the trained policy (DIR/policy.gif)
    "video_steps": 400,
    "plots": True,  # DIR/curves.png
    "tensorboard": True,  # DIR/tb/
    "progress": True,  # progress bar on stderr
    "stop_after_chunks": 0,  # > 0: stop (as if killed) after this many chunks; for tests of --resume
}

SWEEP_KEYS = {"settings", "seeds"}
WEIGHT_KEYS = {"exp", "yolo", "hit", "step"}
# dynamic PPO hyperparameters a sweep setting may vary (jaxrobot.agents.ppo.HPARAM_NAMES)
HPARAM_KEYS = {"learning_rate", "ent_coef", "clip_eps", "vf_coef", "gamma", "gae_lambda", "max_grad_norm"}


def packaged_config(name: str) -> str:
    """Text of the packaged `jaxrobot/configs/<name>.yaml`."""
    try:
        return resources.files("jaxrobot").joinpath("configs", f"{name}.yaml").read_text()
    except FileNotFoundError:
        raise ConfigError(f"no packaged config named {name!r}")


def read_config(path: str | None, default: str = "slayo_tmaze") -> tuple[dict, str]:
    """(mapping, source) from a YAML file, or the packaged default when `path` is None."""
    if path is None:
        text, src = packaged_config(default), f"<packaged {default}.yaml>"
    else:
        if not os.path.isfile(path):
            raise ConfigError(f"config file not found: {path}")
        with open(path) as f:
            text, src = f.read(), path
    try:
        cfg = yaml.safe_load(text) or {}
    except yaml.YAMLError as e:
        raise ConfigError(f"config {src} is not valid YAML: {e}")
    if not isinstance(cfg, dict):
        raise ConfigError(f"config {src} must be a mapping of sections to values")
    return cfg, src


def apply_sets(cfg: dict, sets: list[str]) -> dict:
    """Apply `key=value` overrides with dotted keys (`ppo.learning_rate=1e-3`, `env.episode_length=300`)."""
    cfg = copy.deepcopy(cfg)
    for item in sets:
        if "=" not in item:
            raise ConfigError(f"--set expects key=value, got {item!r}")
        key, text = item.split("=", 1)
        parts = key.strip().split(".")
        if not all(parts):
            raise ConfigError(f"--set: bad key {key!r}")
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError as e:
            raise ConfigError(f"--set {key}: value {text!r} is not valid YAML: {e}")
        node = cfg
        for p in parts[:-1]:
            nxt = node.setdefault(p, {})
            if not isinstance(nxt, dict):
                raise ConfigError(f"--set {key}: {p!r} is not a section")
            node = nxt
        node[parts[-1]] = value
    return cfg


def _number_text(value):
    """PyYAML reads `1e-3` (no dot) as a string; accept such numeric strings for number fields."""
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


def _typed(value, default, where: str):
    """`value` converted to the type of `default`, or a ConfigError naming `where`."""
    if isinstance(default, (int, float)) and not isinstance(default, bool):
        value = _number_text(value)
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{where} must be true or false, got {value!r}")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or float(value) != int(value):
            raise ConfigError(f"{where} must be an integer, got {value!r}")
        return int(value)
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where} must be a number, got {value!r}")
        return float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{where} must be a string, got {value!r}")
        return value
    if isinstance(default, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where} must be a list, got {value!r}")
        if default and all(isinstance(d, int) and not isinstance(d, bool) for d in default):
            return tuple(_typed(v, 0, f"{where}[{i}]") for i, v in enumerate(value))
        return tuple(value)
    return value


def _dataclass_from(cls, values: dict, where: str):
    """`cls(**values)` with unknown keys and wrong types reported by name; the dataclass's own
    validation (impossible values) is re-raised as a ConfigError."""
    defaults = cls()
    fields = {f.name for f in dataclasses.fields(cls)}
    bad = sorted(set(values) - fields)
    if bad:
        raise ConfigError(f"unknown key(s) {bad} in section {where!r}; known keys: {sorted(fields)}")
    kw = {k: _typed(v, getattr(defaults, k), f"{where}.{k}") for k, v in values.items()}
    try:
        return dataclasses.replace(defaults, **kw)
    except (ValueError, TypeError) as e:
        raise ConfigError(f"section {where!r}: {e}")


@dataclasses.dataclass(frozen=True)
class TrainSpec:
    """A validated training config."""

    env_name: str
    env_overrides: dict
    ppo: Any  # PPOConfig
    run: dict
    sweep: dict | None
    raw: dict  # the merged mapping, as written to DIR/config.yaml

    def make_env(self):
        """The unbatched env of the `env` section (`jr.make(name, **overrides)`)."""
        try:
            return envs.make(self.env_name, **self.env_overrides)
        except (KeyError, ValueError, TypeError) as e:
            raise ConfigError(f"section 'env': {e.args[0] if e.args else e}")


def validate(cfg: dict) -> TrainSpec:
    """Check a config mapping against the schema; returns a TrainSpec or raises ConfigError."""
    bad = sorted(set(cfg) - set(SECTIONS))
    if bad:
        raise ConfigError(f"unknown section(s) {bad}; known sections: {list(SECTIONS)}")
    for s in SECTIONS:
        if cfg.get(s) is not None and not isinstance(cfg[s], dict):
            raise ConfigError(f"section {s!r} must be a mapping, got {cfg[s]!r}")
    env = dict(cfg.get("env") or {})
    env_name = env.pop("name", "TMazeSearch")
    if not isinstance(env_name, str):
        raise ConfigError(f"env.name must be a string, got {env_name!r}")

    if env_name not in envs.registered():
        raise ConfigError(f"env.name: unknown environment {env_name!r}; registered: {envs.registered()}")
    # Validate env keys now (types, ranges) so that errors come before any compilation.
    try:
        envs.registry.apply_overrides(envs.registry.default_config(env_name), envs.registry.coerce_overrides(env),
                                      where=f"section 'env' ({env_name})")
    except (KeyError, ValueError, TypeError) as e:
        raise ConfigError(e.args[0] if e.args else str(e))
    ppo_section = dict(cfg.get("ppo") or {})
    if "episode_length" in ppo_section:
        raise ConfigError("ppo.episode_length: the episode's step limit is the env's; set env.episode_length")
    ppo = _dataclass_from(PPOConfig, ppo_section, "ppo")
    run = dict(RUN_DEFAULTS)
    for k, v in (cfg.get("run") or {}).items():
        if k not in RUN_DEFAULTS:
            raise ConfigError(f"unknown key {k!r} in section 'run'; known keys: {sorted(RUN_DEFAULTS)}")
        run[k] = _typed(v, RUN_DEFAULTS[k], f"run.{k}")
    for k in ("chunk_iterations", "eval_episodes", "video_steps", "max_checkpoints"):
        if run[k] < 1:
            raise ConfigError(f"run.{k} must be >= 1, got {run[k]}")
    for k in ("checkpoint_every", "stop_after_chunks", "seed", "eval_seed"):
        if run[k] < 0:
            raise ConfigError(f"run.{k} must be >= 0, got {run[k]}")
    sweep = cfg.get("sweep")
    if sweep is not None:
        bad = sorted(set(sweep) - SWEEP_KEYS)
        if bad:
            raise ConfigError(f"unknown key(s) {bad} in section 'sweep'; known keys: {sorted(SWEEP_KEYS)}")
        settings = sweep.get("settings")
        if not isinstance(settings, dict) or not settings:
            raise ConfigError("sweep.settings must be a non-empty mapping of name -> reward weights / hyperparameters")
        clean = {}
        for name, w in settings.items():
            w = dict(w or {})
            bad = sorted(set(w) - WEIGHT_KEYS - HPARAM_KEYS)
            if bad:
                raise ConfigError(f"unknown key(s) {bad} in sweep.settings.{name}; "
                                  f"known: {sorted(WEIGHT_KEYS | HPARAM_KEYS)}")
            clean[str(name)] = {k: _typed(v, 1.0, f"sweep.settings.{name}.{k}") for k, v in w.items()}
            for k in ("learning_rate", "clip_eps", "max_grad_norm"):
                if k in clean[str(name)] and not clean[str(name)][k] > 0:
                    raise ConfigError(f"sweep.settings.{name}.{k} must be > 0, got {clean[str(name)][k]}")
            for k in ("gamma", "gae_lambda"):
                if k in clean[str(name)] and not 0 <= clean[str(name)][k] <= 1:
                    raise ConfigError(f"sweep.settings.{name}.{k} must be in [0, 1], got {clean[str(name)][k]}")
        seeds = _typed(sweep.get("seeds", 8), 0, "sweep.seeds")
        if seeds < 1:
            raise ConfigError(f"sweep.seeds must be >= 1, got {seeds}")
        sweep = {"settings": clean, "seeds": seeds}
    ppo_raw = {k: v for k, v in dataclasses.asdict(ppo).items() if k != "episode_length"}
    raw = {"env": {"name": env_name, **env}, "ppo": ppo_raw, "run": run}
    if sweep is not None:
        raw["sweep"] = sweep
    return TrainSpec(env_name=env_name, env_overrides=env, ppo=ppo, run=run, sweep=sweep, raw=raw)


def load(path: str | None = None, sets: list[str] | tuple = (), default: str = "slayo_tmaze") -> TrainSpec:
    """Read, override and validate a training config (the packaged default when `path` is None)."""
    cfg, _ = read_config(path, default)
    return validate(apply_sets(cfg, list(sets)))

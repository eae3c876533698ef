"""Training configs: YAML files with sections `env`, `ppo`, `run` (and `sweep` for ablations),
validated against a schema so that an unknown key, a wrong type or an impossible value is an error
that names it. `--set a.b=value` overrides use dotted keys; values are parsed as YAML (every YAML
1.2 number spelling: `1e-3`, `.5`, `1_000`). Loading, `--set` and the type rules are those of
`jaxrobot.config`, shared with `jr.make`, `jaxrobot experiment` and `jaxrobot render`.

    env:   name: TMazeSearch, then any field of the env's config (`jr.envs.default_config(name)`)
    ppo:   any field of `jaxrobot.agents.ppo.PPOConfig`
    run:   any field of `RunConfig` (seed, chunking, checkpoints, evaluation, video, logs)
    sweep: settings: {name: {exp: .., yolo: .., hit: .., step: .., learning_rate: .., ...}}, seeds: N
           (optional; a setting holds reward weights and/or dynamic PPO hyperparameters, HPARAM_KEYS)

A config file that is empty or holds only comments is an error (`ConfigError`: "holds no
settings"), not a run of the built-in defaults: omit `--config` to train on the packaged default.
`TrainSpec.raw` is the fully resolved config (every field of every section, defaults included);
`validate(raw)` gives back an equal spec, so a run directory's config.yaml re-runs it exactly.
"""
from __future__ import annotations

import dataclasses
from typing import Any

from .. import config as _cfg
from .. import envs
from ..config import ConfigError
from .ppo import PPOConfig

__all__ = ["ConfigError", "RunConfig", "RUN_DEFAULTS", "TrainSpec", "validate", "load", "read_config",
           "apply_sets", "packaged_config", "SECTIONS", "HPARAM_KEYS", "WEIGHT_KEYS"]

SECTIONS = ("env", "ppo", "run", "sweep")


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """The `run:` section of a training config."""

    seed: int = 0  # PRNG seed of the training run
    chunk_iterations: int = 10  # PPO iterations per compiled call (progress, logs, checkpoints between)
    checkpoint_every: int = 1  # chunks between checkpoints (0: only the final one)
    max_checkpoints: int = 2  # checkpoints kept on disk
    eval_episodes: int = 1024  # fresh episodes for DIR/eval.json
    eval_seed: int = 12345
    eval_every: int = 10  # iterations between fresh-episode evaluations during training (the curves' headline; 0: none)
    eval_every_episodes: int = 256  # fresh episodes per such evaluation (>= 64; also the final evaluation's batch)
    video: bool = True  # GIF of the trained policy (DIR/policy.gif)
    video_steps: int = 400
    plots: bool = True  # DIR/curves.png
    tensorboard: bool = True  # DIR/tb/
    progress: bool = True  # progress bar on stderr
    stop_after_chunks: int = 0  # > 0: stop (as if killed) after this many chunks; for tests of --resume
    # JAX's persistent compilation cache (repeated runs load their programs instead of compiling):
    # "auto" the user cache folder (~/.cache/jaxrobot/xla; $JAXROBOT_COMPILE_CACHE=off disables it), a folder, or off
    compile_cache: str | bool = "auto"
    xla_gpu_autotune_level: int = -1  # GPU only: XLA's autotuning level (0 none ... 4 XLA's default); -1 leaves XLA_FLAGS as is

    def __post_init__(self):
        cc = self.compile_cache  # YAML reads a bare `off` / `on` as a boolean
        object.__setattr__(self, "compile_cache", "auto" if cc is True else "off" if cc is False else str(cc))
        for k in ("chunk_iterations", "eval_episodes", "video_steps", "max_checkpoints"):
            if getattr(self, k) < 1:
                raise ValueError(f"run.{k} must be >= 1, got {getattr(self, k)}")
        if not -1 <= self.xla_gpu_autotune_level <= 4:
            raise ValueError(f"run.xla_gpu_autotune_level must be in [-1, 4], got {self.xla_gpu_autotune_level}")
        for k in ("checkpoint_every", "stop_after_chunks", "seed", "eval_seed", "eval_every"):
            if getattr(self, k) < 0:
                raise ValueError(f"run.{k} must be >= 0, got {getattr(self, k)}")
        if self.eval_every_episodes < 64:
            raise ValueError(f"run.eval_every_episodes must be >= 64 (no success rate over fewer episodes), "
                             f"got {self.eval_every_episodes}")


# run: section as a dict (the defaults of RunConfig)
RUN_DEFAULTS: dict[str, Any] = _cfg.to_dict(RunConfig())

SWEEP_KEYS = {"settings", "seeds"}
WEIGHT_KEYS = {"exp", "yolo", "hit", "step"}
# dynamic PPO hyperparameters a sweep setting may vary (jaxrobot.agents.ppo.HPARAM_NAMES)
HPARAM_KEYS = {"learning_rate", "ent_coef", "clip_eps", "vf_coef", "gamma", "gae_lambda", "max_grad_norm"}


def packaged_config(name: str) -> str:
    """Text of the packaged config `configs/<name>.yaml` (`jaxrobot.config.packaged_text`)."""
    return _cfg.packaged_text(name)


def read_config(path: str | None, default: str = "slayo_tmaze") -> tuple[dict, str]:
    """(mapping, source) from a YAML file, or the packaged default when `path` is None
    (`jaxrobot.config.read_mapping`: empty, non-UTF-8, invalid or non-mapping files are errors)."""
    return _cfg.read_mapping(path, default)


def apply_sets(cfg: dict, sets: list[str]) -> dict:
    """Apply `key=value` overrides with dotted keys (`ppo.learning_rate=1e-3`, `env.episode_length=300`)."""
    return _cfg.apply_sets(cfg, sets)


@dataclasses.dataclass(frozen=True)
class TrainSpec:
    """A validated training config."""

    env_name: str
    env_overrides: dict
    ppo: Any  # PPOConfig
    run: dict
    sweep: dict | None
    raw: dict  # the fully resolved config (every field), as written to DIR/config.yaml
    env_config: Any = None  # the env's resolved config dataclass

    def make_env(self):
        """The unbatched env of the `env` section (`jr.make(name, **overrides)`)."""
        try:
            return envs.make(self.env_name, **self.env_overrides)
        except (KeyError, ValueError, TypeError) as e:
            raise ConfigError(f"section 'env': {e.args[0] if e.args else e}")


def validate(cfg: dict) -> TrainSpec:
    """Check a config mapping against the schema; returns a TrainSpec or raises ConfigError."""
    if not isinstance(cfg, dict):
        raise ConfigError(f"a training config must be a mapping of sections, got {cfg!r}")
    bad = sorted(set(cfg) - set(SECTIONS))
    if bad:
        raise _cfg.UnknownKeyError(f"unknown section(s) {bad}; known sections: {list(SECTIONS)}")
    for s in SECTIONS:
        if cfg.get(s) is not None and not isinstance(cfg[s], dict):
            raise ConfigError(f"section {s!r} must be a mapping, got {cfg[s]!r}")
    env = dict(cfg.get("env") or {})
    env_name = env.pop("name", "TMazeSearch")
    if not isinstance(env_name, str):
        raise ConfigError(f"env.name must be a string, got {env_name!r}")
    if env_name not in envs.registered():
        raise _cfg.UnknownKeyError(f"env.name: unknown environment {env_name!r}; registered: {envs.registered()}")
    # env keys checked now (types, ranges) so that errors come before any compilation
    env_cfg = _cfg.replace(envs.default_config(env_name), env, "env")
    env = {k: getattr(env_cfg, k) for k in env}
    ppo_section = dict(cfg.get("ppo") or {})
    if "episode_length" in ppo_section:
        raise ConfigError("ppo.episode_length: the episode's step limit is the env's; set env.episode_length")
    ppo = _cfg.build(PPOConfig, ppo_section, "ppo")
    run = _cfg.to_dict(_cfg.build(RunConfig, cfg.get("run") or {}, "run"))
    sweep = cfg.get("sweep")
    if sweep is not None:
        bad = sorted(set(sweep) - SWEEP_KEYS)
        if bad:
            raise _cfg.UnknownKeyError(f"unknown key(s) {bad} in section 'sweep'; known keys: {sorted(SWEEP_KEYS)}")
        settings = sweep.get("settings")
        if not isinstance(settings, dict) or not settings:
            raise ConfigError("sweep.settings must be a non-empty mapping of name -> reward weights / hyperparameters")
        clean = {}
        params = set(envs.param_names(env_name))  # the env's dynamic params (default_params() fields)
        for name, w in settings.items():
            if w is not None and not isinstance(w, dict):
                raise ConfigError(f"sweep.settings.{name} must be a mapping, got {w!r}")
            w = dict(w or {})
            bad = sorted(set(w) - params - HPARAM_KEYS)
            if bad:
                raise _cfg.UnknownKeyError(f"unknown key(s) {bad} in sweep.settings.{name}: not a dynamic param of "
                                           f"{env_name} ({sorted(params)}) nor a PPO hyperparameter; "
                                           f"known: {sorted(params | HPARAM_KEYS)}")
            clean[str(name)] = {k: _cfg.convert(v, float, f"sweep.settings.{name}.{k}") for k, v in w.items()}
            for k in ("learning_rate", "clip_eps", "max_grad_norm"):
                if k in clean[str(name)] and not clean[str(name)][k] > 0:
                    raise ConfigError(f"sweep.settings.{name}.{k} must be > 0, got {clean[str(name)][k]}")
            for k in ("gamma", "gae_lambda"):
                if k in clean[str(name)] and not 0 <= clean[str(name)][k] <= 1:
                    raise ConfigError(f"sweep.settings.{name}.{k} must be in [0, 1], got {clean[str(name)][k]}")
        seeds = _cfg.convert(sweep.get("seeds", 8), int, "sweep.seeds")
        if seeds < 1:
            raise ConfigError(f"sweep.seeds must be >= 1, got {seeds}")
        sweep = {"settings": clean, "seeds": seeds}
    ppo_raw = {k: v for k, v in _cfg.to_dict(ppo).items() if k != "episode_length"}
    raw = {"env": {"name": env_name, **_cfg.to_dict(env_cfg)}, "ppo": ppo_raw, "run": run}
    if sweep is not None:
        raw["sweep"] = sweep
    return TrainSpec(env_name=env_name, env_overrides=env, ppo=ppo, run=run, sweep=sweep, raw=raw,
                     env_config=env_cfg)


def load(path: str | None = None, sets: list[str] | tuple = (), default: str = "slayo_tmaze") -> TrainSpec:
    """Read, override and validate a training config (the packaged default when `path` is None)."""
    cfg, _ = read_config(path, default)
    return validate(apply_sets(cfg, list(sets)))

"""The papers' experiments, run as `jaxrobot experiment NAME [--config F] [--out DIR] [--set key=value ...]`.

Each experiment is a module here with a frozen dataclass config (defaults sized for a 2-core CPU;
a packaged `configs/<name>_gpu.yaml` for a GPU) and `main(config_path, out, sets) -> int`.
"""
from __future__ import annotations

import importlib

# experiment name (CLI) -> module under jaxrobot.experiments
EXPERIMENTS = {
    "rliac": "rliac",
    "rliac-ppo": "rliac_ppo",
    "informed-search": "informed_search",
    "curious-george": "curious_george",
}


def run(name: str, config: str | None, out: str | None, sets: list[str]) -> int:
    """Run experiment `name` (a key of `EXPERIMENTS`); errors name the problem."""
    if name not in EXPERIMENTS:
        raise SystemExit(f"error: unknown experiment {name!r}; known: {sorted(EXPERIMENTS)}")
    try:
        mod = importlib.import_module(f"{__name__}.{EXPERIMENTS[name]}")
    except ModuleNotFoundError as e:
        if e.name == f"{__name__}.{EXPERIMENTS[name]}":
            raise SystemExit(f"error: experiment {name!r} is not installed in this version")
        raise
    return mod.main(config, out, sets)

"""Hypothesis example counts for the two test tiers.

The profile comes from `JR_HYPOTHESIS_PROFILE` (`fast` or `thorough`); `tests/conftest.py` loads it and
switches to `thorough` for the slow tier (`python -m pytest -m slow`). Property tests write their full
example count as `max_examples=examples(N)`: the thorough profile runs N, the fast one about a quarter
(at least 3), so every property still runs in the fast tier, on fewer draws.
"""
from __future__ import annotations

import math
import os

PROFILES = ("fast", "thorough")
FAST_FRACTION = 0.25
FAST_MIN = 3


def profile() -> str:
    """The active profile name, from `JR_HYPOTHESIS_PROFILE` (default `fast`)."""
    name = os.environ.get("JR_HYPOTHESIS_PROFILE", "fast")
    if name not in PROFILES:
        raise ValueError(f"JR_HYPOTHESIS_PROFILE must be one of {PROFILES}, got {name!r}")
    return name


def examples(full: int) -> int:
    """`full` under the thorough profile; max(FAST_MIN, ceil(full * FAST_FRACTION)) (never above full)
    under the fast one."""
    if profile() == "thorough":
        return int(full)
    return int(min(full, max(FAST_MIN, math.ceil(full * FAST_FRACTION))))

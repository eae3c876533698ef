"""Test tiers, Hypothesis profiles, per-test time limits and shared, cached set-up.

Tiers: `python -m pytest` runs the fast tier (everything not marked `slow`); `python -m pytest -m slow`
runs the slow tier: the end-to-end runs, and every Hypothesis property test again at its full example
count (the `thorough` profile). Markers are registered in pyproject.toml (strict: a typo is an error).

Time limits (pytest-timeout): `FAST_TIMEOUT` seconds per fast-tier test and `SLOW_TIMEOUT` per slow one
(a `@pytest.mark.timeout(...)` on a test wins); a test that hangs fails with its name.

Compilation cache: one persistent XLA cache folder for the whole run (see `_TEST_CACHE` below).

Shared set-up: session-scoped fixtures build the envs and trainers that several test files use, once,
on first use (never at import or collection time).
"""
from __future__ import annotations

import os
import tempfile

import pytest
from hypothesis import HealthCheck, settings

# One persistent XLA compilation cache for the whole test run: both tiers, every xdist worker and the
# subprocesses the tests start share it, so a program one test compiled is loaded, not compiled again, by
# the next (CI runs the fast tier, then the slow tier, on one machine). Cache keys hash the program, the
# flags and the jax version, so a code change never loads a stale program. JR_TEST_COMPILE_CACHE=off
# runs the suite without it (then `jaxrobot train` in tests runs without its default cache as well);
# any other value names the folder.
_TEST_CACHE = os.environ.get("JR_TEST_COMPILE_CACHE", os.path.join(tempfile.gettempdir(), "jaxrobot-test-xla-cache"))
if _TEST_CACHE.strip().lower() in ("", "off", "0", "false", "no", "none"):
    os.environ.setdefault("JAXROBOT_COMPILE_CACHE", "off")
else:
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", _TEST_CACHE)
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.3")
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "0")
    os.environ.setdefault("JAXROBOT_COMPILE_CACHE", _TEST_CACHE)

FAST_TIMEOUT = 240  # seconds per fast-tier test
SLOW_TIMEOUT = 1500  # seconds per slow-tier test

_COMMON = dict(deadline=None, database=None, print_blob=True,
               suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
settings.register_profile("fast", max_examples=10, derandomize=True, **_COMMON)
settings.register_profile("thorough", max_examples=100, derandomize=True, **_COMMON)


def _selects_slow(markexpr: str) -> bool:
    """Whether a `-m` expression selects the slow tier (`slow`, `slow and ...`; not `not slow`)."""
    e = " ".join(markexpr.split())
    return "slow" in e and "not slow" not in e


def pytest_configure(config):
    """Pick the Hypothesis profile before any test module is imported (`examples(N)` reads it)."""
    if _selects_slow(config.getoption("markexpr") or "") and "JR_HYPOTHESIS_PROFILE" not in os.environ:
        os.environ["JR_HYPOTHESIS_PROFILE"] = "thorough"
    import _hyp

    settings.load_profile(_hyp.profile())


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Under the thorough profile, property tests belong to the slow tier; every test gets its tier's
    time limit unless it sets its own. Runs before `-m` deselects."""
    import _hyp

    thorough = _hyp.profile() == "thorough"
    for item in items:
        fn = getattr(item, "obj", None)
        if thorough and getattr(fn, "is_hypothesis_test", False):
            item.add_marker(pytest.mark.slow)
        if item.get_closest_marker("timeout") is None:
            slow = item.get_closest_marker("slow") is not None
            item.add_marker(pytest.mark.timeout(SLOW_TIMEOUT if slow else FAST_TIMEOUT))


# ------------------------------------------------------------------ shared set-up (built on first use)
@pytest.fixture(scope="session")
def tmaze_env():
    """The default `TMazeSearch` env (unbatched, unwrapped), shared by the env and task tests."""
    import jaxrobot as jr

    return jr.make("TMazeSearch")


@pytest.fixture(scope="session")
def tmaze_step(tmaze_env):
    """`jax.jit(tmaze_env.step)`, one compiled program shared by every test that steps one state."""
    import jax

    return jax.jit(tmaze_env.step)


@pytest.fixture(scope="session")
def tmaze_vmapped(tmaze_env):
    """(`jit(vmap(reset))`, `jit(vmap(step))`) of the default TMazeSearch, compiled once per batch size."""
    import jax

    return jax.jit(jax.vmap(tmaze_env.reset)), jax.jit(jax.vmap(tmaze_env.step))


# Small configs of every registered env for the env-contract tests (tests/test_env_contract.py) and
# the per-env viewer / training / sweep cases: the same code paths as the defaults, fewer pixels,
# beams and worlds. A registered env without an entry here is checked at its defaults.
CONTRACT_CONFIGS = {
    "TMazeSearch": dict(bank_size=2, map_beams=2, camera_width=16, camera_height=12, episode_length=8),
    "ObjectSearch": dict(bank_size=2, lidar_beams=16, obs_lidar=4, camera_width=16, camera_height=12, seam_rays=8,
                         coverage_rays=4, crop=3, camera_max_boxes=4, camera_max_objects=4, episode_length=8),
    "SaliencyExploration": dict(sim=dict(regions="rooms", num_orientations=1, frames_per_region=1, camera_width=16,
                                         camera_height=12, random_features=16, memory=256, samples_per_learn=64,
                                         steps_per_learn=2, batch_size=32),
                                budget_s=40.0, distill_features=8, distill_hidden=16, novelty_cell=1.0, episode_length=8),
}


@pytest.fixture(scope="session")
def contract_env():
    """`contract_env(name)`: the registered env `name` at its small `CONTRACT_CONFIGS` config (unbatched,
    unwrapped), built once per session on first use; "<name>@<backend>" builds it on that robot
    backend (e.g. "TMazeSearch@mjx")."""
    import jaxrobot as jr

    cache = {}

    def get(name):
        if name not in cache:
            base, _, backend = name.partition("@")
            extra = {"backend": backend} if backend else {}
            cache[name] = jr.make(base, **CONTRACT_CONFIGS.get(base, {}), **extra)
        return cache[name]

    return get

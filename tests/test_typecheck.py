"""mypy, with the configuration of pyproject.toml's [tool.mypy] (files = jaxrobot/), passes
(skipped when mypy is not installed: `pip install -e ".[test]"` brings it)."""
from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_mypy_passes():
    if importlib.util.find_spec("mypy") is None:
        pytest.skip("mypy is not importable (it is in the `test` extra: pip install -e '.[test]')")
    out = subprocess.run([sys.executable, "-m", "mypy", "--config-file", str(ROOT / "pyproject.toml")], cwd=ROOT,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, f"mypy (pyproject.toml's [tool.mypy]) failed:\n{out.stdout}{out.stderr}"


def test_mypy_config_checks_the_package():
    text = (ROOT / "pyproject.toml").read_text()
    assert "[tool.mypy]" in text
    section = text.split("[tool.mypy]", 1)[1].split("\n[", 1)[0]
    assert 'files = ["jaxrobot"]' in section, section

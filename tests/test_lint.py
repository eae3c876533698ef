"""ruff, with the rule set of pyproject.toml's [tool.ruff], passes on jaxrobot/, tests/, eval/ and train/
(skipped when ruff is not installed: `pip install -e ".[test]"` brings it)."""
from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PATHS = ["jaxrobot", "tests", "eval", "train"]


def _ruff() -> list[str] | None:
    if importlib.util.find_spec("ruff") is not None:
        return [sys.executable, "-m", "ruff"]
    exe = shutil.which("ruff")
    return [exe] if exe else None


def test_ruff_passes():
    cmd = _ruff()
    if cmd is None:
        pytest.skip("ruff is not installed (it is in the `test` extra: pip install -e '.[test]')")
    out = subprocess.run(cmd + ["check", "--no-cache", "--output-format", "concise", *PATHS], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, f"ruff check {' '.join(PATHS)} failed:\n{out.stdout}{out.stderr}"


def test_ruff_config_selects_pyflakes_and_syntax_errors():
    text = (ROOT / "pyproject.toml").read_text()
    assert "[tool.ruff.lint]" in text
    sel = next(line for line in text.splitlines() if line.startswith("select = "))
    assert '"F"' in sel and '"E9"' in sel, sel

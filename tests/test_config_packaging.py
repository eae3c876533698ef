"""The packaged configs: top-level `configs/` is the only config folder, shipped inside the package
as `jaxrobot/configs/` (a package-dir mapping) for both editable and wheel installs."""
from __future__ import annotations

import os
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

from jaxrobot import config as J

ROOT = Path(__file__).resolve().parents[1]


def test_configs_is_the_only_config_folder_and_has_no_duplicates():
    assert not (ROOT / "jaxrobot" / "configs").exists()
    files = sorted((ROOT / "configs").glob("*.yaml"))
    assert files and J.packaged_dir() == ROOT / "configs"
    texts = [f.read_bytes() for f in files]
    assert len(set(texts)) == len(texts), "two configs are byte-identical copies"
    assert J.packaged_names() == [f.stem for f in files]
    for f in files:
        assert J.packaged_text(f.stem) == f.read_text()


def test_pyproject_lists_every_package_and_maps_configs():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    found = sorted(".".join(p.relative_to(ROOT).parts[:-1]) for p in (ROOT / "jaxrobot").rglob("__init__.py"))
    assert sorted(meta["packages"]) == sorted(found + ["jaxrobot.configs"])
    assert meta["package-dir"] == {"jaxrobot.configs": "configs"}
    assert meta["package-data"]["jaxrobot.configs"] == ["*.yaml"]


@pytest.mark.slow
def test_wheel_ships_the_configs_and_finds_them_installed(tmp_path):
    wheels = tmp_path / "w"
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", str(ROOT), "-w", str(wheels), "--no-deps", "-q"],
                       capture_output=True, text=True, timeout=600, cwd=tmp_path)
    if r.returncode != 0 and "No matching distribution" in r.stderr:
        pytest.skip("no setuptools/wheel for an isolated build on this machine")
    assert r.returncode == 0, r.stderr[-2000:]
    (whl,) = wheels.glob("jaxrobot-*.whl")
    names = zipfile.ZipFile(whl).namelist()
    shipped = sorted(Path(n).stem for n in names if n.startswith("jaxrobot/configs/") and n.endswith(".yaml"))
    assert shipped == J.packaged_names()
    assert not any(n.startswith("configs/") for n in names)  # no top-level `configs` package
    target = tmp_path / "site"
    r = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target), str(whl)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    code = ("import jaxrobot, jaxrobot.config as J; from jaxrobot.agents import config as C; "
            "print(jaxrobot.__file__); print(J.packaged_dir()); print(C.load(None).env_name)")
    env = dict(os.environ, PYTHONPATH=str(target))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=tmp_path,
                       env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    file, where, name = r.stdout.strip().splitlines()[-3:]
    assert file.startswith(str(target)) and where == str(target / "jaxrobot" / "configs") and name == "TMazeSearch"

"""Provenance of a result file: the commit and state of the source tree, the machine, the library
versions, the command line and the date, as one JSON-ready dict (`provenance()`)."""
from __future__ import annotations

import datetime as _dt
import importlib.metadata as _md
import os
import platform
import subprocess
import sys

import jax

_REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _git(*args: str) -> str | None:
    try:
        p = subprocess.run(["git", "-C", _REPO, *args], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return p.stdout.rstrip() if p.returncode == 0 else None


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for ln in f:
                if ln.startswith("model name"):
                    return ln.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _prog(argv0: str) -> str:
    """The program of the command line: a script of the source tree by its path in it, else its name."""
    p = os.path.abspath(argv0)
    if os.path.isfile(p) and p.startswith(_REPO + os.sep):
        return "python3 " + os.path.relpath(p, _REPO)
    return os.path.basename(argv0)


def provenance() -> dict:
    """{"commit", "dirty", "date", "command", "device", "backend", "cpu", "cpu_count", "load_avg",
    "versions"} of this process. `commit` is `git rev-parse HEAD` of the source tree (or the
    JAXROBOT_COMMIT environment variable where the tree holds no .git); `dirty` lists the tracked
    files that differ from it (None when unknown)."""
    commit = (_git("rev-parse", "HEAD") or "").strip() or os.environ.get("JAXROBOT_COMMIT")
    status = _git("status", "--porcelain", "--untracked-files=no")
    dirty = None if status is None else [ln[3:] for ln in status.splitlines() if ln.strip()]
    versions = {}
    for pkg in ("jax", "jaxlib", "numpy", "flax", "optax", "mujoco", "mujoco-mjx"):
        try:
            versions[pkg] = _md.version(pkg)
        except _md.PackageNotFoundError:
            pass
    try:
        load = list(os.getloadavg())
    except OSError:
        load = None
    return {"commit": commit, "dirty": dirty,
            "date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "command": " ".join([_prog(sys.argv[0])] + sys.argv[1:]) if sys.argv else None,
            "device": str(jax.devices()[0]), "backend": jax.default_backend(), "cpu": _cpu_model(),
            "cpu_count": os.cpu_count(), "load_avg": load, "versions": versions}

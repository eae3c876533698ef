"""Time `import jaxrobot` against `import jax` alone, each in fresh interpreters (median of N runs).

usage: python eval/import_time.py [--runs 7]
Prints the median wall time of `import jax`, of `import jaxrobot`, and their difference (seconds).
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import sys


def _time(stmt: str) -> float:
    code = f"import time; t = time.perf_counter(); {stmt}; print(time.perf_counter() - t)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=7)
    a = ap.parse_args()
    if a.runs < 1:
        raise SystemExit("--runs must be >= 1")
    _time("import jaxrobot")  # warm the file cache
    jx = statistics.median(_time("import jax") for _ in range(a.runs))
    jr = statistics.median(_time("import jaxrobot") for _ in range(a.runs))
    print(f"import jax {jx:.3f} s, import jaxrobot {jr:.3f} s, jaxrobot beyond jax {jr - jx:.3f} s "
          f"(median of {a.runs})")


if __name__ == "__main__":
    main()

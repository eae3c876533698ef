"""Fresh-episode success against PPO iterations, out_of_step on / off, from the evaluation lines of
the time_to_success logs under train/results/out_of_step/*/log.txt (finished runs are also in
time_to_success.json there); writes docs/img/training/out_of_step_cpu.png."""
import glob
import os
import re

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

LINE = re.compile(r"B=(\d+) seed=(\d+) out_of_step=(True|False) it=(\d+) .* success=([0-9.]+)")
here = os.path.dirname(os.path.abspath(__file__))
curves: dict = {}
for path in sorted(glob.glob(os.path.join(here, "*", "log.txt"))):
    res = os.path.join(os.path.dirname(path), "time_to_success.json")
    done = set()  # runs that finished (a run still going is left out)
    if os.path.exists(res):
        import json
        done = {(r["batch"], r["seed"], r["out_of_step"]) for r in json.load(open(res))["runs"]}
    for line in open(path):
        m = LINE.search(line)
        if m:
            b, s, o, it, sr = m.groups()
            if (int(b), int(s), o == "True") in done:
                curves.setdefault((int(b), int(s), o == "True"), []).append((int(it), float(sr)))
fig, ax = plt.subplots(figsize=(6.4, 3.8))
for (b, s, o), pts in sorted(curves.items()):
    ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-" if o else "s--", ms=3,
            label=f"B={b} seed {s} out_of_step {'on' if o else 'off'}")
ax.axhline(0.95, color="0.5", lw=0.8)
ax.set_xlabel("PPO iteration")
ax.set_ylabel("success on 512 fresh episodes")
ax.grid(alpha=0.3)
ax.legend(fontsize=7)
fig.tight_layout()
out = os.path.normpath(os.path.join(here, "..", "..", "..", "docs", "img", "training", "out_of_step_cpu.png"))
fig.savefig(out, dpi=110)
print("wrote", out)
for k, pts in sorted(curves.items()):
    hit = next((it for it, sr in pts if sr >= 0.95), None)
    print(k, "iterations to 0.95:", hit, "last:", pts[-1])

"""Per-setting success rate (training episodes) by iteration, from a sweep's metrics.jsonl, and final eval."""
import json
import sys
import numpy as np
d = sys.argv[1]
rows = [json.loads(x) for x in open(f"{d}/metrics.jsonl")]
names = sorted({r["setting"] for r in rows}, key=lambda n: [r["setting"] for r in rows].index(n))
for n in names:
    sel = [r for r in rows if r["setting"] == n]
    its = sorted({r["iteration"] for r in sel})
    seeds = sorted({r["seed"] for r in sel})
    a = np.full((len(seeds), len(its)), np.nan)
    for r in sel:
        a[r["seed"], its.index(r["iteration"])] = r.get("success_rate", np.nan) if r.get("success_rate") is not None else np.nan
    marks = [i for i in (25, 50, 75, 100, 150, 200, 250, 300) if i <= its[-1]]
    s = " ".join(f"it{i}:" + "".join(f"{int(min(9, 10 * np.nanmean(a[k, max(0, i - 10):i]))) if np.isfinite(np.nanmean(a[k, max(0, i - 10):i])) else '-'}" for k in range(len(seeds))) for i in marks)
    print(f"{n:20s} {s}")
try:
    e = json.load(open(f"{d}/sweep_eval.json"))
    for n in names:
        print(f"{n:20s} eval success per seed {np.round(e['per_run']['success_rate'][names.index(n) * e['seeds']:(names.index(n) + 1) * e['seeds']], 2).tolist()}")
    print("env steps/s", f"{e['env_steps_per_s']:.3g}", "wall", f"{e['wall_s']:.0f}")
except Exception as ex:
    print("no eval", ex)

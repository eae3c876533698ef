"""Where compile time goes: the training, init and evaluation programs of a training config.

    python eval/compile_report.py [--config configs/slayo_gpu.yaml] [--set env.pose_source=odometry]
                                  [--batch 8] [--eval-episodes N] [--top 8] [--json out.json]

For each program that `jaxrobot train` compiles, built exactly as the trainer builds it:
- init:  `trainer.init` (env reset of `ppo.num_envs` envs, network init, normaliser prime),
- train: `trainer.run(state, run.chunk_iterations)` (one chunk of PPO iterations),
- eval:  `ppo.evaluate`'s program (`run.eval_episodes` fresh episodes, deterministic policy),
it prints the tracing + lowering seconds (`jit(f).lower(...)`), the compile seconds
(`lowered.compile()`), the HLO instruction count before (`lowered.as_text()`) and after XLA's
optimisation (`compiled.as_text()`), the jaxpr equation count, and the largest contributors:
- stage: optimised HLO instructions by the jaxrobot module that emitted them (op metadata
  `source_file`), e.g. sensors/lidar.py, mapping/occupancy.py, agents/ppo/train.py,
- lines: the source lines with the most jaxpr equations (a Python `for` loop that unrolls shows
  up as one line with many equations),
- loops: every `scan` / `while` in the jaxpr with its length, unroll factor, body size and line,
- shapes: source lines traced with more than one distinct output shape (one piece of code
  specialised for several shapes, e.g. the same ray code for 13, 4 and 32 beams).
No program is run: arguments are abstract (`jax.eval_shape`), so sizes cost only what the compiler
does with them. `--batch` replaces `ppo.num_envs` (the minibatch split follows: `ppo.minibatch_size`
is capped at num_envs * rollout_length); the eval program keeps `run.eval_episodes` unless
`--eval-episodes` is given. `--compile-cache DIR` compiles through JAX's persistent cache (off by
default here): run twice to see what a repeated `jaxrobot train` pays (tracing and lowering stay). Every figure also goes through `record.emit` (one row per program and
figure; variant = program name) for the GPU ledger.
"""
from __future__ import annotations

import argparse
import ast
import collections
import dataclasses
import functools
import json
import os
import re
import sys
import time
from typing import Any

import jax
import jax.extend.core

from jaxrobot.agents import config as C
from jaxrobot.agents.loop import enable_compile_cache
from jaxrobot.agents.ppo.evaluate import episodes
from jaxrobot.agents.ppo import make_train

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from record import emit  # noqa: E402

PKG = os.path.dirname(os.path.dirname(os.path.abspath(C.__file__)))  # .../jaxrobot
_LOOPS = ("scan", "while")


def hlo_instructions(text: str) -> int:
    """Instructions in an HLO module's text: lines of the form `name = shape op(...)`."""
    return sum(1 for ln in text.splitlines() if _INSTR.match(ln))


_INSTR = re.compile(r"^\s*(ROOT\s+)?[%\w.\-]+\s*=\s*\S")
_FRAME = re.compile(r"stack_frame_id=(\d+)")


def _module_of(path: str) -> str:
    """A short name for a source file: its path inside jaxrobot/ (or eval/, tests/), else 'other'."""
    path = path.replace("\\", "/")
    i = path.rfind("/jaxrobot/")
    if i >= 0:
        return path[i + len("/jaxrobot/"):]
    for top in ("/eval/", "/tests/", "/train/"):
        i = path.rfind(top)
        if i >= 0:
            return path[i + 1:]
    return OTHER


OTHER = "other (jax / flax / optax internals)"


def _frame_files(text: str) -> dict[str, str]:
    """stack_frame_id -> source file of the HLO module's StackFrames table (XLA's op metadata)."""
    sect, files, locs, frames = None, {}, {}, {}
    for ln in text.splitlines():
        if ln.startswith("%") or ln.startswith("ENTRY"):
            break
        st = ln.strip()
        if st in ("FileNames", "FunctionNames", "FileLocations", "StackFrames"):
            sect = st
            continue
        m = re.match(r"(\d+)\s+(.*)", st)
        if not m:
            continue
        i, rest = m.groups()
        if sect == "FileNames":
            files[i] = rest.strip('"')
        elif sect == "FileLocations":
            f = re.search(r"file_name_id=(\d+)", rest)
            locs[i] = files.get(f.group(1), "") if f else ""
        elif sect == "StackFrames":
            f = re.search(r"file_location_id=(\d+)", rest)
            frames[i] = locs.get(f.group(1), "") if f else ""
    return frames


def hlo_by_module(text: str) -> collections.Counter:
    """Optimised-HLO instructions per emitting module (the innermost user frame of each
    instruction's metadata); instructions without metadata count as 'no metadata' (made by XLA:
    parameters, constants, copies, fusion wrappers)."""
    frames = _frame_files(text)
    c: collections.Counter = collections.Counter()
    for ln in text.splitlines():
        if not _INSTR.match(ln):
            continue
        m = _FRAME.search(ln)
        c[_module_of(frames.get(m.group(1), "")) if m else "no metadata"] += 1
    return c


def _user_frames(eqn) -> list[tuple[str, int, str]]:
    """(module, line, function) of every frame of `eqn`'s traceback inside the project (or eval/),
    innermost first."""
    tb = eqn.source_info.traceback
    if tb is None:
        return []
    out = []
    for fr in tb.frames:
        mod = _module_of(fr.file_name)
        if mod != OTHER:
            out.append((mod, fr.line_num, fr.function_name))
    return out


def _sub_jaxprs(eqn):
    for v in eqn.params.values():
        for x in (v if isinstance(v, (list, tuple)) else (v,)):
            if isinstance(x, jax.extend.core.ClosedJaxpr):
                yield x.jaxpr
            elif isinstance(x, jax.extend.core.Jaxpr):
                yield x


def _count_eqns(jaxpr) -> int:
    return sum(1 + sum(_count_eqns(j) for j in _sub_jaxprs(e)) for e in jaxpr.eqns)


def _source_path(mod: str) -> str:
    path = os.path.join(PKG, mod)
    return path if os.path.isfile(path) else os.path.join(os.path.dirname(PKG), mod)


@functools.lru_cache(maxsize=None)
def _for_loops(mod: str) -> tuple[tuple[int, int], ...]:
    """(first line, last line) of every Python `for` statement (and comprehension) in a module."""
    try:
        with open(_source_path(mod)) as f:
            tree = ast.parse(f.read())
    except (OSError, SyntaxError):
        return ()
    kinds = (ast.For, ast.ListComp, ast.GeneratorExp, ast.DictComp, ast.SetComp)
    return tuple((n.lineno, n.end_lineno or n.lineno) for n in ast.walk(tree) if isinstance(n, kinds))


def _enclosing_for(mod: str, line: int) -> int | None:
    """First line of the innermost `for` / comprehension of `mod` spanning `line`, or None."""
    best = None
    for lo, hi in _for_loops(mod):
        if lo <= line <= hi and (best is None or lo >= best[0]):
            best = (lo, hi)
    return best[0] if best else None


_CALLS = ("pjit", "closed_call", "core_call", "custom_jvp_call", "custom_vjp_call", "remat", "checkpoint")


def jaxpr_stats(closed) -> dict:
    """Of a ClosedJaxpr: equation count; `lines` (innermost project line -> equations); `stages`
    (every project line on an equation's call stack -> equations, i.e. inclusive counts, so the
    env's `step` lines that call lidar / SLAM / mapping rank by what they trace); `unrolled`
    (Python `for` loops / comprehensions on an equation's call stack -> equations traced inside
    them: each of those loops is unrolled into the program); `loops` (every scan / while with its
    length, unroll factor and body size); `multi_shape` (innermost lines traced at several
    distinct output shapes)."""
    lines: collections.Counter = collections.Counter()
    stages: collections.Counter = collections.Counter()
    unrolled: collections.Counter = collections.Counter()
    shapes: dict = collections.defaultdict(set)
    loops: list[dict] = []

    def walk(jaxpr, depth):
        for e in jaxpr.eqns:
            frs = _user_frames(e)
            prim = e.primitive.name
            if frs and prim not in _CALLS:
                lines[frs[0]] += 1
                for fr in set(frs):
                    stages[fr] += 1
                for lp in {(m, _enclosing_for(m, ln)) for m, ln, _ in frs}:
                    if lp[1] is not None:
                        unrolled[lp] += 1
                if prim not in _LOOPS:
                    shapes[frs[0]].add(tuple(tuple(getattr(v.aval, "shape", ())) for v in e.outvars))
            if prim in _LOOPS:
                body = e.params.get("jaxpr") or e.params.get("body_jaxpr")
                body = getattr(body, "jaxpr", body)
                loops.append({"kind": prim, "length": e.params.get("length"),
                              "unroll": e.params.get("unroll", 1), "body_eqns": _count_eqns(body) if body else 0,
                              "depth": depth, "where": "%s:%d %s" % frs[0] if frs else "?"})
            for j in _sub_jaxprs(e):
                walk(j, depth + (prim in _LOOPS))

    walk(closed.jaxpr, 0)
    multi = {fr: s for fr, s in shapes.items() if len(s) > 1}
    return {"eqns": _count_eqns(closed.jaxpr), "lines": lines, "stages": stages, "unrolled": unrolled,
            "loops": loops, "multi_shape": multi}


def _line_text(mod: str, line: int) -> str:
    try:
        with open(_source_path(mod)) as f:
            return f.readlines()[line - 1].strip()[:70]
    except (OSError, IndexError):
        return ""


def programs(spec: C.TrainSpec, batch: int | None, eval_episodes: int | None):
    """(trainer, {name: (jitted fn, abstract args, static kwargs)}) of the config's programs."""
    env = spec.make_env()
    ppo = dataclasses.replace(spec.ppo, episode_length=int(env.config.episode_length))
    if batch is not None:
        over: dict[str, Any] = {"num_envs": int(batch)}
        if ppo.minibatch_size:
            over["minibatch_size"] = min(ppo.minibatch_size, int(batch) * ppo.rollout_length)
        else:
            over["num_minibatches"] = min(ppo.num_minibatches, int(batch) * ppo.rollout_length)
        ppo = dataclasses.replace(ppo, **over)
    tr = make_train(ppo, env)
    key = jax.ShapeDtypeStruct((2,), jax.numpy.uint32)
    state = jax.eval_shape(tr.traced_init, key, None)
    n_eval = int(eval_episodes or spec.run["eval_episodes"])
    bs = min(n_eval, 4096)  # evaluate_episodes' default batch on one device
    chunk = int(min(spec.run["chunk_iterations"], ppo.num_iterations))
    return tr, {
        "init": (jax.jit(tr.traced_init), (key, None)),
        "train": (jax.jit(tr.traced_run, static_argnums=1, donate_argnums=0), (state, chunk)),
        "eval": (jax.jit(lambda st, k: episodes(tr, st, k, n_eval, bs, True)), (state, key)),
    }


def measure(fn, args) -> dict:
    """Lower and compile `fn` for `args`; seconds, instruction counts and contributors."""
    t0 = time.perf_counter()
    traced = fn.trace(*args)
    t1 = time.perf_counter()
    lowered = traced.lower()
    t2 = time.perf_counter()
    compiled = lowered.compile()
    t3 = time.perf_counter()
    pre = lowered.as_text()
    post = compiled.as_text() or ""
    stats = jaxpr_stats(traced.jaxpr)
    cost = compiled.cost_analysis()
    cost = cost[0] if isinstance(cost, (list, tuple)) and cost else cost
    return {"trace_s": t1 - t0, "lowering_s": t2 - t0, "mlir_s": t2 - t1, "compile_s": t3 - t2,
            "stablehlo_ops": hlo_instructions_mlir(pre), "hlo_instructions": hlo_instructions(post),
            "by_module": hlo_by_module(post), "flops": float((cost or {}).get("flops", 0.0)),
            "bytes": float((cost or {}).get("bytes accessed", 0.0)), **stats}


def hlo_instructions_mlir(text: str) -> int:
    """Operations in a StableHLO (MLIR) module's text: lines holding `= op` or a bare op."""
    return sum(1 for ln in text.splitlines() if re.match(r"^\s*(%\S+(:\d+)?\s*=\s*)?\"?[a-z_]+\.[a-z_]+", ln))


def report(name: str, r: dict, top: int, batch: int, log=print) -> None:
    log(f"\n== {name}: trace+lower {r['lowering_s']:.2f} s (trace {r['trace_s']:.2f} s), compile "
        f"{r['compile_s']:.2f} s; jaxpr {r['eqns']} eqns, StableHLO {r['stablehlo_ops']} ops, optimised HLO "
        f"{r['hlo_instructions']} instructions")
    tot = max(sum(r["by_module"].values()), 1)
    log("  optimised HLO instructions by stage (source module):")
    for mod, n in r["by_module"].most_common(top):
        log(f"    {n:7d} {100 * n / tot:5.1f}%  {mod}")
    log("  env / trainer stages (jaxpr equations traced under each call line of envs/ and agents/):")
    st = [(k, n) for k, n in r["stages"].most_common() if k[0].startswith(("envs/", "agents/", "worlds/"))]
    for (mod, line, fn), n in st[:top]:
        log(f"    {n:7d}  {mod}:{line} {fn}: {_line_text(mod, line)}")
    log("  source lines with the most jaxpr equations (innermost):")
    for (mod, line, fn), n in r["lines"].most_common(top):
        log(f"    {n:7d}  {mod}:{line} {fn}: {_line_text(mod, line)}")
    log("  Python loops unrolled into the program (equations traced inside each for / comprehension):")
    for (mod, line), n in r["unrolled"].most_common(top):
        log(f"    {n:7d}  {mod}:{line}: {_line_text(mod, line)}")
    loops = sorted(r["loops"], key=lambda d: -d["body_eqns"] * max(int(d["unroll"] or 1), 1))
    log(f"  loops ({len(loops)}; unrolled: {sum(1 for d in loops if (d['unroll'] or 1) != 1)}):")
    for d in loops[:top]:
        log(f"    {d['kind']:5s} length={d['length']} unroll={d['unroll']} body={d['body_eqns']} eqns "
            f"depth={d['depth']}  {d['where']}")
    multi = sorted(r["multi_shape"].items(), key=lambda kv: -r["lines"][kv[0]])
    log(f"  lines traced at more than one shape ({len(multi)}):")
    for (mod, line, fn), s in multi[:top]:
        shown = ", ".join(str(list(x[0]) if len(x) == 1 else [list(y) for y in x]) for x in sorted(s)[:4])
        log(f"    {len(s):3d} shapes  {mod}:{line} {fn}: {shown}{' ...' if len(s) > 4 else ''}")
    extra = dict(lowering_s=r["lowering_s"], trace_s=r["trace_s"], hlo_instructions=r["hlo_instructions"],
                 stablehlo_ops=r["stablehlo_ops"], jaxpr_eqns=r["eqns"])
    emit("lowering s", r["lowering_s"], "s", batch=batch, variant=name, compile_s=r["compile_s"], **extra)
    emit("compile s", r["compile_s"], "s", batch=batch, variant=name, **extra)
    emit("HLO instructions", r["hlo_instructions"], "instructions", batch=batch, variant=name,
         compile_s=r["compile_s"], **extra)
    emit("jaxpr equations", r["eqns"], "equations", batch=batch, variant=name, compile_s=r["compile_s"])
    emit("HLO by stage", r["hlo_instructions"], "instructions", batch=batch, variant=name,
         by_module=dict(r["by_module"].most_common(top)))


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default="configs/slayo_gpu.yaml",
                    help="training config (default configs/slayo_gpu.yaml; 'default': the packaged slayo_tmaze)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override")
    ap.add_argument("--batch", type=int, default=None, help="replaces ppo.num_envs")
    ap.add_argument("--eval-episodes", type=int, default=None, help="replaces run.eval_episodes")
    ap.add_argument("--programs", default="init,train,eval", help="comma-separated subset of init,train,eval")
    ap.add_argument("--top", type=int, default=8, help="rows per contributor table")
    ap.add_argument("--json", default=None, help="write the figures to this JSON file")
    ap.add_argument("--compile-cache", default="off", metavar="DIR",
                    help="JAX's persistent compilation cache for these compiles: off (default), auto (the "
                         "run default, ~/.cache/jaxrobot/xla) or a folder; a second call then shows the warm times")
    a = ap.parse_args(argv)
    if (a.batch is not None and a.batch < 1) or (a.eval_episodes is not None and a.eval_episodes < 1):
        ap.error("--batch and --eval-episodes must be >= 1")
    names = [p.strip() for p in a.programs.split(",") if p.strip()]
    bad = sorted(set(names) - {"init", "train", "eval"})
    if bad:
        ap.error(f"--programs: unknown {bad}; known: init, train, eval")
    cache = enable_compile_cache(a.compile_cache)
    config = None if a.config in ("default", "") else a.config
    spec = C.load(config, a.set)
    tr, progs = programs(spec, a.batch, a.eval_episodes)
    batch = tr.cfg.num_envs
    print(f"config={a.config} {' '.join(a.set)} batch={batch} rollout={tr.cfg.rollout_length} "
          f"minibatches={tr.cfg.num_minibatches} epochs={tr.cfg.update_epochs} backend={jax.default_backend()} "
          f"jax={jax.__version__} compile_cache={cache or 'off'}", flush=True)
    out: dict = {"config": a.config, "sets": a.set, "batch": batch, "backend": jax.default_backend(), "programs": {}}
    for name in names:
        fn, args = progs[name]
        r = measure(fn, args)
        report(name, r, a.top, batch)
        out["programs"][name] = {k: r[k] for k in ("lowering_s", "trace_s", "compile_s", "hlo_instructions",
                                                   "stablehlo_ops", "eqns", "flops", "bytes")}
        out["programs"][name]["by_module"] = dict(r["by_module"].most_common(a.top))
    tot = sum(p["lowering_s"] + p["compile_s"] for p in out["programs"].values())
    print(f"\ntotal trace+lower+compile of {', '.join(names)}: {tot:.2f} s", flush=True)
    emit("lower + compile s (all programs)", tot, "s", batch=batch, variant="total")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=2)
    return out


if __name__ == "__main__":
    main()

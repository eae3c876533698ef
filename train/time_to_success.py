"""Time to success against batch size: wall time (compile included) and env steps until the policy
reaches a target success rate on fresh episodes, for several batch sizes and seeds.

    python3 train/time_to_success.py --batch 256 1024 4096 16384 65536 --seeds 0 1 2 \
        [--config configs/slayo_gpu.yaml] [--set env.pose_source=slam ...] [--recipe scaled --minibatch 32768] \
        [--target 0.95] [--eval-episodes 4096] [--chunk 2] [--max-wall 120] [--max-iterations N] \
        [--out-of-step on off] [--keep-going K] [--out DIR]

Every batch size uses the same env (the config's `env` section) and, as `jaxrobot train` does, the
config's compilation cache (`run.compile_cache`; `--set run.compile_cache=off` for a cold compile).
Per (B, seed): build the trainer, compile the training chunk and the evaluation program in the
background while init runs, then alternate the chunk (timed: the first waits for its compile) and an
evaluation on `--eval-episodes` fresh episodes (not timed: its time is left out of the wall clock),
until the success rate reaches `--target`, the timed wall exceeds `--max-wall` seconds or
`--max-iterations` iterations are done (at least one chunk runs). `--keep-going K` runs K more
chunks (and evaluations) after the target is reached, to see whether success stays there.
`--out-of-step on off` runs every (B, seed) with `PPOConfig.out_of_step` on and off (default: the
config's value): the first episodes start at a uniform step of the episode, or all at step 0.

Recipes (`--recipe`): `config` uses the config's `ppo` section as written, with only `num_envs`
changed (a config with `minibatch_size` keeps its SGD batch fixed); `scaled` sets
`minibatch_size=--minibatch` (so large batches take more gradient steps per iteration instead of
fewer, bigger ones) and `lr_scale: sqrt` against the config's own samples per minibatch (the
learning rate grows with the square root of the minibatch; PPOConfig's fields, so the resulting
config can be written to a YAML file as is).

Prints one line per run and a table (median over seeds) of wall seconds, compile seconds and env
steps to the target; writes everything to DIR/time_to_success.json.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import time

import sys

import jax
import numpy as np

from jaxrobot.agents import config as C
from jaxrobot.agents.loop import prepare_compilation
from jaxrobot.agents.ppo import evaluate, make_train
from jaxrobot.agents.precompile import Precompiler, eval_signature

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "eval"))
from record import emit  # noqa: E402


def recipe(ppo, batch: int, name: str, minibatch: int):
    """The PPOConfig for `batch` envs under recipe `name` ("config" or "scaled", module docstring)."""
    if batch < 1:
        raise ValueError(f"batch must be >= 1, got {batch}")
    if name == "config":
        return dataclasses.replace(ppo, num_envs=batch)
    if name != "scaled":
        raise ValueError(f"unknown recipe {name!r}; known: config, scaled")
    return dataclasses.replace(ppo, num_envs=batch, minibatch_size=minibatch, lr_scale="sqrt",
                               lr_ref_minibatch=ppo.samples_per_minibatch)


def time_to_success(spec, batch: int, seed: int, args, log=print, out_of_step: bool | None = None) -> dict:
    """One run: {"batch", "seed", "out_of_step", "reached", "wall_s" (timed: init + training), "init_s"
    (init, its compile included), "compile_s" (the training program's compile), "env_steps",
    "iterations" (to the target, or done), "evals": [...]}."""
    env = spec.make_env()
    ppo = recipe(dataclasses.replace(spec.ppo, episode_length=int(env.config.episode_length)), batch,
                 args.recipe, args.minibatch)
    if out_of_step is not None:
        ppo = dataclasses.replace(ppo, out_of_step=bool(out_of_step))
    trainer = make_train(ppo, env)
    t0 = time.perf_counter()
    # as `jaxrobot train`: the training chunk and the evaluation program compile in the background
    # while init runs; the first chunk waits for its program (that wait is in the wall clock)
    pre = Precompiler(trainer, [args.chunk], [eval_signature(trainer, args.eval_episodes)])
    state = trainer.init(jax.random.PRNGKey(seed))
    jax.block_until_ready(state)
    init_s = time.perf_counter() - t0  # compiles and runs the batched reset
    wall, evals = init_s, []
    reached, hit, extra = False, None, 0
    max_it = getattr(args, "max_iterations", 0) or 0
    keep = getattr(args, "keep_going", 0) or 0
    while not evals or (hit is not None and extra < keep) or (
            hit is None and wall < args.max_wall and not (max_it and int(state.iteration) >= max_it)):
        t = time.perf_counter()
        state, _ = pre.run(state, args.chunk)
        jax.block_until_ready(state)
        wall += time.perf_counter() - t
        steps = int(state.iteration) * ppo.steps_per_iteration
        ev = evaluate(trainer, state, jax.random.PRNGKey(10_000 + seed), num_episodes=args.eval_episodes)
        evals.append({"wall_s": wall, "env_steps": steps, "iteration": int(state.iteration),
                      "success_rate": ev["success_rate"], "mean_return": ev["mean_return"],
                      "mean_episode_length": ev["mean_episode_length"]})
        log(f"  B={batch} seed={seed} out_of_step={ppo.out_of_step} it={int(state.iteration)} steps={steps:.3g} "
            f"wall={wall:.1f}s success={ev['success_rate']:.3f}", flush=True)
        if hit is not None:
            extra += 1
        elif ev["success_rate"] >= args.target:
            reached, hit = True, len(evals) - 1
            if not keep:
                break
    last = evals[hit if hit is not None else -1] if evals else {"wall_s": wall, "env_steps": 0, "iteration": 0}
    pre.wait()
    if pre.error is not None:
        raise pre.error
    compile_s = pre.seconds.get(f"train/{args.chunk}")  # the training program's (background) compile
    return {"batch": batch, "seed": seed, "out_of_step": ppo.out_of_step, "reached": reached,
            "wall_s": last["wall_s"], "init_s": init_s, "compile_s": compile_s, "env_steps": last["env_steps"],
            "iterations": last["iteration"], "evals": evals, "ppo": dataclasses.asdict(ppo),
            "device": jax.devices()[0].device_kind}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch", type=int, nargs="+", default=[256, 1024, 4096, 16384, 65536])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--config", default="configs/slayo_gpu.yaml")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--recipe", default="scaled", choices=["config", "scaled"])
    ap.add_argument("--minibatch", type=int, default=32768, help="samples per minibatch (scaled recipe)")
    ap.add_argument("--target", type=float, default=0.95)
    ap.add_argument("--eval-episodes", type=int, default=4096)
    ap.add_argument("--chunk", type=int, default=2, help="iterations between evaluations")
    ap.add_argument("--max-wall", type=float, default=120.0, help="timed seconds per run before giving up")
    ap.add_argument("--max-iterations", type=int, default=0, help="iterations per run before giving up (0: no cap)")
    ap.add_argument("--keep-going", type=int, default=0, help="chunks to run on after reaching the target")
    ap.add_argument("--out-of-step", nargs="+", choices=["on", "off"], default=None,
                    help="PPOConfig.out_of_step settings to run (default: the config's)")
    ap.add_argument("--out", default=os.environ.get("OUT", "runs/time_to_success"))
    args = ap.parse_args(argv)
    for name in ("chunk", "eval_episodes", "minibatch"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be >= 1")
    for name in ("max_iterations", "keep_going"):
        if getattr(args, name) < 0:
            ap.error(f"--{name.replace('_', '-')} must be >= 0")
    if not 0 < args.target <= 1:
        ap.error("--target must be in (0, 1]")
    spec = C.load(args.config, args.set)
    cache = prepare_compilation(spec.run)  # the config's compilation cache (run.compile_cache) and XLA flags
    print(f"device {jax.devices()[0].device_kind}; env {spec.env_name} {spec.env_overrides}; recipe {args.recipe}; "
          f"compilation cache {cache or 'off'}")
    runs = []
    options = [None] if args.out_of_step is None else [o == "on" for o in args.out_of_step]
    os.makedirs(args.out, exist_ok=True)
    for b in args.batch:
        for s in args.seeds:
            for oos in options:
                r = time_to_success(spec, b, s, args, out_of_step=oos)
                runs.append(r)
                print(f"B={b:6d} seed={s} out_of_step={r['out_of_step']} reached={r['reached']} "
                      f"iterations={r['iterations']} wall={r['wall_s']:.1f}s init={r['init_s']:.1f}s "
                      f"compile={r['compile_s'] or 0:.1f}s env_steps={r['env_steps']:.3g}", flush=True)
                variant = f"seed {s} target {args.target} recipe {args.recipe}" + (
                    "" if oos is None else f" out_of_step {'on' if oos else 'off'}")
                emit("wall to target" if r["reached"] else "wall, target not reached", r["wall_s"], "s", batch=b,
                     variant=variant, compile_s=r["compile_s"], seed=s, reached=r["reached"], init_s=r["init_s"],
                     env_steps=r["env_steps"], iterations=r["iterations"], out_of_step=r["out_of_step"],
                     final_success=r["evals"][-1]["success_rate"] if r["evals"] else None)
                with open(os.path.join(args.out, "time_to_success.json"), "w") as f:  # after every run
                    json.dump({"args": vars(args), "runs": runs}, f, indent=1,
                              default=lambda o: np.asarray(o).tolist())
    print("\n| B | out_of_step | seeds reached | median iterations | median wall to target (s) | median compile (s) "
          "| median env steps |")
    print("|---|---|---|---|---|---|---|")
    for b in args.batch:
        for oos in sorted({r["out_of_step"] for r in runs}):
            rs = [r for r in runs if r["batch"] == b and r["out_of_step"] == oos]
            ok = [r for r in rs if r["reached"]]
            med = (lambda k: statistics.median(r[k] for r in ok)) if ok else (lambda k: float("nan"))
            comp = statistics.median(r["compile_s"] or 0.0 for r in rs)
            print(f"| {b} | {oos} | {len(ok)}/{len(rs)} | {med('iterations'):.0f} | {med('wall_s'):.1f} | {comp:.1f} "
                  f"| {med('env_steps'):.3g} |")


if __name__ == "__main__":
    main()

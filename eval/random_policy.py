"""How far a random policy gets on TMazeSearch: the baseline that `jaxrobot train` must beat.

The policy is a fresh PPO policy's behaviour: a = tanh(u), u ~ N(0, 1) i.i.d. per step and
component. For `linear_action` "forward" and "signed" it reports, over B episodes of the env's
step limit: the fraction that ever detect the target, that touch it (success) and that reach the
T's crossbar (the robot centre north of the stem, y > stem end).

    python3 eval/random_policy.py [B] [--set key=value ...]   (jr.make overrides, e.g. dt=0.2)

With `--out DIR` it measures reach against episode length and stem length instead and writes
DIR/results.json: for each linear_action and each stem length of `--stems` (metres; the T-maze
generator's `stem`, default 4), B episodes of the longest `--lengths` steps; per episode the first
step at which the target is detected, touched and the crossbar reached (-1: never). The env has no
step limit of its own (only `done` on success, after which the state is frozen), so the first
T steps of a long episode are an episode of T steps: the fraction reached within each length of
`--lengths` comes from the same episodes. Means with 95 % percentile-bootstrap intervals over the
episodes (`experiments._common.mean_ci`).

    python3 eval/random_policy.py 1024 --out docs/results/slayo_random_reach
"""
import argparse
import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
import jaxrobot as jr  # noqa: E402


def _stem_end(env) -> float:
    """y (metres) of the stem's north end: the crossbar starts there."""
    gen = env.generator
    return (round(gen.wall / gen.resolution) * gen.resolution) + gen.stem


def random_rollouts(env, n: int, seed: int = 0):
    """(seen, success, max_y) arrays (n,) of n random-policy episodes of env.config.episode_length steps."""
    T = env.config.episode_length

    def run(key):
        k0, k1 = jax.random.split(key)
        s = env.reset(k0)

        def body(c, k):
            s, seen, done, maxy = c
            s2 = env.step(s, jnp.tanh(jax.random.normal(k, (2,))))
            s2 = jax.tree_util.tree_map(lambda x, y: jnp.where(done, x, y), s, s2)  # freeze after success
            seen = seen | jnp.any(s2.pipeline_state.box != 0)
            return (s2, seen, done | (s2.done > 0), jnp.maximum(maxy, s2.pipeline_state.robot.pose[1])), None

        (s, seen, done, maxy), _ = jax.lax.scan(body, (s, False, False, jnp.float32(0)), jax.random.split(k1, T))
        return seen, done, maxy

    return jax.jit(jax.vmap(run))(jax.random.split(jax.random.PRNGKey(seed), n))


def first_reach(env, n: int, steps: int, seed: int = 0):
    """(seen, success, crossbar) int32 arrays (n,): the first step (1-based) of each of n random-policy
    episodes of `steps` steps at which the target is detected, touched, and the robot centre is north
    of the stem's end; -1 where it never happens."""
    y_end = _stem_end(env)

    def run(key):
        k0, k1 = jax.random.split(key)
        s = env.reset(k0)
        never = jnp.int32(-1)

        def body(c, xs):
            s, done, fs, fd, fc = c
            k, t = xs
            s2 = env.step(s, jnp.tanh(jax.random.normal(k, (2,))))
            s2 = jax.tree_util.tree_map(lambda x, y: jnp.where(done, x, y), s, s2)  # freeze after success
            ps = s2.pipeline_state
            fs = jnp.where((fs < 0) & jnp.any(ps.box != 0), t, fs)
            fd = jnp.where((fd < 0) & (s2.done > 0), t, fd)
            fc = jnp.where((fc < 0) & (ps.robot.pose[1] > y_end), t, fc)
            return (s2, done | (s2.done > 0), fs, fd, fc), None

        init = (s, jnp.bool_(False), never, never, never)
        ts = jnp.arange(1, steps + 1, dtype=jnp.int32)
        (_, _, fs, fd, fc), _ = jax.lax.scan(body, init, (jax.random.split(k1, steps), ts))
        return fs, fd, fc

    return jax.jit(jax.vmap(run))(jax.random.split(jax.random.PRNGKey(seed), n))


def reach_grid(n: int, lengths, stems, modes=("forward", "signed"), seed: int = 0, log=print) -> dict:
    """The results dict of `--out` (see the module docstring)."""
    from jaxrobot.experiments._common import mean_ci

    steps = max(lengths)
    cells = []
    for mode in modes:
        for stem in stems:
            env = jr.make("TMazeSearch", linear_action=mode, world_options=(("stem", float(stem)),))
            t0 = time.perf_counter()
            fs, fd, fc = (np.asarray(x) for x in jax.block_until_ready(first_reach(env, n, steps, seed)))
            wall = time.perf_counter() - t0
            cell = {"linear_action": mode, "stem_m": float(stem), "stem_end_y_m": _stem_end(env),
                    "episodes": n, "steps": steps, "wall_s": wall, "dt_s": env.config.dt,
                    "max_speed": env.config.max_speed, "first_step": {"seen": fs.tolist(), "success": fd.tolist(),
                                                                    "crossbar": fc.tolist()},
                    "reach": {}}
            for T in lengths:
                cell["reach"][str(T)] = {k: mean_ci(((v > 0) & (v <= T)).astype(np.float64), seed=seed)
                                         for k, v in (("seen", fs), ("success", fd), ("crossbar", fc))}
            cells.append(cell)
            r = cell["reach"]
            log(f"{mode:8s} stem {stem:.1f} m: " + "; ".join(
                f"T={T}: crossbar {r[str(T)]['crossbar']['mean']:.3f} seen {r[str(T)]['seen']['mean']:.3f} "
                f"success {r[str(T)]['success']['mean']:.3f}" for T in lengths) + f"  ({wall:.0f} s)")
    return {"experiment": "slayo_random_reach", "policy": "a = tanh(u), u ~ N(0, 1) per step and component",
            "env": "TMazeSearch (defaults, linear_action and world_options stem varied)",
            "episodes": n, "lengths": list(lengths), "stems_m": list(stems), "seed": seed, "cells": cells}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("episodes", nargs="?", type=int, default=512)
    ap.add_argument("--set", action="append", default=[], help="jr.make override key=value (numbers or text)")
    ap.add_argument("--out", help="measure reach against episode length and stem length into DIR/results.json")
    ap.add_argument("--lengths", type=int, nargs="+", default=[300, 1000, 3000], help="episode lengths (steps)")
    ap.add_argument("--stems", type=float, nargs="+", default=[1.0, 2.0, 4.0], help="stem lengths (metres)")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    if a.out:
        from jaxrobot._provenance import provenance
        from jaxrobot.experiments._common import write_json

        t0 = time.perf_counter()
        res = reach_grid(a.episodes, a.lengths, a.stems, seed=a.seed)
        res["wall_s"] = time.perf_counter() - t0
        res["provenance"] = provenance()
        os.makedirs(a.out, exist_ok=True)
        write_json(os.path.join(a.out, "results.json"), res)
        print(f"wrote {os.path.join(a.out, 'results.json')} ({res['wall_s']:.0f} s)")
        return
    kw = {}
    for s in a.set:
        k, v = s.split("=", 1)
        try:
            kw[k] = float(v) if "." in v or "e" in v else int(v)
        except ValueError:
            kw[k] = v
    for mode in ("forward", "signed"):
        env = jr.make("TMazeSearch", linear_action=mode, **kw)
        stem_end = _stem_end(env)
        t = time.perf_counter()
        seen, done, maxy = random_rollouts(env, a.episodes)
        print(f"linear_action={mode:8s} {kw or ''} episodes {a.episodes}: saw target {float(seen.mean()):.3f}, "
              f"success {float(done.mean()):.3f}, reached crossbar {float((maxy > stem_end).mean()):.3f} "
              f"({time.perf_counter() - t:.0f} s)")


if __name__ == "__main__":
    main()

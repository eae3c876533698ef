"""XLA cost analysis (FLOPs and bytes per PPO iteration) of the networks of an image-observation
config, for encoder options side by side; no program is run, so it works on the CPU for GPU sizes.

    python eval/encoder_cost.py [--config configs/slayo_pixels_gpu.yaml] [--batch 4096]
        [--option NAME:KEY=VALUE,KEY=VALUE ...] [--json out.json]

Each option is a set of `--set`-style overrides of the config (e.g. `bf16:ppo.encoder.dtype=bfloat16`,
`small:ppo.encoder.channels=[8,16,16]`, `2ep:ppo.update_epochs=2`); the baseline is the config
itself. Per PPO iteration it counts, from `jax.jit(...).lower(...).compile().cost_analysis()`:
- rollout: rollout_length x (actor + critic forward on num_envs observations) + rollout_length x
  a critic forward for the bootstrap of truncated episodes (with bootstrap_on_truncation),
- update: update_epochs x num_minibatches x (forward + backward of actor and critic on one
  minibatch: the gradient of sum(mean) + sum(value), the networks' share of the PPO loss),
- env: rollout_length x one batched env step (`Trainer.step_batch`, auto-reset included),
and prints FLOPs, bytes accessed and the update's share. The CNN's convolutions use the config's
`ppo.encoder.impl` ("auto": the patch matmul on CPU; pass `ppo.encoder.impl=xla` to count the
convolutions that a GPU runs). Figures go through `record.emit` (variant = option name).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys

import jax
import jax.numpy as jnp

from jaxrobot.agents import config as C
from jaxrobot.agents.ppo import make_train

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from record import emit  # noqa: E402


def _cost(fn, *args) -> tuple[float, float]:
    c = jax.jit(fn).lower(*args).compile().cost_analysis()
    c = c[0] if isinstance(c, (list, tuple)) else c
    return float(c.get("flops", 0.0)), float(c.get("bytes accessed", 0.0))


def _batched(spec, n):
    """Abstract observations (n, ...) of the env's observation spec."""
    env = spec.make_env()
    key = jax.ShapeDtypeStruct((2,), jnp.uint32)
    obs = jax.eval_shape(env.reset, key).obs
    return env, jax.tree_util.tree_map(lambda x: jax.ShapeDtypeStruct((n,) + x.shape, x.dtype), obs)


def iteration_cost(spec, batch: int | None = None, with_env: bool = True) -> dict:
    """FLOPs / bytes per PPO iteration of the config's networks (and env), see the module docstring."""
    env0 = spec.make_env()
    ppo = dataclasses.replace(spec.ppo, episode_length=int(env0.config.episode_length))
    if batch is not None:
        ppo = dataclasses.replace(ppo, num_envs=int(batch))
    tr = make_train(ppo, env0)
    key = jax.ShapeDtypeStruct((2,), jnp.uint32)
    params = jax.eval_shape(lambda k: {"actor": tr.actor.init(k, _obs0(env0, k)),
                                       "critic": tr.critic.init(k, _obs0(env0, k))}, key)
    _, obs_b = _batched(spec, ppo.num_envs)
    _, obs_mb = _batched(spec, ppo.samples_per_minibatch)

    def fwd(p, o):
        return tr.actor.apply(p["actor"], o)[0], tr.critic.apply(p["critic"], o)

    def crit(p, o):
        return tr.critic.apply(p["critic"], o)

    def grad(p, o):
        return jax.grad(lambda q: jnp.sum(fwd(q, o)[0]) + jnp.sum(fwd(q, o)[1]))(p)

    f_fwd, b_fwd = _cost(fwd, params, obs_b)
    f_crit, b_crit = _cost(crit, params, obs_b)
    f_grad, b_grad = _cost(grad, params, obs_mb)
    T, U = ppo.rollout_length, ppo.update_epochs * ppo.num_minibatches
    boot = T if ppo.bootstrap_on_truncation else 0
    out = {"rollout_flops": T * f_fwd + boot * f_crit, "rollout_bytes": T * b_fwd + boot * b_crit,
           "update_flops": U * f_grad, "update_bytes": U * b_grad, "env_flops": 0.0, "env_bytes": 0.0,
           "params": int(sum(x.size for x in jax.tree_util.tree_leaves(params))),
           "num_envs": ppo.num_envs, "minibatch": ppo.samples_per_minibatch, "updates": U}
    if with_env:
        state = jax.eval_shape(tr.traced_init, key, None)
        act = jax.ShapeDtypeStruct((ppo.num_envs, tr.action_size), jnp.float32)
        f_env, b_env = _cost(lambda s, a: tr.step_batch(s, a)[0], state.env_state, act)
        out["env_flops"], out["env_bytes"] = T * f_env, T * b_env
    return out


def _obs0(env, key):
    return jax.tree_util.tree_map(lambda x: jnp.zeros(x.shape, x.dtype), jax.eval_shape(env.reset, key).obs)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default="configs/slayo_pixels_gpu.yaml")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override for every option")
    ap.add_argument("--batch", type=int, default=None, help="replaces ppo.num_envs")
    ap.add_argument("--option", action="append", default=[], metavar="NAME:KEY=VALUE[,KEY=VALUE]")
    ap.add_argument("--no-env", action="store_true", help="skip the env step's cost")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    opts = [("baseline", [])]
    for o in a.option:
        name, _, sets = o.partition(":")
        if not sets:
            ap.error(f"--option {o!r}: expected NAME:KEY=VALUE[,KEY=VALUE]")
        opts.append((name, [x for x in _split(sets) if x]))
    rows = {}
    print(f"config={a.config} {' '.join(a.set)} backend={jax.default_backend()}")
    print(f"{'option':<14} {'params':>8} {'mb':>6} {'upd':>4} {'rollout GFLOP':>14} {'update GFLOP':>13} "
          f"{'env GFLOP':>10} {'update GB':>10} {'total GFLOP':>12} {'update share':>12}")
    base = None
    for name, sets in opts:
        spec = C.load(a.config, a.set + sets)
        r = iteration_cost(spec, a.batch, with_env=not a.no_env and base is None)
        if base is None:
            base = r
        else:  # the env does not depend on the networks
            r["env_flops"], r["env_bytes"] = base["env_flops"], base["env_bytes"]
        tot = r["rollout_flops"] + r["update_flops"] + r["env_flops"]
        r["total_flops"] = tot
        r["update_share"] = r["update_flops"] / max(tot, 1.0)
        rows[name] = {**r, "sets": sets}
        print(f"{name:<14} {r['params']:>8} {r['minibatch']:>6} {r['updates']:>4} {r['rollout_flops'] / 1e9:>14.1f} "
              f"{r['update_flops'] / 1e9:>13.1f} {r['env_flops'] / 1e9:>10.1f} {r['update_bytes'] / 1e9:>10.2f} "
              f"{tot / 1e9:>12.1f} {100 * r['update_share']:>11.0f}%", flush=True)
        emit("PPO iteration FLOPs", tot, "FLOP", batch=r["num_envs"], variant=name, update_flops=r["update_flops"],
             rollout_flops=r["rollout_flops"], env_flops=r["env_flops"], update_bytes=r["update_bytes"],
             rollout_bytes=r["rollout_bytes"], sets=sets)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=2)
    return rows


def _split(sets: str) -> list[str]:
    """Split `k=v,k=[a,b],k=v` at the commas outside brackets."""
    out, depth, cur = [], 0, ""
    for ch in sets:
        depth += ch in "[{"
        depth -= ch in "]}"
        if ch == "," and depth == 0:
            out.append(cur)
            cur = ""
        else:
            cur += ch
    return out + [cur]


if __name__ == "__main__":
    main()

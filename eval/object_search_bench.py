"""Throughput of ObjectSearch with the informed and the uninformed behaviour (one jitted lax.scan rollout).

    python3 eval/object_search_bench.py 64 256 1024 [--steps 80]

Prints one line per (behaviour, batch): batch, robot-steps per second (simulated steps of all
robots per wall second, after compilation), compile seconds (first call minus a timed call).
"""
from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("batches", type=int, nargs="+")
    ap.add_argument("--steps", type=int, default=80)
    ap.add_argument("--bank", type=int, default=16)
    a = ap.parse_args()
    from jaxrobot.agents.baselines.runner import rollout
    from jaxrobot.agents.baselines.informed import make_informed
    from jaxrobot.agents.baselines.reactive import make_reactive
    from jaxrobot.envs.object_search import ObjectSearch, ObjectSearchConfig

    env = ObjectSearch(ObjectSearchConfig(bank_size=a.bank))
    rec = lambda s, m, act: {"t": s.metrics["t"]}
    print(f"device {jax.devices()[0].device_kind}, steps {a.steps}", flush=True)
    for name, beh in (("informed", make_informed(env)), ("uninformed", make_reactive(env))):
        for b in a.batches:
            keys = jax.random.split(jax.random.PRNGKey(b), b)
            wid = {"world_id": jnp.arange(b, dtype=jnp.int32) % a.bank}
            t0 = time.time()
            st, _, _ = rollout(env, beh, keys, a.steps, record=rec, reset_kwargs=wid)
            jax.block_until_ready(st.obs)
            first = time.time() - t0
            t0 = time.time()
            st, _, _ = rollout(env, beh, jax.random.split(jax.random.PRNGKey(b + 1), b), a.steps, record=rec,
                               reset_kwargs=wid)
            jax.block_until_ready(st.obs)
            run = time.time() - t0
            print(f"{name} batch {b} robot_steps_per_s {b * a.steps / run:.1f} compile_s {first - run:.1f}", flush=True)


if __name__ == "__main__":
    main()

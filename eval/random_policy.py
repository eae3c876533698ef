"""How far a random policy gets on TMazeSearch: the baseline that `jaxrobot train` must beat.

The policy is a fresh PPO policy's behaviour: a = tanh(u), u ~ N(0, 1) i.i.d. per step and
component. For `linear_action` "forward" and "signed" it reports, over B episodes of the env's
step limit: the fraction that ever detect the target, that touch it (success) and that reach the
T's crossbar (the robot centre north of the stem, y > stem end).

    python3 eval/random_policy.py [B] [--set key=value ...]   (jr.make overrides, e.g. dt=0.2)
"""
import argparse
import time

import jax
import jax.numpy as jnp

import jaxrobot as jr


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


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("episodes", nargs="?", type=int, default=512)
    ap.add_argument("--set", action="append", default=[], help="jr.make override key=value (numbers or text)")
    a = ap.parse_args()
    kw = {}
    for s in a.set:
        k, v = s.split("=", 1)
        try:
            kw[k] = float(v) if "." in v or "e" in v else int(v)
        except ValueError:
            kw[k] = v
    for mode in ("forward", "signed"):
        env = jr.make("TMazeSearch", linear_action=mode, **kw)
        gen = env.generator
        stem_end = (round(gen.wall / gen.resolution) * gen.resolution) + gen.stem
        t = time.perf_counter()
        seen, done, maxy = random_rollouts(env, a.episodes)
        print(f"linear_action={mode:8s} {kw or ''} episodes {a.episodes}: saw target {float(seen.mean()):.3f}, "
              f"success {float(done.mean()):.3f}, reached crossbar {float((maxy > stem_end).mean()):.3f} "
              f"({time.perf_counter() - t:.0f} s)")


if __name__ == "__main__":
    main()

"""Our PPO (`jaxrobot.agents.ppo`) and Brax's (`brax_ppo.train`) learn SLAYO-RL's T-maze search on the MJX rigid-body backend, on
the CPU (slow tier).

The setting (`_env`), sized so that one test fits in a few minutes of a 2-core CPU with the MJX
compiles (about a minute each for the training and the evaluation programs) included:

- `TMazeSearch` with `backend="mjx"` (the robot a 10 kg planar body on velocity servos) and the
  env's default observation (22,), action (2,) and reward (R_exp + R_yolo + 10 on touching the
  target - 0.001 per step).
- A smaller T-maze: a 2 m stem and 2 m arms (`world_options` stem=2.0, arm=2.0; the default maze has a
  4 m stem and 2.5 m arms), and `bank_size=1`, `bank_seed=2`: a single world whose target stands
  1.7 m along the left arm, so the target side never changes. The target stands about 2 m north
  and 1.7 m west of the start (0.5 m/s top speed: 0.05 m per 0.1 s step).
- Episodes of 120 steps (12 s).
- 64 envs x 32 steps per PPO iteration (2,048 env steps), 30 iterations (61,440 env steps), 4
  minibatches, 4 epochs, learning rate 1e-3, hidden layers (64, 64).

Learning is checked on fresh episodes of the deterministic policy before training (the untrained
network) and after: success rate (touched the target), mean return, and the mean final target
distance in metres. The same setting on backend="kinematic" (seed 0): success 0.00 -> 1.00,
mean return 0.072 -> 10.21, final target distance 1.34 m -> 0.006 m.
"""
import time

import jax
import numpy as np
import pytest

import jaxrobot as jr

EPISODE_LENGTH = 120  # steps of 0.1 s
NUM_ENVS = 64
ITERATIONS = 30  # 2,048 env steps each
WORLD = dict(bank_size=1, bank_seed=2, world_options=(("stem", 2.0), ("arm", 2.0)))


def _env(backend: str = "mjx"):
    """The small T-maze of the module docstring on `backend` ("mjx" or "kinematic")."""
    return jr.make("TMazeSearch", backend=backend, episode_length=EPISODE_LENGTH, **WORLD)


@pytest.mark.slow
def test_our_ppo_learns_tmaze_on_mjx():
    """Our PPO on the MJX T-maze: 30 iterations of 64 envs x 32 steps (61,440 env steps).

    Evaluation: 64 fresh episodes of at most 120 steps, deterministic policy, the same key before and
    after. Measured on a 2-core CPU shared with other jobs: seed 0 (this test) success 0.00 -> 1.00,
    mean return 0.074 -> 10.20, final target distance 1.34 m -> 0.007 m, mean episode length
    120 -> 60 steps, wall 203 s (140-150 s on a quieter machine; two MJX compiles of about a minute
    each included); seed 1 success 0.00 -> 1.00, return 0.075 -> 10.20, distance 1.59 m -> 0.007 m,
    length 120 -> 70 steps (training success on completed episodes 0.01, 0.29, 0.97 after 10, 20, 30
    iterations, against 0.43, 0.90, 1.00 for seed 0)."""
    from jaxrobot.agents.ppo import PPOConfig, evaluate, make_train

    t0 = time.time()
    env = _env("mjx")
    cfg = PPOConfig(num_envs=NUM_ENVS, rollout_length=32, num_minibatches=4, update_epochs=4, learning_rate=1e-3,
                    num_iterations=ITERATIONS, episode_length=EPISODE_LENGTH, hidden_sizes=(64, 64))
    tr = make_train(cfg, env)
    s0 = tr.init(jax.random.PRNGKey(0))
    before = evaluate(tr, s0, jax.random.PRNGKey(7), num_episodes=64)
    s, m = tr.run(s0, ITERATIONS)
    after = evaluate(tr, s, jax.random.PRNGKey(7), num_episodes=64)
    keys = ("success_rate", "mean_return", "final_target_distance", "mean_episode_length")
    print("\nour PPO on mjx, before:", {k: round(before[k], 3) for k in keys},
          "\n                after: ", {k: round(after[k], 3) for k in keys}, f"\nwall {time.time() - t0:.0f} s")
    assert int(np.asarray(m["env_steps"])[-1]) == ITERATIONS * NUM_ENVS * 32
    assert before["success_rate"] <= 0.2, before
    assert after["success_rate"] >= 0.8, (before, after)
    assert after["mean_return"] > before["mean_return"] + 6.0, (before, after)
    assert after["final_target_distance"] < 0.3 * before["final_target_distance"], (before, after)
    assert after["mean_episode_length"] < 0.8 * EPISODE_LENGTH, after


@pytest.mark.slow
def test_brax_ppo_learns_tmaze_on_mjx_with_a_frictionless_bumper():
    """`brax_ppo.train` (Brax's PPO) on the small MJX T-maze with frictionless contacts
    (`physics.friction=0`: the robot slides along walls as on the kinematic backend): 64 envs, 16 x 4
    minibatches x 32 steps, 4 epochs, lr 1e-3, discount 0.99, 131,072 env steps; Brax's own
    deterministic evaluation on 64 episodes.

    Measured (2-core CPU shared with the slow tier): success 0.00 at the start -> 1.00 by 45k env
    steps, still 1.00 at 90k and 135k (return 0.074 -> 10.19 -> 10.17), 12 min wall under that load.
    With the default contact friction (0.5) the untrained policy pins itself against walls, and
    Brax's PPO stays at 0.00 through 205k env steps, while ours (above) learns at that friction; on
    the kinematic backend Brax's PPO reaches 1.00 by 39k steps."""
    from jaxrobot.agents import brax_ppo

    env = jr.make("TMazeSearch", backend="mjx", episode_length=EPISODE_LENGTH, physics={"friction": 0.0}, **WORLD)
    evals = []

    def progress(n, m):
        evals.append((int(n), float(m["eval/episode_success"]), float(m["eval/episode_reward"])))

    t0 = time.time()
    make_policy, params, _ = brax_ppo.train(
        environment=env, num_timesteps=131072, episode_length=EPISODE_LENGTH, num_envs=64, batch_size=16,
        num_minibatches=4, unroll_length=32, num_updates_per_batch=4, num_evals=4, num_eval_envs=64,
        normalize_observations=True, learning_rate=1e-3, discounting=0.99, gae_lambda=0.95, entropy_cost=0.0,
        deterministic_eval=True, seed=0, progress_fn=progress)
    print("\nbrax PPO on mjx (frictionless):", evals, f"wall {time.time() - t0:.0f} s")
    first, last = evals[0], evals[-1]
    assert first[1] <= 0.2, evals
    assert last[1] >= 0.8 and last[2] > first[2] + 6.0, evals
    policy = make_policy(params, deterministic=True)
    action, _ = policy(env.reset(jax.random.PRNGKey(0)).obs, jax.random.PRNGKey(1))
    assert action.shape == (2,) and np.all(np.abs(np.asarray(action)) <= 1)

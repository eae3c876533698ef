"""`jaxrobot experiment rliac-ppo`: PPO policies trained with curiosity rewards on
`SaliencyExploration` against the RL-IAC planner and the random-strategy (RND) baselines.

    jaxrobot train --config configs/saliency_exploration.yaml --out runs/se-lp            # PPO, LP reward
    jaxrobot train --config configs/saliency_exploration.yaml --set env.reward=distill --out runs/se-distill
    jaxrobot experiment rliac-ppo --set 'run_dirs=[runs/se-lp, runs/se-distill]' --out runs/rliac-ppo

For every PPO run directory (all must share one world / frame / learner config; only the reward may
differ), `runs` fresh robots run the trained policy (`deterministic` picks the Gaussian mean,
else a sample) for the env's time budget `budget_s`, and every `eval_every` simulated seconds
their overall error rate is measured (1 - F1 against the renderer's ground-truth object masks on
the experiment's evaluation frames, exactly as `jaxrobot experiment rliac`). The baselines run
through the experiment's own simulation (`rliac.make_simulation`) on the same world, regions,
frame bank, learner config, evaluation set and time budget: RND, IAC, RND+learn and RL-IAC.

Outputs in DIR: results.json ({policy: time_s, error_mean, error_ci, error_runs_final,
learn_actions_mean, move_actions_mean} for "PPO-<reward>" and the four strategies; meta), error.png.
"""
from __future__ import annotations

import dataclasses
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

from ..agents.config import ConfigError
from ..agents.runner import load_run, load_trained
from ..planning.rliac import STRATEGIES
from . import rliac as X
from .._provenance import provenance
from ._common import mean_ci, out_dir, parse_config, write_json

NAME = "rliac-ppo"


@dataclasses.dataclass(frozen=True)
class RliacPPOConfig:
    """Settings of `jaxrobot experiment rliac-ppo`."""

    run_dirs: tuple[str, ...] = ()  # PPO run directories (`jaxrobot train --out`) on SaliencyExploration
    runs: int = 8  # evaluation robots per policy
    eval_every: float = 25.0  # simulated seconds between overall-error evaluations
    deterministic: bool = False  # PPO: Gaussian mean (True) or a sampled action (False)
    seed: int = 0
    eval_frames: int = 12
    eval_min_object_px: int = 3  # the CPU config's 32 x 24 frames show few object pixels
    max_steps_per_interval: int = 10000  # safety bound of the inner loop

    def validate(self):
        if not self.run_dirs:
            raise ConfigError("RliacPPOConfig.run_dirs: name at least one PPO run directory "
                              "(--set 'run_dirs=[runs/se-lp]')")
        for name in ("runs", "eval_frames", "max_steps_per_interval"):
            if getattr(self, name) < 1:
                raise ConfigError(f"RliacPPOConfig.{name} must be >= 1, got {getattr(self, name)}")
        if not self.eval_every > 0:
            raise ConfigError(f"RliacPPOConfig.eval_every must be > 0, got {self.eval_every}")


def load_policy(run_dir: str):
    """Host: (env, trainer, TrainState) of the latest checkpoint of a PPO run directory."""
    spec = load_run(run_dir)
    if spec.env_name != "SaliencyExploration":
        raise ConfigError(f"rliac-ppo: {run_dir} trained env {spec.env_name!r}, not SaliencyExploration")
    run = load_trained(run_dir)
    return run.env, run.trainer, run.state


def make_policy_simulation(env, trainer, policy_params, verr, runs: int, eval_every: float, deterministic: bool,
                           max_steps: int = 10000):
    """A jitted `sim(key) -> (errors (K + 1, runs) float32, learns (runs,), moves (runs,))`: `runs`
    robots of `env` (SaliencyExploration) driven by the PPO policy for the env's `budget_s`;
    K = budget_s // eval_every; errors[k] = overall error (`verr`) of the learners at k * eval_every
    seconds (each robot stepped while its clock is before that time, as in the rliac experiment)."""
    k_eval = int(env.config.budget_s // eval_every)

    def masked(active, new, old):
        return jax.tree.map(lambda n, o: jnp.where(active.reshape(active.shape + (1,) * (n.ndim - 1)), n, o), new, old)

    def interval(carry, k):
        t_next = (k + 1).astype(jnp.float32) * eval_every

        def cond(c):
            st, _, it = c
            return jnp.any(st.pipeline_state.clock < t_next) & (it < max_steps)

        def body(c):
            st, key, it = c
            key, ka = jax.random.split(key)
            action = trainer.policy(policy_params, st.obs, ka, deterministic=deterministic)
            nxt = jax.vmap(env.step)(st, action)
            return masked(st.pipeline_state.clock < t_next, nxt, st), key, it + 1

        st, key = carry
        st, key, _ = jax.lax.while_loop(cond, body, (st, key, jnp.int32(0)))
        return (st, key), verr(st.pipeline_state.learner)

    @jax.jit
    def sim(key):
        k_reset, k_run = jax.random.split(key)
        st = jax.vmap(env.reset)(jax.random.split(k_reset, runs))
        e0 = verr(st.pipeline_state.learner)
        (st, _), errs = jax.lax.scan(interval, (st, k_run), jnp.arange(k_eval))
        learns = st.pipeline_state.learner.updates
        return jnp.concatenate([e0[None], errs]), learns, st.pipeline_state.t - learns

    return sim


def _summary(errs, times, learns, moves, seed):
    cis = [mean_ci(errs[i], seed=seed + i) for i in range(len(times))]
    return {"time_s": times, "error_mean": [float(c["mean"]) for c in cis],
            "error_ci": [[float(c["ci95"][0]), float(c["ci95"][1])] for c in cis],
            "error_runs_final": np.asarray(errs[-1]).tolist(),
            "learn_actions_mean": float(np.mean(learns)), "move_actions_mean": float(np.mean(moves))}


def run(cfg: RliacPPOConfig, out: str | None = None, verbose: bool = True) -> dict:
    """Evaluate the PPO runs and the baselines; returns the results (and writes DIR/ when `out`)."""
    t0 = time.time()
    policies = [load_policy(d) for d in cfg.run_dirs]
    env0 = policies[0][0]
    key_of = lambda e: dataclasses.replace(e.config, reward="lp", reward_scale=1.0)  # noqa: E731
    for d, (env, _, _) in zip(cfg.run_dirs, policies):
        if key_of(env) != key_of(env0):
            raise ConfigError(f"rliac-ppo: {d} uses another world / frame / learner config than {cfg.run_dirs[0]}")
    budget = env0.config.budget_s
    if cfg.eval_every > budget:
        raise ConfigError(f"RliacPPOConfig.eval_every ({cfg.eval_every}) must be <= the env's budget_s ({budget})")
    rcfg = X.RliacConfig(sim=env0.config.sim, runs=cfg.runs, duration_s=budget, eval_every=cfg.eval_every,
                         seed=cfg.seed, eval_frames=cfg.eval_frames, eval_min_object_px=cfg.eval_min_object_px,
                         eval_set="objects", proposals=False)
    rcfg.validate()
    ev = X.build_eval(rcfg, env0.office, env0.regions)
    verr_both = X.make_overall_error(rcfg, ev)
    g = X.GROUND_TRUTHS.index(rcfg.sim.ground_truth)
    verr = lambda ls: verr_both(ls)[:, g]  # noqa: E731  (the configured ground truth)
    k = int(budget // cfg.eval_every) + 1
    times = (np.arange(k) * cfg.eval_every).tolist()
    res, names, wall = {}, [], {}
    for d, (env, trainer, state) in zip(cfg.run_dirs, policies):
        name = f"PPO-{env.config.reward}"
        while name in res:
            name += "'"
        t1 = time.time()
        sim = make_policy_simulation(env, trainer, state.policy_params, verr, cfg.runs, cfg.eval_every,
                                     cfg.deterministic, cfg.max_steps_per_interval)
        errs, learns, moves = jax.device_get(sim(jax.random.PRNGKey(cfg.seed)))
        res[name] = {**_summary(errs, times, learns, moves, cfg.seed), "run_dir": d}
        wall[name] = time.time() - t1
        names.append(name)
    t1 = time.time()
    sim = X.make_simulation(rcfg, env0.office, env0.regions, env0.bank, ev)
    errs, _, learns, moves, _, _ = jax.device_get(sim(jax.random.PRNGKey(cfg.seed)))
    for s, name in enumerate(STRATEGIES):
        res[name] = _summary(errs[:, s, :, g], times, learns[s], moves[s], cfg.seed)
    wall["baselines"] = time.time() - t1
    meta = {"config": dataclasses.asdict(cfg), "env_config": dataclasses.asdict(env0.config),
            "budget_s": budget, "num_regions": env0.regions.num_regions, "wall_s": wall,
            "total_s": time.time() - t0, "device": str(jax.devices()[0]),
            "provenance": provenance()}
    if out is not None:
        write_json(os.path.join(out, "results.json"), {**res, "meta": meta})
        _figure(os.path.join(out, "error.png"), res, budget)
    if verbose:
        print(f"rliac-ppo: {env0.regions.num_regions} regions, budget {budget:.0f} s, {cfg.runs} robots per policy")
        for name, r in res.items():
            print(f"  {name:12s} error {r['error_mean'][0]:.3f} -> {r['error_mean'][-1]:.3f} "
                  f"[{r['error_ci'][-1][0]:.3f}, {r['error_ci'][-1][1]:.3f}] "
                  f"(learn {r['learn_actions_mean']:.0f}, moves {r['move_actions_mean']:.0f})")
    return {**res, "meta": meta}


def _figure(path, res, budget):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4))
    base = {"RND": "tab:blue", "IAC": "tab:orange", "RND+learn": "tab:green", "RL-IAC": "tab:red"}
    others = iter(["k", "tab:purple", "tab:brown", "tab:gray", "tab:cyan"])
    for name, r in res.items():
        c = base.get(name) or next(others)
        t, m, ci = np.asarray(r["time_s"]), np.asarray(r["error_mean"]), np.asarray(r["error_ci"])
        ax.plot(t, m, label=name, color=c, ls="-" if name in base else "--")
        ax.fill_between(t, ci[:, 0], ci[:, 1], color=c, alpha=0.15)
    ax.set_xlabel("simulated time (s)")
    ax.set_ylabel("overall error rate (1 - F1)")
    ax.set_xlim(0, budget)
    ax.set_title("PPO with curiosity rewards vs the RL-IAC planner (mean, 95% CI)", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(config_path: str | None, out: str | None, sets: list[str]) -> int:
    """CLI entry: `jaxrobot experiment rliac-ppo [--config F] [--out DIR] [--set key=value ...]`."""
    cfg = parse_config(RliacPPOConfig, config_path, sets)
    d = out_dir(out, "rliac_ppo", cfg)
    run(cfg, d)
    print(f"rliac-ppo: results in {d}")
    return 0

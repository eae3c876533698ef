"""Stopping rules of the informed search: the runner's `stop` hook (scan == loop, frozen after the
stop, stop step = first step where the condition holds in a numpy scan of the records), the informed
search's `exhausted` rule on a hand-built room (stops at the first plan whose viewpoint and
exploration-goal sets are empty, counted in numpy from the recorded plan outputs), the cap, the stop
reasons, the budget sweep (per budget, equal to a separate run of that budget, non-decreasing
viewpoints) and config errors."""
import math
import os
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))
from _tiny_env import PointGoal, PointGoalConfig  # noqa: E402
from test_object_search import CFG, room_world  # noqa: E402

from jaxrobot.agents.baselines.informed import (ALIGN, APPROACH, CLASSIFY, DONE, InformedConfig, exhausted,
                                                make_informed)
from jaxrobot.agents.baselines.runner import Behaviour, rollout
from jaxrobot.agents.config import ConfigError
from jaxrobot.envs.object_search import ObjectSearch
from jaxrobot.experiments._common import parse_config
from jaxrobot.experiments.informed_search import (InformedSearchConfig, _rollouts, _stop_record, budget_sweep,
                                                  stop_reasons, truncate_at_stop)


def test_runner_stop_freezes_at_first_true_step():
    env = PointGoal(PointGoalConfig(goal_radius=0.01))

    def policy(s, m, k):
        return jnp.array([1.0, 0.3]) + 0.2 * jax.random.normal(k, (2,)), m + 1

    b = Behaviour(lambda s, k: jnp.zeros((), jnp.int32), policy, name="drift")
    stop = lambda s, m: m >= 4 + s.pipeline_state.goal[0].astype(jnp.int32) % 3  # noqa: E731
    rec = lambda s, m, a: {"pos": s.pipeline_state.pos, "m": m, "goal": s.pipeline_state.goal}  # noqa: E731
    keys = jax.random.split(jax.random.PRNGKey(1), 4)
    _, _, free = rollout(env, b, keys, 12, record=rec, mode="scan", freeze_done=False)
    s1, m1, r1 = rollout(env, b, keys, 12, record=rec, mode="scan", freeze_done=False, stop=stop)
    s2, m2, r2 = rollout(env, b, keys, 12, record=rec, mode="loop", freeze_done=False, stop=stop)
    for k in r1:
        np.testing.assert_allclose(np.asarray(r1[k]), np.asarray(r2[k]), rtol=1e-6, atol=1e-6)
    m, goal = np.asarray(free["m"]), np.asarray(free["goal"])
    for j in range(4):
        cond = m[:, j] >= 4 + goal[:, j, 0].astype(np.int32) % 3  # numpy: the condition on the free run
        k = int(np.argmax(cond))
        np.testing.assert_array_equal(np.asarray(r1["pos"])[:k + 1, j], np.asarray(free["pos"])[:k + 1, j])
        assert np.all(np.asarray(r1["pos"])[k:, j] == np.asarray(r1["pos"])[k, j])  # frozen from the stop on
        assert np.all(np.asarray(r1["m"])[k:, j] == m[k, j])
        assert int(np.asarray(m1)[j]) == m[k, j]


def test_stop_config_errors():
    with pytest.raises(ConfigError, match=r"stop must be one of \['budget', 'exhausted'\].*'until_done'"):
        parse_config(InformedSearchConfig, None, ["stop=until_done"])
    with pytest.raises(ConfigError, match="max_time"):
        parse_config(InformedSearchConfig, None, ["stop=exhausted", "max_time=0"])
    with pytest.raises(ConfigError, match="budgets"):
        parse_config(InformedSearchConfig, None, ["budgets=[90, -1]"])
    with pytest.raises(ConfigError, match="sweep needs stop=budget"):
        parse_config(InformedSearchConfig, None, ["stop=exhausted", "search_mode=shared", "fusion=false",
                                                  "sweep=true"])
    cfg = parse_config(InformedSearchConfig, None, ["stop=exhausted", "max_time=300", "budgets=[90, 300, 600]"])
    assert cfg.stop == "exhausted" and cfg.max_time == 300 and cfg.budgets == (90, 300, 600)
    final = {"success": np.array([1.0, 0.0, 0.0])}
    assert stop_reasons(final, np.array([True, True, False]), "exhausted") == ["all_found", "exhausted", "cap"]
    assert stop_reasons(final, None, "budget") == ["all_found", "budget", "budget"]


@pytest.fixture(scope="module")
def room():
    # no target class in the room: nothing is identified, the search runs until it is exhausted
    env = ObjectSearch.from_world(CFG, room_world(), [[1.0, 1.5, math.pi], [1.0, 1.3, math.pi]],
                                  obj_class=[-1, -1, -1, -1], obj_like=[-1, 0, -1, -1])
    return env, make_informed(env, InformedConfig())


def _rec(s, m, a):
    return {"mode": m.mode, "t": s.pipeline_state.t, "sv": m.strong_valid, "wv": m.weak_valid,
            "nf": m.n_frontier, "nv": m.n_visual, "plans": m.plans, "vp": s.pipeline_state.viewpoints}


@pytest.mark.slow
def test_exhausted_stops_when_no_viewpoint_is_left_and_cap(room):
    env, beh = room
    icfg = InformedConfig()
    keys = jax.random.split(jax.random.PRNGKey(0), 2)
    rk = {"world_id": jnp.zeros(2, jnp.int32)}
    steps = 320  # 80 s cap
    st, mem, r = rollout(env, beh, keys, steps, record=_rec, mode="loop", reset_kwargs=rk, stop=exhausted)
    t, mode, plans = np.asarray(r["t"]), np.asarray(r["mode"]), np.asarray(r["plans"])
    left = np.asarray(r["sv"]).sum(-1) + np.asarray(r["wv"]).sum(-1)  # (S, B) unvisited suggestions
    nothing = (left == 0) & (np.asarray(r["nf"]) < icfg.min_frontier) & (np.asarray(r["nv"]) < icfg.min_visual)
    busy_before = np.isin(np.concatenate([np.zeros((1, 2), int), mode[:-1]]), (APPROACH, ALIGN, CLASSIFY))
    is_plan = (np.arange(steps) % beh.plan_every == 0)[:, None] & np.ones((1, 2), bool)
    empty_at_plan = is_plan & nothing & ~busy_before
    for b in range(2):
        assert np.any(empty_at_plan[:, b]), "the room search was not exhausted within the cap"
        k = int(np.argmax(empty_at_plan[:, b]))
        # frozen from step k on: the time stops at (k + 1) dt, the plans and the mode with it
        assert float(st.pipeline_state.t[b]) == pytest.approx((k + 1) * CFG.dt)
        assert np.all(t[k:, b] == t[k, b]) and np.all(np.diff(t[:k + 1, b]) > 0)
        assert np.all(plans[k:, b] == plans[k, b]) and int(mode[k, b]) == DONE
        assert not np.any(mode[:k, b] == DONE)
        assert int(np.asarray(r["vp"])[k, b]) >= 1  # it classified at viewpoints before giving up
    # the cap: with 10 s (40 steps) no run is exhausted; every run ends at the cap
    st2, mem2, r2 = rollout(env, beh, keys, 40, record=_rec, mode="loop", reset_kwargs=rk, stop=exhausted)
    stopped = np.asarray(jax.vmap(exhausted)(st2, mem2))
    assert not stopped.any() and np.all(np.asarray(st2.pipeline_state.t) == pytest.approx(10.0))
    fin = {k: np.asarray(v) for k, v in st2.metrics.items()}
    assert stop_reasons(fin, stopped, "exhausted") == ["cap", "cap"]
    fin1 = {k: np.asarray(v) for k, v in st.metrics.items()}
    assert stop_reasons(fin1, np.asarray(jax.vmap(exhausted)(st, mem)), "exhausted") == ["exhausted"] * 2
    # the experiment's shortcut: an unstopped run truncated at its first stop step equals the stopped run
    cfg = InformedSearchConfig(runs=2, batch=2, rollout_mode="loop")
    _, rec, _ = _rollouts(env, beh, keys, cfg, steps, _stop_record(exhausted))
    final, stopped, k = truncate_at_stop(rec, steps)
    assert stopped.all()
    for key in ("t", "viewpoints", "classifications", "correct", "coverage"):
        np.testing.assert_allclose(final[key], fin1[key], rtol=1e-6)
    f2, s2, k2 = truncate_at_stop(rec, 40)
    assert not s2.any() and np.all(k2 == 39) and np.allclose(f2["t"], 10.0)


@pytest.mark.slow
def test_budget_sweep_is_prefix_of_separate_runs(room):
    env, beh = room
    cfg = InformedSearchConfig(runs=3, batch=2, budgets=(4.0, 9.0, 15.0), rollout_mode="loop")
    keys = jax.random.split(jax.random.PRNGKey(3), 3)
    sweep = budget_sweep(env, {"informed": beh}, keys, cfg, log=lambda *a: None)
    assert [e["time_budget_s"] for e in sweep] == [4.0, 9.0, 15.0] and [e["steps"] for e in sweep] == [16, 36, 60]
    vps = np.array([e["informed"]["per_run"]["viewpoints"] for e in sweep])  # (budgets, runs)
    assert np.all(np.diff(vps, axis=0) >= 0) and vps[-1].sum() >= 1
    # the 9 s entry equals a separate 9 s run (same worlds, starts, keys)
    final, _, _ = _rollouts(env, beh, keys, cfg, 36, lambda s, m, a: {"t": s.pipeline_state.t})
    per = sweep[1]["informed"]["per_run"]
    for k in ("viewpoints", "classifications", "correct", "false_positives"):
        np.testing.assert_array_equal(per[k], final[k])
    np.testing.assert_allclose(per["time"], 9.0)
    assert sweep[1]["informed"]["viewpoints_per_s"]["mean"] == pytest.approx(np.mean(final["viewpoints"]) / 9.0)
    assert sweep[1]["informed"]["stop_reasons"]["budget"] == 3


@pytest.mark.slow
def test_experiment_exhausted_with_budgets(tmp_path):
    import json

    from jaxrobot.experiments import run

    out = str(tmp_path / "out")
    assert run("informed-search", None, out, ["runs=2", "batch=2", "stop=exhausted", "max_time=6", "budgets=[3, 6]",
                                              "reactive_period=1.0", "figures=false"]) == 0
    res = json.load(open(os.path.join(out, "results.json")))
    assert res["stop"] == "exhausted" and res["max_time_s"] == pytest.approx(6.0)
    assert [b["time_budget_s"] for b in res["budgets"]] == [3.0, 6.0]
    for name in ("informed", "uninformed"):
        r, per = res[name], res[name]["per_run"]
        assert sum(r["stop_reasons"].values()) == 2 and set(per["stop_reason"]) <= {"exhausted", "cap", "all_found"}
        assert all(0 < t <= 6.0 + 1e-6 for t in per["time"])
        assert r["viewpoints_per_s"]["mean"] == pytest.approx(np.mean(np.divide(per["viewpoints"], per["time"])))
        last = res["budgets"][1][name]["per_run"]
        assert all(a <= b for a, b in zip(per["viewpoints"], last["viewpoints"]))  # stopped early: no more
        assert all(a <= b for a, b in zip(res["budgets"][0][name]["per_run"]["viewpoints"], last["viewpoints"]))
    # the uninformed baseline has no stopping rule: it runs to the cap, equal to the 6 s budget entry
    assert res["uninformed"]["per_run"]["stop_reason"] == ["cap", "cap"]
    assert res["uninformed"]["per_run"]["viewpoints"] == res["budgets"][1]["uninformed"]["per_run"]["viewpoints"]

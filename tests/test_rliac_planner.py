"""RL-IAC planners (Eq. 5-7) on chain graphs whose best action is known by hand, against an
independent numpy brute-force search over action sequences; the crossover between a near region of
modest progress and a far region of high progress as the hops (or, time-aware, the displacement
time) grow; Bellman residual property; the RND / IAC / RND+learn / RL-IAC strategies, batched."""
from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from _hyp import examples

from jaxrobot.planning import rliac as P
from jaxrobot.planning.regions import LEARN, NUM_ACTIONS, grid_regions
from jaxrobot.worlds.grid import from_grid

N = 8  # chain length (one static shape for every test)
PROP = settings(max_examples=examples(12), deadline=None, suppress_health_check=[HealthCheck.too_slow])
LEFT, RIGHT, STAY = 3, 4, 0


def chain(cell=1.0, speed=0.3):
    """A 1-cell-wide corridor of N square cells of `cell` metres: regions 0..N-1 left to right."""
    occ = np.zeros((10, 10 * N), bool)
    return grid_regions(from_grid(occ, cell / 10), cell_size=cell, num_orientations=1, robot_radius=0.0,
                        speed=speed)




@functools.cache
def _chain():
    """The default chain's regions (built on first use, shared by the tests)."""
    return chain()
vi = jax.jit(P.value_iteration, static_argnames="cfg")
ql = jax.jit(P.q_learning, static_argnames="cfg")


def brute_force(reg, lp, start, gamma, time_aware, depth):
    """Float64 numpy: for each first action, the best discounted return of every action sequence of
    `depth` actions from `start` (Eq. 5 rewards), by explicit enumeration of the sequences."""
    nbr = np.asarray(reg.nbr)
    mt = np.asarray(reg.move_time, np.float64)
    lp = np.asarray(lp, np.float64)
    out = np.full(NUM_ACTIONS, -np.inf)

    def avail(s):
        return [a for a in range(NUM_ACTIONS - 1) if nbr[s, a] >= 0] + [LEARN]

    # enumerate sequences level by level: (region, return so far, discount so far, first action)
    level = [(start, 0.0, 1.0, None)]
    for _ in range(depth):
        nxt = []
        for s, g, d, first in level:
            for a in avail(s):
                r = lp[s] if a == LEARN else 0.0
                t = 1.0 if a == LEARN else mt[s, a]
                s2 = s if a == LEARN else nbr[s, a]
                dd = gamma ** t if time_aware else gamma
                nxt.append((s2, g + d * r, d * dd, a if first is None else first))
        level = nxt
    for s, g, d, first in level:
        out[first] = max(out[first], g)
    return out


def lp_near_far(start, near, far, a=0.2, b=5.0):
    lp = np.zeros(N, np.float32)
    lp[near], lp[far] = a, b
    return jnp.asarray(lp)


def test_chain_graph_is_a_chain():
    nbr = np.asarray(_chain().nbr)
    for r in range(N):
        assert nbr[r, STAY] == r
        assert nbr[r, LEFT] == (r - 1 if r > 0 else -1)
        assert nbr[r, RIGHT] == (r + 1 if r < N - 1 else -1)
    assert np.allclose(np.asarray(_chain().move_time)[1:-1, [LEFT, RIGHT]], 1.0 / 0.3, rtol=1e-5)


@pytest.mark.parametrize("k", [1, 2, 3])
def test_near_vs_far_crossover_per_action(k):
    """Start at 1 with LP 0; near region 0 (1 hop left, LP a = 0.2); far region 1 + k (k hops right,
    LP b = 5). Learning forever at a region reached after h hops is worth gamma^h LP / (1 - gamma),
    so with gamma = 0.1: go right iff b gamma^k > a gamma, i.e. for k = 1, 2 and not k = 3."""
    cfg = P.PlannerConfig(gamma=0.1)
    lp = lp_near_far(1, 0, 1 + k)
    q = np.asarray(vi(_chain(), lp, cfg))[1]
    g = 0.1
    expect_right = 5.0 * g ** k / (1 - g)
    expect_left = 0.2 * g / (1 - g)
    assert q[RIGHT] == pytest.approx(expect_right, rel=1e-4)
    assert q[LEFT] == pytest.approx(expect_left, rel=1e-4)
    best = RIGHT if k <= 2 else LEFT
    assert int(np.argmax(q)) == best
    bf = brute_force(_chain(), lp, 1, g, False, depth=k + 5)
    assert int(np.argmax(bf)) == best
    fin = np.isfinite(bf)
    assert np.allclose(q[fin], bf[fin], rtol=1e-3, atol=1e-5 * 5)
    qq = np.asarray(ql(_chain(), lp, 1, jax.random.PRNGKey(k), P.PlannerConfig(gamma=0.1, episodes=1000)))[1]
    assert int(np.argmax(qq)) == best
    assert np.allclose(qq[fin], q[fin], rtol=2e-3, atol=1e-6)


def test_time_aware_crossover_follows_displacement_time():
    """Near region 1 hop left, far region 2 hops right: per-action discounting gives the same answer
    whatever the speed; with gamma per second the far region loses once the moves get slow."""
    lp = lp_near_far(2, 1, 4, a=0.2, b=1.0)
    g = 0.8
    per_action = P.PlannerConfig(gamma=g)
    timed = P.PlannerConfig(gamma=g, time_aware=True)
    answers = []
    for speed in (2.0, 1.0, 0.5, 0.3):
        reg = chain(speed=speed)
        t = 1.0 / speed  # seconds per hop
        q_pa = np.asarray(vi(reg, lp, per_action))[2]
        q_ta = np.asarray(vi(reg, lp, timed))[2]
        # by hand: learning forever (1 s per learn) after h hops of t seconds each; from region 1 the
        # best is learning there or going on to region 4 (3 hops)
        right = 1.0 * g ** (2 * t) / (1 - g)
        left = g ** t * max(0.2 / (1 - g), 1.0 * g ** (3 * t) / (1 - g))
        assert q_ta[RIGHT] == pytest.approx(right, rel=1e-4)
        assert q_ta[LEFT] == pytest.approx(left, rel=1e-4)
        assert int(np.argmax(q_pa)) == RIGHT  # 1.0 g^2 > 0.2 g for any speed
        bf = brute_force(reg, lp, 2, g, True, depth=7)
        assert int(np.argmax(bf)) == int(np.argmax(q_ta))
        answers.append(int(np.argmax(q_ta)))
    # right iff g^(2t) > 0.2 g^t iff g^t > 0.2 iff t < log(0.2) / log(0.8) = 7.2 s: every speed above
    # (t <= 3.3 s) goes right; at 0.1 m/s (t = 10 s) the near region wins
    slow = chain(speed=0.1)
    q = np.asarray(vi(slow, lp, timed))[2]
    assert answers == [RIGHT] * 4
    assert int(np.argmax(q)) == LEFT
    assert int(np.argmax(np.asarray(vi(slow, lp, per_action))[2])) == RIGHT
    assert int(np.argmax(brute_force(slow, lp, 2, g, True, depth=6))) == LEFT


@PROP
@given(st.lists(st.floats(-1.0, 1.0, width=32), min_size=N, max_size=N), st.floats(0.05, 0.6),
       st.booleans())
@pytest.mark.slow
def test_value_iteration_bellman_and_brute_force(lp, gamma, time_aware):
    """VI satisfies Eq. 6 with the max (Bellman residual ~ 0) and matches a depth-limited brute force
    within its truncation bound gamma_max^depth * max|LP| / (1 - gamma_max)."""
    lp = jnp.asarray(lp, jnp.float32)
    cfg = P.PlannerConfig(gamma=gamma, time_aware=time_aware, vi_iters=400)
    q = np.asarray(vi(_chain(), lp, cfg), np.float64)
    nbr = np.asarray(_chain().nbr)
    mt = np.asarray(_chain().move_time, np.float64)
    v = q.max(1)
    for s in range(N):
        for a in range(NUM_ACTIONS):
            if a < LEARN and nbr[s, a] < 0:
                assert q[s, a] == -np.inf
                continue
            s2 = s if a == LEARN else nbr[s, a]
            t = 1.0 if a == LEARN else mt[s, a]
            d = gamma ** t if time_aware else gamma
            r = float(lp[s]) if a == LEARN else 0.0
            assert q[s, a] == pytest.approx(r + d * v[s2], abs=1e-5)
    assert mt[nbr >= 0].min() >= 1.0  # every action lasts >= 1 s, so no discount exceeds gamma
    dmax = gamma
    depth = 6
    bound = dmax ** depth * float(np.max(np.abs(lp))) / (1 - dmax) + 1e-5
    bf = brute_force(_chain(), lp, 3, gamma, time_aware, depth)
    fin = np.isfinite(bf)
    assert np.all(np.abs(bf[fin] - q[3, fin]) <= bound)


@pytest.mark.slow
def test_q_learning_matches_value_iteration_time_aware():
    lp = lp_near_far(2, 1, 4, a=0.2, b=1.0)
    cfg = P.PlannerConfig(gamma=0.8, time_aware=True, episodes=1000)
    qv = np.asarray(vi(_chain(), lp, P.PlannerConfig(gamma=0.8, time_aware=True, vi_iters=400)))[2]
    qq = np.asarray(ql(_chain(), lp, 2, jax.random.PRNGKey(0), cfg))[2]
    fin = np.isfinite(qv)
    assert int(np.argmax(qq)) == int(np.argmax(qv))
    assert np.allclose(qq[fin], qv[fin], rtol=0.05)


@pytest.mark.slow
def test_q_learning_horizon_limits_the_lookahead():
    """With a horizon shorter than the trip, Q-learning never sees the far region's reward."""
    lp = lp_near_far(1, 0, 3, a=0.2, b=5.0)
    cfg = P.PlannerConfig(gamma=0.9, horizon_s=5.0, episodes=300)  # two moves take 6.7 s
    q = np.asarray(ql(_chain(), lp, 1, jax.random.PRNGKey(1), cfg))
    assert q[3, LEARN] == 0.0  # region 3 never reached: its learn pair was never updated
    assert int(np.argmax(q[1])) == LEFT


@pytest.mark.slow
def test_rliac_action_epsilon_and_batching():
    lp = lp_near_far(1, 0, 2)
    _chain()  # built outside the traces below
    cfg = P.PlannerConfig(planner="vi", epsilon=0.0)
    keys = jax.random.split(jax.random.PRNGKey(0), 64)
    act = jax.jit(jax.vmap(lambda r, k: P.rliac_action(_chain(), lp, r, k, cfg)))
    a = np.asarray(act(jnp.full(64, 1, jnp.int32), keys))
    assert (a == RIGHT).all()  # 5 g / (1 - g) beats 0.2 g / (1 - g) and learning here (LP 0)
    a2 = np.asarray(act(jnp.full(64, 2, jnp.int32), keys))
    assert (a2 == LEARN).all()
    cfg_e = P.PlannerConfig(planner="vi", epsilon=1.0, epsilon_move="adjacent")
    a3 = np.asarray(jax.jit(jax.vmap(lambda r, k: P.rliac_action(_chain(), lp, r, k, cfg_e)))(
        jnp.full(64, 2, jnp.int32), keys))
    assert set(a3.tolist()) <= {STAY, LEFT, RIGHT} and len(set(a3.tolist())) == 3  # random moves only
    # with the paper's epsilon step (a random region, kept in the strategy state) the action is Eq. 7
    cfg_r = P.PlannerConfig(planner="vi", epsilon=1.0)
    a4 = np.asarray(jax.jit(jax.vmap(lambda r, k: P.rliac_action(_chain(), lp, r, k, cfg_r)))(
        jnp.full(64, 2, jnp.int32), keys))
    assert (a4 == LEARN).all()


def test_rliac_epsilon_moves_to_a_random_region():
    """Eq. 7's epsilon step is "move to a random region": with probability epsilon a uniformly random
    region of the chain (from region 0: hop distance k = 0..7 with probability 1/8 each), reached
    along the fastest path (one hop closer per action, no learn on the way)."""
    reg = _chain()
    lp = jnp.zeros(N, jnp.float32).at[0].set(1.0)  # Eq. 7 alone would learn in region 0 forever
    b = 2000
    inits = {eps: jax.jit(jax.vmap(lambda k, c=P.PlannerConfig(planner="vi", epsilon=eps):
                                   P.strategy_init(reg, P.RL_IAC, lp, k, c))) for eps in (0.1, 1.0)}
    for eps, init in inits.items():
        s0 = init(jax.random.split(jax.random.PRNGKey(11), b))
        travel, target = np.asarray(s0.travel), np.asarray(s0.target)
        # binomial: mean of b draws within 4 standard deviations of epsilon
        assert abs(travel.mean() - eps) < 4 * np.sqrt(eps * (1 - eps) / b) + 1e-9
        counts = np.bincount(target[travel], minlength=N)
        exp = travel.sum() / N
        chi2 = ((counts - exp) ** 2 / exp).sum()
        assert chi2 < 24.3  # chi-square, 7 degrees of freedom, p = 0.001
    with pytest.raises(ValueError, match="epsilon_move"):
        P.PlannerConfig(epsilon_move="teleport")


@pytest.mark.slow
def test_rliac_epsilon_walks_the_fastest_path():
    """epsilon = 1: every decision is a random region; 20 actions of 16 robots from region 0."""
    reg = _chain()
    lp = jnp.zeros(N, jnp.float32).at[0].set(1.0)
    cfg = P.PlannerConfig(planner="vi", epsilon=1.0)
    init = jax.jit(jax.vmap(lambda k: P.strategy_init(reg, P.RL_IAC, lp, k, cfg)))
    sel = jax.jit(jax.vmap(lambda s, r, k: P.select_action(reg, P.RL_IAC, s, r, lp, k, cfg)))
    upd = jax.jit(jax.vmap(lambda s, r, a, k: P.strategy_update(reg, P.RL_IAC, s, r, a, lp, k, cfg)))
    nxt = np.asarray(reg.next_region())
    state = init(jax.random.split(jax.random.PRNGKey(12), 16))
    region = np.zeros(16, np.int32)
    far = 0
    for t in range(20):
        k1, k2 = jax.random.split(jax.random.fold_in(jax.random.PRNGKey(13), t))
        tgt = np.asarray(state.target)
        assert np.asarray(state.travel).all()
        a = np.asarray(sel(state, jnp.asarray(region), jax.random.split(k1, 16)))
        assert (a != LEARN).all()
        new = nxt[region, a]
        d0, d1 = np.abs(region - tgt), np.abs(new - tgt)
        assert (d1 == np.maximum(d0 - 1, 0)).all()  # a hop of the fastest path (stay when there)
        far += int((d0 >= 2).sum())
        state = upd(state, jnp.asarray(region), jnp.asarray(a), jax.random.split(k2, 16))
        region = new
    assert far > 0  # destinations beyond the adjacent regions


_CFG_VI = P.PlannerConfig(planner="vi")
_init = jax.jit(jax.vmap(lambda st, lp, k: P.strategy_init(_chain(), st, lp, k), in_axes=(None, None, 0)))
_sel = jax.jit(jax.vmap(lambda st, s, r, lp, k: P.select_action(_chain(), st, s, r, lp, k, _CFG_VI),
                        in_axes=(None, 0, 0, None, 0)))
_upd = jax.jit(jax.vmap(lambda st, s, r, a, lp, k: P.strategy_update(_chain(), st, s, r, a, lp, k),
                        in_axes=(None, 0, 0, 0, None, 0)))


def _run_strategy(strategy, lp, start, steps, key):
    """Python loop of select/update for a batch of 16 robots (jitted, vmapped; the strategy index is
    traced, so one compile serves all); returns the (steps, 16) regions before each action, the
    actions and the destinations."""
    b = 16
    st_ = jnp.int32(strategy)
    state = _init(st_, lp, jax.random.split(key, b))
    sel = lambda s, r, k: _sel(st_, s, r, lp, k)  # noqa: E731
    upd = lambda s, r, a, k: _upd(st_, s, r, a, lp, k)  # noqa: E731
    nxt = np.asarray(_chain().next_region())
    region = np.full(b, start, np.int32)
    regs, acts, targets = [], [], []
    for t in range(steps):
        k1, k2 = jax.random.split(jax.random.fold_in(key, t))
        a = np.asarray(sel(state, jnp.asarray(region), jax.random.split(k1, b)))
        targets.append(np.asarray(state.target))
        state = upd(state, jnp.asarray(region), jnp.asarray(a), jax.random.split(k2, b))
        regs.append(region.copy())
        acts.append(a)
        region = nxt[region, a]
    return np.array(regs), np.array(acts), np.array(targets)


@pytest.mark.slow
def test_rnd_goes_to_its_target_then_learns_once():
    regs, acts, targets = _run_strategy(P.RND, jnp.zeros(N, jnp.float32), 0, 40, jax.random.PRNGKey(3))
    for r in range(16):
        for t in range(40):
            if acts[t, r] == LEARN:
                assert regs[t, r] == targets[t, r]  # learns only at the destination
                if t > 0:
                    assert acts[t - 1, r] != LEARN  # ... once, then moves on (or stays for a new pose)
            else:
                # every move is a hop of the fastest path: distance to the target shrinks by one
                d0 = abs(regs[t, r] - targets[t, r])
                d1 = abs(regs[t + 1, r] - targets[t, r]) if t + 1 < 40 else None
                if d0 > 0 and d1 is not None:
                    assert d1 == d0 - 1
    assert len(np.unique(targets)) > 3  # random destinations


def test_iac_heads_for_max_progress_and_rnd_learn_learns_on_the_way():
    lp = jnp.asarray(np.eye(N, dtype=np.float32)[6] * 0.5)
    regs, acts, targets = _run_strategy(P.IAC, lp, 0, 14, jax.random.PRNGKey(4))
    assert (targets == 6).all()
    first_learn = np.argmax(acts == LEARN, axis=0)
    assert (first_learn == 6).all()  # six hops right, then learn
    assert (regs[6] == 6).all()
    regs, acts, targets = _run_strategy(P.RND_LEARN, jnp.zeros(N, jnp.float32), 0, 30, jax.random.PRNGKey(5))
    for r in range(16):
        for t in range(29):
            if acts[t, r] != LEARN:
                assert acts[t + 1, r] == LEARN  # a learn in every region reached


def test_bad_inputs():
    with pytest.raises(ValueError, match="gamma"):
        P.PlannerConfig(gamma=1.5)
    with pytest.raises(ValueError, match="planner"):
        P.PlannerConfig(planner="astar")
    with pytest.raises(ValueError, match="progress"):
        P.value_iteration(_chain(), jnp.zeros(N + 1))

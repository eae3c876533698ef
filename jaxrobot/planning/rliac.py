"""RL-IAC exploration planners (Craye et al. 2016, Sec. III-D, Eq. 5-7) and the baselines of Sec. IV-B.

The navigation graph is a `jaxrobot.planning.regions.Regions`: actions 0..6 are moves (stay, up, down,
left, right, ccw, cw), action 7 (`LEARN`) is *learn*. With learning progress LP (R,) held constant:

    r(R_j, a) = LP_j if a = learn else 0                                  (Eq. 5)
    Q(s_k, a_k) = r(s_k, a_k) + d(s_k, a_k) max_a' Q(s_{k+1}, a')         (Eq. 6)
    a_t = argmax_a' Q(R_i, a')                                            (Eq. 7)

with d = gamma per action as written in the paper (`time_aware=False`, displacement time matters
only through the number of hops and the horizon) or d = gamma ** (duration of the action in
seconds) (`time_aware=True`, gamma per second; learn lasts `learn_time`).

Planners: `q_learning` simulates `episodes` episodes from the current region in parallel (vmapped),
each until `horizon_s` seconds of simulated time (or `max_steps` actions) have passed, with an
epsilon-greedy behaviour policy (`episode_epsilon`) and the update of Eq. 6 applied as written
(learning rate 1, deterministic transitions, so parallel episodes writing the same (s, a) write the
same value); `value_iteration` is the exact fixed point of Eq. 6 (`vi_iters` sweeps, error <= d_max **
vi_iters times the value range). Strategies (all batched: vmap over robots, seeds, strategies):

* RND: draw a random region, follow the fastest path of the graph to it, learn once there, repeat;
* IAC: as RND with the region of highest progress as the destination;
* RND+learn: as RND, learning once in every region visited on the way;
* RL-IAC: re-plan Q after every action and take Eq. 7's action; with probability `epsilon` per
  decision instead "move to a random region" (Sec. III-D, last paragraph): a uniformly random
  region (the current one included: a new pose there) is drawn and the robot follows the fastest
  path of the graph to it without learning or re-planning on the way (`epsilon_move="region"`, the
  default). `epsilon_move="adjacent"` takes one uniformly random available move instead (a random
  adjacent region or turn; an earlier reading of the paper).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any
import dataclasses

import jax
import jax.numpy as jnp
from flax import struct
from jax import lax

from .regions import LEARN, NUM_ACTIONS, NUM_MOVES, Regions

__all__ = ["STRATEGIES", "PlannerConfig", "StrategyState", "rewards", "discounts", "value_iteration",
           "q_learning", "plan", "greedy", "rliac_action", "strategy_init", "select_action", "strategy_update"]

STRATEGIES = ("RND", "IAC", "RND+learn", "RL-IAC")
RND, IAC, RND_LEARN, RL_IAC = range(4)


@dataclasses.dataclass(frozen=True)
class PlannerConfig:
    """Static (hashable) settings of the RL-IAC planner.

    gamma: discount (0.1, the paper) per action, or per second with `time_aware`. planner:
    "qlearning" (episodic, Eq. 6) or "vi" (exact value iteration). episodes: simulated episodes per
    plan (1000); horizon_s: episode length in simulated seconds (3600); max_steps: cap on actions per
    episode (the loop length); episode_epsilon: random-action rate of the episodes' behaviour policy;
    epsilon: rate of RL-IAC's random moves (10 %); epsilon_move: "region" (move to a uniformly random
    region along the fastest path, the paper) or "adjacent" (one random available move);
    vi_iters: value-iteration sweeps.
    """

    gamma: float = 0.1
    time_aware: bool = False
    planner: str = "qlearning"
    episodes: int = 1000
    horizon_s: float = 3600.0
    max_steps: int = 64
    episode_epsilon: float = 0.5
    epsilon: float = 0.1
    epsilon_move: str = "region"
    vi_iters: int = 60

    def __post_init__(self):
        if not 0.0 <= self.gamma < 1.0:
            raise ValueError(f"PlannerConfig: gamma must be in [0, 1), got {self.gamma}")
        if self.planner not in ("qlearning", "vi"):
            raise ValueError(f"PlannerConfig: planner must be 'qlearning' or 'vi', got {self.planner!r}")
        for name in ("episodes", "max_steps", "vi_iters"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"PlannerConfig: {name} must be an integer >= 1, got {v!r}")
        if not self.horizon_s > 0:
            raise ValueError(f"PlannerConfig: horizon_s must be > 0 seconds, got {self.horizon_s}")
        if self.epsilon_move not in ("region", "action", "adjacent"):
            raise ValueError("PlannerConfig: epsilon_move must be 'region', 'action' or 'adjacent', "
                             f"got {self.epsilon_move!r}")
        for name in ("episode_epsilon", "epsilon"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"PlannerConfig: {name} must be in [0, 1], got {getattr(self, name)}")


@struct.dataclass
class StrategyState:
    """Per-robot state of a strategy: destination region () int32, whether the next action is *learn*
    () bool (RND / IAC / RND+learn: arrived at the destination, or for RND+learn in a newly visited
    region) and whether RL-IAC is on an epsilon move to the random region `target` () bool."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> StrategyState: ...

    target: jax.Array
    pending: jax.Array
    travel: jax.Array


def _check_progress(regions: Regions, progress):
    progress = jnp.asarray(progress, jnp.float32)
    if progress.shape[-1:] != (regions.max_regions,):
        raise ValueError(f"planner: progress must be (..., R={regions.max_regions}), got shape {progress.shape}")
    return progress


def rewards(regions: Regions, progress) -> jax.Array:
    """(R, NUM_ACTIONS) float32 reward of Eq. 5: progress[j] for learn in region j, 0 for moves."""
    progress = _check_progress(regions, progress)
    r = jnp.zeros((regions.max_regions, NUM_ACTIONS), jnp.float32)
    return r.at[:, LEARN].set(jnp.where(regions.valid, progress, 0.0))


def discounts(regions: Regions, cfg: PlannerConfig) -> jax.Array:
    """(R, NUM_ACTIONS) float32 discount of each action: gamma, or gamma ** seconds when time_aware."""
    if cfg.time_aware:
        return jnp.power(jnp.float32(cfg.gamma), regions.action_time()).astype(jnp.float32)
    return jnp.full((regions.max_regions, NUM_ACTIONS), cfg.gamma, jnp.float32)


def _masked_max(q, mask):
    return jnp.max(jnp.where(mask, q, -jnp.inf), axis=-1)


def value_iteration(regions: Regions, progress, cfg: PlannerConfig = PlannerConfig()) -> jax.Array:
    """Exact Q (R, NUM_ACTIONS) of Eq. 6 by `cfg.vi_iters` synchronous sweeps from Q = 0.

    progress: (R,) learning progress per region (held constant). Unavailable actions get -inf.
    Jittable; vmap over progress for many robots."""
    r = rewards(regions, progress)
    d = discounts(regions, cfg)
    nxt = jnp.maximum(regions.next_region(), 0)
    mask = regions.action_mask()

    def sweep(_, q):
        v = _masked_max(q, mask)  # (R,)
        return r + d * v[nxt]

    q = lax.fori_loop(0, cfg.vi_iters, sweep, jnp.zeros_like(r))
    return jnp.where(mask, q, -jnp.inf)


def _pick(key, q, mask):
    """Argmax of q over mask with uniform random tie-breaking. q, mask (..., A)."""
    qm = jnp.where(mask, q, -jnp.inf)
    best = qm >= jnp.max(qm, axis=-1, keepdims=True)
    u = jax.random.uniform(key, q.shape)
    return jnp.argmax(jnp.where(best & mask, u, -1.0), axis=-1).astype(jnp.int32)


def _random_action(key, mask):
    """A uniform random action among `mask` (..., A)."""
    u = jax.random.uniform(key, mask.shape)
    return jnp.argmax(jnp.where(mask, u, -1.0), axis=-1).astype(jnp.int32)


def q_learning(regions: Regions, progress, start, key, cfg: PlannerConfig = PlannerConfig()) -> jax.Array:
    """Q (R, NUM_ACTIONS) from `cfg.episodes` simulated episodes of Eq. 6 starting in region `start`.

    progress: (R,) held constant during the episodes; start: () int32; key: PRNG key. Each episode
    runs until `cfg.horizon_s` simulated seconds (action durations from the graph) or
    `cfg.max_steps` actions; the episodes run in parallel and update one shared Q (from zeros) after
    every step. Unvisited pairs stay 0; unavailable actions get -inf. Jittable."""
    r = rewards(regions, progress)
    d = discounts(regions, cfg)
    nxt = regions.next_region()
    mask = regions.action_mask()
    dur = regions.action_time()
    e = cfg.episodes
    nr = regions.max_regions
    s0 = jnp.full((e,), start, jnp.int32)

    def step(_, c):
        q, s, clock, key = c
        key, k1, k2, k3 = jax.random.split(key, 4)
        alive = clock < cfg.horizon_s
        m = mask[s]
        a = jnp.where(jax.random.uniform(k1, (e,)) < cfg.episode_epsilon, _random_action(k2, m), _pick(k3, q[s], m))
        s2 = jnp.maximum(nxt[s, a], 0)
        target = r[s, a] + d[s, a] * _masked_max(q[s2], mask[s2])
        q = q.at[jnp.where(alive, s, nr), a].set(target, mode="drop")
        return q, jnp.where(alive, s2, s), clock + jnp.where(alive, dur[s, a], 0.0), key

    q0 = jnp.zeros_like(r)
    q, _, _, _ = lax.fori_loop(0, cfg.max_steps, step, (q0, s0, jnp.zeros((e,), jnp.float32), key))
    return jnp.where(mask, q, -jnp.inf)


def plan(regions: Regions, progress, start, key, cfg: PlannerConfig = PlannerConfig()) -> jax.Array:
    """Q (R, NUM_ACTIONS) from the configured planner (`q_learning` or `value_iteration`)."""
    if cfg.planner == "vi":
        return value_iteration(regions, progress, cfg)
    return q_learning(regions, progress, start, key, cfg)


def greedy(q_row, mask_row, key) -> jax.Array:
    """Eq. 7: argmax over available actions of a Q row (A,), ties broken uniformly. () int32."""
    return _pick(key, q_row, mask_row)


def rliac_action(regions: Regions, progress, region, key, cfg: PlannerConfig = PlannerConfig()) -> jax.Array:
    """RL-IAC's planned action () int32 in region `region`: re-plan Q with the current progress
    (R,), then Eq. 7. With `cfg.epsilon_move="adjacent"`, with probability `cfg.epsilon` a uniformly
    random available move (not learn) instead; with "region" (the default) the epsilon step is a
    move to a random region, kept in the `StrategyState` (`select_action`, `strategy_update`), and
    this is Eq. 7 alone. With "action" (textbook epsilon-greedy), with probability `cfg.epsilon` a
    uniformly random available action of M u {learn} (learn included). Batched use: vmap over
    (progress, region, key)."""
    k1, k2, k3, k4 = jax.random.split(key, 4)
    q = plan(regions, progress, region, k1, cfg)
    mask = regions.action_mask()[region]
    act = greedy(q[region], mask, k4)
    if cfg.epsilon_move == "region":
        return act
    moves = mask if cfg.epsilon_move == "action" else mask & (jnp.arange(NUM_ACTIONS) < NUM_MOVES)
    explore = jax.random.uniform(k2) < cfg.epsilon
    return jnp.where(explore, _random_action(k3, moves), act)


# ------------------------------------------------------------------------------------------------
# strategies as batched action-selection functions

def _draw_target(regions: Regions, strategy, progress, key):
    """RND / RND+learn: a uniform random region; IAC: the region of highest progress (random ties)."""
    k1, k2 = jax.random.split(key)
    rnd = jax.random.randint(k1, (), 0, regions.num_regions, dtype=jnp.int32)
    iac = _pick(k2, progress, regions.valid)
    return jnp.where(strategy == IAC, iac, rnd)


def _epsilon_region(regions: Regions, strategy, key, cfg: PlannerConfig):
    """RL-IAC's epsilon decision: (travel () bool with probability epsilon, a uniform random region
    () int32). Never travels for the other strategies or with `epsilon_move="adjacent"`."""
    k1, k2 = jax.random.split(key)
    on = (strategy == RL_IAC) & (cfg.epsilon_move == "region")
    travel = on & (jax.random.uniform(k1) < cfg.epsilon)
    return travel, jax.random.randint(k2, (), 0, regions.num_regions, dtype=jnp.int32)


def strategy_init(regions: Regions, strategy, progress, key, cfg: PlannerConfig = PlannerConfig()) -> StrategyState:
    """Initial `StrategyState` of a robot: a first destination (strategy () int32 index into
    STRATEGIES; progress (R,)), nothing pending; for RL-IAC the first epsilon decision (a random
    region with probability `cfg.epsilon`). Jittable, vmappable."""
    progress = _check_progress(regions, progress)
    strategy = jnp.asarray(strategy, jnp.int32)
    k1, k2 = jax.random.split(key)
    target = _draw_target(regions, strategy, progress, k1)
    travel, rand = _epsilon_region(regions, strategy, k2, cfg)
    return StrategyState(target=jnp.where(travel, rand, target).astype(jnp.int32), pending=jnp.bool_(False),
                         travel=travel)


def select_action(regions: Regions, strategy, state: StrategyState, region, progress, key,
                  cfg: PlannerConfig = PlannerConfig()) -> jax.Array:
    """The next action () int32 of `strategy` (() int32 index into STRATEGIES, may be traced) for a
    robot in `region` (() int32) with the current progress (R,). RND / IAC / RND+learn: learn when
    `state.pending`, else the first hop of the fastest path to `state.target` (stay when already
    there: a new pose in the region); RL-IAC: the next hop to `state.target` while `state.travel`
    (an epsilon move to a random region), else `rliac_action`. vmap for robots / strategies."""
    progress = _check_progress(regions, progress)
    strategy = jnp.asarray(strategy, jnp.int32)
    hop = regions.first_move[region, state.target]
    base = jnp.where(state.pending, LEARN, hop).astype(jnp.int32)
    if cfg.planner == "qlearning":  # do not pay for episodes unless the strategy is RL-IAC
        rl = lax.cond(strategy == RL_IAC, lambda: rliac_action(regions, progress, region, key, cfg),
                      lambda: jnp.int32(0))
    else:
        rl = rliac_action(regions, progress, region, key, cfg)
    rl = jnp.where(state.travel, hop, rl)
    return jnp.where(strategy == RL_IAC, rl, base)


def strategy_update(regions: Regions, strategy, state: StrategyState, region, action, progress, key,
                    cfg: PlannerConfig = PlannerConfig()) -> StrategyState:
    """`StrategyState` after `action` was taken in `region` (progress (R,) as after the action, for
    IAC's next destination). After learn at the destination a new destination is drawn; after a move
    `pending` becomes True on arrival (RND, IAC) or in every region reached (RND+learn). RL-IAC: an
    epsilon move goes on until the robot reaches its random region; otherwise (and on arrival) the
    next epsilon decision is drawn."""
    progress = _check_progress(regions, progress)
    strategy = jnp.asarray(strategy, jnp.int32)
    new_region = jnp.where(action == LEARN, region, regions.nbr[region, jnp.minimum(action, NUM_MOVES - 1)])
    learned = action == LEARN
    at_target = region == state.target
    redraw = learned & at_target
    pend_move = jnp.where(strategy == RND_LEARN, True, new_region == state.target)
    pending = jnp.where(learned, False, pend_move)
    k1, k2 = jax.random.split(key)
    target = jnp.where(redraw, _draw_target(regions, strategy, progress, k1), state.target)
    going = state.travel & (new_region != state.target)
    travel, rand = _epsilon_region(regions, strategy, k2, cfg)
    travel = going | travel
    rl_target = jnp.where(going, state.target, jnp.where(travel, rand, state.target))
    target = jnp.where(strategy == RL_IAC, rl_target, target)
    return StrategyState(target=target.astype(jnp.int32), pending=pending, travel=travel)

"""Hand-designed behaviours (batched, jittable): pairs of pure functions `init(env_state, key) -> memory`
and `policy(env_state, memory, key) -> (action, memory)` (plus an optional periodic `plan`), run by
`rollout` (one jitted `lax.scan` over steps of a `vmap` over robots, or a host loop over a shared
jitted env step).

Behaviours re-exported here (add new ones below and to `__all__`):
- informed search (Ziegler et al. 2010): `make_informed`, `InformedConfig`, `InformedMemory`
- uninformed reactive baseline (Ziegler et al. Sec. 4): `make_reactive`, `ReactiveConfig`, `ReactiveMemory`
- Curious George (Meger et al. 2008): frontier exploration (`frontier`, `make_frontier`), coverage
  planning (`coverage`, `make_coverage`), object permanence by view-angle histograms (`permanence`)
  and the attention behaviour (`attention`, `make_attention`)
"""
from .runner import Behaviour, default_record, make_rollout, policy_with_plan, rollout
from .informed import InformedConfig, InformedMemory, make_informed
from .reactive import ReactiveConfig, ReactiveMemory, make_reactive
from . import attention, coverage, frontier, permanence
from .frontier import FrontierConfig, Percept, percept, choose_frontier, robot_field, planning_grid
from .coverage import CoverageConfig, coverage_gains, greedy_gazes, visible_window
from .permanence import view_histogram_update, best_view_angle, angle_spread, choose_viewpoint
from .attention import AttentionConfig, PotentialObjects, register_potential_objects, attend, config_for

make_frontier, make_coverage, make_attention = frontier.behaviour, coverage.behaviour, attention.behaviour

__all__ = [
    # runner
    "Behaviour", "default_record", "make_rollout", "policy_with_plan", "rollout",
    # informed search and the uninformed baseline
    "InformedConfig", "InformedMemory", "make_informed",
    "ReactiveConfig", "ReactiveMemory", "make_reactive",
    # Curious George behaviours
    "attention", "coverage", "frontier", "permanence", "FrontierConfig", "Percept", "percept", "choose_frontier",
    "robot_field", "planning_grid", "CoverageConfig", "coverage_gains", "greedy_gazes", "visible_window",
    "view_histogram_update", "best_view_angle", "angle_spread", "choose_viewpoint", "AttentionConfig",
    "PotentialObjects", "register_potential_objects", "attend", "config_for", "make_frontier", "make_coverage",
    "make_attention",
]

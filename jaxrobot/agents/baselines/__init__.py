"""Hand-designed behaviours (batched, jittable): pairs of pure functions `init(env_state, key) -> memory`
and `policy(env_state, memory, key) -> (action, memory)` (plus an optional periodic `plan`), run by
`rollout` (one jitted `lax.scan` over steps of a `vmap` over robots, or a host loop over a shared
jitted env step).

Behaviours re-exported here (add new ones below and to `__all__`):
- informed search (Ziegler et al. 2010): `make_informed`, `InformedConfig`, `InformedMemory`
- uninformed reactive baseline (Ziegler et al. Sec. 4): `make_reactive`, `ReactiveConfig`, `ReactiveMemory`
- Curious George behaviours (`frontier`, `coverage`, `permanence`, `attention` modules): their
  names go here when their author hands them over
"""
from ._runner import Behaviour, default_record, make_rollout, policy_with_plan, rollout
from .informed import InformedConfig, InformedMemory, make_informed
from .reactive import ReactiveConfig, ReactiveMemory, make_reactive

__all__ = [
    # runner
    "Behaviour", "default_record", "make_rollout", "policy_with_plan", "rollout",
    # informed search and the uninformed baseline
    "InformedConfig", "InformedMemory", "make_informed",
    "ReactiveConfig", "ReactiveMemory", "make_reactive",
    # Curious George behaviours: add here
]

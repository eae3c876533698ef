"""Hand-designed behaviours (batched, jittable): pairs of pure functions `init(env_state, key) -> memory`
and `policy(env_state, memory, key) -> (action, memory)` (plus an optional periodic `plan`), run by
`rollout` (one jitted `lax.scan` over steps of a `vmap` over robots).

Behaviours (re-exported below; add new ones to `__all__`):
- informed search (Ziegler et al. 2010): `informed.make_informed`, `InformedConfig`
- uninformed reactive baseline (Ziegler et al. Sec. 4): `reactive.make_reactive`, `ReactiveConfig`
- Curious George behaviours (frontier, coverage, permanence, attention): added by their author
"""
from ._runner import Behaviour, default_record, make_rollout, policy_with_plan, rollout

__all__ = ["Behaviour", "default_record", "make_rollout", "policy_with_plan", "rollout"]

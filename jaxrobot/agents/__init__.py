"""jaxrobot.agents (re-exports are added as modules land)."""

"""jaxrobot.planning (re-exports are added as modules land)."""

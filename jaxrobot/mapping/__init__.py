"""jaxrobot.mapping (re-exports are added as modules land)."""

"""jaxrobot.perception (re-exports are added as modules land)."""

"""jaxrobot: a JAX-vectorised simulator of mobile robots that search for objects.

Subpackages: `jr.worlds` (World pytree, generators, floor plans), `jr.robot` (differential drive),
`jr.sensors` (exact lidar), `jr.envs` (Brax-compatible tasks, registry, wrappers), `jr.viz`.
"""
from . import worlds, robot, sensors, envs, viz
from .envs import make, registered

__version__ = "0.1.0"
__all__ = ["worlds", "robot", "sensors", "envs", "viz", "make", "registered"]

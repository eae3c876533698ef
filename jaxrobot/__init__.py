"""jaxrobot: a JAX-vectorised simulator of mobile robots that search for objects.

Subpackages: `jr.worlds` (World pytree, generators, floor plans), `jr.robot` (differential drive),
`jr.sensors` (exact lidar and depth camera), `jr.perception` (detector, saliency, segmentation,
colour cues), `jr.mapping` (occupancy, SLAM, exploration, frontiers, SeAM layers), `jr.planning`
(wavefront, path following, viewpoints, RL-IAC regions and planner), `jr.curiosity` (online saliency
learning, learning progress), `jr.rewards` (SLAYO terms), `jr.tasks` (simulations shared by envs and
experiments: the RL-IAC world, frame bank and act step), `jr.envs` (Brax-compatible
environments, registry, wrappers), `jr.agents` (PPO, Brax shim, sweeps, hand-designed baselines),
`jr.experiments` (the papers' experiments), `jr.viz`.
"""
from . import worlds, robot, sensors, perception, mapping, planning, curiosity, rewards, tasks, envs, agents, viz
from .envs import make, registered

__version__ = "0.1.0"
__all__ = ["worlds", "robot", "sensors", "perception", "mapping", "planning", "curiosity", "rewards", "tasks", "envs",
           "agents", "viz",
           "make", "registered"]

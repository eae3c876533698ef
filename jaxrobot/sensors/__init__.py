"""Sensors: exact batched lidar (and, as they land, the depth camera)."""
from .lidar import lidar, slayo_angles, uniform_angles

__all__ = ["lidar", "slayo_angles", "uniform_angles"]

"""Sensors: exact batched lidar and depth camera."""
from .lidar import lidar, slayo_angles, uniform_angles
from .camera import Camera, Frame, render, visible_counts

__all__ = ["lidar", "slayo_angles", "uniform_angles", "Camera", "Frame", "render", "visible_counts"]

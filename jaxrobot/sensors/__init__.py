"""Sensors: exact batched lidar and depth camera; a lidar and a depth camera through MJX's `mjx.ray` (`mjx_ray`)."""
from .lidar import lidar, slayo_angles, uniform_angles
from .camera import Camera, Frame, render, visible_counts
from .mjx_ray import MjxFrame, MjxView, lidar_mjx, merge_frames, mjx_view, render_mjx

__all__ = ["lidar", "slayo_angles", "uniform_angles", "Camera", "Frame", "render", "visible_counts", "lidar_mjx",
           "render_mjx", "MjxFrame", "MjxView", "mjx_view", "merge_frames"]

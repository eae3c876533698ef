"""Mapping: differentiable log-odds occupancy grids, scan matching and SLAM, the SLAYO exploration
map, frontiers, camera coverage, and the SeAM semantic layers of informed search.

    grid = jr.mapping.init((H, W), resolution)
    grid = jr.mapping.update(grid, pose, ranges, angles, max_range)
    prob = jr.mapping.occupancy_probability(grid)
    pose_hat = jr.mapping.match_scan(grid, ranges, angles, pose_guess, max_range)
"""
from . import coverage, exploration, frontiers, occupancy, semantic, slam
from .frontiers import Frontiers, frontier_mask
from .frontiers import frontiers as find_frontiers
from .occupancy import OccupancyGrid, init, observed_cells, occupancy_probability, update
from .semantic import (SeamCamera, SeamMaps, SeamParams, box_far_limit, detection_cones, init_seam, log_odds_update,
                       register_detections, register_on_plane, register_surfaces, seam_camera_from, seam_update,
                       surface_votes)
from .slam import SlamState, compose, match_scan, odometry_delta, slam_init, slam_step

__all__ = ["init", "update", "occupancy_probability", "match_scan", "OccupancyGrid", "observed_cells",
           "SlamState", "slam_init", "slam_step", "odometry_delta", "compose", "exploration", "coverage",
           "frontiers", "find_frontiers", "Frontiers", "frontier_mask", "occupancy", "semantic", "slam",
           "SeamCamera", "SeamParams", "SeamMaps", "init_seam", "detection_cones", "surface_votes",
           "log_odds_update", "register_detections", "register_surfaces", "register_on_plane", "seam_update",
           "box_far_limit", "seam_camera_from"]

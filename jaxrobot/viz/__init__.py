"""Viewers: top-down pictures of worlds and robots, camera panels, map layers, episode GIF / MP4."""
from .panels import (LABEL_PALETTE, SEG_COLORS, camera_panels, compose, depth_panel, draw_boxes, label_panel, layout,
                     rgb_panel, saliency_panel, segmentation_panel)
from .maps import counts_image, draw_points, occupancy_image, overlay_mask, seam_image, upscale
from .topdown import draw_robots, draw_world, episode_frames, save_png, save_video

__all__ = ["draw_world", "draw_robots", "save_png", "save_video", "episode_frames", "compose", "layout",
           "camera_panels", "rgb_panel", "depth_panel", "label_panel", "saliency_panel", "segmentation_panel",
           "draw_boxes", "LABEL_PALETTE", "SEG_COLORS", "occupancy_image", "counts_image", "seam_image", "overlay_mask",
           "draw_points", "upscale"]

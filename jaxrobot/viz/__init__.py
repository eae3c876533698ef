"""Viewers: top-down pictures of worlds and robots, episode GIF / MP4."""
from .topdown import draw_world, draw_robots, save_png, save_video, episode_frames

__all__ = ["draw_world", "draw_robots", "save_png", "save_video", "episode_frames"]

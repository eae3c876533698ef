"""Planning on grids: wavefront distance transforms, a path-following controller, SeAM viewpoints."""
from .viewpoints import Viewpoints, farthest_point_init, kmeans, ring_cells, viewpoint_candidates, viewpoints
from .wavefront import cell_mask, follow, inflate, obstacle_grid, path_length, point_mask, wavefront

__all__ = ["wavefront", "path_length", "follow", "inflate", "obstacle_grid", "cell_mask", "point_mask",
           "viewpoints", "Viewpoints", "kmeans", "farthest_point_init", "ring_cells", "viewpoint_candidates"]

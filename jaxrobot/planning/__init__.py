"""Planning on grids: wavefront distance transforms, a path-following controller, SeAM viewpoints, and
RL-IAC's regions of (x, y, theta), navigation graph and Q-learning / value-iteration planner."""
from .regions import (LEARN, MOVES, NUM_ACTIONS, OFFICE_AREAS, Regions, grid_regions, office_regions, region_of,
                      room_regions, sample_pose)
from .rliac import (STRATEGIES, PlannerConfig, plan, q_learning, rliac_action, select_action, strategy_init,
                    strategy_update, value_iteration)
from .viewpoints import Viewpoints, farthest_point_init, kmeans, ring_cells, viewpoint_candidates, viewpoints
from .wavefront import (cell_mask, descent_step, field_value, follow, inflate, obstacle_grid, path_length, point_mask,
                        steer_to, wavefront)

__all__ = ["wavefront", "path_length", "follow", "field_value", "descent_step", "steer_to", "inflate", "obstacle_grid",
           "cell_mask", "point_mask", "viewpoints", "Viewpoints", "kmeans", "farthest_point_init", "ring_cells",
           "viewpoint_candidates", "Regions", "grid_regions", "room_regions", "office_regions", "sample_pose",
           "region_of", "MOVES", "LEARN", "NUM_ACTIONS", "OFFICE_AREAS", "PlannerConfig", "STRATEGIES",
           "value_iteration", "q_learning", "plan", "rliac_action", "select_action", "strategy_init", "strategy_update"]

"""Worlds: the `World` pytree, building worlds from grids and PNG floor plans, and generators."""
from .types import World, stack_worlds, index_world
from .grid import boxes_world, from_grid, from_png, add_objects, pad_world, merge_rectangles
from .mjcf import MjcfOthers, RasterWarning, from_mjcf, to_mjcf

__all__ = ["World", "stack_worlds", "index_world", "from_grid", "from_png", "add_objects", "pad_world",
           "merge_rectangles", "boxes_world", "to_mjcf", "from_mjcf", "MjcfOthers", "RasterWarning"]
from .bank import Generator, WorldBank, free_starts, make_generator, register_generator, GENERATORS
from . import generators  # noqa: F401  (registers the built-in generators)
from .generators import Apartment, MjcfScene, Office, Rooms, TMaze

__all__ += ["Generator", "WorldBank", "free_starts", "make_generator", "register_generator", "GENERATORS", "TMaze", "Office", "Apartment", "Rooms", "MjcfScene"]

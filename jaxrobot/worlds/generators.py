"""World generators: `t_maze` (SLAYO-RL), `office` (RL-IAC), `apartment` (informed search), `rooms`.

Each is a frozen dataclass (its fields are the options) registered by name; see `bank.py` for how a
generator becomes a bank of worlds drawn inside `jit`. Layouts are documented in docs/worlds.md.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .bank import Generator, free_starts, register_generator
from .grid import add_objects, from_grid

TARGET_COLOR = (220, 30, 30)


def _cells(v: float, res: float) -> int:
    return int(round(v / res))


@register_generator
@dataclasses.dataclass(frozen=True)
class TMaze(Generator):
    """The T-shaped world of SLAYO-RL.

    A stem corridor `corridor` metres wide and `stem` metres long running north (+y) from the start,
    opening into a crossbar corridor of the same width whose two arms reach `arm` metres to each side
    of the stem; walls `wall` metres thick. The robot starts at the foot of the stem facing north.
    One red target cylinder stands at one of `len(TARGETS)` candidate places in the arms, all out of
    direct view from the start (the stem's walls hide the arms); world k of a bank uses candidate
    k mod len(TARGETS).
    """

    resolution: float = 0.05
    corridor: float = 1.0
    stem: float = 4.0
    arm: float = 2.5
    wall: float = 0.1
    target_radius: float = 0.12
    target_height: float = 0.5
    max_boxes: int = 8
    max_objects: int = 1
    heading_jitter: float = 0.2
    position_jitter: float = 0.1

    name = "t_maze"
    # candidate target places as (arm side -1/+1, distance from the stem's centre line, metres)
    TARGETS = ((-1, 2.6), (1, 2.6), (-1, 1.7), (1, 1.7))

    def layout(self):
        """(occupancy, stem centre x, crossbar centre y) of the T in cells / metres."""
        r = self.resolution
        wc, c, s, a = _cells(self.wall, r), _cells(self.corridor, r), _cells(self.stem, r), _cells(self.arm, r)
        width = 2 * wc + 2 * a + c
        height = 2 * wc + s + c
        occ = np.ones((height, width), bool)
        x0 = wc + a  # stem's west edge, cells
        occ[wc:wc + s + c, x0:x0 + c] = False  # stem (and the crossing)
        occ[wc + s:wc + s + c, wc:wc + 2 * a + c] = False  # crossbar
        return occ, (x0 + c / 2) * r, (wc + s + c / 2) * r

    def build(self, rng, seed):
        occ, xc, yb = self.layout()
        world = from_grid(occ, self.resolution)
        side, dist = self.TARGETS[seed % len(self.TARGETS)]
        world = add_objects(world, [[xc + side * dist, yb]], [self.target_radius], [self.target_height],
                            [TARGET_COLOR], is_target=[True])
        start = np.array([[xc, _cells(self.wall, self.resolution) * self.resolution + 0.5, np.pi / 2]])
        return world, start

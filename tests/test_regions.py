"""Regions and navigation graph: a hand-built two-room world whose centroids, adjacency, move slots,
displacement times and fastest paths are worked out by hand; the office world's room graph; graph
invariants against scipy's Dijkstra; poses drawn in a region lie in it (property test)."""
from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import HealthCheck, given, settings, strategies as st
from _hyp import examples
from scipy.sparse.csgraph import dijkstra

from jaxrobot.planning.regions import (LEARN, NUM_MOVES, grid_regions, office_regions, region_of, room_regions,
                                       sample_pose)
from jaxrobot.worlds.generators import Office
from jaxrobot.worlds.grid import from_grid

PROP = settings(max_examples=examples(20), deadline=None, suppress_health_check=[HealthCheck.too_slow])
STAY, UP, DOWN, LEFT, RIGHT, CCW, CW = range(7)
V = 0.3  # m/s


def two_rooms():
    """4 m x 2 m at 0.1 m: a wall at x in [2.0, 2.1] with a door at y in [0.2, 0.8]."""
    occ = np.zeros((20, 40), bool)
    occ[:, 20] = True
    occ[2:8, 20] = False
    return from_grid(occ, 0.1)


WORLD = two_rooms()


@functools.cache
def _regions():
    """The two rooms' 1-orientation regions (built on first use, shared by the tests)."""
    return grid_regions(WORLD, cell_size=1.0, num_orientations=1, robot_radius=0.0, speed=V,
                        areas={"west": (0, 0, 2.0, 2.0), "east": (2.1, 0, 4.0, 2.0)})


@functools.cache
def _regions2():
    """The two rooms' 2-orientation regions (built on first use)."""
    return grid_regions(WORLD, cell_size=1.0, num_orientations=2, robot_radius=0.0, speed=V, turn_speed=0.5,
                        max_regions=20)


def b(ci, cj):
    return ci * 4 + cj  # bases in row-major order of the 2 x 4 cells


# by hand: cell (0, 2) holds 90 cells right of the wall (mean x 2.55) and the 6 door cells (x 2.05)
X02 = (90 * 2.55 + 6 * 2.05) / 96
CENT = {b(0, 0): (0.5, 0.5), b(0, 1): (1.5, 0.5), b(0, 2): (X02, 0.5), b(0, 3): (3.5, 0.5),
        b(1, 0): (0.5, 1.5), b(1, 1): (1.5, 1.5), b(1, 2): (2.55, 1.5), b(1, 3): (3.5, 1.5)}


def test_centroids_by_hand():
    assert _regions().num_regions == 8
    c = np.asarray(_regions().centroid)
    for k, xy in CENT.items():
        assert np.allclose(c[k], xy, atol=1e-5), k


def test_adjacency_and_slots_by_hand():
    nbr = np.asarray(_regions().nbr)
    expect = {  # (up, down, left, right)
        b(0, 0): (b(1, 0), -1, -1, b(0, 1)),
        b(0, 1): (b(1, 1), -1, b(0, 0), b(0, 2)),  # the door joins (0, 1) and (0, 2)
        b(0, 2): (b(1, 2), -1, b(0, 1), b(0, 3)),
        b(0, 3): (b(1, 3), -1, b(0, 2), -1),
        b(1, 0): (-1, b(0, 0), -1, b(1, 1)),
        b(1, 1): (-1, b(0, 1), b(1, 0), -1),  # the wall separates (1, 1) and (1, 2)
        b(1, 2): (-1, b(0, 2), -1, b(1, 3)),
        b(1, 3): (-1, b(0, 3), b(1, 2), -1),
    }
    for r, slots in expect.items():
        assert nbr[r, STAY] == r
        assert tuple(nbr[r, 1:5]) == slots, r
        assert nbr[r, CCW] == -1 and nbr[r, CW] == -1  # one orientation bin: no turns


def test_displacement_times_by_hand():
    mt = np.asarray(_regions().move_time, np.float64)
    assert mt[b(0, 0), RIGHT] == pytest.approx(1.0 / V, rel=1e-5)
    assert mt[b(0, 1), RIGHT] == pytest.approx((X02 - 1.5) / V, rel=1e-5)
    assert mt[b(0, 2), UP] == pytest.approx(math.hypot(2.55 - X02, 1.0) / V, rel=1e-5)
    assert _regions().learn_time == 1.0
    assert np.asarray(_regions().action_time())[0, LEARN] == 1.0
    # stay: mean distance between two random floor points of a 1 m square is 0.5214 m
    assert mt[b(0, 0), STAY] == pytest.approx(0.5214 / V, rel=0.12)
    # fastest path (1, 1) -> (1, 2) goes round through the door: down, right, up
    pt = np.asarray(_regions().path_time, np.float64)
    hand = (1.0 + (X02 - 1.5) + math.hypot(2.55 - X02, 1.0)) / V
    assert pt[b(1, 1), b(1, 2)] == pytest.approx(hand, rel=1e-5)
    assert np.asarray(_regions().first_move)[b(1, 1), b(1, 2)] == DOWN
    assert np.asarray(_regions().first_move)[b(1, 2), b(1, 2)] == STAY


def test_areas_and_orientations():
    names = _regions().area_names
    area = np.asarray(_regions().area)
    assert names == ("west", "east")
    for (ci, cj) in [(0, 0), (0, 1), (1, 0), (1, 1)]:
        assert names[area[b(ci, cj)]] == "west"
    for (ci, cj) in [(0, 2), (0, 3), (1, 2), (1, 3)]:
        assert names[area[b(ci, cj)]] == "east"
    # two orientation bins: region = base * 2 + bin; turns switch the bin in pi / 0.5 = 2 pi seconds
    assert _regions2().num_regions == 16 and _regions2().max_regions == 20
    nbr = np.asarray(_regions2().nbr)
    mt = np.asarray(_regions2().move_time)
    for base in range(8):
        for o in range(2):
            r = base * 2 + o
            assert nbr[r, CCW] == base * 2 + (1 - o) and nbr[r, CW] == base * 2 + (1 - o)
            assert mt[r, CCW] == pytest.approx(2 * math.pi, rel=1e-5)
            # translations keep the bin
            up = nbr[r, UP]
            assert up == -1 or up % 2 == o
    assert np.allclose(np.asarray(_regions2().theta)[:2], [-math.pi / 2, math.pi / 2], atol=1e-6)
    assert not np.asarray(_regions2().valid)[16:].any()
    assert (nbr[16:, 1:] == -1).all()


def test_path_times_match_scipy_dijkstra():
    for reg in (_regions(), _regions2()):
        n = reg.num_regions
        nbr = np.asarray(reg.nbr)[:n]
        mt = np.asarray(reg.move_time, np.float64)[:n]
        g = np.full((n, n), np.inf)
        for r in range(n):
            for s in range(1, NUM_MOVES):
                if nbr[r, s] >= 0:
                    g[r, nbr[r, s]] = min(g[r, nbr[r, s]], mt[r, s])
        ref = dijkstra(sp.csr_matrix(np.where(np.isfinite(g), g, 0)), directed=True)
        pt = np.asarray(reg.path_time, np.float64)[:n, :n]
        assert np.allclose(pt, ref, rtol=1e-5)
        fm = np.asarray(reg.first_move)[:n, :n]
        for r in range(n):
            for q in range(n):
                if r != q:  # the first hop lies on a fastest path
                    s = fm[r, q]
                    assert s > 0
                    assert mt[r, s] + pt[nbr[r, s], q] == pytest.approx(pt[r, q], rel=1e-5)


def test_room_regions_by_hand_and_office_room_graph():
    rooms = room_regions(WORLD, {"west": (0, 0, 2.0, 2.0), "east": (2.1, 0, 4.0, 2.0)}, robot_radius=0.0, speed=V)
    # the 6 door cells (x 2.05) join the west room (ties go to the left neighbour)
    wx, wy = (400 * 1.0 + 6 * 2.05) / 406, (400 * 1.0 + 6 * 0.5) / 406  # 20 x 20 cells + the door
    c = np.asarray(rooms.centroid)
    assert np.allclose(c[0], (wx, wy), atol=1e-5) and np.allclose(c[1], (3.05, 1.0), atol=1e-5)
    assert np.asarray(rooms.nbr)[0, RIGHT] == 1 and np.asarray(rooms.nbr)[1, LEFT] == 0
    assert np.asarray(rooms.move_time)[0, RIGHT] == pytest.approx(math.hypot(3.05 - wx, 1.0 - wy) / V, rel=1e-5)
    # office: a star around the corridor, each room one door away
    w, _ = Office().make(0)
    reg = office_regions(w, kind="rooms")
    names = list(Office.REGIONS)  # corridor, lab, office1, office2, hall
    nbr = np.asarray(reg.nbr)
    corridor = names.index("corridor")
    assert sorted(nbr[corridor, 1:5].tolist()) == sorted(names.index(n) for n in ("lab", "office1", "office2", "hall"))
    for n in ("lab", "office1", "office2", "hall"):
        k = names.index(n)
        assert sorted(x for x in nbr[k, 1:5].tolist() if x >= 0) == [corridor]
    area = [reg.area_names[a] for a in np.asarray(reg.area)]
    assert area == ["corridor", "lab", "office", "office", "hall"]


@pytest.mark.slow
def test_office_grid_regions_cover_all_areas_and_are_connected():
    w, _ = Office().make(0)
    reg = office_regions(w, kind="grid", cell_size=2.0, num_orientations=2)
    n = reg.num_regions
    assert np.isfinite(np.asarray(reg.path_time)[:n, :n]).all()
    area = np.asarray(reg.area)[:n]
    assert set(area.tolist()) == {0, 1, 2, 3}
    # a region whose centroid lies in a room's rectangle belongs to that room's area
    c = np.asarray(reg.centroid)[:n]
    for k in range(n):
        for a, rooms in (("lab", ["lab"]), ("office", ["office1", "office2"]), ("corridor", ["corridor"]),
                         ("hall", ["hall"])):
            for rn in rooms:
                x0, y0, x1, y1 = Office.REGIONS[rn]
                if x0 + 0.3 < c[k, 0] < x1 - 0.3 and y0 + 0.3 < c[k, 1] < y1 - 0.3:
                    assert reg.area_names[area[k]] == a
    wf = office_regions(w, kind="grid", cell_size=2.0, num_orientations=1, distance="wavefront")
    eu = office_regions(w, kind="grid", cell_size=2.0, num_orientations=1)
    m = np.asarray(eu.nbr)[:, 1:5] >= 0
    t_wf, t_eu = np.asarray(wf.move_time)[:, 1:5][m], np.asarray(eu.move_time)[:, 1:5][m]
    assert (t_wf >= t_eu - 0.35 / V).all()  # a path is never much shorter than the straight line
    assert (t_wf > t_eu + 0.5 / V).any()  # ... and some go round furniture or through a door


@PROP
@given(st.integers(0, 15), st.integers(0, 2 ** 31 - 1))
def test_sampled_poses_lie_in_their_region(r, seed):
    pose = sample_pose(_regions2(), jnp.int32(r), jax.random.PRNGKey(seed))
    assert int(region_of(_regions2(), pose)) == r
    assert not WORLD.occupancy[int(pose[1] / 0.1), int(pose[0] / 0.1)]


def test_bad_inputs():
    with pytest.raises(ValueError, match="num_orientations"):
        grid_regions(WORLD, num_orientations=0)
    with pytest.raises(ValueError, match="distance"):
        grid_regions(WORLD, distance="manhattan")
    with pytest.raises(ValueError, match="max_regions"):
        grid_regions(WORLD, cell_size=1.0, num_orientations=1, robot_radius=0.0, max_regions=4)
    with pytest.raises(ValueError, match="no reachable floor"):
        room_regions(WORLD, {"nowhere": (10, 10, 11, 11)}, robot_radius=0.0)

"""World generators (t_maze, office, apartment, rooms): determinism, shapes, clearance of the start
poses, connectivity of the free space, objects on furniture, reachable targets, box budgets."""
from __future__ import annotations

import functools

import jax
import numpy as np
import pytest
from scipy import ndimage

from jaxrobot.robot import clearance
from jaxrobot.worlds.bank import GENERATORS, make_generator
from jaxrobot.worlds.generators import Apartment, Office, Rooms

NAMES = ["t_maze", "office", "apartment", "rooms"]
RANDOM = ["office", "apartment", "rooms"]  # generators whose seed changes more than the target place
BANK = 8
SEEDS = 20
REACH_TOL = 1.2  # metres: some start-reachable robot centre lies this close to every target


def host(world, k=None):
    """Dict of numpy arrays of a World (or of world k of a stacked World)."""
    out = {}
    for f in type(world).__dataclass_fields__:
        if f == "resolution":
            continue
        a = np.asarray(getattr(world, f))
        out[f] = a if k is None else a[k]
    return out


@functools.lru_cache(maxsize=None)
def bank(name: str):
    return make_generator(name).bank(BANK, seed=0)


@functools.lru_cache(maxsize=None)
def built(name: str):
    """Unpadded (World, starts) of seeds 0 .. SEEDS-1, straight from `build`."""
    g = make_generator(name)
    return [g.build(np.random.default_rng(s), s) for s in range(SEEDS)]


def bank_worlds(name):
    """[(host arrays, starts (S, 3))] of the bank's worlds, and the resolution."""
    b = bank(name)
    st = np.asarray(b.starts)
    return [(host(b.worlds, k), st[k]) for k in range(b.size)], b.worlds.resolution


def cell_of(xy, res):
    return int(np.floor(xy[1] / res)), int(np.floor(xy[0] / res))


def cspace(a, res, r):
    """(H, W) bool: cell centres where a disc of radius r touches no solid cell, grid edge or floor
    object (scipy's exact EDT, independent of the generators' opencv code)."""
    occ = a["occupancy"]
    free = np.pad(~occ, 1)
    d = ndimage.distance_transform_edt(free)[1:-1, 1:-1] * res - 0.5 * res
    h, w = occ.shape
    ii, jj = np.mgrid[0:h, 0:w]
    x, y = (jj + 0.5) * res, (ii + 0.5) * res
    ok = (d >= r) & ~occ
    for k in np.flatnonzero(a["obj_valid"] & (a["obj_base"] == 0)):
        ok &= np.hypot(x - a["obj_xy"][k, 0], y - a["obj_xy"][k, 1]) >= a["obj_radius"][k] + r
    return ok


def numpy_clearance(a, res, xy):
    """Distance (metres) from xy (2,) to the nearest solid cell square or grid edge (numpy)."""
    occ = a["occupancy"]
    h, w = occ.shape
    ii, jj = np.nonzero(occ)
    ex = np.maximum(np.maximum(jj * res - xy[0], xy[0] - (jj + 1) * res), 0.0)
    ey = np.maximum(np.maximum(ii * res - xy[1], xy[1] - (ii + 1) * res), 0.0)
    d = np.hypot(ex, ey).min() if len(ii) else np.inf
    return min(d, xy[0], w * res - xy[0], xy[1], h * res - xy[1])


def test_registered_and_options():
    for n in NAMES:
        assert n in GENERATORS
    assert isinstance(make_generator("office"), Office)
    assert isinstance(make_generator("apartment", kitchen=False), Apartment)
    assert make_generator("rooms", size=(6.0, 4.0)).make(0)[0].shape == (84, 124)
    assert make_generator("apartment", kitchen=False).make(0)[0].shape == (104, 124)
    assert make_generator("apartment").make(0)[0].shape == (104, 176)
    assert make_generator("office").make(0)[0].shape == (200, 320)
    with pytest.raises(KeyError):
        make_generator("rooms", colour=1)


@pytest.mark.parametrize("name", NAMES)
def test_same_seed_same_world(name):
    g = make_generator(name)
    (w1, s1), (w2, s2) = g.make(5), g.make(5)
    a1, a2 = host(w1), host(w2)
    for k in a1:
        np.testing.assert_array_equal(a1[k], a2[k], err_msg=k)
    np.testing.assert_array_equal(s1, s2)


@pytest.mark.parametrize("name", RANDOM)
def test_different_seeds_differ(name):
    ws = [host(w) for w, _ in built(name)[:6]]
    for i in range(len(ws)):
        for j in range(i + 1, len(ws)):
            assert not np.array_equal(ws[i]["obj_xy"], ws[j]["obj_xy"]), (i, j)
    if name != "office":  # office: fixed layout, only the objects move
        assert len({w["occupancy"].tobytes() for w in ws}) == len(ws)
    else:
        assert len({w["occupancy"].tobytes() for w in ws}) == 1


def test_tmaze_seed_picks_one_of_four_targets():
    g = make_generator("t_maze")
    ws = [host(g.make(s)[0]) for s in range(8)]
    places = [tuple(np.round(w["obj_xy"][w["obj_target"]][0], 4)) for w in ws]
    assert len(set(places[:4])) == 4
    assert places[4:] == places[:4]
    assert all(np.array_equal(w["occupancy"], ws[0]["occupancy"]) for w in ws)


@pytest.mark.parametrize("name", NAMES)
def test_bank_stacks(name):
    g, b = make_generator(name), bank(name)
    w = b.worlds
    h, wd = g.make(0)[0].shape
    assert b.size == BANK
    assert w.occupancy.shape == (BANK, h, wd) and w.heights.shape == (BANK, h, wd)
    assert w.colors.shape == (BANK, h, wd, 3)
    assert w.boxes.shape == (BANK, g.max_boxes, 4) and w.box_valid.shape == (BANK, g.max_boxes)
    assert w.obj_xy.shape == (BANK, g.max_objects, 2) and w.obj_target.shape == (BANK, g.max_objects)
    assert b.starts.shape == (BANK, 32, 3)
    # world k of the bank is seed k
    a0, a5 = host(w, 0), host(w, 5)
    np.testing.assert_array_equal(a5["obj_xy"], host(g.make(5)[0])["obj_xy"])
    assert not np.array_equal(a0["obj_xy"], a5["obj_xy"])


@pytest.mark.parametrize("name", NAMES)
def test_start_clearance(name):
    g, b = make_generator(name), bank(name)
    r = g.robot_radius
    c = np.asarray(jax.jit(jax.vmap(clearance))(b.worlds, b.starts[..., :2]))
    assert c.shape == (BANK, 32)
    assert np.all(c >= r), c.min()
    worlds, res = bank_worlds(name)
    for a, starts in worlds:
        for x, y, th in starts:
            assert numpy_clearance(a, res, (x, y)) >= r - 1e-5
            for k in np.flatnonzero(a["obj_valid"]):
                assert np.hypot(x - a["obj_xy"][k, 0], y - a["obj_xy"][k, 1]) >= a["obj_radius"][k] + r - 1e-5
            assert -np.pi <= th <= np.pi


@pytest.mark.parametrize("name", NAMES)
def test_free_space_connected(name):
    g = make_generator(name)
    worlds, res = bank_worlds(name)
    for a, starts in worlds:
        _, n = ndimage.label(~a["occupancy"])
        assert n == 1
        # the robot (radius r) can drive between all the start poses: one component holds them all
        lab, _ = ndimage.label(cspace(a, res, g.robot_radius))
        ids = {int(lab[cell_of(s, res)]) for s in starts}
        assert len(ids) == 1 and 0 not in ids


@pytest.mark.parametrize("name", NAMES)
def test_objects_stand_on_what_is_under_them(name):
    worlds, res = bank_worlds(name)
    raised = 0
    for a, _ in worlds:
        for k in np.flatnonzero(a["obj_valid"]):
            (x, y), r, base = a["obj_xy"][k], a["obj_radius"][k], a["obj_base"][k]
            assert a["heights"][cell_of((x, y), res)] == pytest.approx(base, abs=1e-6)
            # the whole footprint is on one surface: floor objects touch no solid cell
            for t in np.linspace(0, 2 * np.pi, 16, endpoint=False):
                p = (x + 0.98 * r * np.cos(t), y + 0.98 * r * np.sin(t))
                assert a["heights"][cell_of(p, res)] == pytest.approx(base, abs=1e-6)
            if base > 0:
                raised += 1
                assert base < 2.0  # on furniture, never on a wall
        assert not a["obj_valid"][a["obj_valid"].sum():].any()  # packed
    if name in ("office", "apartment"):
        assert raised > 0


def _assert_targets_reachable(a, starts, res, r):
    free_lab, _ = ndimage.label(~a["occupancy"])
    c_lab, _ = ndimage.label(cspace(a, res, r))
    start_free = {int(free_lab[cell_of(s, res)]) for s in starts}
    start_c = {int(c_lab[cell_of(s, res)]) for s in starts}
    assert len(start_c) == 1
    h, w = a["occupancy"].shape
    ii, jj = np.mgrid[0:h, 0:w]
    x, y = (jj + 0.5) * res, (ii + 0.5) * res
    targets = np.flatnonzero(a["obj_valid"] & a["obj_target"])
    for k in targets:
        d = np.hypot(x - a["obj_xy"][k, 0], y - a["obj_xy"][k, 1])
        near = np.unravel_index(np.argmin(np.where(a["occupancy"], np.inf, d)), d.shape)
        assert int(free_lab[near]) in start_free
        assert d[c_lab == next(iter(start_c))].min() <= REACH_TOL + a["obj_radius"][k]
    return len(targets)


@pytest.mark.parametrize("name", NAMES)
def test_targets_reachable(name):
    g = make_generator(name)
    worlds, res = bank_worlds(name)
    counts = [_assert_targets_reachable(a, s, res, g.robot_radius) for a, s in worlds]
    assert counts == [0 if name == "office" else 1] * BANK


def test_num_targets_options():
    for g, want in ((Office(num_targets=2), 2), (Apartment(num_targets=2), 2), (Apartment(num_targets=0), 0)):
        for seed in range(3):
            w, s = g.make(seed)
            a = host(w)
            assert _assert_targets_reachable(a, s, w.resolution, g.robot_radius) == want
            # targets are red, nothing else is
            red = np.all(a["obj_color"] == (220, 30, 30), -1) & a["obj_valid"]
            np.testing.assert_array_equal(red, a["obj_target"] & a["obj_valid"])
    with pytest.raises(ValueError):
        Apartment(num_targets=4).make(0)


@pytest.mark.parametrize("name", NAMES)
def test_box_and_object_budget(name):
    g = make_generator(name)
    for seed, (w, starts) in enumerate(built(name)):
        assert int(np.asarray(w.box_valid).sum()) <= g.max_boxes, seed
        assert int(np.asarray(w.obj_valid).sum()) <= g.max_objects, seed
        assert len(starts) > 0
        # boxes cover exactly the solid cells, with their heights
        a, res = host(w), w.resolution
        cov = np.zeros_like(a["occupancy"])
        for (x0, y0, x1, y1), hb in zip(a["boxes"][a["box_valid"]], a["box_height"][a["box_valid"]]):
            s = (slice(round(y0 / res), round(y1 / res)), slice(round(x0 / res), round(x1 / res)))
            assert np.all(a["heights"][s] == hb)
            cov[s] = True
        np.testing.assert_array_equal(cov, a["occupancy"])


def test_heights_and_colours():
    for name in RANDOM:
        for w, _ in built(name)[:5]:
            a = host(w)
            h = a["heights"][a["occupancy"]]
            walls = np.isclose(h, 2.5)
            assert walls.any()
            low = np.unique(h[~walls])
            if name == "rooms":
                assert len(low) == 0  # walls only
            else:
                assert len(low) >= 4 and low.min() >= 0.4 - 1e-6 and low.max() <= 1.8 + 1e-6
                assert not np.any(a["heights"][~a["occupancy"]])


def test_office_regions():
    g = Office()
    regs = g.regions()
    assert set(regs) == {"corridor", "lab", "office1", "office2", "hall"}
    w, starts = g.make(0)
    a, res = host(w), w.resolution
    wx, wy = w.extent
    assert (wx, wy) == pytest.approx((16.0, 10.0))
    masks = {}
    for n, (x0, y0, x1, y1) in regs.items():
        assert 0 <= x0 < x1 <= wx and 0 <= y0 < y1 <= wy
        s = (slice(round(y0 / res), round(y1 / res)), slice(round(x0 / res), round(x1 / res)))
        m = np.zeros_like(a["occupancy"])
        m[s] = True
        masks[n] = m
        assert (~a["occupancy"][s]).mean() > 0.6, n  # mostly floor
        assert (a["heights"][s] == np.float32(2.5)).mean() < 0.05, n  # no walls inside, a pillar at most
    names = list(masks)
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            assert not (masks[names[i]] & masks[names[j]]).any()
    # every region can be driven to from the starts
    lab, _ = ndimage.label(cspace(a, res, g.robot_radius))
    sid = int(lab[cell_of(starts[0], res)])
    for n, m in masks.items():
        assert (lab[m] == sid).any(), n
    # objects are spread over several regions across seeds
    seen = set()
    for w, _ in built("office")[:8]:
        b = host(w)
        for xy in b["obj_xy"][b["obj_valid"]]:
            seen |= {n for n, (x0, y0, x1, y1) in regs.items() if x0 <= xy[0] <= x1 and y0 <= xy[1] <= y1}
        n_obj = int(b["obj_valid"].sum())
        assert 6 <= n_obj <= 12
    assert len(seen) >= 4


def test_apartment_furniture():
    g = Apartment()
    for w, _ in built("apartment")[:10]:
        a = host(w)
        n_obj = int(a["obj_valid"].sum())
        assert 3 + 2 <= n_obj <= 3 + 4
        placed = []
        for name, (_, height, color, _) in g.LIVING.items():
            m = np.all(a["colors"] == color, -1) & a["occupancy"]
            if not m.any():
                placed.append(None)
                continue
            ii, jj = np.nonzero(m)
            # one whole rectangle: nothing overlaps it
            assert m.sum() == (np.ptp(ii) + 1) * (np.ptp(jj) + 1), name
            assert np.all(a["heights"][m] == np.float32(height))
            living = g.rooms()["living"]
            assert living[0] - 1e-6 <= jj.min() * w.resolution and (jj.max() + 1) * w.resolution <= living[2] + 1e-6
            placed.append(name)
        for must in ("couch", "bookshelf", "sideboard", "armchair"):
            assert must in placed
        assert 1 <= ("coffee_table" in placed) + ("dining_table" in placed) <= 2


def test_rooms_layout():
    g = Rooms()
    for seed, (w, starts) in enumerate(built("rooms")[:10]):
        a, res = host(w), w.resolution
        plan, rooms = g.layout(np.random.default_rng(seed))
        np.testing.assert_array_equal(plan.occ, a["occupancy"])
        assert 2 <= len(rooms) <= 2 ** g.max_depth
        assert sum((x1 - x0) * (y1 - y0) for x0, y0, x1, y1 in rooms) < 64.0
        for x0, y0, x1, y1 in rooms:
            assert min(x1 - x0, y1 - y0) >= g.min_room - 1e-6
        # every room can be driven into from the starts
        lab, _ = ndimage.label(cspace(a, res, g.robot_radius))
        sid = int(lab[cell_of(starts[0], res)])
        for x0, y0, x1, y1 in rooms:
            s = (slice(round(y0 / res), round(y1 / res)), slice(round(x0 / res), round(x1 / res)))
            assert (lab[s] == sid).any()
        assert int(a["obj_valid"].sum()) == 1 + g.num_distractors


def test_office_corridor_is_bare():
    """The office corridor (x 0.1-15.9 m, y 4.2-5.8 m) holds no salient element by default: every
    grid cell of it is free floor and no object (disc of radius r) reaches into it, for 5 seeds;
    `bare_corridor=False` puts the lockers (0.4 m x 0.8 m) and the printer (0.6 m x 0.6 m) back:
    (8 x 16) + (12 x 12) = 272 solid cells of 5 cm."""
    x0, y0, x1, y1 = Office.REGIONS["corridor"]
    res = Office.resolution
    rows = slice(int(round(y0 / res)), int(round(y1 / res)))
    cols = slice(int(round(x0 / res)), int(round(x1 / res)))

    def inside(xy, r):
        return (xy[:, 0] + r > x0) & (xy[:, 0] - r < x1) & (xy[:, 1] + r > y0) & (xy[:, 1] - r < y1)

    for seed in range(5):
        w = host(Office().make(seed)[0])
        assert not w["occupancy"][rows, cols].any()
        assert not (inside(w["obj_xy"], w["obj_radius"]) & w["obj_valid"]).any()
    assert "corridor" not in {f[1] for f in Office().furniture()}
    assert int(Office().plan().occ[rows, cols].sum()) == 0
    assert int(Office(bare_corridor=False).plan().occ[rows, cols].sum()) == 272
    full = [host(Office(bare_corridor=False).make(seed)[0]) for seed in range(5)]
    assert sum(int((inside(w["obj_xy"], w["obj_radius"]) & w["obj_valid"]).sum()) for w in full) > 0

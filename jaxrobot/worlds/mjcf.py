"""MuJoCo MJCF in and out (host functions): `to_mjcf` writes a `World` as MJCF XML, e.g. to cast the
same scene with `mujoco.mj_ray` or MJX's `mjx.ray`, or to look at it in MuJoCo's viewer; `from_mjcf`
reads a MuJoCo scene (written by `to_mjcf`, by hand or by another tool) back into a `World`.

Geom groups of the exported model (pass `LIDAR_GEOMGROUP` as `geomgroup` to `mj_ray` / `mjx.ray` to
see what `jaxrobot.sensors.lidar` sees):

- group 0 (`GROUP_STATIC`): one box per valid merged box of the world and the four boundary walls;
- group 1 (`GROUP_FLOOR`): the floor plane;
- group 2 (`GROUP_DUMMY`): the dummy free body's sphere;
- group 3 (`GROUP_OBJECTS`): one vertical cylinder per valid object.

Note that `mjx.ray` (mujoco-mjx 4.1) has no ray-cylinder test: it silently ignores the objects.
CPU MuJoCo's `mj_ray` does intersect cylinders. docs/mjcf.md lists what each ray back end supports.
"""
from __future__ import annotations

import dataclasses
import os
import warnings
from typing import Any

import numpy as np

from .grid import add_objects, boxes_world, from_grid, pad_world
from .types import DEFAULT_WALL_HEIGHT, World

GROUP_STATIC = 0
GROUP_FLOOR = 1
GROUP_DUMMY = 2
GROUP_OBJECTS = 3
# geomgroup mask (6 flags) of the geoms that block the lidar: boxes, boundary walls and objects
LIDAR_GEOMGROUP = (1, 0, 0, 1, 0, 0)
# names of the <custom> entries `to_mjcf` writes and `from_mjcf` reads
META_RESOLUTION = "jaxrobot_resolution"  # numeric (1,): metres per cell
META_SHAPE = "jaxrobot_shape"  # numeric (2,): grid (H, W) in cells; the grid spans [0, W res] x [0, H res]
META_SLOTS = "jaxrobot_slots"  # numeric (2,): box and object slot counts (padding included)
META_SKIP = "jaxrobot_skip"  # text: space-separated names of geoms that are no part of the World
META_TARGETS = "jaxrobot_targets"  # text: space-separated names of the target objects' geoms
WALL_NAMES = ("wall_west", "wall_east", "wall_south", "wall_north")


def boundary_walls(extent, thickness: float = 1.0) -> np.ndarray:
    """(4, 4) float64 rectangles [x0, y0, x1, y1] (metres) of the walls `thickness` thick just outside
    a grid of `extent` (width, height) metres, in the order of `WALL_NAMES`; the west and east walls
    also cover the corners. They stand for the grid's solid outside."""
    wx, wy = (float(v) for v in extent)
    t = float(thickness)
    return np.array([[-t, -t, 0.0, wy + t], [wx, -t, wx + t, wy + t], [0.0, -t, wx, 0.0], [0.0, wy, wx, wy + t]])
DEFAULT_RESOLUTION = 0.05  # metres per cell of a scene without jaxrobot metadata


def _f(v) -> str:
    """A float as MJCF text; 9 significant digits round-trip float32 exactly."""
    return f"{float(v):.9g}"


def _rgba(c) -> str:
    c = np.asarray(c, np.float64) / 255.0
    return f"{_f(c[0])} {_f(c[1])} {_f(c[2])} 1"


def to_mjcf(world: World, floor: bool = True, *, boundary_thickness: float = 1.0,
            boundary_height: float | None = None, model_name: str = "jaxrobot_world") -> str:
    """MJCF XML (a string for `mujoco.MjModel.from_xml_string`) of an unbatched `World`.

    Units are the World's: metres, z up, the floor at z = 0; the grid spans x in [0, width],
    y in [0, height] (`world.extent`).

    - every valid merged box [x0, y0, x1, y1] becomes a static box geom ("box<k>") from z = 0 to
      `world.box_height[k]`, coloured `world.box_color[k]`; padding boxes are skipped;
    - every valid object becomes a static vertical cylinder ("obj<k>", k = the object's index) of radius
      `obj_radius`, from z = `obj_base` to `obj_base + obj_height`;
    - the grid's outside (solid and infinitely tall for the lidar) becomes four boundary wall boxes
      ("wall_west", "wall_east", "wall_south", "wall_north") `boundary_thickness` metres thick just
      outside the grid rectangle, from z = 0 to `boundary_height` (default: the tallest box or
      object, at least 2.5 m, plus 1 m); the west and east walls also cover the corners;
    - `floor=True` adds a floor plane ("floor") at z = 0 covering the grid and the walls;
    - a dummy body ("dummy") with a free joint and a 1 cm sphere that collides with nothing, outside
      the south-west corner (mujoco-mjx 3.x's `mjx.ray` failed on a model without a degree of freedom);
    - a `<custom>` element with what `from_mjcf` needs to give the same World back (`META_*` names):
      the resolution, the grid shape (H, W), the box and object slot counts, the names of the geoms
      that are no part of the World (walls, dummy) and the names of the target objects.

    Geoms are in the groups listed in this module's docstring: use `geomgroup=LIDAR_GEOMGROUP` for
    rays that skip the floor and the dummy. Every geom references one white material "jaxrobot" (its
    explicit rgba takes precedence), because `mjx.ray` (4.1 too) fails on a model without any material. Boxes
    and cylinders keep MuJoCo's default contype/conaffinity, so the scene can also be simulated.
    """
    occ = np.asarray(world.occupancy)
    if occ.ndim != 2:
        raise ValueError(f"to_mjcf needs an unbatched World (occupancy (H, W)), got shape {occ.shape}")
    if not boundary_thickness > 0:
        raise ValueError(f"boundary_thickness must be > 0 metres, got {boundary_thickness}")
    boxes = np.asarray(world.boxes, np.float64)
    bh = np.asarray(world.box_height, np.float64)
    bc = np.asarray(world.box_color)
    bv = np.asarray(world.box_valid, bool)
    oxy = np.asarray(world.obj_xy, np.float64)
    orad = np.asarray(world.obj_radius, np.float64)
    ohgt = np.asarray(world.obj_height, np.float64)
    obase = np.asarray(world.obj_base, np.float64)
    ocol = np.asarray(world.obj_color)
    ov = np.asarray(world.obj_valid, bool)
    wx, wy = world.extent
    t = float(boundary_thickness)
    if boundary_height is None:
        tops = [DEFAULT_WALL_HEIGHT] + list(bh[bv]) + list((obase + ohgt)[ov])
        boundary_height = max(tops) + 1.0
    zb = float(boundary_height)
    if not zb > 0:
        raise ValueError(f"boundary_height must be > 0 metres, got {zb}")

    def box_geom(name, x0, y0, x1, y1, z1, rgba, group):
        hx, hy, hz = (x1 - x0) / 2, (y1 - y0) / 2, z1 / 2
        return (f'    <geom name="{name}" type="box" group="{group}" pos="{_f(x0 + hx)} {_f(y0 + hy)} {_f(hz)}" '
                f'size="{_f(hx)} {_f(hy)} {_f(hz)}" rgba="{rgba}" material="jaxrobot"/>')

    lines = [f'<mujoco model="{model_name}">',
             '  <compiler angle="radian"/>',
             # at least one material: mjx.ray (mujoco-mjx 3.17.0) fails with a gather error on a model
             # without materials (it indexes the empty mat_rgba with geom_matid = -1)
             '  <asset>',
             '    <material name="jaxrobot" rgba="1 1 1 1"/>',
             '  </asset>',
             '  <custom>',
             f'    <numeric name="{META_RESOLUTION}" data="{world.resolution!r}"/>',
             f'    <numeric name="{META_SHAPE}" size="2" data="{occ.shape[0]} {occ.shape[1]}"/>',
             f'    <numeric name="{META_SLOTS}" size="2" data="{boxes.shape[0]} {oxy.shape[0]}"/>',
             f'    <text name="{META_SKIP}" data="{" ".join(WALL_NAMES + ("dummy",))}"/>']
    tnames = [f"obj{k}" for k in np.flatnonzero(ov & np.asarray(world.obj_target, bool))]
    if tnames:
        lines.append(f'    <text name="{META_TARGETS}" data="{" ".join(tnames)}"/>')
    lines += ['  </custom>',
              '  <worldbody>']
    if floor:
        lines.append(f'    <geom name="floor" type="plane" group="{GROUP_FLOOR}" pos="{_f(wx / 2)} {_f(wy / 2)} 0" '
                     f'size="{_f(wx / 2 + t)} {_f(wy / 2 + t)} 0.1" rgba="0.6 0.6 0.6 1" material="jaxrobot"/>')
    wall_rgba = "0.5 0.5 0.5 1"
    lines += [
        box_geom(name, x0, y0, x1, y1, zb, wall_rgba, GROUP_STATIC)
        for name, (x0, y0, x1, y1) in zip(WALL_NAMES, boundary_walls(world.extent, t))
    ]
    for k in np.flatnonzero(bv):
        x0, y0, x1, y1 = boxes[k]
        if not (x1 > x0 and y1 > y0 and bh[k] > 0):
            continue  # degenerate box: MuJoCo rejects zero sizes
        lines.append(box_geom(f"box{k}", x0, y0, x1, y1, bh[k], _rgba(bc[k]), GROUP_STATIC))
    for k in np.flatnonzero(ov):
        hz = ohgt[k] / 2
        lines.append(f'    <geom name="obj{k}" type="cylinder" group="{GROUP_OBJECTS}" '
                     f'pos="{_f(oxy[k, 0])} {_f(oxy[k, 1])} {_f(obase[k] + hz)}" size="{_f(orad[k])} {_f(hz)}" '
                     f'rgba="{_rgba(ocol[k])}" material="jaxrobot"/>')
    lines += [f'    <body name="dummy" pos="{_f(-t - 1.0)} {_f(-t - 1.0)} 0.5">',
              '      <freejoint/>',
              f'      <geom name="dummy" type="sphere" size="0.01" group="{GROUP_DUMMY}" contype="0" conaffinity="0" '
              'rgba="1 0 1 1" material="jaxrobot"/>',
              '    </body>',
              '  </worldbody>',
              '</mujoco>']
    return "\n".join(lines) + "\n"


def num_geoms(world: World, floor: bool = True) -> dict:
    """Counts of the geoms `to_mjcf(world, floor)` writes: {"box", "cylinder", "wall", "plane", "sphere"}."""
    boxes = np.asarray(world.boxes)
    bh = np.asarray(world.box_height)
    bv = np.asarray(world.box_valid, bool)
    ok = bv & (boxes[:, 2] > boxes[:, 0]) & (boxes[:, 3] > boxes[:, 1]) & (bh > 0)
    return {"box": int(ok.sum()), "cylinder": int(np.asarray(world.obj_valid, bool).sum()), "wall": 4,
            "plane": int(bool(floor)), "sphere": 1}


# ---------------------------------------------------------------------------------------------------- import

OTHERS_MODES = ("reject", "return", "ignore")
_TOL = 1e-6  # metres / direction cosines: slack of the axis-alignment and floor-plane tests
FLOOR_TOL = 1e-3  # metres: a box whose bottom is at most this far above z = 0 stands on the floor
_DEFAULT_RGBA = (0.5, 0.5, 0.5, 1.0)  # MuJoCo's geom rgba default: a geom with a material then shows the material's


@dataclasses.dataclass(frozen=True)
class MjcfOthers:
    """The geoms of a MuJoCo scene that `from_mjcf(..., others="return")` could not express as World boxes
    or upright cylinders (spheres, capsules, ellipsoids, meshes, height fields, tilted boxes, ...).

    model / data: the scene's `mujoco.MjModel` and its `mujoco.MjData` after `mj_forward` (pass
    `mjx.put_model(model)` and `mjx.put_data(model, data)` to `jaxrobot.sensors.lidar_mjx` / `render_mjx`,
    or this object to `jaxrobot.sensors.mjx_view`).
    geom_ids: (K,) int geom indices, in scene order; names / types / reasons: (K,) strings (name or
    "geom <id>", MuJoCo type name, why it is not a World primitive). origin: (2,) metres, the MuJoCo
    (x, y) of the World's (0, 0): a World pose (x, y, theta) is the MuJoCo pose (x + origin[0],
    y + origin[1], theta). geomgroup: (6,) 0/1 flags of the geom groups that hold these geoms.
    """

    model: Any
    data: Any
    geom_ids: np.ndarray
    names: tuple[str, ...]
    types: tuple[str, ...]
    reasons: tuple[str, ...]
    origin: np.ndarray
    geomgroup: tuple[int, ...]

    def __len__(self) -> int:
        return len(self.geom_ids)


class RasterWarning(UserWarning):
    """`from_mjcf` replaced exact scene geometry by cells of the World's grid; the message gives the
    size of the change (solid area added / removed in m^2, the largest face shift in metres)."""


SNAP = 1e-6  # metres: a box face this close to a cell boundary is put on it (round trips stay exact)


def snap_box(rect, res: float) -> np.ndarray:
    """(4,) float64 box [x0, y0, x1, y1] (metres) with every face within `SNAP` of a cell boundary
    (a multiple of `res`) moved onto it; other faces are kept exactly."""
    r = np.asarray(rect, np.float64)
    k = np.round(r / res)
    return np.where(np.abs(r - k * res) <= SNAP, k * res, r)


def clip_box(rect, extent):
    """(4,) box clipped to the grid [0, width] x [0, height] (metres), or None when nothing is left."""
    wx, wy = (float(v) for v in extent)
    x0, y0, x1, y1 = np.asarray(rect, np.float64)
    out = np.array([max(x0, 0.0), max(y0, 0.0), min(x1, wx), min(y1, wy)])
    return out if out[2] > out[0] and out[3] > out[1] else None


def _cells(lo: float, hi: float, res: float, n: int, mode: str) -> slice:
    """Cells [a, b) along one axis of the interval [lo, hi] metres: "cover" every cell it overlaps
    with positive length; "round" its ends rounded to the nearest boundary (a piece thinner than one
    cell keeps the cell under its centre)."""
    if mode == "cover":
        a, b = int(np.floor(lo / res + SNAP / res)), int(np.ceil(hi / res - SNAP / res))
    else:
        a, b = int(np.round(lo / res)), int(np.round(hi / res))
    if b <= a:
        a = int(np.floor((lo + hi) / 2 / res))
        b = a + 1
    return slice(min(max(a, 0), n), min(max(b, 0), n))


def rasterise_boxes(rects, tops, rgb, shape, res: float, mode: str):
    """(occupancy (H, W) bool, heights (H, W) float32 metres, colours (H, W, 3) uint8) of boxes
    `rects` (K, 4) [x0, y0, x1, y1] metres with tops (K,) metres and colours (K, 3), on a grid of
    `shape` cells of `res` metres. mode "cover": every cell a box overlaps is solid (a superset of
    the boxes, for planning and start poses); "round": faces rounded to the nearest cell boundary.
    Where boxes overlap, the taller one gives height and colour (ties: the earlier one)."""
    h, w = shape
    occ = np.zeros((h, w), bool)
    hts = np.zeros((h, w), np.float32)
    cols = np.zeros((h, w, 3), np.uint8)
    for (x0, y0, x1, y1), top, c in zip(np.asarray(rects, np.float64).reshape(-1, 4), tops, rgb):
        si, sj = _cells(y0, y1, res, h, mode), _cells(x0, x1, res, w, mode)
        top32 = np.float32(top)
        win = hts[si, sj] < top32
        occ[si, sj] |= win
        hts[si, sj] = np.where(win, top32, hts[si, sj])
        cols[si, sj] = np.where(win[..., None], np.asarray(c, np.uint8), cols[si, sj])
    return occ, hts, cols


def raster_change(rects, occupancy, res: float) -> tuple[float, float]:
    """(area added, area removed) in m^2 when the union of boxes `rects` (K, 4) metres is replaced by
    the solid cells of `occupancy` (H, W) at `res` metres per cell (exact, by coordinate compression)."""
    occ = np.asarray(occupancy, bool)
    h, w = occ.shape
    r = np.asarray(rects, np.float64).reshape(-1, 4)
    xs = np.unique(np.concatenate([np.arange(w + 1) * res, r[:, 0], r[:, 2]]).clip(0, w * res))
    ys = np.unique(np.concatenate([np.arange(h + 1) * res, r[:, 1], r[:, 3]]).clip(0, h * res))
    inside = np.zeros((len(ys) - 1, len(xs) - 1), bool)
    for x0, y0, x1, y1 in r:
        inside[np.searchsorted(ys, y0):np.searchsorted(ys, y1), np.searchsorted(xs, x0):np.searchsorted(xs, x1)] = True
    cx, cy = (xs[:-1] + xs[1:]) / 2, (ys[:-1] + ys[1:]) / 2
    solid = occ[np.minimum((cy / res).astype(int), h - 1)[:, None], np.minimum((cx / res).astype(int), w - 1)[None]]
    area = np.diff(ys)[:, None] * np.diff(xs)[None]
    return float(area[solid & ~inside].sum()), float(area[inside & ~solid].sum())


def snap_shift(rects, res: float) -> float:
    """Largest distance in metres by which a face of boxes `rects` (K, 4) moves when it is rounded to
    the nearest cell boundary ("round" rasterising); a box thinner than a cell counts its widening."""
    r = np.asarray(rects, np.float64).reshape(-1, 4)
    if not len(r):
        return 0.0
    k = np.round(r / res)
    thin = np.tile(k[:, 2:] <= k[:, :2], 2)  # per face (x0, y0, x1, y1): its box is thinner than a cell
    c = (r[:, :2] + r[:, 2:]) / 2
    lo = np.floor(c / res) * res
    cell = np.concatenate([lo, lo + res], 1)
    return float(np.max(np.where(thin, np.abs(cell - r), np.abs(k * res - r))))


def _load_model(xml_or_path):
    """(MjModel, source description) of an XML string or a file path; clear errors naming the file."""
    import mujoco

    if isinstance(xml_or_path, (str, os.PathLike)) and not (isinstance(xml_or_path, str) and "<" in xml_or_path):
        path = os.fspath(xml_or_path)
        if not os.path.isfile(path):
            raise FileNotFoundError(f"from_mjcf: MJCF file not found: {path}")
        try:
            return mujoco.MjModel.from_xml_path(path), f"file {path}"
        except Exception as e:  # mujoco raises ValueError with the parser's message
            raise ValueError(f"from_mjcf: could not load the MJCF file {path}: {e}") from e
    if not isinstance(xml_or_path, str):
        raise TypeError(f"from_mjcf: expected an MJCF XML string or a file path, got {type(xml_or_path).__name__}")
    try:
        return mujoco.MjModel.from_xml_string(xml_or_path), "XML string"
    except Exception as e:
        raise ValueError(f"from_mjcf: could not load the MJCF XML string: {e}") from e


def _custom(m, name: str, kind: str):
    """The data of a <custom> numeric (np.ndarray) or text (str) entry, or None when absent."""
    import mujoco

    obj = mujoco.mjtObj.mjOBJ_NUMERIC if kind == "numeric" else mujoco.mjtObj.mjOBJ_TEXT
    i = mujoco.mj_name2id(m, obj, name)
    if i < 0:
        return None
    if kind == "numeric":
        a, n = int(m.numeric_adr[i]), int(m.numeric_size[i])
        return np.asarray(m.numeric_data[a:a + n], np.float64).copy()
    a, n = int(m.text_adr[i]), int(m.text_size[i])
    return bytes(m.text_data[a:a + n]).split(b"\0", 1)[0].decode()


def geom_rgb(m, g: int) -> np.ndarray:
    """(3,) uint8 colour of geom g of MjModel `m`: its rgba, or its material's when the rgba is
    MuJoCo's default (the rule of MuJoCo's renderer)."""
    rgba = np.asarray(m.geom_rgba[g], np.float64)
    mat = int(m.geom_matid[g])
    if mat >= 0 and np.allclose(rgba, _DEFAULT_RGBA, atol=1e-7):
        rgba = np.asarray(m.mat_rgba[mat], np.float64)
    return np.round(np.clip(rgba[:3], 0.0, 1.0) * 255.0).astype(np.uint8)


def _classify(m, d, g: int):
    """What geom g of the posed scene is: ("floor" | "drop", None), ("box", (x0, y0, x1, y1, top)),
    ("cylinder", (x, y, radius, base, height)) or ("other", reason)."""
    import mujoco

    t = int(m.geom_type[g])
    pos = np.asarray(d.geom_xpos[g], np.float64)
    rot = np.asarray(d.geom_xmat[g], np.float64).reshape(3, 3)
    size = np.asarray(m.geom_size[g], np.float64)
    G = mujoco.mjtGeom
    if t == G.mjGEOM_PLANE:
        if rot[2, 2] > 1 - _TOL and abs(pos[2]) <= _TOL:
            return "floor", None
        return "other", "a plane that is not the floor (normal +z at z = 0)"
    if t == G.mjGEOM_BOX:
        a = np.abs(rot)
        if not (np.all((a < _TOL) | (a > 1 - _TOL)) and np.allclose(a.sum(0), 1, atol=_TOL)
                and np.allclose(a.sum(1), 1, atol=_TOL)):
            return "other", "a box whose axes are not the world's (rotated other than by multiples of 90 deg)"
        half = np.round(a) @ size
        lo, hi = pos - half, pos + half
        if hi[2] <= _TOL:
            return "drop", None
        if lo[2] > FLOOR_TOL:
            return "other", f"a box floating above the floor (bottom at z = {lo[2]:.4g} m)"
        return "box", (lo[0], lo[1], hi[0], hi[1], hi[2])
    if t == G.mjGEOM_CYLINDER:
        if abs(rot[2, 2]) < 1 - _TOL:
            return "other", "a cylinder whose axis is not vertical"
        r, hz = size[0], size[1]
        top = pos[2] + hz
        if top <= _TOL:
            return "drop", None
        base = max(pos[2] - hz, 0.0)
        return "cylinder", (pos[0], pos[1], r, base, top - base)
    return "other", "a geom type with no World primitive"


def _xy_bounds(kind, val, m, d, g):
    """(x0, y0, x1, y1) MuJoCo-frame footprint of a kept geom, or None (planes)."""
    if kind == "box":
        return val[:4]
    if kind == "cylinder":
        x, y, r = val[:3]
        return (x - r, y - r, x + r, y + r)
    rb = float(m.geom_rbound[g])
    if rb <= 0:
        return None
    x, y = np.asarray(d.geom_xpos[g], np.float64)[:2]
    return (x - rb, y - rb, x + rb, y + rb)


def from_mjcf(xml_or_path, *, resolution: float | None = None, others: str = "reject",
              max_boxes: int | None = None, max_objects: int | None = None, targets=None):
    """A `World` from a MuJoCo MJCF scene (host function): an XML string or the path of an MJCF file.

    The scene is compiled by MuJoCo (`MjModel.from_xml_path` / `from_xml_string`: nested bodies,
    defaults and includes work) and posed by `mj_forward` at its initial configuration (`qpos0`); each
    geom is then taken at its world-frame pose (metres, z up, the floor at z = 0):

    - a plane with normal +z at z = 0 is the floor (ignored); geoms entirely below z = 0 are dropped;
    - a box whose axes are the world's (any rotation by multiples of 90 deg) and whose bottom is at or
      below the floor (within `FLOOR_TOL` = 1 mm) becomes one exact World box (`boxes`, `box_height`
      = its top z, `box_color`), in scene order, clipped to the grid; faces within `SNAP` (1 um) of a
      cell boundary are put on it, others kept where they are, so the lidar, camera and collision
      see the scene's faces (within float32 rounding) wherever they lie. The grid arrays
      (`occupancy`, `heights`, `colors`) mark every cell a box overlaps (a superset of the boxes, for
      start poses and planners); where boxes overlap, the taller wins. When the scene has more boxes
      than `max_boxes` slots, the boxes are rasterised instead (faces rounded to the nearest cell
      boundary, a box thinner than a cell keeps the cell under its centre) and the cells merged by
      `from_grid`, with a `RasterWarning` giving the solid area added and removed (m^2) and the
      largest face shift (metres); an error when even the merged cells do not fit;
    - an upright cylinder (axis along z, bottom at or above the floor, or clipped at it) becomes an
      object (xy, radius, height, base, colour); object k is the k-th such geom in scene order;
    - colours come from the geom's rgba, or its material's when the rgba is MuJoCo's default;
    - anything else (spheres, capsules, ellipsoids, meshes, height fields, SDFs, tilted boxes,
      non-upright cylinders, boxes floating above the floor, other planes): `others="reject"` raises
      a ValueError naming each geom; `others="return"` returns `(world, MjcfOthers)` describing them
      (for `jaxrobot.sensors.mjx_ray.lidar_mjx`); `others="ignore"` drops them.

    Frame and extent. A scene written by `to_mjcf` carries metadata (`META_*`): the World keeps its
    coordinates, resolution, grid shape, slot counts and target flags, and the boundary walls and the
    dummy are left out, so `from_mjcf(to_mjcf(world))` has the same boxes, objects, extent and lidar
    scans. Any other scene: the World's origin (0, 0) is the south-west corner of the bounding box of
    the kept geoms' footprints (boxes, cylinder discs and, unless ignored, the others' bounding
    spheres), i.e. World xy = MuJoCo xy - origin (the origin is `MjcfOthers.origin`); the grid covers
    that bounding box, rounded up to whole cells. Outside the grid is solid for the lidar, so a scene
    without walls is closed by its bounding box.

    resolution: metres per cell (default: the metadata's, else 0.05). max_boxes / max_objects: pad the
    World's box / object arrays to these sizes, so that worlds of one shape stack (error when the scene
    needs more); default: the metadata's slot counts, else exactly what the scene needs (at least 1
    box). targets: optional names of cylinder geoms to mark `obj_target` (default: the metadata's,
    else none). Bad paths, unreadable XML, unknown target names and bad options raise errors naming
    the file, geom or option.
    """
    import mujoco

    if others not in OTHERS_MODES:
        raise ValueError(f"from_mjcf: others must be one of {OTHERS_MODES}, got {others!r}")
    m, source = _load_model(xml_or_path)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)

    meta_res = _custom(m, META_RESOLUTION, "numeric")
    meta_shape = _custom(m, META_SHAPE, "numeric")
    meta_slots = _custom(m, META_SLOTS, "numeric")
    skip = set((_custom(m, META_SKIP, "text") or "").split())
    if resolution is None:
        resolution = float(meta_res[0]) if meta_res is not None and meta_res.size else DEFAULT_RESOLUTION
    res = float(resolution)
    if not np.isfinite(res) or res <= 0:
        raise ValueError(f"from_mjcf: resolution must be a positive number of metres, got {resolution}")

    boxes, cyls, oth = [], [], []  # (geom id, value)
    for g in range(m.ngeom):
        name = m.geom(g).name
        if name and name in skip:
            continue
        kind, val = _classify(m, d, g)
        if kind == "box":
            boxes.append((g, val))
        elif kind == "cylinder":
            cyls.append((g, val))
        elif kind == "other":
            oth.append((g, val))

    def label(g):
        name = m.geom(g).name
        return f"'{name}'" if name else f"geom {g}"

    def type_name(g):
        return mujoco.mjtGeom(int(m.geom_type[g])).name.removeprefix("mjGEOM_").lower()

    if oth and others == "reject":
        listed = "; ".join(f"{label(g)} ({type_name(g)}: {why})" for g, why in oth[:8])
        more = f" and {len(oth) - 8} more" if len(oth) > 8 else ""
        raise ValueError(f"from_mjcf: {source}: {len(oth)} geom(s) cannot be expressed as World boxes or upright "
                         f"cylinders: {listed}{more}. Pass others='return' to get them back (for mjx.ray: "
                         "jaxrobot.sensors.lidar_mjx / render_mjx; the `mjcf` world generator takes it too) or "
                         "others='ignore' to drop them")
    if others == "ignore":
        oth = []

    if meta_shape is not None and meta_shape.size == 2:
        origin = np.zeros(2)
        hh, ww = int(meta_shape[0]), int(meta_shape[1])
        if meta_res is not None and meta_res.size:
            wx, wy = ww * float(meta_res[0]), hh * float(meta_res[0])
        else:
            wx, wy = ww * res, hh * res
    else:
        fp = [b for kind, items in (("box", boxes), ("cylinder", cyls), ("other", oth))
              for b in (_xy_bounds(kind, v, m, d, g) for g, v in items) if b is not None]
        if not fp:
            raise ValueError(f"from_mjcf: {source} has no box, cylinder or other geom to build a world from "
                             "(only a floor, or nothing)")
        fp_arr = np.asarray(fp, np.float64)
        origin = fp_arr[:, :2].min(0)
        wx, wy = fp_arr[:, 2].max() - origin[0], fp_arr[:, 3].max() - origin[1]
    w = max(1, int(np.ceil(wx / res - 1e-6)))
    h = max(1, int(np.ceil(wy / res - 1e-6)))

    if max_boxes is None and meta_slots is not None and meta_slots.size == 2:
        max_boxes = int(meta_slots[0])
    if max_objects is None and meta_slots is not None and meta_slots.size == 2:
        max_objects = int(meta_slots[1])
    rects = [(g, clip_box(snap_box(np.asarray(v[:4]) - np.tile(origin, 2), res), (w * res, h * res)), v[4])
             for g, v in boxes]
    rects = [(g, r, top) for g, r, top in rects if r is not None]
    rgb = [geom_rgb(m, g) for g, _, _ in rects]
    exact = np.asarray([r for _, r, _ in rects], np.float64).reshape(-1, 4)
    tops = np.asarray([top for _, _, top in rects], np.float64)
    if max_boxes is None or len(rects) <= max_boxes:
        occ, hts, cols = rasterise_boxes(exact, tops, rgb, (h, w), res, "cover")
        world = boxes_world(exact, tops, rgb, occ, hts, cols, res, max(1, max_boxes or len(rects)))
    else:  # more boxes than slots: the grid's merged cells instead, if they fit
        occ, hts, cols = rasterise_boxes(exact, tops, rgb, (h, w), res, "round")
        world = from_grid(occ, res, heights=hts, colors=cols)
        nb = int(np.asarray(world.box_valid).sum())
        if nb > max_boxes:
            raise ValueError(f"from_mjcf: {source} has {len(rects)} boxes, {nb} when merged on the {res} m grid, "
                             f"but max_boxes={max_boxes}")
        added, removed = raster_change(exact, occ, res)
        warnings.warn(f"from_mjcf: {source} has {len(rects)} boxes but max_boxes={max_boxes}: rasterised to the "
                      f"{res} m grid and merged into {nb} boxes, which adds {added:.4g} m^2 of solid floor area and "
                      f"removes {removed:.4g} m^2; box faces move by up to {snap_shift(exact, res):.4g} m "
                      "(raise max_boxes to keep every box exact)", RasterWarning, stacklevel=2)
        world = pad_world(world, max_boxes=max_boxes)

    if targets is None:
        targets = (_custom(m, META_TARGETS, "text") or "").split()
    targets = [targets] if isinstance(targets, str) else list(targets)
    cyl_names = [m.geom(g).name for g, _ in cyls]
    bad = sorted(set(targets) - set(cyl_names))
    if bad:
        raise ValueError(f"from_mjcf: targets {bad} are not upright cylinder geoms of {source}; "
                         f"its cylinders: {[n for n in cyl_names if n]}")
    if max_objects is not None and len(cyls) > max_objects:
        raise ValueError(f"from_mjcf: {source} has {len(cyls)} objects but max_objects={max_objects}")
    if cyls:
        v = np.asarray([val for _, val in cyls], np.float64)
        world = add_objects(world, xy=v[:, :2] - origin, radius=v[:, 2], height=v[:, 4],
                            color=np.stack([geom_rgb(m, g) for g, _ in cyls]), base=v[:, 3],
                            is_target=[n in targets for n in cyl_names])
    world = pad_world(world, max_objects=max(len(cyls), max_objects or 0))
    if others != "return":
        return world
    ids = np.asarray([g for g, _ in oth], np.int64)
    groups = {int(np.clip(m.geom_group[g], 0, 5)) for g in ids}
    return world, MjcfOthers(model=m, data=d, geom_ids=ids, names=tuple(m.geom(int(g)).name or f"geom {g}" for g in ids),
                             types=tuple(type_name(int(g)) for g in ids), reasons=tuple(why for _, why in oth),
                             origin=np.asarray(origin, np.float64),
                             geomgroup=tuple(int(k in groups) for k in range(6)))

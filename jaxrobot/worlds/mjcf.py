"""Export a `World` to MuJoCo MJCF XML (host function), e.g. to cast the same scene with `mujoco.mj_ray`
or MJX's `mjx.ray`, or to look at it in MuJoCo's viewer.

Geom groups of the exported model (pass `LIDAR_GEOMGROUP` as `geomgroup` to `mj_ray` / `mjx.ray` to
see what `jaxrobot.sensors.lidar` sees):

- group 0 (`GROUP_STATIC`): one box per valid merged box of the world and the four boundary walls;
- group 1 (`GROUP_FLOOR`): the floor plane;
- group 2 (`GROUP_DUMMY`): the dummy free body's sphere (MJX needs a model with >= 1 degree of freedom);
- group 3 (`GROUP_OBJECTS`): one vertical cylinder per valid object.

Note that `mjx.ray` (mujoco-mjx 3.17.0) has no ray-cylinder test: it silently ignores the
objects. CPU MuJoCo's `mj_ray` does intersect cylinders.
"""
from __future__ import annotations

import numpy as np

from .types import DEFAULT_WALL_HEIGHT, World

GROUP_STATIC = 0
GROUP_FLOOR = 1
GROUP_DUMMY = 2
GROUP_OBJECTS = 3
# geomgroup mask (6 flags) of the geoms that block the lidar: boxes, boundary walls and objects
LIDAR_GEOMGROUP = (1, 0, 0, 1, 0, 0)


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
      the south-west corner: MJX needs at least one degree of freedom (`mjx.ray` fails otherwise).

    Geoms are in the groups listed in this module's docstring: use `geomgroup=LIDAR_GEOMGROUP` for
    rays that skip the floor and the dummy. Every geom references one white material "jaxrobot" (its
    explicit rgba takes precedence), because `mjx.ray` fails on a model without any material. Boxes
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
             '  <worldbody>']
    if floor:
        lines.append(f'    <geom name="floor" type="plane" group="{GROUP_FLOOR}" pos="{_f(wx / 2)} {_f(wy / 2)} 0" '
                     f'size="{_f(wx / 2 + t)} {_f(wy / 2 + t)} 0.1" rgba="0.6 0.6 0.6 1" material="jaxrobot"/>')
    wall_rgba = "0.5 0.5 0.5 1"
    lines += [
        box_geom("wall_west", -t, -t, 0.0, wy + t, zb, wall_rgba, GROUP_STATIC),
        box_geom("wall_east", wx, -t, wx + t, wy + t, zb, wall_rgba, GROUP_STATIC),
        box_geom("wall_south", 0.0, -t, wx, 0.0, zb, wall_rgba, GROUP_STATIC),
        box_geom("wall_north", 0.0, wy, wx, wy + t, zb, wall_rgba, GROUP_STATIC),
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

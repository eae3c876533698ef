"""Planar lidar through MuJoCo MJX's `mjx.ray`: a ray back end for the geoms a `World` cannot express.

`jaxrobot.sensors.lidar` casts exactly against a World's boxes and upright cylinders; `lidar_mjx`
casts against the geoms of an MJX model that `mjx.ray` (mujoco-mjx 4.1) intersects: planes, spheres,
capsules, ellipsoids, boxes (any orientation) and meshes. `mjx.ray` has no test for cylinders, height
fields or SDF geoms (it skips them); `lidar_mjx` raises when the selected geoms include any, unless
told to ignore them. The two back ends combine by an elementwise minimum of their ranges (see
docs/mjcf.md). `mujoco.mjx` is imported lazily, on the first call.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

UNSUPPORTED_MODES = ("raise", "ignore")
# MuJoCo geom type ids (mjtGeom) that mjx.ray skips: hfield 1, cylinder 5, sdf 8
_MJX_SKIPS = {1: "hfield", 5: "cylinder", 8: "sdf"}


def mjx_ray_unsupported(mjx_model, geomgroup=None) -> list[tuple[int, str]]:
    """(geom id, type name) of the geoms in `geomgroup` (6 flags, None: all) that `mjx.ray` skips."""
    types = np.asarray(mjx_model.geom_type)
    sel = _group_mask(mjx_model, geomgroup)
    return [(int(g), _MJX_SKIPS[int(t)]) for g, t in enumerate(types) if sel[g] and int(t) in _MJX_SKIPS]


def _geom_label(mjx_model, g: int) -> str:
    """'name' of geom g (quoted), or "geom <g>" when it has none."""
    names, adr = getattr(mjx_model, "names", b""), getattr(mjx_model, "name_geomadr", None)
    if adr is None or g >= len(adr):
        return f"geom {g}"
    a = int(adr[g])
    name = bytes(names[a:names.find(b"\0", a)]).decode(errors="replace") if a < len(names) else ""
    return f"'{name}' (geom {g})" if name else f"geom {g}"


def _group_mask(mjx_model, geomgroup) -> np.ndarray:
    """(ngeom,) bool: geoms selected by a 6-flag geomgroup (None: all)."""
    groups = np.clip(np.asarray(mjx_model.geom_group), 0, 5)
    if geomgroup is None:
        return np.ones(groups.shape, bool)
    return np.asarray(geomgroup, bool)[groups]


def lidar_mjx(mjx_model, mjx_data, pose, angles, max_range, *, z: float = 0.25, geomgroup=None,
              origin=(0.0, 0.0), bodyexclude=-1, unsupported: str = "raise") -> jax.Array:
    """Planar lidar scan by `mjx.ray`, with the conventions of `jaxrobot.sensors.lidar`.

    mjx_model / mjx_data: `mjx.put_model(m)` and an `mjx.Data` whose geom poses are set (e.g.
    `mjx.put_data(m, d)` after CPU `mujoco.mj_forward`, or `mjx.forward`). pose: (..., 3) = (x, y,
    theta) in metres and radians, theta counter-clockwise from +x, in the frame whose (0, 0) is the
    MuJoCo point `origin` (2,) metres (`MjcfOthers.origin` for a World from `from_mjcf`; default the
    MuJoCo frame itself). angles: (N,) beam angles relative to the heading, radians. max_range:
    metres (> 0). z: height of the horizontal beams, metres. geomgroup: 6 geom-group flags (a static
    tuple; None: every group). bodyexclude: body id (or ids) whose geoms are skipped, e.g. the robot's.
    Returns (..., N) float32: distance in metres along each beam to the first geom surface,
    `max_range` where nothing is closer (misses included). Jittable and vmappable over poses.

    unsupported: "raise" (default) raises a ValueError when the selected geoms include types that
    `mjx.ray` skips (cylinder, hfield, sdf), naming them; "ignore" casts past them. A model without
    any material (which `mjx.ray` cannot index) is given one opaque placeholder material row.
    """
    from mujoco import mjx

    if unsupported not in UNSUPPORTED_MODES:
        raise ValueError(f"lidar_mjx: unsupported must be one of {UNSUPPORTED_MODES}, got {unsupported!r}")
    if isinstance(max_range, (int, float)) and not max_range > 0:
        raise ValueError(f"lidar_mjx: max_range must be > 0 metres, got {max_range}")
    if geomgroup is not None:
        geomgroup = tuple(int(bool(v)) for v in geomgroup)
        if len(geomgroup) != 6:
            raise ValueError(f"lidar_mjx: geomgroup must have 6 flags (MuJoCo's geom groups 0-5), got {len(geomgroup)}")
    if unsupported == "raise":
        bad = mjx_ray_unsupported(mjx_model, geomgroup)
        if bad:
            listed = ", ".join(f"{_geom_label(mjx_model, g)}: {t}" for g, t in bad[:8]) + (f" and {len(bad) - 8} more" if len(bad) > 8 else "")
            raise ValueError(f"lidar_mjx: mjx.ray cannot intersect {listed}; cast those with "
                             "jaxrobot.sensors.lidar (upright cylinders as World objects) or mujoco.mj_ray, leave "
                             "them out by geomgroup, or pass unsupported='ignore'")
    if mjx_model.mat_rgba.shape[0] == 0:  # mjx.ray gathers mat_rgba[geom_matid] even when every matid is -1
        mjx_model = mjx_model.replace(mat_rgba=jnp.ones((1, 4), jnp.float32))
    pose = jnp.asarray(pose, jnp.float32)
    angles = jnp.asarray(angles, jnp.float32)
    lead = pose.shape[:-1]
    flat = pose.reshape(-1, 3)
    org = jnp.asarray(origin, jnp.float32)
    kw = dict(geomgroup=geomgroup if geomgroup is not None else ())
    if bodyexclude != -1:
        kw["bodyexclude"] = bodyexclude

    def beam(p, a):
        th = p[2] + a
        pnt = jnp.stack([p[0] + org[0], p[1] + org[1], jnp.float32(z)])
        vec = jnp.stack([jnp.cos(th), jnp.sin(th), jnp.float32(0.0)])
        dist, _ = mjx.ray(mjx_model, mjx_data, pnt, vec, **kw)
        return dist

    dist = jax.vmap(lambda p: jax.vmap(lambda a: beam(p, a))(angles))(flat)
    rmax = jnp.asarray(max_range, jnp.float32)
    out = jnp.where(dist < 0, rmax, jnp.minimum(dist, rmax))
    return out.reshape(lead + angles.shape)

"""Object detector: image bounding boxes of an object label, exact (from the rendered label image) or
fast and geometric (projected cylinder silhouette + a few occlusion rays, no rendering).

Box convention (the contract): (4,) float32 [x_min, y_min, x_max, y_max] with x = column / width and
y = row / height, edges at pixel borders (pixel columns c0..c1 give x_min = c0 / W, x_max = (c1+1) / W);
all zeros when the label is not seen.
"""
from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from ..sensors.camera import Camera, camera_basis, cast_rays, camera_primitives, render
from ..worlds.types import World

N_RIM = 32  # points per rim circle for the silhouette
_SIDE_S = (-0.8, 0.0, 0.8)  # lateral positions (fraction of the radius) of the occlusion samples
_SIDE_H = (0.1, 0.5, 0.9)  # heights (fraction of the object height) of the occlusion samples
_CAP_S = (-0.6, 0.0, 0.6)


def box_from_labels(label_img, label) -> jax.Array:
    """(..., 4) float32 box enclosing the pixels of `label_img` (..., H, W) int equal to `label`
    (an int, may be traced); zeros where no pixel carries it."""
    label_img = jnp.asarray(label_img)
    h, w = label_img.shape[-2:]
    m = label_img == jnp.asarray(label, label_img.dtype)[..., None, None]
    cols = jnp.any(m, axis=-2)  # (..., W)
    rows = jnp.any(m, axis=-1)  # (..., H)
    any_ = jnp.any(cols, axis=-1)
    c0 = jnp.argmax(cols, axis=-1)
    c1 = w - 1 - jnp.argmax(cols[..., ::-1], axis=-1)
    r0 = jnp.argmax(rows, axis=-1)
    r1 = h - 1 - jnp.argmax(rows[..., ::-1], axis=-1)
    box = jnp.stack([c0 / w, r0 / h, (c1 + 1) / w, (r1 + 1) / h], -1).astype(jnp.float32)
    return jnp.where(any_[..., None], box, 0.0)


def detect(world: World, pose, cam: Camera, label, yaw=None) -> jax.Array:
    """Exact box of object `label` (= 2 + k) in `render(world, pose, cam).label`.

    world: unbatched World. pose: (..., 3) (x, y, theta) metres / radians. cam: Camera (static).
    label: int label value (may be traced). yaw: optional runtime camera yaw (...) in radians.
    Returns (..., 4) float32 [x_min, y_min, x_max, y_max] in image fractions; zeros if not seen.
    Noise options of the camera do not affect labels, so no key is needed.
    """
    clean = dataclasses.replace(cam, depth_noise_std=0.0, depth_dropout=0.0, rgb_noise_std=0.0)
    return box_from_labels(render(world, pose, clean, yaw=yaw).label, label)


def _geometric_one(world: World, pose, yaw, cam: Camera, label):
    m = world.obj_xy.shape[0]
    if m == 0:
        return jnp.zeros((4,), jnp.float32), jnp.asarray(False)
    k = jnp.asarray(label, jnp.int32) - 2
    ok_k = (k >= 0) & (k < m)
    kk = jnp.clip(k, 0, m - 1)
    valid = ok_k & world.obj_valid[kk]
    cx, cy = world.obj_xy[kk, 0], world.obj_xy[kk, 1]
    r = world.obj_radius[kk]
    base = world.obj_base[kk]
    top = base + world.obj_height[kk]
    ox, oy = pose[0], pose[1]
    z = jnp.float32(cam.z)
    phi = pose[2] + yaw
    fwd, left, up = camera_basis(cam.pitch, phi)
    f = cam.focal

    def project(px, py, pz):
        vx, vy, vz = px - ox, py - oy, pz - z
        zc = vx * fwd[0] + vy * fwd[1] + vz * fwd[2]
        xr = -(vx * left[0] + vy * left[1])
        yd = -(vx * up[0] + vy * up[1] + vz * up[2])
        zs = jnp.maximum(zc, 1e-6)
        return f * xr / zs + cam.width / 2, f * yd / zs + cam.height / 2, zc

    # silhouette: bounding box of the two projected rim circles (the extremes of a projection of a
    # convex body lie on its extreme points, i.e. on the rims)
    ang = jnp.asarray(np.linspace(0, 2 * np.pi, N_RIM, endpoint=False), jnp.float32)
    rx, ry = cx + r * jnp.cos(ang), cy + r * jnp.sin(ang)
    rim_x = jnp.concatenate([rx, rx])
    rim_y = jnp.concatenate([ry, ry])
    rim_z = jnp.concatenate([jnp.full_like(rx, base), jnp.full_like(rx, top)])
    u, v, zc = project(rim_x, rim_y, rim_z)
    # pixels whose centre lies inside [umin, umax]
    c0 = jnp.clip(jnp.ceil(u.min() - 0.5), 0, cam.width - 1)
    c1 = jnp.clip(jnp.floor(u.max() - 0.5), 0, cam.width - 1)
    r0 = jnp.clip(jnp.ceil(v.min() - 0.5), 0, cam.height - 1)
    r1 = jnp.clip(jnp.floor(v.max() - 0.5), 0, cam.height - 1)
    nonempty = ((u.max() - 0.5 >= 0) & (u.min() - 0.5 <= cam.width - 1) & (v.max() - 0.5 >= 0)
                & (v.min() - 0.5 <= cam.height - 1) & (jnp.ceil(u.min() - 0.5) <= jnp.floor(u.max() - 0.5))
                & (jnp.ceil(v.min() - 0.5) <= jnp.floor(v.max() - 0.5)) & (zc.max() > 0) & (zc.min() <= cam.max_depth))
    box = jnp.stack([c0 / cam.width, r0 / cam.height, (c1 + 1) / cam.width, (r1 + 1) / cam.height]).astype(jnp.float32)

    # occlusion: rays to points of the surface that faces the camera
    hx, hy = ox - cx, oy - cy
    hn = jnp.sqrt(hx * hx + hy * hy)
    hx, hy = hx / jnp.maximum(hn, 1e-9), hy / jnp.maximum(hn, 1e-9)
    qx, qy = -hy, hx
    s = np.array([a for a in _SIDE_S for _ in _SIDE_H], np.float32)
    fh = np.array([b for _ in _SIDE_S for b in _SIDE_H], np.float32)
    c = np.sqrt(1 - s * s)
    sx = cx + r * (c * hx + s * qx)
    sy = cy + r * (c * hy + s * qy)
    sz = base + fh * (top - base)
    cap_z = jnp.where(z >= top, top, base)
    cs = np.asarray(_CAP_S, np.float32)
    kx = cx + r * (0.3 * hx + cs * qx)
    ky = cy + r * (0.3 * hy + cs * qy)
    px = jnp.concatenate([sx, kx])
    py = jnp.concatenate([sy, ky])
    pz = jnp.concatenate([sz, jnp.broadcast_to(cap_z, kx.shape)])
    su, sv, szc = project(px, py, pz)
    in_view = (szc > 0) & (szc <= cam.max_depth) & (su >= 0) & (su < cam.width) & (sv >= 0) & (sv < cam.height)
    prims = camera_primitives(world, ox, oy, z, phi, cam)
    t0 = jnp.full(px.shape, jnp.inf, jnp.float32)
    _, ident = cast_rays(world, ox, oy, z, px - ox, py - oy, pz - z, prims, t0, jnp.full(px.shape, -1, jnp.int32))
    seen = jnp.any(in_view & (ident == k + 2))
    vis = valid & nonempty & seen
    return jnp.where(vis, box, 0.0), vis


def detect_geometric(world: World, pose, cam: Camera, label, yaw=None) -> jax.Array:
    """Fast box of object `label` (= 2 + k) without rendering.

    The box is the pixel-quantised bounding box (pixels whose centre lies within it) of the object's
    projected silhouette (its two rim circles, N_RIM points each), clipped to the image; it is
    returned when at least one of 12 rays from the camera to points of the object's camera-facing
    surface (3 x 3 on the side, 3 on the visible cap) is in view and reaches the object first, else
    zeros. The box is the unoccluded silhouette's (a partly hidden object keeps its full box).
    pose: (..., 3); label: int (may be traced); yaw: optional runtime yaw (...). Returns (..., 4).
    """
    pose = jnp.asarray(pose, jnp.float32)
    if pose.ndim < 1 or pose.shape[-1] != 3:
        raise ValueError(f"detect_geometric: pose must have shape (..., 3), got {pose.shape}")
    lead = pose.shape[:-1]
    yaw = jnp.broadcast_to(jnp.asarray(cam.yaw if yaw is None else yaw, jnp.float32), lead).reshape(-1)
    lab = jnp.broadcast_to(jnp.asarray(label, jnp.int32), lead).reshape(-1)
    box, _ = jax.vmap(lambda p, y, l: _geometric_one(world, p, y, cam, l))(pose.reshape(-1, 3), yaw, lab)
    return box.reshape(lead + (4,))


def box_iou(a, b) -> jax.Array:
    """Intersection over union of boxes (..., 4) [x0, y0, x1, y1]; 1 when both are empty (all zeros)."""
    a, b = jnp.asarray(a), jnp.asarray(b)
    iw = jnp.maximum(jnp.minimum(a[..., 2], b[..., 2]) - jnp.maximum(a[..., 0], b[..., 0]), 0.0)
    ih = jnp.maximum(jnp.minimum(a[..., 3], b[..., 3]) - jnp.maximum(a[..., 1], b[..., 1]), 0.0)
    inter = iw * ih
    area = lambda x: (x[..., 2] - x[..., 0]) * (x[..., 3] - x[..., 1])  # noqa: E731
    union = area(a) + area(b) - inter
    both_empty = (area(a) <= 0) & (area(b) <= 0)
    return jnp.where(both_empty, 1.0, inter / jnp.maximum(union, 1e-12))


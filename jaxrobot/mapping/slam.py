"""Scan matching (Hector-style Gauss-Newton) and a SLAM loop: odometry prediction, scan-to-map
correction, map update at the estimate.

`match_scan` maximises sum_i M(S_i(xi)) over the hit endpoints S_i of a scan placed at pose xi, with
M the bilinearly interpolated map, by Gauss-Newton on the residuals 1 - M(S_i(xi)) (Jacobian by
`jax.jacfwd`), coarse to fine over max-pooled copies of the map. M is the map's occupied-ness
clip(2 p - 1, 0, 1) (free and unknown are both 0, so endpoints are not drawn into unknown space)
smoothed by a small separable blur at each level, which widens the basin of attraction to a few
cells per level. A fixed number of iterations per level keeps it static for jit / vmap.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any
import jax
import jax.numpy as jnp
from flax import struct

from ..robot import wrap_angle
from .occupancy import OccupancyGrid, check_scan, range_and_bound, init as _init_grid, occupancy_probability, update

LEVELS = (4, 2, 1)  # max-pool factors, coarse to fine
ITERS = (10, 10, 15)  # Gauss-Newton iterations per level
_DAMP = 0.1  # initial Levenberg-Marquardt damping (relative to the diagonal)
_MAX_STEP = (0.05, 0.05, 0.05)  # metres, metres, radians per pooling factor: a step is clipped to this


def _blur(m):
    k = jnp.array([0.25, 0.5, 0.25], m.dtype)
    m = jnp.pad(m, 1, mode="edge")
    m = k[0] * m[:-2] + k[1] * m[1:-1] + k[2] * m[2:]
    return k[0] * m[:, :-2] + k[1] * m[:, 1:-1] + k[2] * m[:, 2:]


def _pyramid(prob, levels):
    occ = jnp.clip(2.0 * prob - 1.0, 0.0, 1.0)
    h, w = occ.shape
    maps = []
    for f in levels:
        hp, wp = -(-h // f) * f, -(-w // f) * f
        m = jnp.pad(occ, ((0, hp - h), (0, wp - w)))
        m = m.reshape(hp // f, f, wp // f, f).max(axis=(1, 3))
        m = _blur(m)
        maps.append(m / jnp.maximum(jnp.max(m), 1e-6))  # walls near 1 at every level
    return maps


def solve3(a, b) -> jax.Array:
    """Solution x (3,) of a x = b for a (3, 3) symmetric matrix and b (3,), in closed form (the
    adjugate over the determinant: about 40 multiply-adds, no pivoting or batched LU); non-finite
    for a singular matrix."""
    a00, a01, a02, a11, a12, a22 = a[0, 0], a[0, 1], a[0, 2], a[1, 1], a[1, 2], a[2, 2]
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    det = a00 * c00 + a01 * c01 + a02 * c02
    return jnp.stack([c00 * b[0] + c01 * b[1] + c02 * b[2], c01 * b[0] + c11 * b[1] + c12 * b[2],
                      c02 * b[0] + c12 * b[1] + c22 * b[2]]) / det


def _bilinear(m, x, y, res):
    """Bilinear interpolation of cell-centre values m (H, W) at points (x, y) metres; 0 outside."""
    h, w = m.shape
    gx = x / res - 0.5
    gy = y / res - 0.5
    x0 = jnp.floor(gx)
    y0 = jnp.floor(gy)
    fx = gx - x0
    fy = gy - y0
    x0 = x0.astype(jnp.int32)
    y0 = y0.astype(jnp.int32)

    def at(i, j):
        ok = (i >= 0) & (i < h) & (j >= 0) & (j < w)
        return jnp.where(ok, m[jnp.clip(i, 0, h - 1), jnp.clip(j, 0, w - 1)], 0.0)

    return ((1 - fy) * ((1 - fx) * at(y0, x0) + fx * at(y0, x0 + 1))
            + fy * ((1 - fx) * at(y0 + 1, x0) + fx * at(y0 + 1, x0 + 1)))


def match_scan(grid: OccupancyGrid, ranges, angles, pose_guess, max_range, *, levels=LEVELS,
               iters=ITERS) -> jax.Array:
    """Pose (3,) float32 (x, y, theta; metres, radians) that best aligns the scan with the map.

    grid: an `OccupancyGrid`. ranges, angles: (N,) metres / radians relative to the heading (beams
    with range >= max_range are ignored). pose_guess: (3,) initial pose. max_range: metres.
    levels: max-pool factors (coarse to fine); iters: Gauss-Newton iterations per level.
    With no usable endpoint (no hit, or an empty map) the guess is returned unchanged.
    """
    pose_guess, ranges, angles = check_scan(pose_guess, ranges, angles, "match_scan")
    rmax, _ = range_and_bound(max_range, "match_scan", grid.shape, grid.resolution)
    if len(levels) != len(iters) or any(int(f) < 1 for f in levels):
        raise ValueError("match_scan: levels and iters must have equal length, levels >= 1")
    hit = (ranges < rmax) & (ranges > 0) & jnp.isfinite(ranges)
    # the hit cell's centre lies about half a cell beyond the measured surface: aim there, so that
    # maximising M does not pull the endpoints half a cell into the wall (Hector's bias)
    r = jnp.where(hit, ranges + 0.5 * grid.resolution, 0.0)
    wgt = hit.astype(jnp.float32)
    lx = r * jnp.cos(angles)  # endpoints in the sensor frame
    ly = r * jnp.sin(angles)
    maps = _pyramid(occupancy_probability(grid), tuple(int(f) for f in levels))
    res = grid.resolution
    lim = jnp.array(_MAX_STEP, jnp.float32)

    def residual(pose, m, lres):
        c, s = jnp.cos(pose[2]), jnp.sin(pose[2])
        x = pose[0] + c * lx - s * ly
        y = pose[1] + s * lx + c * ly
        return wgt * (1.0 - _bilinear(m, x, y, lres))

    pose = pose_guess
    for m, f, n in zip(maps, levels, iters):
        lres = res * f

        def gn(_, carry, m=m, lres=lres):
            p, lam = carry
            rv = residual(p, m, lres)
            jac = jax.jacfwd(residual)(p, m, lres)  # (N, 3)
            a = jac.T @ jac
            a = a + (lam * jnp.diag(a) + 1e-9) * jnp.eye(3)
            step = -solve3(a, jac.T @ rv)
            step = jnp.clip(jnp.where(jnp.isfinite(step), step, 0.0), -lim * f, lim * f)
            new = p + step
            # Levenberg-Marquardt: accept improving steps and relax the damping, else damp harder
            better = jnp.sum(residual(new, m, lres) ** 2) < jnp.sum(rv ** 2)
            return jnp.where(better, new, p), jnp.where(better, lam * 0.3, lam * 10.0)

        pose, _ = jax.lax.fori_loop(0, int(n), gn, (pose, jnp.float32(_DAMP)))
    ok = jnp.sum(wgt) > 0
    return jnp.where(ok, pose.at[2].set(wrap_angle(pose[2])), pose_guess).astype(jnp.float32)


@struct.dataclass
class SlamState:
    """SLAM estimate: the map built at the estimated poses and the current pose estimate."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> SlamState: ...

    grid: OccupancyGrid
    pose: jax.Array  # (3,) float32 estimated pose (x, y, theta), metres / radians
    steps: jax.Array  # () int32 number of scans fused


def slam_init(shape, resolution: float, pose, **grid_kwargs) -> SlamState:
    """SLAM state with an empty map of `shape` (H, W) cells of `resolution` metres, at `pose` (3,)."""
    return SlamState(grid=_init_grid(shape, resolution, **grid_kwargs), pose=jnp.asarray(pose, jnp.float32),
                     steps=jnp.zeros((), jnp.int32))


def odometry_delta(prev_odom, odom) -> jax.Array:
    """(3,) motion (forward, left metres, turn radians) in the frame of `prev_odom` (3,) that takes
    it to `odom` (3,): the SE(2) relative pose prev^-1 * odom."""
    prev_odom = jnp.asarray(prev_odom, jnp.float32)
    odom = jnp.asarray(odom, jnp.float32)
    d = odom[:2] - prev_odom[:2]
    c, s = jnp.cos(prev_odom[2]), jnp.sin(prev_odom[2])
    return jnp.stack([c * d[0] + s * d[1], -s * d[0] + c * d[1], wrap_angle(odom[2] - prev_odom[2])])


def compose(pose, delta) -> jax.Array:
    """(3,) pose moved by `delta` (3,) (forward, left, turn) expressed in the pose's frame."""
    c, s = jnp.cos(pose[2]), jnp.sin(pose[2])
    return jnp.stack([pose[0] + c * delta[0] - s * delta[1], pose[1] + s * delta[0] + c * delta[1],
                      wrap_angle(pose[2] + delta[2])])


def slam_step(state: SlamState, odom_delta, ranges, angles, max_range, *, gate: float = 0.3,
              mode: str = "hard") -> SlamState:
    """One SLAM step: predict with odometry, correct by scan matching, fuse the scan at the estimate.

    odom_delta: (3,) motion since the last step in the robot frame (see `odometry_delta`).
    ranges, angles: (N,) metres / radians. max_range: metres. gate: metres; a match that moves the
    pose more than this from the prediction is rejected (prediction kept). mode: map update form.
    The first scan only initialises the map.
    """
    pred = compose(state.pose, jnp.asarray(odom_delta, jnp.float32))
    matched = match_scan(state.grid, ranges, angles, pred, max_range)
    jump = jnp.hypot(matched[0] - pred[0], matched[1] - pred[1])
    use = (state.steps > 0) & (jump <= gate)
    pose = jnp.where(use, matched, pred)
    grid = update(state.grid, pose, ranges, angles, max_range, mode=mode)
    return SlamState(grid=grid, pose=pose, steps=state.steps + 1)

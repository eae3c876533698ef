"""Top-down pictures of worlds, robots, lidar beams and objects (opencv), and episode videos."""
from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import numpy as np

from ..worlds.types import World

FLOOR = (245, 245, 240)


def _px(x, y, scale, h_px):
    """World metres -> integer pixel (col, row); image row 0 is the largest y (north up)."""
    return int(round(x * scale)), int(round(h_px - y * scale))


def draw_world(world: World, scale: float = 60.0) -> np.ndarray:
    """(H_px, W_px, 3) uint8 RGB top-down image of an unbatched world: floor, cells in their colours
    (shaded by block height), objects as discs (targets ringed). scale: pixels per metre."""
    import cv2

    occ = np.asarray(world.occupancy)
    cols = np.asarray(world.colors).astype(np.float32)
    hts = np.asarray(world.heights)
    shade = 0.55 + 0.45 * np.clip(hts / 2.5, 0, 1)[..., None]
    img: np.ndarray = np.where(occ[..., None], cols * shade, np.asarray(FLOOR, np.float32)).astype(np.uint8)
    img = img[::-1]  # north up
    wx, wy = world.extent
    w_px, h_px = max(1, int(round(wx * scale))), max(1, int(round(wy * scale)))
    img = cv2.resize(img, (w_px, h_px), interpolation=cv2.INTER_NEAREST)
    img = np.ascontiguousarray(img)
    valid = np.asarray(world.obj_valid)
    for k in np.flatnonzero(valid):
        x, y = np.asarray(world.obj_xy[k], np.float64)
        r = max(1, int(round(float(world.obj_radius[k]) * scale)))
        c = tuple(int(v) for v in np.asarray(world.obj_color[k]))
        cv2.circle(img, _px(x, y, scale, h_px), r, c, -1, cv2.LINE_AA)
        ring = (0, 0, 0) if bool(world.obj_target[k]) else (90, 90, 90)
        cv2.circle(img, _px(x, y, scale, h_px), r, ring, 2 if bool(world.obj_target[k]) else 1, cv2.LINE_AA)
    return img


def draw_robots(img: np.ndarray, world: World, poses, radius: float = 0.15, ranges=None, angles=None,
                scale: float = 60.0, color=(30, 90, 220)) -> np.ndarray:
    """Draw robots (poses (R, 3) or (3,), metres / radians) with heading marks and, if given, lidar
    beams (ranges (R, N) metres at beam angles (N,) radians) onto a copy of `img` from `draw_world`."""
    import cv2

    img = img.copy()
    h_px = img.shape[0]
    poses = np.asarray(poses, np.float64).reshape(-1, 3)
    if ranges is not None:
        ranges = np.asarray(ranges, np.float64).reshape(len(poses), -1)
        angles = np.asarray(angles, np.float64)
        for p, rr in zip(poses, ranges):
            for a, r in zip(angles, rr):
                e = (p[0] + r * np.cos(p[2] + a), p[1] + r * np.sin(p[2] + a))
                cv2.line(img, _px(p[0], p[1], scale, h_px), _px(*e, scale, h_px), (250, 170, 0), 1, cv2.LINE_AA)
                cv2.circle(img, _px(*e, scale, h_px), 2, (230, 80, 0), -1)
    for p in poses:
        c = _px(p[0], p[1], scale, h_px)
        cv2.circle(img, c, max(2, int(round(radius * scale))), color, -1, cv2.LINE_AA)
        tip = _px(p[0] + radius * np.cos(p[2]), p[1] + radius * np.sin(p[2]), scale, h_px)
        cv2.line(img, c, tip, (255, 255, 255), 2, cv2.LINE_AA)
    return img


def save_png(img: np.ndarray, path: str | os.PathLike) -> str:
    """Write an RGB uint8 image as PNG; returns the path. Raises OSError if it cannot be written."""
    import cv2

    path = os.fspath(path)
    d = os.path.dirname(path)
    if d:
        os.makedirs(d, exist_ok=True)
    try:
        ok = cv2.imwrite(path, np.ascontiguousarray(img[..., ::-1]))
    except cv2.error as e:
        raise OSError(f"could not write image {path}: {e}") from None
    if not ok:
        raise OSError(f"could not write image {path}")
    return path


def save_video(frames: list[np.ndarray], path: str | os.PathLike, fps: float = 10.0) -> str:
    """Write RGB uint8 frames as an animated GIF (Pillow) or MP4 (opencv), by the path's suffix.

    In a GIF, identical consecutive frames are stored once and shown for their summed duration."""
    path = os.fspath(path)
    if not frames:
        raise ValueError("save_video: no frames")
    if not fps > 0:
        raise ValueError(f"save_video: fps must be > 0, got {fps}")
    d = os.path.dirname(path)
    if d:
        os.makedirs(d, exist_ok=True)
    ext = os.path.splitext(path)[1].lower()
    if ext == ".gif":
        from PIL import Image

        ims = [Image.fromarray(f) for f in frames]
        ims[0].save(path, save_all=True, append_images=ims[1:], duration=int(1000 / fps), loop=0)
    elif ext == ".mp4":
        import cv2

        h, w = frames[0].shape[:2]
        fourcc = cv2.VideoWriter_fourcc(*"mp4v")  # type: ignore[attr-defined]  # missing from cv2's stubs
        vw = cv2.VideoWriter(path, fourcc, fps, (w, h))
        if not vw.isOpened():
            raise OSError(f"opencv cannot write MP4 to {path}")
        for f in frames:
            vw.write(np.ascontiguousarray(f[..., ::-1]))
        vw.release()
    else:
        raise ValueError(f"save_video: unsupported suffix {ext!r} (use .gif or .mp4)")
    return path


def episode_frames(env, key, steps: int = 100, policy=None, scale: float = 60.0) -> tuple[list[np.ndarray], dict]:
    """Roll out `env` (an unbatched env with the viewer hooks of the env contract: `world(ps)`,
    `viewer_pose(ps)` (3,), `viewer_beams(ps)` -> (angles (N,), ranges (N,)) and `viewer_radius`
    metres) for `steps` steps from `key` and draw each step: the world, the robot at its pose and
    its beams. policy(obs, key) -> action; default uniform random in [-1, 1]. The rollout is one
    jitted `lax.scan` that keeps only what is drawn; drawing happens afterwards on the host. Returns
    (frames, summary metrics: steps, return, success, collisions; a metric the env lacks counts 0)."""
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    if policy is None:
        def policy(obs, k):
            return jax.random.uniform(k, (env.action_size,), minval=-1.0, maxval=1.0)

    k0, kp = jax.random.split(key)

    def view(ps):
        return env.viewer_pose(ps), env.viewer_beams(ps)[1]

    def summary_metrics(s):
        zero = jnp.zeros((), jnp.float32)
        return {k: s.metrics.get(k, zero) for k in ("success", "collision")}

    @jax.jit
    def rollout(k0, kp):
        s0 = env.reset(k0)

        def f(s, k):
            s2 = env.step(s, policy(s.obs, k))
            return s2, (view(s2.pipeline_state), s2.done, s2.reward, summary_metrics(s2))

        _, traj = jax.lax.scan(f, s0, jax.random.split(kp, steps))
        return s0.pipeline_state, traj

    ps0, ((poses, ranges), done, reward, metrics) = rollout(k0, kp)
    pose0, ranges0 = view(ps0)
    done = np.asarray(done)
    n = int(np.argmax(done) + 1) if done.any() else steps
    world = env.world(ps0)
    base = draw_world(world, scale)
    radius = float(env.viewer_radius)
    angles = np.asarray(env.viewer_beams(ps0)[0])
    beams = angles.size > 0
    frames = [draw_robots(base, world, np.asarray(pose0), radius, np.asarray(ranges0) if beams else None,
                          angles if beams else None, scale)]
    for t in range(n):
        frames.append(draw_robots(base, world, np.asarray(poses[t]), radius,
                                  np.asarray(ranges[t]) if beams else None, angles if beams else None, scale))
    summary = {"steps": n, "return": float(np.asarray(reward)[:n].sum()),
               "success": float(np.asarray(metrics["success"])[:n].max()),
               "collisions": float(np.asarray(metrics["collision"])[:n].sum())}
    return frames, summary

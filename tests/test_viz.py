"""Top-down viewer: draw_world / draw_robots pixels, PNG / GIF / MP4 writers, episode_frames.

Pixel expectations are computed here from the grid contract (cell (i, j) is x in [j*res, (j+1)*res],
y in [i*res, (i+1)*res]; the image is north up, so row i = 0 is at the bottom) and from the
colours / shading formula documented in `jaxrobot.viz.topdown`, not from its helpers.
"""
from __future__ import annotations

import math

import cv2
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct
from PIL import Image

import jaxrobot as jr
from jaxrobot.viz import draw_robots, draw_world, episode_frames, save_png, save_video
from jaxrobot.viz.topdown import FLOOR

ROBOT = (30, 90, 220)  # draw_robots' default body colour
WHITE = (255, 255, 255)  # heading mark
BEAM = (250, 170, 0)  # beam line (anti-aliased)
BEAM_END = (230, 80, 0)  # beam end point disc (not anti-aliased)


# --------------------------------------------------------------------------------------------------
# A small world with known cells: 4 rows (y) x 5 columns (x), 0.5 m cells, drawn at 20 px/m, so every
# cell is a 10 x 10 pixel block and the image is 50 px wide, 40 px tall.

RES, SCALE, CELL_PX = 0.5, 20.0, 10
H, W = 4, 5
# (i, j) -> (colour, height metres)
SOLID = {
    (0, 0): ((200, 40, 40), 2.5),  # bottom-left in the image (south-west in the world)
    (0, 4): ((40, 200, 40), 1.0),  # bottom-right, lower block -> darker shade
    (3, 1): ((40, 40, 200), 5.0),  # top row; taller than 2.5 m -> shade clipped at 1
    (2, 3): ((250, 250, 10), 0.25),  # very low block
}


def shade(height):
    """The documented shading: colour * (0.55 + 0.45 * clip(height / 2.5, 0, 1))."""
    return 0.55 + 0.45 * min(max(height / 2.5, 0.0), 1.0)


def small_world():
    occ = np.zeros((H, W), bool)
    hts = np.zeros((H, W))
    # free cells get a loud colour: the floor must not take it
    cols = np.full((H, W, 3), (0, 0, 0), np.uint8)
    for (i, j), (c, h) in SOLID.items():
        occ[i, j] = True
        hts[i, j] = h
        cols[i, j] = c
    return jr.worlds.from_grid(occ, RES, heights=hts, colors=cols)


def cell_block(img, i, j, cell_px=CELL_PX):
    """The pixel block of cell (i, j) in a north-up image with `cell_px` pixels per cell."""
    h_px = img.shape[0]
    r1 = h_px - i * cell_px  # exclusive bottom row of the block
    return img[r1 - cell_px:r1, j * cell_px:(j + 1) * cell_px]


def pixel_of(x, y, scale, h_px):
    """(row, col) of the pixel that contains world point (x, y) metres, north up."""
    return int(math.floor(h_px - y * scale)), int(math.floor(x * scale))


def test_draw_world_size_dtype_and_default_scale():
    w = small_world()
    img = draw_world(w, SCALE)
    assert img.dtype == np.uint8 and img.shape == (40, 50, 3)
    # extent * scale, rounded, for a scale that does not divide evenly: 2.5 m * 12.3 = 30.75, 2 m -> 24.6
    img = draw_world(w, 12.3)
    assert img.shape == (25, 31, 3)
    # default scale 60 px/m: 2.5 m x 2 m -> 150 x 120
    assert draw_world(w).shape == (120, 150, 3)


def test_draw_world_cell_colours_shading_and_north_up():
    w = small_world()
    img = draw_world(w, SCALE)
    for i in range(H):
        for j in range(W):
            block = cell_block(img, i, j).reshape(-1, 3).astype(int)
            # nearest-neighbour upscaling: each cell is one uniform block
            assert (block == block[0]).all(), f"cell ({i}, {j}) block is not uniform"
            if (i, j) in SOLID:
                c, h = SOLID[(i, j)]
                want = np.asarray(c, float) * shade(h)
                assert np.abs(block[0] - want).max() <= 1.0, f"cell ({i}, {j}): got {block[0]}, want {want}"
            else:
                assert tuple(block[0]) == FLOOR, f"free cell ({i}, {j}) is {block[0]}, not the floor"
    # spelled out: the south-west cell (0, 0) is the bottom-left block of the image, cell (3, 1) of the
    # top row is near the top-left, and the top-left block (3, 0) is floor
    assert tuple(img[35, 5]) == (200, 40, 40)
    assert tuple(img[5, 15]) == (40, 40, 200)
    assert tuple(img[5, 5]) == FLOOR
    assert np.abs(img[35, 45].astype(float) - np.array([40, 200, 40]) * 0.73).max() <= 1  # 1 m tall: x0.73
    # the image of the vertically flipped grid is the vertically flipped image
    occ = np.asarray(w.occupancy)[::-1]
    flipped = jr.worlds.from_grid(occ, RES, heights=np.asarray(w.heights)[::-1], colors=np.asarray(w.colors)[::-1])
    assert np.array_equal(draw_world(flipped, SCALE), img[::-1])


def test_draw_world_all_free_is_floor():
    w = jr.worlds.from_grid(np.zeros((3, 7), bool), 0.1)
    img = draw_world(w, 30.0)
    assert img.shape == (9, 21, 3)
    assert (img.reshape(-1, 3) == np.asarray(FLOOR)).all()


def test_draw_world_object_discs():
    w = small_world()
    # cell (1, 2) centre is (1.25, 0.75); cell (3, 3) centre is (1.75, 1.75); both cells are free
    w = jr.worlds.add_objects(w, [[1.25, 0.75], [1.75, 1.75]], [0.2, 0.2], [0.5, 0.5],
                              [(250, 200, 10), (220, 30, 30)], is_target=[False, True])
    scale = 40.0  # 20 px cells, object radius 8 px
    img = draw_world(w, scale)
    assert img.shape == (80, 100, 3)
    h_px = img.shape[0]
    for (x, y), c in [((1.25, 0.75), (250, 200, 10)), ((1.75, 1.75), (220, 30, 30))]:
        r, col = pixel_of(x, y, scale, h_px)
        # the centre is on a pixel corner: the 4 x 4 pixels around it are the disc's colour
        for dr in (-2, -1, 0, 1):
            for dc in (-2, -1, 0, 1):
                assert tuple(img[r + dr, col + dc]) == c, f"object at {(x, y)}: pixel {(r + dr, col + dc)}"
    # the disc of radius 0.2 m stays inside its 0.5 m cell: the cell's corners are still floor
    for (i, j) in [(1, 2), (3, 3)]:
        b = cell_block(img, i, j, 20)
        assert all(tuple(b[a, z]) == FLOOR for a in (0, -1) for z in (0, -1))
    # north up: nothing object-coloured at the mirrored place (y -> 2 - y) of the first object
    r, col = pixel_of(1.25, 2.0 - 0.75, scale, h_px)
    assert tuple(img[r, col]) == FLOOR
    # the target is ringed in black (width 2), the other object in grey (width 1): look 8 px east
    rt, ct = pixel_of(1.75, 1.75, scale, h_px)
    assert img[rt, ct + 8].max() < 60, img[rt, ct + 8]
    ro, co = pixel_of(1.25, 0.75, scale, h_px)
    ring = img[ro, co + 6:co + 11].astype(int)
    assert ((np.abs(ring - 90) <= 30).all(axis=1)).any(), ring
    assert not (ring < 60).all(axis=1).any(), ring  # grey, not black
    # invalid (padding) object slots are not drawn
    padded = jr.worlds.pad_world(small_world(), max_objects=3)
    assert np.array_equal(draw_world(padded, SCALE), draw_world(small_world(), SCALE))


def test_draw_robots_beam_end_points():
    w = jr.worlds.from_grid(np.zeros((H, W), bool), RES)
    base = draw_world(w, SCALE)
    h_px = base.shape[0]
    pose = (1.0, 1.0, 0.0)
    angles = np.array([0.0, np.pi / 2, np.pi])
    ranges = np.array([0.8, 0.9, 0.55])
    img = draw_robots(base, w, pose, 0.3, ranges=ranges, angles=angles, scale=SCALE)
    assert np.array_equal(base, draw_world(w, SCALE)), "draw_robots must not modify its input"
    ends = [(pose[0] + r * np.cos(a), pose[1] + r * np.sin(a)) for a, r in zip(angles, ranges)]
    # ends at (1.8, 1.0), (1.0, 1.9), (0.45, 1.0)
    for e in ends:
        r, c = pixel_of(*e, SCALE, h_px)
        assert tuple(img[r, c]) == BEAM_END, f"beam end {e} at pixel {(r, c)} is {img[r, c]}"
    # north up: the beam at +90 deg goes up the image; nothing at its mirror image below the robot
    r, c = pixel_of(1.0, 1.0 - 0.9, SCALE, h_px)
    assert tuple(img[r, c]) == FLOOR
    assert pixel_of(1.0, 1.9, SCALE, h_px)[0] == 2  # 0.1 m below the top edge
    # midway along the east beam the pixel is beam-coloured (anti-aliased), not floor
    r, c = pixel_of(1.4, 1.0, SCALE, h_px)
    px = img[r, c].astype(float)
    assert np.abs(px - BEAM).sum() < np.abs(px - FLOOR).sum(), px
    # the body: 0.3 m * 20 = 6 px radius; 3-4 px behind the centre (opposite the heading) is body,
    # 2-4 px ahead is the white heading mark (towards +x), above and below the centre is body
    r0, c0 = pixel_of(*pose[:2], SCALE, h_px)
    assert [tuple(img[r0, c0 - k]) for k in (3, 4)] == [ROBOT] * 2
    assert [tuple(img[r0, c0 + k]) for k in (2, 3, 4)] == [WHITE] * 3
    assert tuple(img[r0 - 4, c0]) == ROBOT and tuple(img[r0 + 4, c0]) == ROBOT
    # the body covers the beams' start: no beam colour within 4 px of the centre
    assert not (img[r0 - 3:r0 + 4, c0 - 3:c0 + 4] == BEAM).all(-1).any()
    # three end discs of radius 2 px (13 pixels each) were drawn, nothing else in that colour
    n_end = int((img.reshape(-1, 3) == BEAM_END).all(-1).sum())
    assert n_end == 3 * 13, n_end


def test_draw_robots_several_robots_with_beams():
    w = jr.worlds.from_grid(np.zeros((H, W), bool), RES)
    base = draw_world(w, SCALE)
    h_px = base.shape[0]
    poses = np.array([[0.5, 0.5, 0.0], [2.0, 1.5, np.pi / 2]])
    ranges = np.array([[0.7], [0.4]])
    img = draw_robots(base, w, poses, 0.25, ranges=ranges, angles=[0.0], scale=SCALE, color=(10, 200, 10))
    for (x, y, th), (rng,) in zip(poses, ranges):
        r, c = pixel_of(x + rng * np.cos(th), y + rng * np.sin(th), SCALE, h_px)
        assert tuple(img[r, c]) == BEAM_END
        # custom body colour, 0.25 m * 20 = 5 px radius: 3 px behind the centre
        r0, c0 = pixel_of(x - 0.15 * np.cos(th), y - 0.15 * np.sin(th), SCALE, h_px)
        assert tuple(img[r0, c0]) == (10, 200, 10)
    # without ranges, no beams
    img2 = draw_robots(base, w, poses, 0.25, scale=SCALE)
    assert not (img2.reshape(-1, 3) == BEAM_END).all(-1).any()


# --------------------------------------------------------------------------------------------------
# Writers


def rgb_test_image(h=7, w=9):
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    img[0, 0] = (255, 0, 0)  # pure red, top-left
    img[0, 1] = (0, 0, 255)  # pure blue
    return img


def test_save_png_round_trip_rgb_order(tmp_path):
    img = rgb_test_image()
    p = save_png(img, tmp_path / "sub" / "dir" / "a.png")  # creates the directories
    assert isinstance(p, str) and p.endswith("a.png")
    bgr = cv2.imread(p, cv2.IMREAD_COLOR)
    assert bgr is not None and bgr.shape == img.shape
    assert np.array_equal(bgr[..., ::-1], img)
    assert tuple(bgr[0, 0]) == (0, 0, 255)  # red is the last channel in opencv's BGR
    with Image.open(p) as im:
        assert im.mode == "RGB" and np.array_equal(np.asarray(im), img)
    # a drawn world survives the round trip exactly
    world_img = draw_world(small_world(), SCALE)
    q = save_png(world_img, tmp_path / "w.png")
    assert np.array_equal(cv2.imread(q)[..., ::-1], world_img)


def test_save_png_cannot_write_raises_oserror(tmp_path):
    (tmp_path / "d.png").mkdir()  # a directory where the file should go
    with pytest.raises(OSError):
        save_png(rgb_test_image(), tmp_path / "d.png")


def test_save_png_unsupported_suffix_raises_oserror(tmp_path):
    # documented: "Raises OSError if it cannot be written"; opencv has no writer for .foo
    with pytest.raises(OSError):
        save_png(rgb_test_image(), tmp_path / "a.foo")


def distinct_frames(n=4, h=24, w=32):
    out = []
    for k in range(n):
        f = np.zeros((h, w, 3), np.uint8)
        f[..., k % 3] = 60 + 60 * k  # a different solid colour per frame
        f[2:6, 2 + 5 * k:6 + 5 * k] = 255  # a moving white square
        out.append(f)
    return out


def test_save_video_gif(tmp_path):
    frames = distinct_frames()
    p = save_video(frames, tmp_path / "v" / "a.gif", fps=5)
    assert isinstance(p, str)
    with Image.open(p) as im:
        assert im.format == "GIF" and im.n_frames == len(frames)
        assert im.size == (32, 24)
        for k, f in enumerate(frames):
            im.seek(k)
            assert im.info["duration"] == 200  # 1000 / fps ms
            got = np.asarray(im.convert("RGB"))
            # few colours per frame: the palette holds them exactly
            assert np.array_equal(got, f), f"frame {k}"
        assert im.info.get("loop") == 0


def test_save_video_gif_keeps_the_timing_of_repeated_frames(tmp_path):
    # Pillow merges identical consecutive frames into one shown twice as long: the GIF must still play
    # for len(frames) / fps seconds and end on the last frame
    a, b = distinct_frames(2)
    p = save_video([a, a, b], tmp_path / "r.gif", fps=10)
    with Image.open(p) as im:
        total = 0
        for k in range(im.n_frames):
            im.seek(k)
            total += im.info["duration"]
        assert total == 300
        assert np.array_equal(np.asarray(im.convert("RGB")), b)


def _mp4_writable(tmp_path) -> bool:
    vw = cv2.VideoWriter(str(tmp_path / "probe.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 10.0, (16, 16))
    ok = vw.isOpened()
    vw.release()
    return ok


def test_save_video_mp4(tmp_path):
    if not _mp4_writable(tmp_path):
        pytest.skip("opencv cannot write mp4v here")
    frames = []
    for k, c in enumerate([(255, 0, 0), (0, 255, 0), (0, 0, 255), (255, 255, 0), (0, 0, 0)]):
        frames.append(np.full((48, 64, 3), c, np.uint8))
    p = save_video(frames, tmp_path / "m" / "a.mp4", fps=10)
    cap = cv2.VideoCapture(p)
    assert cap.isOpened()
    got = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        got.append(f)
    cap.release()
    assert len(got) == len(frames)
    assert got[0].shape == (48, 64, 3)
    for f_bgr, f in zip(got, frames):
        # lossy, but solid colours come back close, in RGB order once BGR is flipped
        assert np.abs(f_bgr[..., ::-1].astype(int) - f).mean() < 12


def test_save_video_errors(tmp_path):
    with pytest.raises(ValueError, match="no frames"):
        save_video([], tmp_path / "a.gif")
    with pytest.raises(ValueError, match=r"\.avi"):
        save_video(distinct_frames(2), tmp_path / "a.avi")
    with pytest.raises(ValueError, match="unsupported suffix"):
        save_video(distinct_frames(2), tmp_path / "noext")
    assert not (tmp_path / "a.avi").exists() and not (tmp_path / "a.gif").exists()


# --------------------------------------------------------------------------------------------------
# episode_frames on the real TMazeSearch (one jitted rollout, compiled once for the module)

STEPS = 15
KEY = jax.random.PRNGKey(3)


@pytest.fixture(scope="module")
def tmaze():
    env = jr.make("TMazeSearch")
    frames, summary = episode_frames(env, KEY, STEPS)
    return env, frames, summary


@pytest.mark.slow
def test_episode_frames_count_and_summary(tmaze):
    env, frames, summary = tmaze
    assert set(summary) == {"steps", "return", "success", "collisions"}
    # the target is >= 1.7 m sideways from the stem, the stem is 4 m long and the robot covers at most
    # 0.05 m a step: it cannot succeed within 15 steps, so the episode runs all of them
    assert summary["steps"] == STEPS
    assert len(frames) == summary["steps"] + 1
    assert summary["success"] == 0.0
    # no target reached: the return is the exploration and detection terms minus the step penalty
    assert -env.config.step_penalty * STEPS - 1e-6 <= summary["return"] <= 1.0
    assert 0 <= summary["collisions"] <= STEPS and float(summary["collisions"]).is_integer()
    wx, wy = env.bank.world(0).extent
    shape = (round(wy * 60), round(wx * 60), 3)
    assert shape == (312, 372, 3)
    for f in frames:
        assert f.dtype == np.uint8 and f.shape == shape
    # the robot moves under the random policy: the frames are not all the same
    assert not np.array_equal(frames[0], frames[-1])


def test_episode_frames_first_frame_is_reset_pose(tmaze):
    env, frames, _ = tmaze
    k0, _ = jax.random.split(KEY)
    s0 = jax.jit(env.reset)(k0)
    ps = s0.pipeline_state
    pose = np.asarray(ps.robot.pose, np.float64)
    world = env.world(ps)
    # the T-maze start: stem centre x = 3.1 m, 0.6 m from the south edge, facing north (jitter 0.1 m, 0.2 rad)
    assert abs(pose[0] - 3.1) <= 0.1 + 1e-6 and abs(pose[1] - 0.6) <= 0.1 + 1e-6
    assert abs(pose[2] - np.pi / 2) <= 0.2 + 1e-6
    f0 = frames[0]
    h_px = f0.shape[0]
    rad = env.config.robot_radius  # 0.15 m = 9 px
    # body pixels behind the centre (away from the heading mark) at the reset pose
    for back in (0.3, 0.6):
        x, y = pose[0] - back * rad * np.cos(pose[2]), pose[1] - back * rad * np.sin(pose[2])
        r, c = pixel_of(x, y, 60.0, h_px)
        assert tuple(f0[r, c]) == ROBOT, f"no robot body at {back} radius behind the reset pose"
    # ... and not at the mirrored (south-up) place
    r, c = pixel_of(pose[0], world.extent[1] - pose[1], 60.0, h_px)
    assert tuple(f0[r, c]) != ROBOT
    # the body's pixels are centred on the reset pose (to about a pixel)
    rr, cc = np.nonzero((f0 == ROBOT).all(-1) | (f0 == WHITE).all(-1))
    near = (np.abs(rr - (h_px - pose[1] * 60)) < 12) & (np.abs(cc - pose[0] * 60) < 12)
    assert abs(rr[near].mean() + 0.5 - (h_px - pose[1] * 60)) < 1.5
    assert abs(cc[near].mean() + 0.5 - pose[0] * 60) < 1.5
    # the whole first frame is the drawing of the reset state (ranges from the reset scan)
    want = draw_robots(draw_world(world, 60.0), world, pose, rad, np.asarray(ps.ranges), np.asarray(env.angles), 60.0)
    diff = np.any(want != f0, axis=-1)
    assert diff.mean() < 1e-3, f"{diff.sum()} pixels differ from a drawing of the reset state"
    # the world is drawn: the red target disc and the wall colour
    tx, ty = np.asarray(world.obj_xy[0], np.float64)
    r, c = pixel_of(tx, ty, 60.0, h_px)
    assert tuple(f0[r, c]) == (220, 30, 30)
    assert tuple(f0[h_px - 1, 0]) == (200, 200, 200)  # south-west corner cell is wall


def test_episode_frames_rejects_no_steps(tmaze):
    env, _, _ = tmaze
    with pytest.raises(ValueError, match="steps"):
        episode_frames(env, KEY, 0)


# --------------------------------------------------------------------------------------------------
# episode_frames' truncation at `done` and summary arithmetic, on a tiny fake env (fast to compile)


@struct.dataclass
class _Robot:
    pose: jax.Array


@struct.dataclass
class _PS:
    robot: _Robot
    ranges: jax.Array
    t: jax.Array


@struct.dataclass
class _State:
    pipeline_state: _PS
    obs: jax.Array
    reward: jax.Array
    done: jax.Array
    metrics: dict


@struct.dataclass
class _Cfg:
    robot_radius: float = 0.1


class FakeEnv:
    """x moves by 0.1 * action[0] per step; reward at step t is t; done from step `done_at` on;
    collision on even steps."""

    action_size = 2

    def __init__(self, done_at):
        self.done_at = done_at
        self.config = _Cfg()
        self.angles = jnp.array([0.0])
        self._world = jr.worlds.from_grid(np.zeros((10, 20), bool), 0.1)  # 2 m x 1 m

    def world(self, ps):
        return self._world

    # the viewer hooks of the env contract
    viewer_radius = 0.1

    def viewer_pose(self, ps):
        return ps.robot.pose

    def viewer_beams(self, ps):
        return self.angles, ps.ranges

    def _state(self, ps, reward, done, coll):
        return _State(pipeline_state=ps, obs=jnp.zeros(3), reward=jnp.float32(reward), done=jnp.float32(done),
                      metrics={"success": jnp.float32(done), "collision": jnp.float32(coll)})

    def reset(self, key):
        ps = _PS(robot=_Robot(pose=jnp.array([0.3, 0.5, 0.0])), ranges=jnp.array([0.2]), t=jnp.int32(0))
        return self._state(ps, 0.0, 0.0, 0.0)

    def step(self, s, action):
        t = s.pipeline_state.t + 1
        pose = s.pipeline_state.robot.pose + jnp.array([0.1, 0.0, 0.0]) * action[0]
        ps = _PS(robot=_Robot(pose=pose), ranges=s.pipeline_state.ranges, t=t)
        return self._state(ps, t.astype(jnp.float32), t >= self.done_at, (t % 2) == 0)


def robot_col(frame):
    rr, cc = np.nonzero((frame == ROBOT).all(-1) | (frame == WHITE).all(-1))
    return cc.mean() + 0.5


def test_episode_frames_stops_at_done_and_sums(tmp_path):
    env = FakeEnv(done_at=3)
    frames, summary = episode_frames(env, jax.random.PRNGKey(0), steps=10, policy=lambda obs, k: jnp.ones(2),
                                     scale=50.0)
    # done at step 3: reset frame + 3 steps
    assert summary["steps"] == 3 and len(frames) == 4
    assert summary["return"] == pytest.approx(1 + 2 + 3)
    assert summary["success"] == 1.0
    assert summary["collisions"] == 1.0  # step 2 only
    assert frames[0].shape == (50, 100, 3)
    # the policy's action moves the robot 0.1 m = 5 px east per frame, from x = 0.3 m
    cols = [robot_col(f) for f in frames]
    assert np.allclose(cols, [15 + 5 * k for k in range(4)], atol=1.0), cols


def test_episode_frames_never_done_runs_all_steps():
    env = FakeEnv(done_at=100)
    frames, summary = episode_frames(env, jax.random.PRNGKey(0), steps=4, policy=lambda obs, k: jnp.zeros(2))
    assert summary == {"steps": 4, "return": pytest.approx(10.0), "success": 0.0, "collisions": 2.0}
    assert len(frames) == 5
    # zero action: the robot stays at the reset pose in every frame
    assert all(np.array_equal(f, frames[0]) for f in frames)


# --------------------------------------------------------------------------------------------------
# video and `jaxrobot render` for every registered env, through the env contract's viewer hooks


@pytest.mark.slow
@pytest.mark.parametrize("name", jr.envs.registered())
def test_episode_frames_and_render_cli_for_every_env(name, contract_env, tmp_path, capsys):
    from conftest import CONTRACT_CONFIGS

    from jaxrobot import cli

    env = contract_env(name)
    key = jax.random.PRNGKey(5)
    frames, summary = episode_frames(env, key, 3, scale=20.0)
    assert 1 <= summary["steps"] <= 3 and len(frames) == summary["steps"] + 1
    # the first frame is the drawing of the reset state from the viewer hooks, drawn independently
    k0, _ = jax.random.split(key)
    ps = jax.jit(env.reset)(k0).pipeline_state
    world = env.world(ps)
    wx, wy = world.extent
    assert frames[0].shape == (max(1, round(wy * 20)), max(1, round(wx * 20)), 3)
    angles, ranges = (np.asarray(x) for x in env.viewer_beams(ps))
    want = draw_robots(draw_world(world, 20.0), world, np.asarray(env.viewer_pose(ps)), env.viewer_radius,
                       ranges if angles.size else None, angles if angles.size else None, 20.0)
    assert np.mean(np.any(want != frames[0], -1)) < 1e-3
    # the robot is drawn where viewer_pose says
    x, y, _ = np.asarray(env.viewer_pose(ps), np.float64)
    r, c = pixel_of(x, y, 20.0, frames[0].shape[0])
    assert tuple(frames[0][r, c]) in (ROBOT, WHITE)
    # jaxrobot render, at the same small config
    sets = [f"--set={k}={v}" for k, v in CONTRACT_CONFIGS.get(name, {}).items()]
    out = tmp_path / "ep.gif"
    assert cli.main(["render", "--env", name, "--steps", "2", "--out", str(out)] + sets) == 0
    assert out.is_file() and (tmp_path / "ep.png").is_file()
    assert name in capsys.readouterr().out

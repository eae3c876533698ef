"""Command line: `jaxrobot render | world | envs`, run in-process through `jaxrobot.cli.main`
(plus one real subprocess). Error cases must exit with a message naming the offending key / path."""
from __future__ import annotations

import re
import subprocess
import sys

import cv2
import jax
import numpy as np
import pytest
from PIL import Image

import jaxrobot as jr
from jaxrobot import cli


def exit_message(argv) -> str:
    """Run main(argv), expect SystemExit with a message (not a bare status), return the message."""
    with pytest.raises(SystemExit) as e:
        cli.main(argv)
    code = e.value.code
    assert isinstance(code, str), f"expected an error message, got exit status {code!r}"
    return code


@pytest.fixture
def spy(monkeypatch):
    """Record the env, steps, frames and summary that `render` produces (still running the real rollout)."""
    calls = []
    real = jr.viz.episode_frames

    def wrapped(env, key, steps=100, policy=None, scale=60.0):
        frames, summary = real(env, key, steps, policy=policy, scale=scale)
        calls.append(dict(env=env, key=np.asarray(key), steps=steps, scale=scale, frames=frames, summary=summary))
        return frames, summary

    monkeypatch.setattr(jr.viz, "episode_frames", wrapped)
    return calls


def read_png_rgb(path):
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert bgr is not None, f"cannot read {path}"
    return bgr[..., ::-1]


# --------------------------------------------------------------------------------------------------
# render


@pytest.mark.slow
def test_render_writes_gif_png_and_summary(tmp_path, spy, capsys):
    out = tmp_path / "tmp" / "ep.gif"
    assert cli.main(["render", "--steps", "5", "--out", str(out)]) == 0
    (call,) = spy
    frames, summary = call["frames"], call["summary"]
    # the packaged render.yaml: TMazeSearch, seed 0, 60 px/m, 10 fps
    assert call["steps"] == 5 and call["scale"] == 60.0
    assert np.array_equal(call["key"], np.asarray(jax.random.PRNGKey(0)))
    assert call["env"].config == jr.envs.default_config("TMazeSearch")
    assert summary["steps"] == 5 and len(frames) == 6  # cannot reach the target in 5 steps
    png = tmp_path / "tmp" / "ep.png"
    assert out.is_file() and png.is_file()
    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames == len(frames)
        assert im.size == (372, 312)  # T-maze 6.2 m x 5.2 m at 60 px/m
        assert im.info["duration"] == 100
    # the PNG is the last frame, RGB order intact
    assert np.array_equal(read_png_rgb(png), frames[-1])
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0] == (f"TMazeSearch: 5 steps, return {summary['return']:.3f}, success 0, "
                        f"collisions {summary['collisions']:.0f}")
    assert re.fullmatch(r"TMazeSearch: 5 steps, return -?\d+\.\d{3}, success 0, collisions [0-5]", lines[0]), lines[0]
    assert lines[1] == f"wrote {out} (6 frames) and {png}"


@pytest.mark.slow
def test_render_set_and_config_file(tmp_path, spy, capsys):
    cfg = tmp_path / "r.yaml"
    cfg.write_text("env: TMazeSearch\nsteps: 3\nseed: 7\nscale: 30\nfps: 5\n"
                   "overrides: {lidar_max_range: 5.0, max_speed: 0.4}\n")
    out = tmp_path / "e.gif"
    assert cli.main(["render", "--config", str(cfg), "--steps", "4", "--out", str(out),
                     "--set", "lidar_max_range=6.0"]) == 0
    (call,) = spy
    c = call["env"].config
    assert c.lidar_max_range == 6.0 and isinstance(c.lidar_max_range, float)  # --set beats the file
    assert c.max_speed == 0.4  # the file's other overrides still apply
    assert call["steps"] == 4  # --steps beats the file
    assert call["scale"] == 30.0
    assert np.array_equal(call["key"], np.asarray(jax.random.PRNGKey(7)))
    assert len(call["frames"]) == 5
    with Image.open(out) as im:
        assert im.size == (186, 156) and im.n_frames == 5 and im.info["duration"] == 200
    assert "TMazeSearch: 4 steps" in capsys.readouterr().out


def test_render_unknown_set_key(tmp_path, spy):
    msg = exit_message(["render", "--steps", "2", "--out", str(tmp_path / "a.gif"), "--set", "no_such_key=1"])
    assert "no_such_key" in msg
    assert not spy and not (tmp_path / "a.gif").exists()


def test_render_set_without_equals(tmp_path, spy):
    msg = exit_message(["render", "--out", str(tmp_path / "a.gif"), "--set", "lidar_max_range"])
    assert "lidar_max_range" in msg and "key=value" in msg
    assert not spy


def test_render_unknown_env(tmp_path, spy):
    msg = exit_message(["render", "--env", "NoSuchEnv", "--out", str(tmp_path / "a.gif")])
    assert "NoSuchEnv" in msg and "TMazeSearch" in msg  # lists the registered ones
    assert not spy


def test_render_config_unknown_key(tmp_path, spy):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("steps: 3\nstpes: 4\n")
    msg = exit_message(["render", "--config", str(cfg)])
    assert "stpes" in msg
    assert not spy


def test_render_config_missing_file(tmp_path, spy):
    path = tmp_path / "nope" / "missing.yaml"
    msg = exit_message(["render", "--config", str(path)])
    assert str(path) in msg
    assert not spy


def test_render_config_invalid_yaml(tmp_path, spy):
    cfg = tmp_path / "broken.yaml"
    cfg.write_text("steps: [3\nseed: 0\n")
    msg = exit_message(["render", "--config", str(cfg)])
    assert str(cfg) in msg and "YAML" in msg
    assert not spy


def test_render_config_not_a_mapping(tmp_path, spy):
    cfg = tmp_path / "list.yaml"
    cfg.write_text("- steps\n- 3\n")
    msg = exit_message(["render", "--config", str(cfg)])
    assert str(cfg) in msg and "mapping" in msg
    assert not spy


def test_render_set_wrong_type_is_a_clean_error(tmp_path, spy):
    # a value of the wrong type should exit with an error naming the key, not a TypeError traceback
    msg = exit_message(["render", "--out", str(tmp_path / "a.gif"), "--set", "lidar_max_range=abc"])
    assert "lidar_max_range" in msg
    assert not spy


def test_render_bad_steps_is_a_clean_error(tmp_path):
    # like the other bad inputs, --steps 0 should exit with an error message, not a traceback
    msg = exit_message(["render", "--steps", "0", "--out", str(tmp_path / "a.gif")])
    assert "steps" in msg


def test_render_bad_out_suffix_is_a_clean_error(tmp_path, monkeypatch):
    # an unsupported --out suffix should exit with an error message naming it (ideally before the
    # rollout); the rollout is stubbed here to keep the test fast
    frame = np.zeros((8, 8, 3), np.uint8)
    monkeypatch.setattr(jr.viz, "episode_frames",
                        lambda env, key, steps, scale=60.0: ([frame, frame], {"steps": 1, "return": 0.0,
                                                                              "success": 0.0, "collisions": 0.0}))
    msg = exit_message(["render", "--steps", "1", "--out", str(tmp_path / "ep.avi")])
    assert ".avi" in msg


def test_main_requires_a_command(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main([])
    assert e.value.code == 2


# --------------------------------------------------------------------------------------------------
# world


def test_world_apartment_png(tmp_path, capsys):
    out = tmp_path / "w" / "apt.png"
    assert cli.main(["world", "apartment", "--seed", "2", "--out", str(out)]) == 0
    gen = jr.worlds.make_generator("apartment")
    world, starts = gen.make(2)
    assert world.extent == pytest.approx((8.8, 5.2))  # kitchen on
    img = read_png_rgb(out)
    assert img.shape == (208, 352, 3)  # 5.2 m x 8.8 m at the default 40 px/m
    # the picture is the seed-2 world with the robot at its first start pose
    want = jr.viz.draw_robots(jr.viz.draw_world(world, 40.0), world, starts[:1], gen.robot_radius, scale=40.0)
    assert np.array_equal(img, want)
    h, w = world.shape
    nb, no = int(world.box_valid.sum()), int(world.obj_valid.sum())
    assert capsys.readouterr().out.strip() == f"apartment seed 2: {h}x{w} cells, {nb} boxes, {no} objects; wrote {out}"
    # another seed gives another furniture layout
    cli.main(["world", "apartment", "--seed", "3", "--out", str(tmp_path / "apt3.png")])
    assert not np.array_equal(read_png_rgb(tmp_path / "apt3.png"), img)


def test_world_scale_and_set(tmp_path):
    out = tmp_path / "t.png"
    assert cli.main(["world", "t_maze", "--scale", "10", "--set", "stem=2.0", "--out", str(out)]) == 0
    # t_maze with a 2 m stem: 6.2 m x (0.2 + 2 + 1) m at 10 px/m
    assert read_png_rgb(out).shape == (32, 62, 3)


def test_world_unknown_name(tmp_path):
    msg = exit_message(["world", "nosuch", "--out", str(tmp_path / "n.png")])
    assert "nosuch" in msg and "apartment" in msg  # lists the known generators
    assert not (tmp_path / "n.png").exists()


def test_world_unknown_option(tmp_path):
    msg = exit_message(["world", "t_maze", "--set", "no_such_opt=1", "--out", str(tmp_path / "n.png")])
    assert "no_such_opt" in msg


# --------------------------------------------------------------------------------------------------
# envs


def test_envs_in_process(capsys):
    assert cli.main(["envs"]) == 0
    names = capsys.readouterr().out.split()
    assert names == jr.registered() and "TMazeSearch" in names


def test_envs_subprocess():
    p = subprocess.run([sys.executable, "-m", "jaxrobot.cli", "envs"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert "TMazeSearch" in p.stdout.splitlines()


def test_experiment_help_lists_every_experiment(capsys):
    from jaxrobot.experiments import EXPERIMENTS

    with pytest.raises(SystemExit):
        cli.main(["experiment", "--help"])
    flat = lambda text: re.sub(r"-\s+", "-", " ".join(text.split()))  # noqa: E731  (help lines wrap at hyphens)
    out = flat(capsys.readouterr().out)
    assert len(EXPERIMENTS) == 4
    for name in ("rliac", "rliac-ppo", "informed-search", "curious-george"):
        assert name in EXPERIMENTS and re.search(rf"(^|[\s|(,]){re.escape(name)}([\s|),]|$)", out), (name, out)
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    out = flat(capsys.readouterr().out)
    assert all(n in out for n in EXPERIMENTS), out

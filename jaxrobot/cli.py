"""Command line: `jaxrobot train | eval | experiment | render | world | envs`."""
from __future__ import annotations

import argparse
import dataclasses
import os
import sys

import jax

import jaxrobot as jr

from .agents.runner import RunError, eval_run, main_train
from .config import ConfigError, build, merge, parse_sets, read_mapping
from .experiments import EXPERIMENTS, run

RENDER_KEYS = {"env", "steps", "seed", "out", "scale", "fps", "overrides"}


@dataclasses.dataclass(frozen=True)
class RenderConfig:
    """Settings of `jaxrobot render` (the packaged `configs/render.yaml` holds the defaults)."""

    env: str = "TMazeSearch"  # registered environment
    steps: int = 200  # maximum steps
    seed: int = 0
    out: str = "out/episode.gif"  # .gif or .mp4; the last frame is also written as .png beside it
    scale: float = 60.0  # pixels per metre
    fps: float = 10.0
    overrides: dict = dataclasses.field(default_factory=dict)  # env config overrides

    def __post_init__(self):
        if self.steps < 1:
            raise ValueError(f"steps must be >= 1, got {self.steps}")
        if os.path.splitext(self.out)[1].lower() not in (".gif", ".mp4"):
            raise ValueError(f"--out must end in .gif or .mp4, got {self.out!r}")


def load_config(path: str | None, name: str) -> dict:
    """A YAML config (default: the packaged `configs/<name>.yaml`); errors name the file."""
    try:
        return read_mapping(path, name)[0]
    except ConfigError as e:
        raise SystemExit(f"error: {e}")


def _parse_set(items: list[str]) -> dict:
    """`--set key.sub=value` items as a nested mapping (`jaxrobot.config.parse_sets`)."""
    try:
        return parse_sets(items)
    except ConfigError as e:
        raise SystemExit(f"error: {e}")


def cmd_render(args) -> int:
    raw = load_config(args.config, "render")
    for k in ("env", "steps", "seed", "out"):
        v = getattr(args, k)
        if v is not None:
            raw[k] = v
    try:
        cfg = build(RenderConfig, raw, "render config")
    except ConfigError as e:
        raise SystemExit(f"error: {e}")
    overrides = merge(cfg.overrides, _parse_set(args.set))
    try:
        env = jr.make(cfg.env, **overrides)
    except (KeyError, ValueError) as e:
        raise SystemExit(f"error: {e.args[0] if e.args else e}")
    except TypeError as e:
        raise SystemExit(f"error: an override has a value of the wrong type ({sorted(overrides)}): {e}")
    frames, summary = jr.viz.episode_frames(env, jax.random.PRNGKey(cfg.seed), cfg.steps, scale=cfg.scale)
    out = cfg.out
    jr.viz.save_video(frames, out, fps=cfg.fps)
    png = os.path.splitext(out)[0] + ".png"
    jr.viz.save_png(frames[-1], png)
    print(f"{cfg.env}: {summary['steps']} steps, return {summary['return']:.3f}, "
          f"success {summary['success']:.0f}, collisions {summary['collisions']:.0f}")
    print(f"wrote {out} ({len(frames)} frames) and {png}")
    return 0


def cmd_world(args) -> int:
    if args.seed < 0:
        raise SystemExit(f"error: --seed must be >= 0, got {args.seed}")
    opts = _parse_set(args.set)
    try:
        gen = jr.worlds.make_generator(args.name, **opts)
        world, starts = gen.make(args.seed)
    except (KeyError, ValueError) as e:
        raise SystemExit(f"error: {e.args[0] if e.args else e}")
    except TypeError as e:
        raise SystemExit(f"error: a generator option has a value of the wrong type ({sorted(opts)}): {e}")
    img = jr.viz.draw_robots(jr.viz.draw_world(world, args.scale), world, starts[:1], gen.robot_radius,
                             scale=args.scale)
    out = args.out or f"out/{args.name}_{args.seed}.png"
    jr.viz.save_png(img, out)
    print(f"{args.name} seed {args.seed}: {world.shape[0]}x{world.shape[1]} cells, "
          f"{int(world.box_valid.sum())} boxes, {int(world.obj_valid.sum())} objects; wrote {out}")
    return 0


def cmd_envs(args) -> int:
    for n in jr.registered():
        print(n)
    return 0


def cmd_train(args) -> int:
    return main_train(args.config, args.out, args.set, args.resume)


def cmd_eval(args) -> int:
    try:
        eval_run(args.run, episodes=args.episodes, seed=args.seed)
    except (RunError, ValueError) as e:
        raise SystemExit(f"error: {e}")
    return 0


def cmd_experiment(args) -> int:
    try:
        return run(args.name, args.config, args.out, args.set)
    except ConfigError as e:
        raise SystemExit(f"error: {e}")


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `jaxrobot` console script."""
    p = argparse.ArgumentParser(prog="jaxrobot", description="jaxrobot: batched robot search simulator")
    sub = p.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("train", help="train PPO (default: TMazeSearch on the packaged slayo_tmaze.yaml)")
    t.add_argument("--config", help="YAML training config (default: the packaged slayo_tmaze.yaml)")
    t.add_argument("--out", help="run directory (new or empty; default runs/<timestamp>)")
    t.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value, dotted keys (e.g. ppo.learning_rate=1e-3)")
    t.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    t.set_defaults(fn=cmd_train)
    ev = sub.add_parser("eval", help="evaluate a run's last checkpoint on fresh episodes")
    ev.add_argument("--run", required=True, help="run directory written by `jaxrobot train`")
    ev.add_argument("--episodes", type=int, help="number of fresh episodes (default: the run's eval_episodes)")
    ev.add_argument("--seed", type=int, help="evaluation seed (default: the run's eval_seed + 1)")
    ev.set_defaults(fn=cmd_eval)
    x = sub.add_parser("experiment", help=f"run one of the papers' experiments ({', '.join(EXPERIMENTS)})")
    x.add_argument("name", help=" | ".join(EXPERIMENTS))
    x.add_argument("--config", help="YAML config (default: the experiment's CPU defaults)")
    x.add_argument("--out", help="output directory (new or empty; default runs/<name>-<timestamp>)")
    x.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config value")
    x.set_defaults(fn=cmd_experiment)
    r = sub.add_parser("render", help="render a random-policy episode as GIF/MP4 + PNG")
    r.add_argument("--config", help="YAML config (default: the packaged render.yaml)")
    r.add_argument("--env")
    r.add_argument("--steps", type=int)
    r.add_argument("--seed", type=int)
    r.add_argument("--out", help="output .gif or .mp4")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="env config override")
    r.set_defaults(fn=cmd_render)
    w = sub.add_parser("world", help="draw one world of a generator as PNG")
    w.add_argument("name", help="t_maze | office | apartment | rooms")
    w.add_argument("--seed", type=int, default=0)
    w.add_argument("--scale", type=float, default=40.0)
    w.add_argument("--out")
    w.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="generator option")
    w.set_defaults(fn=cmd_world)
    e = sub.add_parser("envs", help="list registered environments")
    e.set_defaults(fn=cmd_envs)
    args = p.parse_args(argv)
    return args.fn(args)


if __name__ == "__main__":
    sys.exit(main())

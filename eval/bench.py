"""Throughput benchmark: jaxrobot's exact lidar against MJX's `mjx.ray` and a plain-XLA baseline, side by
side in one run on one device, plus environment steps per second.

Scenes
  peer-grid        the 8 m x 6 m scene of /work/shared/bench/mjx_lidar_peer.py (its 24 boxes, copied
                   below) rasterised at 0.05 m (boxes only, like its grid_method) -> from_grid
  peer-grid+obj    the same plus the peer's 8 cylinders (add_objects)
  peer-exact       the peer's 24 boxes exactly (no rasterisation) as World boxes
  peer-exact+obj   the same plus the 8 cylinders (the scene the peer and the XLA baseline cast)
  apartment        jr.worlds.make_generator("apartment").make(0)[0], when that generator exists

Methods (64 beams over 360 deg, 8 m, B robots at poses in free space drawn from a fixed seed)
  ours/const   jax.jit(lambda P: jr.sensors.lidar(world, P, angles, 8.0)), the world a closed-over constant
  ours/arg     jax.jit(lambda W, P: jr.sensors.lidar(W, P, angles, 8.0)), the world an argument
  mjx.ray/peer-own     the peer's own mjx_method (its MJCF scene), loaded from --peer-path
  mjx.ray/<scene>      the same ray function on `to_mjcf(world)` of our scene (mjx.ray ignores cylinders)
  xla-scan/peer-own    slab_scan of xla_lidar_baseline.py (lax.scan over 24 boxes + 8 cylinders)
Every measurement: compile time = jax.jit(f).lower(*args).compile(), then one warm-up call, then the
median of --reps timed calls (block_until_ready). rays/s = B * 64 / median. At each B all methods are
compiled first and then timed in turns, one call each per round (--no-interleave: back to back), so a
machine load that changes during the run (a shared CPU) biases no method against another.

Env: jr.make("TMazeSearch"): jit(vmap(reset)), jit(vmap(step)) with random actions in [-1, 1], and a
lax.scan of --scan-steps steps in one jit (steps/s = B * steps / t).

  python eval/bench.py                      # default sizes for the device (CPU: 256 1024 4096)
  python eval/bench.py --quick              # smoke run
  python eval/bench.py --sizes 1024 4096 --json out/bench.json
"""
from __future__ import annotations

import argparse
import datetime
import importlib.util
import json
import os
import platform
import socket
import statistics
import sys
import time
import traceback

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if REPO not in sys.path:
    sys.path.insert(0, REPO)

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import jaxrobot as jr  # noqa: E402
from jaxrobot.worlds.mjcf import LIDAR_GEOMGROUP, to_mjcf  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from record import emit  # noqa: E402

NB = 64  # beams
RMAX = 8.0  # metres
Z_LIDAR = 0.25  # lidar height for mjx.ray, metres (as in the peer)
RES = 0.05  # rasterisation, metres per cell
PEER_W, PEER_H = 8.0, 6.0  # peer scene extent, metres
POSE_SEED = 1234
CLEARANCE = 0.1  # metres of free space around every benchmark pose


# --------------------------------------------------------------------------------------------------
# the peer scene (copied from /work/shared/bench/mjx_lidar_peer.py: scene())

def peer_scene():
    """(boxes [(cx, cy, hx, hy, hz)], cylinders [(cx, cy, r, half_height)]) of the peer, metres.
    Boxes span z in [0, 2 hz], cylinders z in [0, 2 half_height]."""
    rng = np.random.default_rng(0)
    boxes = [  # cx, cy, hx, hy, hz
        (4.0, 0.05, 4.0, 0.05, 1.2), (4.0, 5.95, 4.0, 0.05, 1.2), (0.05, 3.0, 0.05, 3.0, 1.2), (7.95, 3.0, 0.05, 3.0, 1.2),
        (3.0, 1.2, 0.05, 1.2, 1.2), (3.0, 4.8, 0.05, 1.2, 1.2), (5.5, 3.0, 1.0, 0.05, 1.2), (1.5, 3.0, 1.4, 0.05, 1.2),
        (6.8, 1.5, 0.05, 0.6, 1.2), (6.8, 4.6, 0.05, 0.5, 1.2)]
    for _ in range(14):
        cx, cy = rng.uniform(0.6, 7.4), rng.uniform(0.6, 5.4)
        boxes.append((cx, cy, rng.uniform(0.2, 0.6), rng.uniform(0.2, 0.5), rng.uniform(0.3, 0.9)))
    cyls = [(rng.uniform(0.6, 7.4), rng.uniform(0.6, 5.4), 0.1, 0.3) for _ in range(8)]
    return boxes, cyls


def peer_xml():
    """The peer's MJCF scene, written exactly as its mjx_method writes it (floor group 1, dummy group 2)."""
    boxes, cyls = peer_scene()
    g = "".join(f"<geom type='box' pos='{cx} {cy} {hz}' size='{hx} {hy} {hz}' material='m'/>" for cx, cy, hx, hy, hz in boxes)
    g += "".join(f"<geom type='cylinder' pos='{cx} {cy} {h}' size='{r} {h}' material='m'/>" for cx, cy, r, h in cyls)
    return ("<mujoco><asset><material name='m' rgba='1 1 1 1'/></asset><worldbody><geom type='plane' size='9 9 0.1' "
            f"material='m' group='1'/>{g}<body name='dummy' pos='20 20 1'><freejoint/><geom type='sphere' size='0.01' "
            "material='m' group='2'/></body></worldbody></mujoco>")


PEER_GEOMGROUP = (1, 0, 0, 0, 0, 0)


def rasterise_peer(res=RES):
    """(H, W) occupancy of the peer's boxes: a cell is solid when it overlaps a box's interior (the
    peer's grid_method test |centre - c| <= h + res/2, with the boundary case excluded so that walls
    on grid lines come out exactly)."""
    boxes, _ = peer_scene()
    h, w = int(round(PEER_H / res)), int(round(PEER_W / res))
    yy, xx = np.mgrid[0:h, 0:w]
    x, y = (xx + 0.5) * res, (yy + 0.5) * res
    occ = np.zeros((h, w), bool)
    for cx, cy, hx, hy, _hz in boxes:
        occ |= (np.abs(x - cx) < hx + res / 2 - 1e-6) & (np.abs(y - cy) < hy + res / 2 - 1e-6)
    return occ


def add_peer_cylinders(world):
    _, cyls = peer_scene()
    return jr.worlds.add_objects(world, xy=[(c[0], c[1]) for c in cyls], radius=[c[2] for c in cyls],
                                 height=[2 * c[3] for c in cyls], color=[(30, 30, 220)] * len(cyls))


def peer_exact_world(grid_world):
    """A World whose boxes are exactly the peer's 24 boxes (heights 2 hz); occupancy from the raster."""
    boxes, _ = peer_scene()
    b = np.array([(cx - hx, cy - hy, cx + hx, cy + hy) for cx, cy, hx, hy, _ in boxes], np.float32)
    k = len(b)
    return grid_world.replace(boxes=jnp.asarray(b), box_height=jnp.asarray([2 * bx[4] for bx in boxes], jnp.float32),
                              box_color=jnp.full((k, 3), 200, jnp.uint8), box_valid=jnp.ones((k,), bool))


def build_scenes(log):
    scenes = {}
    grid = jr.worlds.from_grid(rasterise_peer(), RES)
    scenes["peer-grid"] = grid
    scenes["peer-grid+obj"] = add_peer_cylinders(grid)
    exact = peer_exact_world(grid)
    scenes["peer-exact"] = exact
    scenes["peer-exact+obj"] = add_peer_cylinders(exact)
    try:
        gen = jr.worlds.make_generator("apartment")
        scenes["apartment"] = gen.make(0)[0]
    except KeyError as e:
        log(f"skip scene apartment: {e}")
    except Exception as e:  # noqa: BLE001
        log(f"skip scene apartment: {type(e).__name__}: {e}")
    return scenes


def free_poses(world, n, seed=POSE_SEED, clearance=CLEARANCE):
    """(n, 3) float32 poses uniform over the grid with `clearance` metres to every solid cell, the grid
    edge and every object (rejection sampling, numpy, deterministic)."""
    occ = np.asarray(world.occupancy)
    res = world.resolution
    h, w = occ.shape
    wx, wy = world.extent
    k = int(np.ceil(clearance / res))
    pad = np.pad(occ, k, constant_values=True)
    dil = np.zeros_like(occ)
    for di in range(-k, k + 1):
        for dj in range(-k, k + 1):
            dil |= pad[k + di:k + di + h, k + dj:k + dj + w]
    oxy = np.asarray(world.obj_xy)[np.asarray(world.obj_valid)]
    orad = np.asarray(world.obj_radius)[np.asarray(world.obj_valid)]
    rng = np.random.default_rng(seed)
    out = []
    got = 0
    while got < n:
        m = max(4 * (n - got), 1024)
        x, y = rng.uniform(0, wx, m), rng.uniform(0, wy, m)
        th = rng.uniform(-np.pi, np.pi, m)
        i = np.clip((y / res).astype(int), 0, h - 1)
        j = np.clip((x / res).astype(int), 0, w - 1)
        ok = ~dil[i, j]
        for c, r in zip(oxy, orad):
            ok &= np.hypot(x - c[0], y - c[1]) > r + clearance
        sel = np.stack([x[ok], y[ok], th[ok]], -1)
        out.append(sel)
        got += len(sel)
    return np.concatenate(out)[:n].astype(np.float32)


# --------------------------------------------------------------------------------------------------
# measurement

def compile_job(fn, args):
    """Lower and compile a jax.jit-wrapped fn for args, run it once. Returns (compiled, record, output)."""
    t0 = time.perf_counter()
    lowered = fn.lower(*args)
    t1 = time.perf_counter()
    compiled = lowered.compile()
    t2 = time.perf_counter()
    out = jax.block_until_ready(compiled(*args))  # warm-up
    t3 = time.perf_counter()
    return compiled, dict(lower_s=t1 - t0, compile_s=t2 - t1, first_call_s=t3 - t2), out


def time_jobs(jobs, reps, interleave=True):
    """Time each job's compiled(*args) `reps` times (block_until_ready). With `interleave`, the jobs take
    turns (round robin), so that a changing machine load hits every method alike. Adds median_s, min_s,
    max_s, times_s to each job's record."""
    ts = [[] for _ in jobs]
    order = [(r, i) for r in range(reps) for i in range(len(jobs))] if interleave else \
        [(r, i) for i in range(len(jobs)) for r in range(reps)]
    for _, i in order:
        compiled, args = jobs[i]["compiled"], jobs[i]["args"]
        s = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        ts[i].append(time.perf_counter() - s)
    for job, t in zip(jobs, ts):
        job["rec"].update(median_s=statistics.median(t), min_s=min(t), max_s=max(t), reps=reps, times_s=t)


def load_module(path, name):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def mjx_lidar_fn(xml, geomgroup=LIDAR_GEOMGROUP):
    """jit(vmap) of a 64-beam lidar with mjx.ray on the MJCF model `xml`: the peer's function, with the
    geom poses from CPU mj_forward instead of an eager mjx.forward (same values, minutes less on a CPU).
    geomgroup: our export's groups by default (boxes + objects, no floor, no dummy)."""
    import mujoco
    from mujoco import mjx

    m = mujoco.MjModel.from_xml_string(xml)
    dc = mujoco.MjData(m)
    mujoco.mj_forward(m, dc)
    mx = mjx.put_model(m)
    d = mjx.put_data(m, dc)  # geom poses from CPU mj_forward (same as mjx.forward, no compile)
    ang = jnp.asarray(jr.sensors.uniform_angles(NB))

    def lidar(p):
        a = p[2] + ang
        vecs = jnp.stack([jnp.cos(a), jnp.sin(a), jnp.zeros_like(a)], -1)
        pnt = jnp.array([p[0], p[1], Z_LIDAR])
        dist, _ = jax.vmap(lambda v: mjx.ray(mx, d, pnt, v, geomgroup=geomgroup))(vecs)
        return jnp.where((dist < 0) | (dist > RMAX), RMAX, dist)

    return jax.jit(jax.vmap(lidar)), m.ngeom


def agreement(a, b):
    d = np.abs(np.asarray(a, np.float64) - np.asarray(b, np.float64)).ravel()
    return dict(median_abs=float(np.median(d)), p99_abs=float(np.percentile(d, 99)), max_abs=float(d.max()),
                frac_gt_1cm=float(np.mean(d > 0.01)))


# --------------------------------------------------------------------------------------------------

def default_sizes(platform_name):
    return [256, 1024, 4096] if platform_name == "cpu" else [1024, 4096, 16384, 65536]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--sizes", type=int, nargs="+", help="lidar batch sizes B (default: CPU 256 1024 4096; "
                    "GPU 1024 4096 16384 65536)")
    ap.add_argument("--env-sizes", type=int, nargs="+", help="env batch sizes (default: CPU 256; GPU --sizes)")
    ap.add_argument("--reps", type=int, default=7, help="timed calls per measurement (median; >= 7 advised)")
    ap.add_argument("--scan-steps", type=int, default=100, help="env steps inside one lax.scan")
    ap.add_argument("--env", default="TMazeSearch", help="environment name for jr.make")
    ap.add_argument("--backends", nargs="+", default=["kinematic"], choices=["kinematic", "mjx", "mjx-wheeled"],
                    help="robot backends of the env, benchmarked side by side (e.g. --backends kinematic mjx); "
                         "mjx-wheeled: backend mjx with physics.robot = wheeled")
    ap.add_argument("--skip", nargs="*", default=[], choices=["ours", "arg", "mjx", "xla", "env", "agreement"],
                    help="groups of measurements to leave out")
    ap.add_argument("--scenes", nargs="*", help="scenes of ours to run (default all)")
    ap.add_argument("--peer-path", default=os.path.join("..", "shared", "bench", "mjx_lidar_peer.py"),
                    help="the peer script (relative to the repo root unless absolute)")
    ap.add_argument("--peer-mjx", choices=["peer", "copy"], default=None,
                    help="mjx.ray/peer-own: 'peer' = the peer script's own mjx_method (its eager mjx.forward takes "
                    "1-2 min on a 2-core CPU); 'copy' = the same MJCF, copied here, geom poses from mj_forward "
                    "(default: peer, copy with --quick)")
    ap.add_argument("--xla-path", default=None, help="xla_lidar_baseline.py (default: next to --peer-path)")
    ap.add_argument("--no-interleave", action="store_true",
                    help="time each method's calls back to back (default: methods take turns, call by call)")
    ap.add_argument("--quick", action="store_true", help="smoke run: one small size, 3 reps, 10 scan steps")
    ap.add_argument("--json", default=None, help="write every number to this JSON file")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()

    dev = jax.devices()[0]
    plat = dev.platform
    sizes = args.sizes or ([256] if args.quick and plat == "cpu" else [1024] if args.quick else default_sizes(plat))
    # CPU: one env size by default (compiling the env step takes minutes on CPU, see docs/benchmarks.md)
    env_sizes = args.env_sizes or (sizes[:1] if args.quick else [256] if plat == "cpu" else sizes)
    reps = 3 if args.quick and args.reps == 7 else args.reps
    scan_steps = 10 if args.quick and args.scan_steps == 100 else args.scan_steps
    skip = set(args.skip)
    peer_mjx = args.peer_mjx or ("copy" if args.quick else "peer")

    records, agreements, speedups, messages = [], [], [], []

    def log(msg):
        print(msg, flush=True)
        messages.append(msg)

    cpu_model = ""
    try:
        with open("/proc/cpuinfo") as f:
            cpu_model = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), "")
    except OSError:
        pass
    try:
        import mujoco
        mj_version = mujoco.__version__
    except Exception:  # noqa: BLE001
        mj_version = None
    try:
        import importlib.metadata as _md
        mjx_version = _md.version("mujoco-mjx")
    except Exception:  # noqa: BLE001
        mjx_version = None
    meta = dict(date=datetime.datetime.now().astimezone().isoformat(timespec="seconds"), host=socket.gethostname(),
                platform=plat, device_kind=dev.device_kind, device_count=jax.device_count(),
                jax=jax.__version__, jaxlib=getattr(jax.lib, "__version__", None) or _jaxlib_version(),
                mujoco=mj_version, mujoco_mjx=mjx_version, python=platform.python_version(), cpu=cpu_model, cpu_count=os.cpu_count(),
                command=" ".join([os.path.relpath(sys.argv[0], REPO) if sys.argv[0] else "bench.py"] + list(
                    argv if argv is not None else sys.argv[1:])),
                sizes=sizes, env_sizes=env_sizes, reps=reps, scan_steps=scan_steps, beams=NB, max_range_m=RMAX,
                lidar_height_mjx_m=Z_LIDAR, pose_seed=POSE_SEED, interleaved=not args.no_interleave,
                loadavg_start=_loadavg(), git=_git_state())
    print(f"# device {dev.device_kind} ({plat}) x{jax.device_count()}  jax {jax.__version__}  mujoco {mj_version}  "
          f"{meta['date']}  {cpu_model} ({os.cpu_count()} cpus)", flush=True)
    print(f"# sizes {sizes}  env sizes {env_sizes}  reps {reps}  scan steps {scan_steps}", flush=True)
    hdr = f"{'B':>6} {'what':<34} {'compile s':>9} {'median ms':>10} {'throughput':>11} {'at min':>11}  unit"
    print(hdr, flush=True)

    def add(kind, name, b, rec, unit_count, unit, **extra):
        r = dict(kind=kind, name=name, B=b, **extra, **rec)
        r[unit] = unit_count / rec["median_s"]  # at the median time
        r[unit + "_at_min"] = unit_count / rec["min_s"]  # at the fastest call
        records.append(r)
        print(f"{b:6d} {name:<34} {rec['compile_s']:9.2f} {rec['median_s'] * 1e3:10.3f} {r[unit]:11.3e} "
              f"{r[unit + '_at_min']:11.3e}  {unit}", flush=True)
        emit(kind, r[unit], unit.replace("_per_s", "/s").replace("_", " "), batch=b, variant=name,
             compile_s=rec["compile_s"], median_ms=rec["median_s"] * 1e3, at_min=r[unit + "_at_min"])
        return r

    def fail(b, name, e):
        msg = f"{b:6d} {name:<34} FAILED {type(e).__name__}: {str(e).splitlines()[0][:200] if str(e) else ''}"
        log(msg)
        records.append(dict(kind="error", name=name, B=b, error=f"{type(e).__name__}: {str(e)[:2000]}",
                            traceback=traceback.format_exc()[-4000:]))

    # ---------------------------------------------------------------- scenes and peer modules
    scenes = build_scenes(log)
    if args.scenes:
        scenes = {k: v for k, v in scenes.items() if k in args.scenes}
    for name, w in scenes.items():
        meta.setdefault("scenes", {})[name] = dict(
            grid=list(w.shape), extent_m=list(w.extent), boxes=int(np.asarray(w.box_valid).sum()),
            box_slots=w.num_boxes, objects=int(np.asarray(w.obj_valid).sum()), object_slots=w.num_objects)
        log(f"# scene {name}: grid {w.shape}, {int(np.asarray(w.box_valid).sum())} boxes ({w.num_boxes} slots), "
            f"{int(np.asarray(w.obj_valid).sum())} objects ({w.num_objects} slots)")

    peer_path = args.peer_path if os.path.isabs(args.peer_path) else os.path.join(REPO, args.peer_path)
    xla_path = args.xla_path or os.path.join(os.path.dirname(peer_path), "xla_lidar_baseline.py")
    peer = xla = None
    if os.path.exists(peer_path):
        try:
            peer = load_module(peer_path, "mjx_lidar_peer")
            same = peer.scene() == peer_scene()
            meta["peer_path"] = os.path.abspath(peer_path)
            meta["peer_scene_matches_copy"] = bool(same)
            if not same:
                log("WARNING: the peer's scene() differs from the copy in eval/bench.py")
        except Exception as e:  # noqa: BLE001
            log(f"could not load the peer {peer_path}: {type(e).__name__}: {e}")
            peer = None
    else:
        log(f"peer script not found at {peer_path}: mjx.ray/peer-own uses to_mjcf(peer-exact+obj) instead")
    if "xla" not in skip:
        if os.path.exists(xla_path) and peer is not None:
            try:
                xla = load_module(xla_path, "xla_lidar_baseline")
                meta["xla_baseline_path"] = os.path.abspath(xla_path)
            except Exception as e:  # noqa: BLE001
                log(f"could not load the XLA baseline {xla_path}: {type(e).__name__}: {e}")
        else:
            log(f"XLA baseline not run: {xla_path} or the peer script is missing")

    angles = jnp.asarray(jr.sensors.uniform_angles(NB))
    # poses: free in the rasterised grid and clear of the cylinders, valid for every peer scene
    base_world = jr.worlds.from_grid(rasterise_peer(), RES)
    base_world = add_peer_cylinders(base_world)
    maxb = max(sizes)
    poses_peer = free_poses(base_world, maxb)
    poses_apt = free_poses(scenes["apartment"], maxb) if "apartment" in scenes else None

    # mjx models
    mjx_fns = {}
    if "mjx" not in skip:
        try:
            if peer is not None and peer_mjx == "peer":
                mjx_fns["mjx.ray/peer-own"] = lambda b: (peer.mjx_method(b), None)
                meta["mjx_peer_own"] = "mjx_method() of the peer script"
            elif peer_mjx == "copy":
                mjx_fns["mjx.ray/peer-own"] = lambda b: mjx_lidar_fn(peer_xml(), PEER_GEOMGROUP)
                meta["mjx_peer_own"] = "the peer's MJCF (copied in bench.py) through mjx_lidar_fn"
            else:  # "peer" asked for, but no peer script
                xml = to_mjcf(peer_exact_world(base_world) if "peer-exact+obj" not in scenes else scenes["peer-exact+obj"])
                mjx_fns["mjx.ray/peer-own"] = lambda b, xml=xml: mjx_lidar_fn(xml)
                meta["mjx_peer_own"] = "to_mjcf(peer-exact+obj) (peer script missing)"
        except Exception as e:  # noqa: BLE001
            fail(0, "mjx.ray/peer-own", e)
        for s in ("peer-grid", "peer-grid+obj", "apartment"):
            if s in scenes:
                mjx_fns[f"mjx.ray/{s}"] = (lambda b, xml=to_mjcf(scenes[s]): mjx_lidar_fn(xml))

    # ---------------------------------------------------------------- lidar
    mjx_built = {}
    for b in sizes:
        outs = {}
        p_peer = jnp.asarray(poses_peer[:b])
        p_apt = jnp.asarray(poses_apt[:b]) if poses_apt is not None else None
        jobs = []  # compiled first, then timed together (round robin unless --no-interleave)

        def compile_into(name, fn, fargs, **meta_):
            try:
                compiled, rec, out = compile_job(fn, fargs)
                jobs.append(dict(name=name, compiled=compiled, args=fargs, rec=rec, meta=meta_))
                outs[name] = np.asarray(out)
            except Exception as e:  # noqa: BLE001
                fail(b, name, e)

        if "ours" not in skip:
            for s, world in scenes.items():
                P = p_apt if s == "apartment" else p_peer
                cnt = dict(boxes=int(np.asarray(world.box_valid).sum()), objects=int(np.asarray(world.obj_valid).sum()))
                compile_into(f"ours/const/{s}", jax.jit(lambda P, world=world: jr.sensors.lidar(world, P, angles, RMAX)),
                             (P,), method="ours", variant="const", scene=s, **cnt)
                if "arg" not in skip:
                    compile_into(f"ours/arg/{s}", jax.jit(lambda W, P: jr.sensors.lidar(W, P, angles, RMAX)),
                                 (world, P), method="ours", variant="arg", scene=s, **cnt)
        for name, mk in mjx_fns.items():
            P = p_apt if name.endswith("apartment") else p_peer
            if name not in mjx_built:  # the model and its jitted ray function are built once for all B
                try:
                    t0 = time.perf_counter()
                    mjx_built[name] = (*mk(b), time.perf_counter() - t0)
                except Exception as e:  # noqa: BLE001
                    mjx_built[name] = e
            if isinstance(mjx_built[name], Exception):
                e = mjx_built[name]
                fail(b, name, e)
                continue
            fn, ngeom, build = mjx_built[name]
            compile_into(name, fn, (P,), method="mjx.ray", scene=name.split("/", 1)[1], model_build_s=build, ngeom=ngeom)
        if xla is not None:
            for fname in ("slab_scan", "slab_broadcast"):
                compile_into(f"xla-{fname.split('_')[1]}/peer-own", jax.jit(getattr(xla, fname)), (p_peer,),
                             method=f"xla-{fname}", scene="peer-own")
        try:
            time_jobs(jobs, reps, interleave=not args.no_interleave)
        except Exception as e:  # noqa: BLE001
            fail(b, "timing", e)
        for job in jobs:
            if "median_s" in job["rec"]:
                add("lidar", job["name"], b, job["rec"], b * NB, "rays_per_s", beams=NB, **job["meta"])
        jobs.clear()  # frees the compiled programs of this B

        # agreement and speed-ups at this B
        if "agreement" not in skip:
            pairs = [("ours/const/peer-grid", "mjx.ray/peer-grid", "same geometry: expect ~0"),
                     ("ours/const/peer-exact", "mjx.ray/peer-own", "same geometry: expect ~0"),
                     ("ours/const/peer-grid", "mjx.ray/peer-own", "0.05 m rasterisation of the boxes"),
                     ("ours/const/peer-grid+obj", "mjx.ray/peer-grid+obj", "mjx.ray ignores the 8 cylinders"),
                     ("ours/const/peer-exact+obj", "mjx.ray/peer-own", "mjx.ray ignores the 8 cylinders"),
                     ("ours/const/peer-exact+obj", "xla-scan/peer-own", "same geometry: expect ~0"),
                     ("ours/const/apartment", "mjx.ray/apartment", "mjx.ray ignores cylinders"),
                     ("ours/const/peer-grid", "ours/arg/peer-grid", "constant vs argument world")]
            for a, c, note in pairs:
                if a in outs and c in outs:
                    ag = dict(B=b, a=a, b=c, note=note, **agreement(outs[a], outs[c]))
                    agreements.append(ag)
        rate = {r["name"]: r["rays_per_s"] for r in records if r.get("B") == b and "rays_per_s" in r}
        rate_min = {r["name"]: r["rays_per_s_at_min"] for r in records if r.get("B") == b and "rays_per_s" in r}
        for a, c in [("ours/const/peer-grid", "mjx.ray/peer-own"), ("ours/arg/peer-grid", "mjx.ray/peer-own"),
                     ("ours/const/peer-grid+obj", "mjx.ray/peer-own"), ("ours/const/peer-grid", "mjx.ray/peer-grid"),
                     ("ours/const/peer-exact+obj", "mjx.ray/peer-own"), ("ours/const/peer-exact+obj", "xla-scan/peer-own"),
                     ("ours/const/peer-grid+obj", "xla-scan/peer-own"), ("ours/const/apartment", "mjx.ray/apartment")]:
            if a in rate and c in rate:
                speedups.append(dict(B=b, ours=a, other=c, speedup=rate[a] / rate[c],
                                     speedup_at_min=rate_min[a] / rate_min[c]))

    # ---------------------------------------------------------------- env
    if "env" not in skip:
        for backend in args.backends:
            env = None
            label = args.env if backend == "kinematic" else f"{args.env}@{backend}"
            try:
                env = (jr.make(args.env, backend="mjx", physics={"robot": "wheeled"}) if backend == "mjx-wheeled"
                       else jr.make(args.env, backend=backend))
            except Exception as e:  # noqa: BLE001
                log(f"skip env: jr.make({args.env!r}, backend={backend!r}) failed: {type(e).__name__}: {e}")
            if env is not None:
                bench_env(env, label, env_sizes, reps, scan_steps, add, fail, log, interleave=not args.no_interleave)
        if len(args.backends) > 1:
            print("\n# backend cost: env steps/s of each backend / the first's (scan rollout)", flush=True)
            base = args.env if args.backends[0] == "kinematic" else f"{args.env}@{args.backends[0]}"
            rate = {(r["env"], r["B"]): r["steps_per_s"] for r in records
                    if r.get("kind") == "env" and r["name"].endswith(f"/scan{scan_steps}")}
            for backend in args.backends[1:]:
                lab = f"{args.env}@{backend}"
                for b in env_sizes:
                    if (lab, b) in rate and (base, b) in rate:
                        ratio = rate[(lab, b)] / rate[(base, b)]
                        print(f"{b:6d} {lab} / {base}: {ratio:.3f} ({rate[(lab, b)]:.3e} vs "
                              f"{rate[(base, b)]:.3e} steps/s)", flush=True)
                        meta.setdefault("backend_ratio", []).append(dict(B=b, backend=lab, base=base, ratio=ratio))

    # ---------------------------------------------------------------- summary
    print("\n# speed-ups (rays/s ratio at the median times; at the fastest calls)", flush=True)
    for s in speedups:
        print(f"{s['B']:6d} {s['ours']:<28} / {s['other']:<24} {s['speedup']:8.2f}x {s['speedup_at_min']:8.2f}x",
              flush=True)
    if agreements:
        print("\n# agreement |a - b| in metres", flush=True)
        for g in agreements:
            print(f"{g['B']:6d} {g['a']:<28} vs {g['b']:<24} median {g['median_abs']:.2e}  p99 {g['p99_abs']:.2e}  "
                  f"max {g['max_abs']:.2e}  >1cm {100 * g['frac_gt_1cm']:.2f}%  ({g['note']})", flush=True)
    meta["loadavg_end"] = _loadavg()
    meta["wall_s"] = time.perf_counter() - t_start
    print(f"\n# load average start {meta['loadavg_start']} end {meta['loadavg_end']}; total {meta['wall_s']:.0f} s",
          flush=True)
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as f:
            json.dump(dict(meta=meta, results=records, agreement=agreements, speedups=speedups, messages=messages),
                      f, indent=1, default=float)
        print(f"\n# wrote {args.json}", flush=True)
    return 0


def _git_state():
    import subprocess
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True, timeout=10)
        dirty = subprocess.run(["git", "status", "--porcelain"], cwd=REPO, capture_output=True, text=True, timeout=10)
        return dict(commit=head.stdout.strip() or None, dirty_files=len(dirty.stdout.splitlines()))
    except Exception:  # noqa: BLE001
        return None


def _loadavg():
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None


def _jaxlib_version():
    try:
        import jaxlib
        return jaxlib.__version__
    except Exception:  # noqa: BLE001
        return None


def _action_size(env, state0):
    for attr in ("action_size", "num_actions", "action_dim"):
        v = getattr(env, attr, None)
        if isinstance(v, int):
            return v
    spec = getattr(env, "action_spec", None)
    if callable(spec):
        spec = spec()
    shape = getattr(spec, "shape", None)
    if shape:
        return int(np.prod(shape))
    return 2  # (linear, angular) of the differential drive


def bench_env(env, env_name, sizes, reps, scan_steps, add, fail, log, interleave=True):
    """reset / step / lax.scan rollout of `env` vmapped over B envs, for each B in sizes."""
    reset = jax.jit(jax.vmap(env.reset))
    step = jax.jit(jax.vmap(env.step))

    def rollout(state, actions):  # actions (T, B, A): the whole episode chunk in one jit
        def body(s, a):
            return jax.vmap(env.step)(s, a), None
        s, _ = jax.lax.scan(body, state, actions)
        return s

    rollout = jax.jit(rollout)
    out = []
    for b in sizes:
        keys = jax.random.split(jax.random.PRNGKey(0), b)
        jobs = []
        try:
            compiled, rec, state = compile_job(reset, (keys,))
            jobs.append(dict(name=f"env/{env_name}/reset", compiled=compiled, args=(keys,), rec=rec, n=b, meta={}))
        except Exception as e:  # noqa: BLE001
            fail(b, f"env/{env_name}/reset", e)
            continue
        na = _action_size(env, state)
        rng = np.random.default_rng(0)
        act = jnp.asarray(rng.uniform(-1, 1, (b, na)), jnp.float32)
        try:
            compiled, rec, _ = compile_job(step, (state, act))
            jobs.append(dict(name=f"env/{env_name}/step", compiled=compiled, args=(state, act), rec=rec, n=b,
                             meta=dict(action_size=na)))
        except Exception as e:  # noqa: BLE001
            fail(b, f"env/{env_name}/step", e)
        if scan_steps > 0:
            try:
                acts = jnp.asarray(rng.uniform(-1, 1, (scan_steps, b, na)), jnp.float32)
                compiled, rec, _ = compile_job(rollout, (state, acts))
                jobs.append(dict(name=f"env/{env_name}/scan{scan_steps}", compiled=compiled, args=(state, acts), rec=rec,
                                 n=b * scan_steps, meta=dict(action_size=na, scan_steps=scan_steps)))
            except Exception as e:  # noqa: BLE001
                fail(b, f"env/{env_name}/scan{scan_steps}", e)
        try:
            time_jobs(jobs, reps, interleave=interleave)
        except Exception as e:  # noqa: BLE001
            fail(b, f"env/{env_name}/timing", e)
        for job in jobs:
            if "median_s" in job["rec"]:
                out.append(add("env", job["name"], b, job["rec"], job["n"], "steps_per_s", env=env_name, **job["meta"]))
    return out


if __name__ == "__main__":
    sys.exit(main())

"""The dense map update against the exact traversal on random 2.5D scenes, maps fused from many
scans against the floor plan, scan matching on such maps, and pose gradients through the hits
(central finite differences, pose refinement by gradient descent)."""
from __future__ import annotations

import numpy as np
import jax
import jax.numpy as jnp
import pytest

import jaxrobot as jr
import reference as ref
from jaxrobot.mapping import occupancy as occ, slam
from jaxrobot.sensors.lidar import lidar, uniform_angles

RES = 0.05


def random_scene(seed, n=60):
    """A random 2.5D floor plan (walls, low blocks, cylinders) of n x n cells at RES, and free poses."""
    rng = np.random.default_rng(seed)
    o, hts, cols = ref.random_plan(rng, n, n)
    objs = ref.random_objects(rng, (n * RES, n * RES), 4)
    w = jr.worlds.from_grid(o, resolution=RES, heights=hts, colors=cols)
    w = jr.worlds.add_objects(w, objs["xy"], objs["radius"], objs["height"], objs["color"], base=objs["base"])
    xy = ref.random_free_points(rng, o, RES, 6, margin=0.05, objects=objs)
    poses = np.concatenate([xy, rng.uniform(-np.pi, np.pi, (6, 1))], -1).astype(np.float32)
    return w, jnp.asarray(poses)


def sign_disagreement(a, b):
    """Fraction of the cells touched by either map (log-odds != 0) whose log-odds differ in sign."""
    touched = (a != 0) | (b != 0)
    return np.sum(np.sign(a) != np.sign(b)) / max(int(touched.sum()), 1), int(touched.sum())


def dense_vs_exact(layout, seeds, heights):
    """Worst fraction of touched cells differing in sign (dense vs exact), both forms, over the
    random scenes `seeds` scanned at `heights`; a range of 1.2 m makes the window smaller than the
    60 x 60 grid, and one pose sits at the grid's corner."""
    rmax = 1.2
    if layout == "uniform":
        ang = uniform_angles(90)
    else:  # a non-uniform partial layout: the binary-search path
        ang = jnp.asarray(np.sort(np.random.default_rng(7).uniform(-2.2, 2.2, 40)), jnp.float32)
    g0 = occ.init((60, 60), RES)

    def both(p, r):
        return jnp.stack([occ.update(g0, p, r, ang, rmax, mode=mode, method=m).log_odds
                          for mode in ("soft", "hard") for m in ("dense", "exact")])

    fn = jax.jit(jax.vmap(both))
    worst = 0.0
    for seed in seeds:
        world, poses = random_scene(seed)
        poses = poses.at[0].set(jnp.array([0.01, 0.02, 0.7]))
        for height in heights:
            scans = jax.vmap(lambda p: lidar(world, p, ang, rmax, height=height))(poses)
            out = np.asarray(fn(poses, scans))  # (P, 4, H, W): soft dense, soft exact, hard dense, hard exact
            np.testing.assert_allclose(out[:, 0], out[:, 1], atol=1e-4)
            for k in range(len(poses)):
                for a, b in ((out[k, 0], out[k, 1]), (out[k, 2], out[k, 3])):
                    frac, n = sign_disagreement(a, b)
                    assert n > 30
                    worst = max(worst, frac)
    return worst


@pytest.mark.slow
def test_dense_matches_exact_on_random_scene():
    """At most 1 % of the touched cells differ in sign between the dense and the exact update
    (measured: none)."""
    assert dense_vs_exact("uniform", [0], [0.5]) <= 0.01


@pytest.mark.slow
@pytest.mark.parametrize("layout", ["uniform", "sorted"])
def test_dense_matches_exact_on_random_25d_scenes(layout):
    """As above over 3 scenes and two lidar heights (low blocks below / above the beam), also for a
    non-uniform partial beam layout (measured: no cell differs)."""
    assert dense_vs_exact(layout, [1, 2, 3], [0.2, 0.8]) <= 0.01


def test_update_errors():
    g = occ.init((8, 8), 0.1)
    r, a = jnp.ones(4), jnp.linspace(-1, 1, 4)
    assert occ.update_method("auto", a) == ("exact" if jax.default_backend() == "cpu" else "dense")
    with pytest.raises(ValueError, match="pose must be finite"):
        occ.update(g, jnp.array([jnp.nan, 0.3, 0.0]), r, a, 2.0)
    with pytest.raises(ValueError, match="max_range"):
        occ.update(g, jnp.array([0.3, 0.3, 0.0]), r, a, 0.0)
    with pytest.raises(ValueError, match="method"):
        occ.update(g, jnp.array([0.3, 0.3, 0.0]), r, a, 2.0, method="fast")
    with pytest.raises(ValueError, match="concrete angles"):
        jax.jit(lambda an: occ.update(g, jnp.array([0.3, 0.3, 0.0]), r, an, 2.0, method="dense"))(a)
    # under jit a non-finite pose poisons the map instead of being ignored
    for m in ("dense", "exact"):
        out = jax.jit(lambda p, m=m: occ.update(g, p, r, a, 2.0, method=m).log_odds)(jnp.array([jnp.nan, 0.3, 0.0]))
        assert np.all(np.isnan(np.asarray(out)))


# ------------------------------------------------------------------------------------------------
# Fused maps and scan matching (25 scans of 180 beams over 360 deg, 6 m, 0.05 m cells)

ANG180 = uniform_angles(180)


def plan_of(world):
    """(H, W) bool floor plan: wall cells and cells touched by an object's disc."""
    res = world.resolution
    solid = np.asarray(world.occupancy).copy()
    yy, xx = np.meshgrid((np.arange(world.shape[0]) + 0.5) * res, (np.arange(world.shape[1]) + 0.5) * res,
                         indexing="ij")
    for (cx, cy), r, v in zip(np.asarray(world.obj_xy), np.asarray(world.obj_radius), np.asarray(world.obj_valid)):
        if v:
            solid |= (np.abs(xx - cx) <= r + res / 2) & (np.abs(yy - cy) <= r + res / 2)
    return solid


def office_poses(world, n, seed, clearance=6, rng=None):
    """n random poses (n, 3) in the office with no wall cell within `clearance` cells."""
    rng = np.random.default_rng(seed) if rng is None else rng
    return jnp.asarray(ref.clear_poses(world, n, rng, clearance, 0.5))


@pytest.fixture(scope="module")
def fused():
    world, _ = jr.worlds.make_generator("office").make(3)
    poses = office_poses(world, 25, 0)
    scans = jax.jit(jax.vmap(lambda p: lidar(world, p, ANG180, 6.0)))(poses)
    f = jax.jit(lambda g, p, r: occ.update(g, p, r, ANG180, 6.0, method="dense"))
    g = occ.init(world.shape, world.resolution)
    for p, r in zip(poses, scans):
        g = f(g, p, r)
    return world, poses, scans, g


@pytest.mark.slow
def test_fused_map_matches_floor_plan(fused):
    """>= 95 % of observed cells (|p - 0.5| > 0.05) match the floor plan; >= 90 % of the first-hit
    cells (the cell holding the point 1 mm past a hit) read occupied (measured: 0.9987, 0.9938)."""
    world, poses, scans, g = fused
    prob = np.asarray(occ.occupancy_probability(g))
    solid = plan_of(world)
    obs = np.abs(prob - 0.5) > 0.05
    match = np.mean((prob[obs] > 0.5) == solid[obs])
    th = np.asarray(poses[:, 2], np.float64)[:, None] + np.asarray(ANG180, np.float64)[None]
    r = np.asarray(scans, np.float64)
    hit = r < 6.0
    px = np.asarray(poses[:, 0], np.float64)[:, None] + (r + 1e-3) * np.cos(th)
    py = np.asarray(poses[:, 1], np.float64)[:, None] + (r + 1e-3) * np.sin(th)
    hi, hj = np.floor(py[hit] / world.resolution).astype(int), np.floor(px[hit] / world.resolution).astype(int)
    inside = (hi >= 0) & (hi < world.shape[0]) & (hj >= 0) & (hj < world.shape[1])
    first = set(zip(hi[inside], hj[inside]))
    occupied = np.mean([prob[c] > 0.5 for c in first])
    print(f"observed {obs.sum()} cells, {match:.4f} match the plan; {len(first)} first-hit cells, {occupied:.4f} occupied")
    assert obs.sum() > 10000 and match >= 0.95 and occupied >= 0.90


@pytest.mark.slow
def test_match_scan_on_fused_dense_map(fused):
    """match_scan recovers 10 cm / 5 deg perturbations to within 3 cm / 1 deg on the fused map
    (measured: at most 0.30 cm, 0.23 deg over 25 scans)."""
    world, poses, scans, g = fused
    rng = np.random.default_rng(5)
    d = rng.uniform(-1, 1, (25, 3)) * np.array([0.1, 0.1, np.deg2rad(5.0)])
    out = np.asarray(jax.jit(jax.vmap(lambda r, p: slam.match_scan(g, r, ANG180, p, 6.0)))(
        scans, poses + jnp.asarray(d, jnp.float32)))
    e = np.hypot(*(out[:, :2] - np.asarray(poses[:, :2])).T)
    a = np.abs((out[:, 2] - np.asarray(poses[:, 2]) + np.pi) % (2 * np.pi) - np.pi)
    print(f"match_scan: max {e.max() * 100:.2f} cm, {np.rad2deg(a.max()):.2f} deg")
    assert e.max() < 0.03 and np.rad2deg(a.max()) < 1.0


# ------------------------------------------------------------------------------------------------
# Gradients through the hits

ANG64 = uniform_angles(64)


def wall_score_fns(world):
    """The wall score sum(p * plan) of the map of one scan, and its pose gradient, vmapped over
    (pose, scan); 0.5 * sum(plan) is subtracted (the same function up to a constant) so that
    float32 differences of 1e-3 are not lost in rounding."""
    plan = jnp.asarray(world.occupancy, jnp.float32)
    g0 = occ.init(world.shape, world.resolution)

    def score(p, r):
        return jnp.sum((occ.occupancy_probability(occ.update(g0, p, r, ANG64, 6.0, method="dense")) - 0.5) * plan)

    return jax.jit(jax.vmap(score)), jax.jit(jax.vmap(jax.grad(score)))


def gradient_vs_fd(n, seed):
    world, _ = jr.worlds.make_generator("office").make(3)
    poses = office_poses(world, n, seed, clearance=4)
    scans = jax.jit(jax.vmap(lambda p: lidar(world, p, ANG64, 6.0)))(poses)  # the exact scan at each pose
    f, grad = wall_score_fns(world)
    g = np.asarray(grad(poses, scans), np.float64)
    fd = {}
    for h in (1e-3, 2e-3):
        cols = []
        for k in range(3):
            e = jnp.zeros(3).at[k].set(h)
            cols.append((np.asarray(f(poses + e, scans), np.float64) - np.asarray(f(poses - e, scans), np.float64))
                        / (2 * h))
        fd[h] = np.stack(cols, -1)
    agree = np.linalg.norm(g - fd[1e-3], axis=1) <= 0.2 * np.linalg.norm(fd[1e-3], axis=1)
    # a central difference's error grows as h^2: at 2 mm about 4 times that at 1 mm
    smooth = np.linalg.norm(fd[1e-3] - fd[2e-3], axis=1) <= 0.4 * np.linalg.norm(fd[2e-3], axis=1)
    return g, agree, smooth


@pytest.mark.slow
def test_wall_score_gradient_small_room():
    """A 2 m square room with a pillar, 32 beams: the wall-score gradient (scan taken at the pose) is
    finite, non-zero, and agrees with central differences to 20 % on most poses (fast check; the
    office test below is the full one)."""
    o = np.zeros((40, 40), bool)
    o[:, :2] = o[:, -2:] = o[:2] = o[-2:] = True
    o[18:23, 25:29] = True
    world = jr.worlds.from_grid(o, resolution=RES)
    ang = uniform_angles(32)
    plan = jnp.asarray(o, jnp.float32)
    g0 = occ.init(o.shape, RES)

    def score(p, r):
        return jnp.sum((occ.occupancy_probability(occ.update(g0, p, r, ang, 3.0, method="dense")) - 0.5) * plan)

    poses = jnp.asarray(np.concatenate([np.random.default_rng(4).uniform(0.3, 1.0, (8, 2)),
                                        np.random.default_rng(5).uniform(-3, 3, (8, 1))], -1), jnp.float32)
    scans = jax.vmap(lambda p: lidar(world, p, ang, 3.0))(poses)
    g = np.asarray(jax.jit(jax.vmap(jax.grad(score)))(poses, scans), np.float64)
    f = jax.jit(jax.vmap(score))
    fd = np.stack([(np.asarray(f(poses + e, scans), np.float64) - np.asarray(f(poses - e, scans), np.float64)) / 2e-3
                   for e in jnp.eye(3) * 1e-3], -1)
    assert np.all(np.isfinite(g)) and np.all(np.abs(g).max(1) > 0.1)
    agree = np.linalg.norm(g - fd, axis=1) <= 0.2 * np.linalg.norm(fd, axis=1)
    assert agree.sum() >= 6, (g, fd)


@pytest.mark.slow
def test_wall_score_gradient_matches_finite_differences():
    """jax.grad of sum(p * plan) with respect to the pose (scan: the exact lidar scan at that pose) is
    finite and non-zero, and agrees with central differences (1e-3 m, 1e-3 rad) to within 20 % (norm
    of the difference of the 3-vectors) on >= 75 of 100 random office poses (measured: 78; the
    misses are in theta, see docs/mapping.md); differences at 1 mm and 2 mm agree to 40 % on >= 80
    (measured: 82). tests/test_mapping_grad.py is the 180-beam check."""
    g, agree, smooth = gradient_vs_fd(100, 0)
    print(f"gradient agrees with FD on {agree.sum()} / 100 poses; FD 1 mm vs 2 mm on {smooth.sum()} / 100")
    assert np.all(np.isfinite(g)) and np.all(np.abs(g).max(1) > 0)
    assert agree.sum() >= 75 and smooth.sum() >= 80


# ------------------------------------------------------------------------------------------------
# Pose refinement by gradient descent through `update` (the example of docs/mapping.md)

def refine_pose(pose, scan, angles, max_range, plan, resolution, levels=((4, 40, 0.01), (2, 30, 0.005),
                                                                          (1, 30, 0.002))):
    """Refine `pose` (3,) so that the map of `scan` (N,) taken there matches the floor plan
    `plan` (H, W) bool: Adam ascent on sum((p - 0.5) * plan) of `update`'s soft map, coarse to fine
    (plan max-pooled by f, cells f * resolution); levels: (pool factor, steps, learning rate)."""
    import optax

    h, w = plan.shape
    for f, steps, lr in levels:
        hp, wp = -(-h // f) * f, -(-w // f) * f
        target = jnp.pad(jnp.asarray(plan, jnp.float32), ((0, hp - h), (0, wp - w)))
        target = target.reshape(hp // f, f, wp // f, f).max(axis=(1, 3))
        g0 = occ.init(target.shape, resolution * f)

        def loss(p, g0=g0, target=target):
            prob = occ.occupancy_probability(occ.update(g0, p, scan, angles, max_range))
            return -jnp.sum((prob - 0.5) * target)

        opt = optax.adam(lr)

        def step(carry, _, loss=loss, opt=opt):
            p, s = carry
            u, s = opt.update(jax.grad(loss)(p), s)
            return (p + u, s), None

        (pose, _), _ = jax.lax.scan(step, (pose, opt.init(pose)), None, length=steps)
    return pose


@pytest.mark.slow
def test_pose_refinement_through_update():
    """10 cm / 5 deg perturbations of 40 office poses are recovered to within 3 cm / 1 deg in >= 85 %
    of the cases (measured: 36 of 40; the misses are local optima a few cm off), and the median
    position error falls from about 7 cm to under 1 cm."""
    world, _ = jr.worlds.make_generator("office").make(3)
    rng = np.random.default_rng(2)
    poses = office_poses(world, 40, None, rng=rng)
    scans = jax.vmap(lambda p: lidar(world, p, ANG64, 6.0))(poses)
    d = rng.uniform(-1, 1, (40, 3)) * np.array([0.1, 0.1, np.deg2rad(5.0)])
    plan = jnp.asarray(world.occupancy)
    out = np.asarray(jax.jit(jax.vmap(lambda p, r: refine_pose(p, r, ANG64, 6.0, plan, world.resolution)))(
        poses + jnp.asarray(d, jnp.float32), scans))
    e = np.hypot(*(out[:, :2] - np.asarray(poses[:, :2])).T)
    a = np.rad2deg(np.abs((out[:, 2] - np.asarray(poses[:, 2]) + np.pi) % (2 * np.pi) - np.pi))
    ok = (e < 0.03) & (a < 1.0)
    print(f"recovered {ok.sum()} / 40; errors (cm) {np.round(e * 100, 1)}, (deg) {np.round(a, 2)}")
    assert ok.mean() >= 0.85
    assert np.median(e) < 0.01 < np.median(np.hypot(*d[:, :2].T))

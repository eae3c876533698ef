"""Pose gradients of the soft occupancy map against central finite differences, as a user would
check them: a floor plan generated from a seed used by no other test (apartment, seed 7), a
180-beam 360 deg lidar of 6 m, 100 random free poses, the scan held fixed at the pose's own
exact scan. Two scores: the occupancy probability summed over the plan's wall cells, and the
log-odds summed over its free cells."""
from __future__ import annotations

import numpy as np
import jax
import jax.numpy as jnp
import pytest

import jaxrobot as jr
from jaxrobot.mapping import occupancy as occ
from jaxrobot.sensors.lidar import lidar, uniform_angles
from reference import clear_poses

ANG = uniform_angles(180)
RMAX = 6.0
STEPS = (1e-3, 2e-3, 1e-4)  # metres (x, y) and radians (theta)


def free_poses(world, n, seed, clearance=4):
    """n random poses (n, 3) with no solid cell within `clearance` cells."""
    return jnp.asarray(clear_poses(world, n, np.random.default_rng(seed), clearance, 0.3))


def scores_and_differences(world, poses, scans):
    """(values (P, 2), gradients (P, 2, 3), central differences {h: (P, 2, 3)}) of the wall score
    sum((p - 0.5) * wall) (the same function as sum(p * wall) up to a constant, kept small for
    float32 differences) and the free score sum(log-odds * free), from one jitted program."""
    wall = jnp.asarray(world.occupancy, jnp.float32)
    free = 1.0 - wall
    g0 = occ.init(world.shape, world.resolution)

    def scores(p, r):
        g = occ.update(g0, p, r, ANG, RMAX, mode="soft", method="dense")
        return jnp.stack([jnp.sum((occ.occupancy_probability(g) - 0.5) * wall), jnp.sum(g.log_odds * free)])

    eye = jnp.eye(3, dtype=jnp.float32)
    shifts = jnp.concatenate([eye * (s * h) for h in STEPS for s in (1.0, -1.0)])  # (6 len(STEPS), 3)

    def one(p, r):
        jac, val = jax.jacfwd(lambda q: (scores(q, r), scores(q, r)), has_aux=True)(p)
        around = jax.vmap(lambda d: scores(p + d, r))(shifts)  # (6 len(STEPS), 2)
        return val, jac, around

    val, jac, around = (np.asarray(x, np.float64) for x in jax.jit(jax.vmap(one))(poses, scans))
    fd = {}
    for k, h in enumerate(STEPS):
        plus, minus = around[:, 6 * k:6 * k + 3], around[:, 6 * k + 3:6 * k + 6]  # (P, 3, 2)
        fd[h] = np.transpose((plus - minus) / (2 * h), (0, 2, 1))
    return val, jac, fd


def agreement(a, b, tol=0.2):
    """Per pose and score: |a - b| <= tol |b| (norms of the 3-vectors)."""
    return np.linalg.norm(a - b, axis=-1) <= tol * np.linalg.norm(b, axis=-1)


@pytest.mark.slow
def test_pose_gradient_matches_central_differences():
    """jax.grad of the scores agrees with 1 mm / 1 mrad central differences within 20 % at >= 80
    (wall) and >= 90 (free) of the 100 poses (measured 85, 96), and the 1 mm and 2 mm differences
    agree within 40 % at >= 85 / 90 (measured 90, 95; within 20 %: 62, 72): the differences shrink
    with the step in theta, where a 1 mrad turn moves the hits 6 m away by 0.12 cell. At 0.1 mm /
    0.1 mrad, where the score is smooth, jax.grad agrees within 10 % at >= 98 of the 100 poses for
    both scores (measured 100, 100; within 5 %: 100, 99): the misses at 1 mrad are the differences'
    truncation error, not a wrong gradient. Every gradient is finite and non-zero."""
    world, _ = jr.worlds.make_generator("apartment").make(7)
    poses = free_poses(world, 100, 7)
    scans = jax.jit(jax.vmap(lambda p: lidar(world, p, ANG, RMAX)))(poses)
    _, jac, fd = scores_and_differences(world, poses, scans)
    assert np.all(np.isfinite(jac)) and np.all(np.abs(jac).max(-1) > 0)
    grad_ok = agreement(jac, fd[1e-3])
    smooth = agreement(fd[1e-3], fd[2e-3])
    smooth40 = agreement(fd[1e-3], fd[2e-3], 0.4)
    print(f"grad vs FD (wall, free): {grad_ok.sum(0)} / 100; FD 1 mm vs 2 mm: {smooth.sum(0)} (20 %), "
          f"{smooth40.sum(0)} (40 %) / 100")
    fine = agreement(jac, fd[1e-4], 0.1)
    print(f"grad vs 0.1 mm / 0.1 mrad FD within 10 %: {fine.sum(0)} / 100")
    assert np.all(grad_ok.sum(0) >= [80, 90]) and np.all(smooth40.sum(0) >= [85, 90])
    assert np.all(fine.sum(0) >= 98)

"""Scan matching on generator worlds and a long noisy-odometry drive with SLAM vs odometry alone."""
from __future__ import annotations

import numpy as np
import jax
import jax.numpy as jnp
import pytest

import jaxrobot as jr
from jaxrobot.mapping import occupancy as occ, slam
from jaxrobot.robot import RobotParams, init_robot, step_robot
from jaxrobot.sensors.lidar import lidar, uniform_angles

RMAX = 6.0
ANG = uniform_angles(120)
match = jax.jit(lambda g, r, p: slam.match_scan(g, r, ANG, p, RMAX))


def _angdiff(a, b):
    return abs((a - b + np.pi) % (2 * np.pi) - np.pi)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["office", "apartment"])
def test_match_recovers_perturbed_poses(name):
    world, starts = jr.worlds.make_generator(name).make(1)
    g = occ.init(world.shape, world.resolution)
    for p in starts[:6]:
        g = occ.update(g, p, lidar(world, p, ANG, RMAX), ANG, RMAX, mode="hard")
    rng = np.random.default_rng(0)
    errs = []
    for p in np.asarray(starts[:6], np.float64):
        r = lidar(world, p, ANG, RMAX)
        for _ in range(3):
            d = rng.uniform(-1, 1, 3) * np.array([0.1, 0.1, np.deg2rad(5.0)])
            ph = np.asarray(match(g, r, jnp.asarray(p + d, jnp.float32)))
            assert ph.dtype == np.float32 and ph.shape == (3,)
            errs.append((np.hypot(*(ph[:2] - p[:2])), _angdiff(ph[2], p[2])))
    errs = np.array(errs)
    assert errs[:, 0].max() < 0.03 and np.rad2deg(errs[:, 1].max()) < 1.0, errs.max(0)


@pytest.mark.slow
def test_match_no_hits_returns_guess():
    g = occ.init((20, 20), 0.1)
    guess = jnp.array([1.0, 1.0, 0.3], jnp.float32)
    out = slam.match_scan(g, jnp.full((8,), 2.0), jnp.linspace(-1, 1, 8), guess, 2.0)
    np.testing.assert_array_equal(np.asarray(out), np.asarray(guess))


def test_solve3_matches_numpy():
    """The closed-form 3 x 3 solve of the Gauss-Newton step equals numpy's LU solve on random
    symmetric positive-definite systems (as J^T J + damping), and a batch of them under vmap."""
    rng = np.random.default_rng(0)
    j = rng.normal(size=(64, 20, 3))
    a = np.einsum("bni,bnj->bij", j, j) + 1e-3 * np.eye(3)
    b = rng.normal(size=(64, 3))
    out = np.asarray(jax.jit(jax.vmap(slam.solve3))(jnp.asarray(a, jnp.float32), jnp.asarray(b, jnp.float32)))
    ref = np.linalg.solve(a, b[..., None])[..., 0]
    np.testing.assert_allclose(out, ref, rtol=2e-3, atol=2e-4 * np.abs(ref).max())


def test_odometry_delta_compose_roundtrip():
    a = jnp.array([1.0, 2.0, 0.4])
    b = jnp.array([1.3, 2.5, -0.2])
    np.testing.assert_allclose(np.asarray(slam.compose(a, slam.odometry_delta(a, b))), np.asarray(b), atol=1e-6)


@pytest.mark.slow
def test_slam_bounds_drift_of_noisy_odometry():
    """A 240-step drive in the office (corridor, then into the hall) with noisy odometry: odometry
    alone drifts without bound; SLAM (no loop closure) drifts far less and stops drifting once the
    robot stays in mapped space."""
    world, starts = jr.worlds.make_generator("office").make(0)
    params = RobotParams(odom_noise_v=0.05, odom_noise_w=0.1, odom_noise_drift=0.05)
    start = jnp.asarray([2.0, 5.0, 0.0], jnp.float32)  # corridor, facing east
    # drive east along the corridor and back, with gentle weaving
    t = np.arange(240)
    acts = np.stack([np.where(t < 150, 0.8, 0.8), np.where((t >= 140) & (t < 150), 1.0, 0.15 * np.sin(t / 8))], -1)
    acts = np.where((t >= 140)[:, None] & (t < 150)[:, None], np.array([0.1, 1.0]), acts)

    def body(carry, xs):
        rs, st, key = carry
        a, = xs
        key, k = jax.random.split(key)
        prev_odom = rs.odom_pose
        rs = step_robot(world, rs, a, params, k)
        r = lidar(world, rs.pose, ANG, RMAX)
        st = slam.slam_step(st, slam.odometry_delta(prev_odom, rs.odom_pose), r, ANG, RMAX)
        return (rs, st, key), (rs.pose, rs.odom_pose, st.pose)

    st0 = slam.slam_init(world.shape, world.resolution, start)
    st0 = slam.slam_step(st0, jnp.zeros(3), lidar(world, start, ANG, RMAX), ANG, RMAX)
    run = jax.jit(lambda: jax.lax.scan(body, (init_robot(start), st0, jax.random.PRNGKey(0)),
                                       (jnp.asarray(acts, jnp.float32),))[1])
    true, odom, est = (np.asarray(x) for x in run())
    e_odom = np.hypot(*(odom[:, :2] - true[:, :2]).T)
    e_slam = np.hypot(*(est[:, :2] - true[:, :2]).T)
    a_slam = _angdiff(est[:, 2], true[:, 2])
    print(f"final odom err {e_odom[-1]:.3f} m, slam max {e_slam.max():.3f} m, slam max angle {np.rad2deg(a_slam.max()):.2f} deg")
    assert np.abs(true[-1, :2] - true[0, :2]).max() < 8  # it did move
    assert e_odom[-1] > 0.2
    assert e_slam.max() < 0.15 and np.rad2deg(a_slam.max()) < 2.0
    assert e_slam[-1] < 0.5 * e_odom[-1]

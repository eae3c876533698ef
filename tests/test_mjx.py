"""The MJX rigid-body backend (`jaxrobot.physics`, `backend="mjx"` of TMazeSearch / ObjectSearch):
its config checks, the physics model it writes, agreement with the kinematic backend in free space,
no penetration at walls, a hand-checked push, and the envs on it. Everything that compiles MJX is in
the slow tier (an MJX step compiles for 10-70 s on the 2-core CPU); the env-contract tests over the
mjx backend are in tests/test_env_contract.py."""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxrobot as jr
from jaxrobot import physics as P
from jaxrobot import robot as rb
from jaxrobot.config import ConfigError
from jaxrobot.worlds.clearance import clearance
from reference import open_room, stacked

R = 0.15  # robot radius, metres



# ------------------------------------------------------------------ config and model (fast)
def test_backend_and_physics_config_errors_name_the_problem():
    with pytest.raises((ValueError, ConfigError), match="backend must be one of"):
        jr.make("TMazeSearch", backend="bullet")
    with pytest.raises((ValueError, ConfigError), match="whole number of physics.timestep"):
        jr.make("TMazeSearch", backend="mjx", physics={"timestep": 0.03, "contact_timeconst": 0.06})
    with pytest.raises((ValueError, ConfigError), match="movable must be one of"):
        jr.make("ObjectSearch", backend="mjx", physics={"movable": "some"})
    with pytest.raises((ValueError, ConfigError), match="robot_mass must be > 0"):
        P.PhysicsConfig(robot_mass=-1.0)
    with pytest.raises((ValueError, ConfigError), match="contact_timeconst"):
        P.PhysicsConfig(timestep=0.02, contact_timeconst=0.02)
    with pytest.raises(KeyError, match="robot_mas"):
        jr.make("TMazeSearch", backend="mjx", physics={"robot_mas": 3.0})


def test_physics_model_has_the_documented_bodies_joints_and_drive():
    """The MJCF of the physics model, compiled by MuJoCo itself: 3 robot dofs + 2 per movable
    object slot, velocity servos with kv = mass / tau and the force limit mass * max_accel, the
    robot's mass and the spheres' sizes."""
    mujoco = pytest.importorskip("mujoco")
    cfg = P.PhysicsConfig(movable="all", robot_mass=8.0, drive_tau=0.02, max_accel=10.0, floor_friction=0.5)
    m = mujoco.MjModel.from_xml_string(P.mjcf_scene(5, 3, R, cfg))
    assert (m.nq, m.nv, m.nu) == (3 + 6, 3 + 6, 3)
    assert m.ngeom == 5 + 3 + 1 + 3
    rid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "robot")
    assert m.body_mass[rid] == pytest.approx(8.0)
    assert m.geom_size[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "robot"), 0] == pytest.approx(R)
    np.testing.assert_allclose(m.actuator_gainprm[:2, 0], 8.0 / 0.02)  # kv, N s / m
    np.testing.assert_allclose(m.actuator_forcerange[:2], [[-80.0, 80.0]] * 2)
    inertia = 0.4 * 8.0 * R * R
    assert m.actuator_gainprm[2, 0] == pytest.approx(inertia / 0.02)
    assert m.opt.timestep == pytest.approx(0.01) and tuple(m.opt.gravity) == (0.0, 0.0, 0.0)
    # Coulomb floor friction of the movable objects: mu m g on each slide joint
    np.testing.assert_allclose(m.dof_frictionloss[3:], 0.5 * 2.0 * 9.81)
    assert P.mjcf_scene(5, 3, R, P.PhysicsConfig()).count("<body") == 1  # movable "none": the robot only


# ------------------------------------------------------------------ physics (slow: compiles MJX)
def _rollouts(world, poses, commands, steps, cfg=P.PhysicsConfig()):
    """MJX and kinematic trajectories (B, steps, 3) and the MJX clearance - R (B, steps) under
    per-step commands (B, steps, 2) in [-1, 1]."""
    sc = P.MjxScene(stacked(world), R, cfg)
    params = rb.RobotParams(radius=R, max_speed=0.5, max_turn=1.5, dt=0.1, substeps=2)

    def run(pose, cmds):
        d = sc.init(0, pose, world.obj_xy)

        def body(carry, a):
            d, km, kk = carry
            km, d, _ = sc.drive(d, 0, world, km, a, params)
            kk = rb.step_robot(world, kk, a, params)
            return (d, km, kk), (km.pose, kk.pose, clearance(world, km.pose[:2]) - R, km.collided)

        _, out = jax.lax.scan(body, (d, rb.init_robot(pose), rb.init_robot(pose)), cmds)
        return out

    return [np.asarray(x) for x in jax.jit(jax.vmap(run))(poses, commands)]


@pytest.mark.slow
def test_free_space_trajectories_match_the_kinematic_backend():
    """32 robots in an open 12 m room under constant commands (speeds 0.15-0.5 m/s, turn rates up to
    +-1.5 rad/s): once the actuators settle (0.3 s), MJX and the kinematic backend started from the
    same pose follow the same trajectory to within 2 cm and 1 deg over 5 s (measured: see the
    printout), and the whole MJX run from rest stays within 2 cm / 1 deg of the kinematic one."""
    world = open_room()
    rng = np.random.default_rng(0)
    b, settle, n = 32, 3, 50
    poses = jnp.asarray(np.c_[rng.uniform(4.5, 7.5, (b, 2)), rng.uniform(-np.pi, np.pi, b)], jnp.float32)
    speed = rng.choice([-1.0, 1.0], b) * rng.uniform(0.3, 1.0, b)  # actions: 0.15-0.5 m/s either way
    cmds = jnp.asarray(np.repeat(np.c_[speed, rng.uniform(-1, 1, b)][:, None], settle + n, 1), jnp.float32)
    pm, pk, gap, _ = _rollouts(world, poses, cmds, settle + n)
    assert gap.min() > 0.5  # free space all along
    params = rb.RobotParams(radius=R, max_speed=0.5, max_turn=1.5, dt=0.1, substeps=2)

    def kin(pose, c):  # the kinematic robot from the settled MJX pose
        def body(st, a):
            st = rb.step_robot(world, st, a, params)
            return st, st.pose
        return jax.lax.scan(body, rb.init_robot(pose), c)[1]

    pk2 = np.asarray(jax.jit(jax.vmap(kin))(jnp.asarray(pm[:, settle - 1]), cmds[:, settle:]))

    def err(a, b):
        e = np.hypot(*(a[..., :2] - b[..., :2]).transpose(2, 0, 1))
        return e, np.rad2deg(np.abs((a[..., 2] - b[..., 2] + np.pi) % (2 * np.pi) - np.pi))

    e, a = err(pm[:, settle:], pk2)
    e0, a0 = err(pm, pk)
    print(f"settled: max position error {e.max() * 100:.2f} cm, heading {a.max():.3f} deg; "
          f"from rest: {e0.max() * 100:.2f} cm, {a0.max():.3f} deg")
    assert e.max() < 0.02 and a.max() < 1.0
    assert e0.max() < 0.02 and a0.max() < 1.0
    path = np.hypot(*np.diff(pk2[..., :2], axis=1).transpose(2, 0, 1)).sum(1)
    assert np.sort(path)[4] > 0.5  # the comparison is about motion, not standing still


@pytest.mark.slow
def test_no_penetration_on_1000_random_collisions():
    """1,000 robots driven at walls (T-maze worlds: random start, heading and turn rate, full speed
    for 3 s): the sphere never sinks more than 1 cm into a wall (exact clearance of the World's
    boxes), and most runs do hit one (measured on these 1,000 runs: deepest 6.5 mm, 93 % touch a
    wall; docs/mjx.md)."""
    env = jr.make("TMazeSearch")
    world = env.bank.world(0)
    rng = np.random.default_rng(1)
    b = 1000
    starts = np.asarray(env.bank.starts[0])[rng.integers(0, env.bank.starts.shape[1], b)]
    poses = jnp.asarray(np.c_[starts[:, :2], rng.uniform(-np.pi, np.pi, b)], jnp.float32)
    cmds = jnp.asarray(np.repeat(np.c_[np.ones(b), rng.uniform(-0.3, 0.3, b)][:, None], 30, 1), jnp.float32)
    pm, _, gap, hit = _rollouts(world, poses, cmds, 30)
    deepest = -gap.min()
    print(f"deepest penetration {deepest * 1000:.1f} mm; {hit.any(1).mean():.2f} of the runs touch a wall")
    assert hit.any(1).mean() > 0.7
    assert deepest < 0.01
    assert np.all(np.isfinite(pm))


def _push(world, cfg, robot_xy, cmds):
    """Object positions and velocities (T, M, 2) of an MJX run of `cmds` (T, 2) from `robot_xy`."""
    params = rb.RobotParams(radius=R, max_speed=0.5, max_turn=1.5, dt=0.1, substeps=2)
    sc = P.MjxScene(stacked(world), R, cfg)
    pose = jnp.array([robot_xy[0], robot_xy[1], 0.0])
    m = world.num_objects

    def body(carry, a):
        d, st = carry
        st, d, _ = sc.drive(d, 0, world, st, a, params)
        return (d, st), (d.qpos[3:3 + 2 * m].reshape(m, 2), d.qvel[3:3 + 2 * m].reshape(m, 2))

    run = jax.jit(lambda d: jax.lax.scan(body, (d, rb.init_robot(pose)), cmds)[1])
    return [np.asarray(x) for x in run(sc.init(0, pose, world.obj_xy))]


@pytest.mark.slow
def test_pushed_objects_conserve_momentum_and_friction_stops_them():
    """Hand-checked pushes (frictionless contacts, 2 kg objects of radius 0.2 m):
    (1) on a frictionless floor the robot (0.4 m/s) pushes object A into object B at rest, head-on,
    and backs off: A leaves with between 1 and 2 times the pusher's speed (a collision with the
    velocity-servoed robot, restitution between 0 and 1), and after A hits B the momentum along
    the line of centres is A's before the hit (to 2 %), B moves on faster than A, nothing moves
    sideways, and no kinetic energy appears; (2) with floor friction mu = 0.4 a pushed object
    stops u^2 / (2 mu g) after its release at speed u (to 15 %)."""
    room = open_room(10.0, 4.0)
    two = jr.worlds.add_objects(room, xy=[(2.5, 2.0), (4.0, 2.0)], radius=[0.2, 0.2], height=[0.5, 0.5],
                                color=[(200, 0, 0), (0, 200, 0)])
    cmds = jnp.asarray([[0.8, 0.0]] * 15 + [[-1.0, 0.0]] * 45, jnp.float32)
    cfg = P.PhysicsConfig(movable="all", friction=0.0, floor_friction=0.0, object_mass=2.0)
    xy, v = _push(two, cfg, (1.8, 2.0), cmds)
    u = v[20, 0, 0]  # A after the release, before it reaches B
    assert v[20, 1, 0] == 0.0 and 0.4 <= u <= 0.8
    hit = int(np.argmax(v[:, 1, 0] > 0))
    assert 20 < hit < 55
    after = v[-1]
    print(f"A leaves at {u:.3f} m/s; after the hit A {after[0, 0]:.3f}, B {after[1, 0]:.3f} m/s")
    assert after[0, 0] + after[1, 0] == pytest.approx(u, rel=0.02)
    assert after[1, 0] > after[0, 0] >= -1e-3
    assert np.abs(v[..., 1]).max() < 1e-4
    assert after[0, 0] ** 2 + after[1, 0] ** 2 <= u * u * 1.001

    one = jr.worlds.add_objects(room, xy=[(2.5, 2.0)], radius=[0.2], height=[0.5], color=[(200, 0, 0)])
    cfg = P.PhysicsConfig(movable="all", friction=0.0, floor_friction=0.4, object_mass=2.0)
    xy, v = _push(one, cfg, (1.8, 2.0), cmds)
    rel = int(np.argmax((v[:, 0, 0] > 0) & (np.arange(len(v)) >= 15)))  # the robot backs off from step 15
    u = v[14, 0, 0]
    travel = xy[-1, 0, 0] - xy[14, 0, 0]
    want = u * u / (2 * 0.4 * 9.81)
    print(f"friction: release speed {u:.3f} m/s; travel {travel * 100:.2f} cm vs u^2/(2 mu g) {want * 100:.2f} cm")
    assert u > 0.3 and rel >= 15
    assert abs(v[-1, 0, 0]) < 1e-3
    assert travel == pytest.approx(want, rel=0.15)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["TMazeSearch", "ObjectSearch"])
def test_env_on_mjx_tracks_the_physics_and_moves_objects(name):
    """The env on the mjx backend: the pipeline_state's robot pose is the MJX pose, the MJX time
    advances by dt per step, and with movable objects the World the sensors see (env.world(state))
    has the objects where MJX has them."""
    from conftest import CONTRACT_CONFIGS

    env = jr.make(name, backend="mjx", physics={"movable": "all"}, **CONTRACT_CONFIGS[name])
    s = jax.jit(env.reset)(jax.random.PRNGKey(2))
    step = jax.jit(env.step)
    a = jnp.zeros(env.action_spec.shape).at[0].set(1.0)
    for _ in range(5):
        s = step(s, a)
    ps = s.pipeline_state
    np.testing.assert_allclose(np.asarray(ps.robot.pose), np.asarray(env.physics.pose(ps.physics)), atol=1e-6)
    assert float(ps.physics.time) == pytest.approx(5 * env.config.dt, abs=1e-4)
    w = env.world(ps)
    np.testing.assert_allclose(np.asarray(w.obj_xy), np.asarray(env.physics.object_xy(ps.physics, ps.world_id,
                                                                                       env.bank.world(ps.world_id).obj_xy)))
    assert math.isfinite(float(s.reward))

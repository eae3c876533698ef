"""The wheeled robot of the MJX backend (`physics.robot: wheeled`, `jaxrobot.physics`): a
differential drive under gravity on two hinged wheels and two ball casters. Its model (fast), and
against independent references (slow tier: every test here compiles MJX): free-space motion
against the kinematic model, no penetration at walls, a hand-checked push."""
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
WHEELED = P.PhysicsConfig(robot="wheeled")
PARAMS = rb.RobotParams(radius=R, max_speed=0.5, max_turn=1.5, dt=0.1, substeps=2)



# ------------------------------------------------------------------ model (fast)
def test_wheeled_model_has_the_documented_bodies_drive_and_gravity():
    """The MJCF of the wheeled robot, compiled by MuJoCo: a free body (7 qpos, 6 dofs) plus two wheel
    hinges, two velocity actuators with the documented gain, gravity on, the robot's total mass, the
    wheels inside the robot's disc, the wheel-speed map of the (v, w) convention, and named errors."""
    mujoco = pytest.importorskip("mujoco")
    cfg = P.PhysicsConfig(robot="wheeled", movable="all", robot_mass=8.0, wheel_mass=0.4, wheel_radius=0.04,
                          axle_width=0.2)
    m = mujoco.MjModel.from_xml_string(P.mjcf_scene(5, 3, R, cfg))
    assert (m.nq, m.nv, m.nu) == (7 + 2 + 6, 6 + 2 + 6, 2)
    assert tuple(m.opt.gravity) == pytest.approx((0.0, 0.0, -9.81))
    assert m.opt.timestep == pytest.approx(0.005) and cfg.mjx_timeconst == pytest.approx(0.01)
    rid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "robot")
    assert m.body_subtreemass[rid] == pytest.approx(8.0)
    # kv: each wheel drives half the body's mass at the tyre plus its own spin inertia, over wheel_tau
    kv = (0.5 * 8.0 * 0.04 ** 2 + 0.4 * 0.4 * 0.04 ** 2) / cfg.wheel_tau
    np.testing.assert_allclose(m.actuator_gainprm[:2, 0], kv, rtol=1e-6)
    gid = {n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("robot", "wheel_left", "wheel_right",
                                                                         "floor")}
    assert m.geom_size[gid["robot"], 0] == pytest.approx(R)
    mujoco_data = mujoco.MjData(m)
    mujoco.mj_forward(m, mujoco_data)
    for side, y in (("left", 0.1), ("right", -0.1)):
        np.testing.assert_allclose(mujoco_data.geom_xpos[gid[f"wheel_{side}"]], [0.0, y, 0.04], atol=1e-9)
    assert P.mjcf_scene(5, 3, R, P.PhysicsConfig()).count('type="plane"') == 0  # planar: no floor
    # the (v, w) convention: w > 0 turns counter-clockwise, so the right wheel runs faster
    np.testing.assert_allclose(np.asarray(P.wheel_speeds(jnp.array([0.5, 0.0]), WHEELED)), [10.0, 10.0])
    np.testing.assert_allclose(np.asarray(P.wheel_speeds(jnp.array([0.0, 1.5]), WHEELED)), [-3.0, 3.0], rtol=1e-6)
    with pytest.raises((ValueError, ConfigError), match="robot must be one of"):
        P.PhysicsConfig(robot="legged")
    with pytest.raises(ValueError, match="wheels must fit inside"):
        P.mjcf_scene(1, 0, R, P.PhysicsConfig(robot="wheeled", axle_width=0.3))
    with pytest.raises((ValueError, ConfigError), match="whole number of physics.timestep"):
        jr.make("TMazeSearch", backend="mjx", physics={"robot": "wheeled", "timestep": 0.03})


# ------------------------------------------------------------------ physics (slow: compiles MJX)
def _rollouts(world, poses, commands, cfg):
    """MJX (wheeled) and kinematic trajectories (B, T, 3), the MJX clearance - R (B, T), collided
    flags (B, T) and the chassis height (B, T) metres under per-step commands (B, T, 2) in [-1, 1]."""
    sc = P.MjxScene(stacked(world), R, cfg)

    def run(pose, cmds):
        d = sc.init(0, pose, world.obj_xy)

        def body(carry, a):
            d, km, kk = carry
            km, d, _ = sc.drive(d, 0, world, km, a, PARAMS)
            kk = rb.step_robot(world, kk, a, PARAMS)
            return (d, km, kk), (km.pose, kk.pose, clearance(world, km.pose[:2]) - R, km.collided, d.qpos[2])

        _, out = jax.lax.scan(body, (d, rb.init_robot(pose), rb.init_robot(pose)), cmds)
        return out

    return [np.asarray(x) for x in jax.jit(jax.vmap(run))(poses, commands)]


def _err(a, b):
    """Position error (metres) and heading error (degrees) between pose arrays (..., 3)."""
    e = np.hypot(a[..., 0] - b[..., 0], a[..., 1] - b[..., 1])
    return e, np.rad2deg(np.abs((a[..., 2] - b[..., 2] + np.pi) % (2 * np.pi) - np.pi))


@pytest.mark.slow
def test_wheeled_free_space_motion_matches_the_kinematic_model():
    """Constant commands for 5 s in an open 12 m room: straight ahead and back, turns in place
    either way, and arcs of several radii forward and backward. Once the wheels have spun up
    (0.3 s from rest), the wheeled robot and the kinematic model started from the same pose stay
    within 2 cm and 1 deg over the next 5 s (measured: 0.32 cm, 0.26 deg). From rest the wheeled
    robot lags by at least its ramp's v^2 / (2 wheel_accel) = 1.6 cm at 0.5 m/s, and by up to
    7.7 cm and 9.1 deg on the tightest arc (the turn rate, the spin-up slip); the test bounds that
    at 10 cm and 10 deg, and the chassis stays on the floor."""
    world = open_room()
    cmds = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0], [0.8, 0.5], [1.0, 1.0], [0.3, -0.4],
                     [-0.6, -0.7], [0.5, 1.0], [-1.0, 0.3]], np.float32)
    b, settle, n = len(cmds), 3, 50
    rng = np.random.default_rng(0)
    poses = jnp.asarray(np.c_[rng.uniform(5.0, 7.0, (b, 2)), rng.uniform(-np.pi, np.pi, b)], jnp.float32)
    seq = jnp.asarray(np.repeat(cmds[:, None], settle + n, 1))
    pm, pk, gap, _, z = _rollouts(world, poses, seq, WHEELED)
    assert gap.min() > 0.5  # free space all along

    def kin(pose, c):  # the kinematic robot from the settled MJX pose
        def body(st, a):
            st = rb.step_robot(world, st, a, PARAMS)
            return st, st.pose
        return jax.lax.scan(body, rb.init_robot(pose), c)[1]

    pk2 = np.asarray(jax.jit(jax.vmap(kin))(jnp.asarray(pm[:, settle - 1]), seq[:, settle:]))
    e, a = _err(pm[:, settle:], pk2)
    e0, a0 = _err(pm, pk)
    for i, c in enumerate(cmds):
        print(f"command {c}: settled {e[i].max() * 100:.2f} cm {a[i].max():.3f} deg; "
              f"from rest {e0[i].max() * 100:.2f} cm {a0[i].max():.3f} deg")
    print(f"settled: max {e.max() * 100:.2f} cm, {a.max():.3f} deg; from rest: {e0.max() * 100:.2f} cm, "
          f"{a0.max():.3f} deg; chassis height {z.min() * 1000:.2f} .. {z.max() * 1000:.2f} mm")
    assert e.max() < 0.02 and a.max() < 1.0
    lag = 0.5 ** 2 / (2 * WHEELED.wheel_accel)  # metres behind, at least, after a ramp from rest to 0.5 m/s
    assert e0[0].max() > 0.8 * lag and e0.max() < 0.10 and a0.max() < 10.0
    assert np.abs(z).max() < 0.005  # on the floor: neither sinking nor hopping
    # the runs do move: straight 2.5 m, turns 7.5 rad
    assert np.hypot(*(pm[0, -1, :2] - pm[0, 0, :2])) > 2.3


@pytest.mark.slow
def test_wheeled_robot_stops_at_walls():
    """256 robots driven at full speed into the T-maze's walls (random start, heading and turn rate,
    3 s each): the bumper never sinks more than 1 cm into a wall (exact clearance of the World's
    boxes; measured 3.2 mm), most runs do hit one, nothing blows up, and the chassis stays on the
    floor to within 5 cm (measured: up to 3.7 cm, a pitch chatter while the tyres slip against a
    wall at full grip)."""
    env = jr.make("TMazeSearch")
    world = env.bank.world(0)
    rng = np.random.default_rng(1)
    b = 256
    starts = np.asarray(env.bank.starts[0])[rng.integers(0, env.bank.starts.shape[1], b)]
    poses = jnp.asarray(np.c_[starts[:, :2], rng.uniform(-np.pi, np.pi, b)], jnp.float32)
    cmds = jnp.asarray(np.repeat(np.c_[np.ones(b), rng.uniform(-0.3, 0.3, b)][:, None], 30, 1), jnp.float32)
    pm, _, gap, hit, z = _rollouts(world, poses, cmds, WHEELED)
    deepest = -gap.min()
    print(f"deepest penetration {deepest * 1000:.1f} mm; {hit.any(1).mean():.2f} of the runs touch a wall; "
          f"chassis height {z.min() * 1000:.2f} .. {z.max() * 1000:.2f} mm")
    assert hit.any(1).mean() > 0.7
    assert deepest < 0.01
    assert np.all(np.isfinite(pm)) and np.abs(z).max() < 0.05


def _push(world, cfg, robot_xy, cmds):
    """Object positions and velocities (T, M, 2) and robot poses (T, 3) of a wheeled MJX run of
    `cmds` (T, 2) from `robot_xy` heading +x."""
    sc = P.MjxScene(stacked(world), R, cfg)
    pose = jnp.array([robot_xy[0], robot_xy[1], 0.0])
    m = world.num_objects
    q0, v0 = sc.obj_qpos0, sc.obj_qvel0

    def body(carry, a):
        d, st = carry
        st, d, _ = sc.drive(d, 0, world, st, a, PARAMS)
        return (d, st), (d.qpos[q0:q0 + 2 * m].reshape(m, 2), d.qvel[v0:v0 + 2 * m].reshape(m, 2), st.pose)

    run = jax.jit(lambda d: jax.lax.scan(body, (d, rb.init_robot(pose)), cmds)[1])
    return [np.asarray(x) for x in run(sc.init(0, pose, world.obj_xy))]


@pytest.mark.slow
def test_wheeled_robot_pushes_objects_and_momentum_is_conserved():
    """The hand-checked push of the planar model, with the wheeled robot (frictionless bumper
    contacts, 2 kg objects of radius 0.2 m on a frictionless floor): the robot (0.4 m/s) pushes
    object A into object B at rest, head-on, and backs off. A leaves with between 1 and 2 times the
    pusher's speed; after A hits B the momentum along the line of centres is A's before the hit (to
    2 %), B moves on faster than A, nothing moves sideways, and no kinetic energy appears."""
    room = open_room(10.0, 4.0)
    two = jr.worlds.add_objects(room, xy=[(2.5, 2.0), (4.0, 2.0)], radius=[0.2, 0.2], height=[0.5, 0.5],
                                color=[(200, 0, 0), (0, 200, 0)])
    cmds = jnp.asarray([[0.8, 0.0]] * 15 + [[-1.0, 0.0]] * 45, jnp.float32)
    cfg = P.PhysicsConfig(robot="wheeled", movable="all", friction=0.0, floor_friction=0.0, object_mass=2.0)
    xy, v, pose = _push(two, cfg, (1.8, 2.0), cmds)
    u = v[20, 0, 0]  # A after the release, before it reaches B
    hit = int(np.argmax(v[:, 1, 0] > 0))
    after = v[-1]
    print(f"A leaves at {u:.3f} m/s; B hit at step {hit}; after the hit A {after[0, 0]:.3f}, B {after[1, 0]:.3f} m/s "
          f"(momentum {2 * (after[0, 0] + after[1, 0]):.4f} vs {2 * u:.4f} kg m/s); "
          f"max sideways speed {np.abs(v[..., 1]).max():.2e} m/s; robot heading drift {np.abs(pose[:, 2]).max():.2e} rad")
    assert v[20, 1, 0] == 0.0 and 0.4 <= u <= 0.8
    assert 20 < hit < 55
    assert after[0, 0] + after[1, 0] == pytest.approx(u, rel=0.02)
    assert after[1, 0] > after[0, 0] >= -1e-3
    assert np.abs(v[..., 1]).max() < 1e-3
    assert after[0, 0] ** 2 + after[1, 0] ** 2 <= u * u * 1.001
    assert pose[-1, 0] < pose[14, 0] - 0.5  # the robot did back off


@pytest.mark.slow
def test_tmaze_on_the_wheeled_robot_tracks_the_physics():
    """TMazeSearch with `physics.robot: wheeled` and a movable target: the pipeline_state's robot pose
    is the wheeled body's pose, the MJX time advances by dt per step, a full-speed command moves
    the robot about max_speed * dt per step once under way, and the World the sensors see has the
    objects where MJX has them."""
    from conftest import CONTRACT_CONFIGS

    env = jr.make("TMazeSearch", backend="mjx", physics={"robot": "wheeled", "movable": "all"},
                  **CONTRACT_CONFIGS["TMazeSearch"])
    s = jax.jit(env.reset)(jax.random.PRNGKey(2))
    step = jax.jit(env.step)
    a = jnp.zeros(env.action_spec.shape).at[0].set(1.0)
    poses = [np.asarray(s.pipeline_state.robot.pose)]
    for _ in range(6):
        s = step(s, a)
        poses.append(np.asarray(s.pipeline_state.robot.pose))
    ps = s.pipeline_state
    np.testing.assert_allclose(np.asarray(ps.robot.pose), np.asarray(env.physics.pose(ps.physics)), atol=1e-6)
    assert float(ps.physics.time) == pytest.approx(6 * env.config.dt, abs=1e-4)
    d = np.hypot(*np.diff(np.asarray(poses)[:, :2], axis=0).T)
    print("per-step travel (m):", np.round(d, 4))
    if not np.asarray(ps.robot.collided):
        assert d[-1] == pytest.approx(env.params.max_speed * env.config.dt, rel=0.05)
    w = env.world(ps)
    np.testing.assert_allclose(np.asarray(w.obj_xy), np.asarray(env.physics.object_xy(ps.physics, ps.world_id,
                                                                                       env.bank.world(ps.world_id).obj_xy)))
    assert math.isfinite(float(s.reward))

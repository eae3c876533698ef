"""SLAYO-RL's paper settings: the exploration map fed by the SLAM scan at the SLAM pose, the
12 m x 12 m MapSize, the camera geometry in which R_yolo grows toward contact (Fig. 3(c)), and the
shipped paper / ablation configs (every field pinned, SB3's PPO defaults, the three discounts)."""
import dataclasses
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml

import jaxrobot as jr
from jaxrobot import rewards as rw
from jaxrobot.agents import config as C
from jaxrobot.agents.ppo import PPOConfig
from jaxrobot.perception.detector import detect_geometric

ROOT = Path(__file__).resolve().parents[1]
PAPER_CAMERA = dict(camera_width=64, camera_height=64, camera_hfov=1.0472, camera_z=0.8, camera_pitch=-0.6)


def test_exp_options_reject_bad_input():
    with pytest.raises(ValueError, match="exp_source='slam'.*pose_source='slam'"):
        jr.make("TMazeSearch", exp_source="slam", pose_source="odometry")
    with pytest.raises(ValueError, match="exp_source must be one of"):
        jr.make("TMazeSearch", exp_source="lidar")
    with pytest.raises(ValueError, match="exp_map_size must be >= 0"):
        jr.make("TMazeSearch", exp_map_size=-1.0)
    with pytest.raises(ValueError, match="exp_map_size=3.0 m is smaller than the world"):
        jr.make("TMazeSearch", exp_map_size=3.0)


def _drive(env, steps=25, seed=0):
    s = jax.jit(env.reset)(jax.random.PRNGKey(seed))
    step = jax.jit(env.step)
    r_exp = []
    for t in range(steps):
        s = step(s, jnp.array([0.6, 0.4 * math.sin(0.3 * t)]))
        r_exp.append(float(s.metrics["r_exp"]))
    return s, np.array(r_exp)


@pytest.mark.slow
def test_mapsize_12m_is_eq_1_over_14400_pixels():
    """Map_exp with exp_map_size 12 m: the counts live in a (120, 120) map, R_exp telescopes to
    sum(counts) / 255 / 14,400 (Eq. 1-2, numpy), and the same drive earns the default map's R_exp
    scaled by its pixel count over 14,400 (the world's cells sit inside the big map, shifted)."""
    small = jr.make("TMazeSearch", pose_source="true", odom_noise_v=0.0, odom_noise_w=0.0, odom_noise_drift=0.0)
    big = jr.make("TMazeSearch", pose_source="true", odom_noise_v=0.0, odom_noise_w=0.0, odom_noise_drift=0.0,
                  exp_map_size=12.0)
    s_big, r_big = _drive(big)
    s_small, r_small = _drive(small)
    counts = np.asarray(s_big.pipeline_state.explore.counts, np.float64)
    assert counts.shape == (120, 120)
    s0 = jax.jit(big.reset)(jax.random.PRNGKey(0))
    c0 = np.asarray(s0.pipeline_state.explore.counts, np.float64)
    np.testing.assert_allclose(r_big.sum(), (counts.sum() - c0.sum()) / 255 / 14400, rtol=1e-4)
    cs = np.asarray(s_small.pipeline_state.explore.counts, np.float64)
    assert cs.sum() == pytest.approx(counts.sum(), rel=0.02)  # the same cells observed
    np.testing.assert_allclose(r_big.sum(), r_small.sum() * cs.size / 14400, rtol=0.02)
    # the shift puts the world in the middle: no count near the 12 m map's border
    assert counts[:20].sum() == 0 and counts[-20:].sum() == 0 and counts[:, :20].sum() == 0


@pytest.mark.slow
def test_exploration_map_from_slam_scan_at_slam_pose():
    """With exp_source "slam" the exploration map marks exactly the cells the SLAM map has
    observed (log-odds != 0), both fed by the same scan at the SLAM estimate."""
    env = jr.make("TMazeSearch", pose_source="slam", exp_source="slam", slam_fov=1.0472, odom_noise_v=0.0,
                  odom_noise_w=0.0, odom_noise_drift=0.0)
    s, r = _drive(env, steps=20)
    ps = s.pipeline_state
    seen = np.asarray(ps.explore.counts) > 0
    slam_seen = np.asarray(ps.slam.grid.log_odds) != 0
    assert seen.shape == slam_seen.shape
    assert np.array_equal(seen, slam_seen)
    assert r.sum() > 0
    # the SLAM lidar's opening decides what is explored: a 360-degree scan sees more than 60 degrees
    # (in the stem's corridor the side walls are close, so not many times more)
    full = jr.make("TMazeSearch", pose_source="slam", exp_source="slam", odom_noise_v=0.0, odom_noise_w=0.0,
                   odom_noise_drift=0.0)
    s_full, _ = _drive(full, steps=20)
    assert (np.asarray(s_full.pipeline_state.explore.counts) > 0).sum() > 1.15 * seen.sum()


def _r_yolo_along_approach(env, ds):
    """R_yolo of the exact box with the robot on the target's arm, facing it, `ds` metres of gap."""
    for i in range(env.bank.worlds.obj_xy.shape[0]):
        w = env.bank.world(i)
        t = np.asarray(w.obj_xy)[0]
        if t[0] > 4.5:  # a target at the far end of the east arm (a straight approach of 3 m)
            break
    out = []
    for d in ds:
        x = t[0] - float(w.obj_radius[0]) - env.config.robot_radius - d
        out.append(float(rw.r_yolo(detect_geometric(w, jnp.array([x, t[1], 0.0]), env.camera, 2))))
    return np.array(out)


@pytest.mark.slow
def test_paper_camera_moves_the_box_to_the_bottom_centre():
    """Fig. 3(c): with the paper config's camera, R_yolo grows monotonically as the robot closes in
    (from < 5e-5 at 3 m to > 8e-4 at contact); with the old camera (0.3 m, pitch -0.1) it barely
    changes (within a factor 2 between 3 m and contact)."""
    ds = np.linspace(3.0, 0.0, 16)
    new = _r_yolo_along_approach(jr.make("TMazeSearch", **PAPER_CAMERA), ds)
    assert np.all(np.diff(new) >= -1e-6)
    assert new[0] < 5e-5 and new[-1] > 8e-4
    old = _r_yolo_along_approach(jr.make("TMazeSearch"), ds)
    assert np.all(old > 0) and old.max() < 2 * old.min()


# ------------------------------------------------------------------ the shipped configs
def _yaml(name):
    return yaml.safe_load((ROOT / "configs" / f"{name}.yaml").read_text())


PAPER_LIKE = ["slayo_paper", "slayo_ablation", "slayo_ablation_noise", "slayo_ablation_cpu",
              "slayo_ablation_noise_cpu"]


@pytest.mark.parametrize("name", PAPER_LIKE)
def test_paper_configs_pin_every_field(name):
    raw = _yaml(name)
    spec = C.load(str(ROOT / "configs" / f"{name}.yaml"))
    env_fields = {f.name for f in dataclasses.fields(spec.env_config)}
    ppo_fields = {f.name for f in dataclasses.fields(PPOConfig)} - {"episode_length"}
    assert set(raw["env"]) == env_fields | {"name"}, "env fields not pinned"
    assert set(raw["ppo"]) == ppo_fields, "ppo fields not pinned"
    assert set(raw["run"]) == set(C.RUN_DEFAULTS), "run fields not pinned"
    assert (ROOT / "configs" / f"{name}.yaml").read_text() == C.packaged_config(name)
    # the recorded config (a run directory's config.yaml) holds every env field, linear_action too
    assert spec.raw["env"]["linear_action"] == "signed" and set(spec.raw["env"]) == env_fields | {"name"}


@pytest.mark.parametrize("name", PAPER_LIKE)
def test_paper_configs_are_sb3_ppo_with_the_paper_params(name):
    spec = C.load(str(ROOT / "configs" / f"{name}.yaml"))
    p, e = spec.ppo, spec.env_config
    # "gamma = 0.095; learning_rate = 0.0003; batch_size = 2048; optimizer_class = torch.optim.RMSprop"
    assert p.gamma == 0.095 and p.learning_rate == 3e-4 and p.samples_per_minibatch == 2048
    assert p.optimizer == "rmsprop_torch" and p.loss_convention == "sb3"
    # SB3 PPO defaults: n_steps 2048, n_epochs 10, clip 0.2, GAE 0.95, vf 0.5, ent 0, grad norm 0.5
    assert p.steps_per_iteration == 2048 and p.update_epochs == 10 and p.num_minibatches == 1
    assert (p.clip_eps, p.gae_lambda, p.vf_coef, p.ent_coef, p.max_grad_norm) == (0.2, 0.95, 0.5, 0.0, 0.5)
    assert p.hidden_sizes == (64, 64) and p.activation == "tanh" and p.init_log_std == 0.0
    assert p.distribution == "clip" and not p.normalize_obs and not p.clip_value_loss
    assert p.normalize_advantage and p.bootstrap_on_truncation and p.lr_schedule == "constant"
    # the paper's env: signed driving, the camera's opening for the SLAM lidar, 12 m map, rewards
    assert e.linear_action == "signed" and e.slam_fov == e.camera_hfov and e.exp_map_size == 12.0
    assert (e.w_exp, e.w_yolo, e.hit_reward, e.step_penalty) == (1.0, 1.0, 10.0, 0.001)
    assert {k: getattr(e, k) for k in PAPER_CAMERA} == PAPER_CAMERA
    if not name.endswith("_cpu"):
        assert e.pose_source == "slam" and e.exp_source == "slam" and p.num_envs == 1


@pytest.mark.parametrize("name", PAPER_LIKE[1:])
def test_ablation_configs_cover_three_rewards_times_three_discounts(name):
    spec = C.load(str(ROOT / "configs" / f"{name}.yaml"))
    st = spec.sweep["settings"]
    want = {(r, g) for r in ("r_exp", "r_yolo", "r_yolo+r_exp") for g in (0.095, 0.95, 0.99)}
    got = {(n.split("@")[0], s["gamma"]) for n, s in st.items()}
    assert got == want and len(st) == 9
    for n, s in st.items():
        r = n.split("@")[0]
        assert (s["exp"], s["yolo"]) == {"r_exp": (1.0, 0.0), "r_yolo": (0.0, 1.0), "r_yolo+r_exp": (1.0, 1.0)}[r]
        assert float(n.split("@")[1]) == s["gamma"]
    if name.endswith("_cpu"):
        assert spec.sweep["seeds"] >= 2
    else:
        assert spec.sweep["seeds"] >= 16 and spec.ppo.num_iterations * spec.ppo.steps_per_iteration >= 1_000_000
    noisy = "noise" in name
    assert (spec.env_config.det_miss_rate > 0 and spec.env_config.det_jitter > 0) == noisy


def test_setting_groups_split_label_and_group():
    from jaxrobot.agents.sweep import setting_groups

    g = setting_groups(["r_exp@0.95", "r_yolo@0.95", "r_exp@0.99", "plain"])
    assert g == {"0.95": [("r_exp@0.95", "r_exp"), ("r_yolo@0.95", "r_yolo")], "0.99": [("r_exp@0.99", "r_exp")],
                 "": [("plain", "plain")]}

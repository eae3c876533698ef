"""The tasks layer: the RL-IAC simulation (`jaxrobot.tasks.rliac`) shared by the experiment and the
SaliencyExploration env, its config nested in the env's config, and the experiment's re-exports."""
from __future__ import annotations

import dataclasses

import pytest

from jaxrobot._errors import ConfigError
from jaxrobot.agents.config import ConfigError as AgentsConfigError
from jaxrobot.envs.saliency_exploration import SaliencyExplorationConfig
from jaxrobot.experiments import rliac as X
from jaxrobot.tasks import rliac as T


def test_experiment_reexports_the_simulation():
    for name in ("RliacSimConfig", "Act", "build_world", "build_bank", "make_act", "progress_of"):
        assert getattr(X, name) is getattr(T, name), name
    assert AgentsConfigError is ConfigError


def test_experiment_config_embeds_the_sim_and_round_trips():
    from jaxrobot.experiments._common import parse_config

    sim_fields = {f.name for f in dataclasses.fields(T.RliacSimConfig)}
    exp_fields = {f.name for f in dataclasses.fields(X.RliacConfig)}
    assert "sim" in exp_fields and not sim_fields & exp_fields and len(sim_fields) == 36  # embedded, not repeated
    sim = T.RliacSimConfig(regions="rooms", camera_width=16, lr=0.5)
    cfg = X.RliacConfig(sim=sim, runs=3)
    assert cfg.sim == sim and cfg.runs == 3 and cfg.sim.camera_width == 16
    assert parse_config(X.RliacConfig, None, ["runs=3", "sim.regions=rooms", "sim.camera_width=16", "sim.lr=0.5"]) == cfg
    assert X.RliacConfig().sim == T.RliacSimConfig()  # the same defaults


def test_env_config_nests_the_sim_and_applies_mappings_over_its_defaults():
    default = SaliencyExplorationConfig().sim
    assert isinstance(default, T.RliacSimConfig)
    assert (default.regions, default.camera_width, default.camera_height) == ("rooms", 32, 24)
    c = SaliencyExplorationConfig(sim={"camera_width": 16, "camera_height": 12, "lr": 1})
    assert c.sim == dataclasses.replace(default, camera_width=16, camera_height=12, lr=1.0)
    assert isinstance(c.sim.lr, float)
    with pytest.raises(KeyError, match="camera_widht"):
        SaliencyExplorationConfig(sim={"camera_widht": 16})
    with pytest.raises(ValueError, match="sim must be"):
        SaliencyExplorationConfig(sim=3)
    with pytest.raises(ValueError, match="distill_pool"):
        SaliencyExplorationConfig(sim={"camera_width": 30})  # not divisible by distill_pool = 4


@pytest.mark.parametrize("field,value,message", [("history", 5, "history"), ("regions", "hex", "regions"),
                                                 ("samples_per_learn", 100_000, "samples_per_learn"),
                                                 ("lr", 0.0, "lr"), ("threshold", 1.5, "threshold")])
def test_sim_validation_names_the_field(field, value, message):
    bad = dataclasses.replace(T.RliacSimConfig(), **{field: value})
    with pytest.raises(ConfigError, match=f"sim.{message}"):
        bad.validate("sim")
    with pytest.raises(ConfigError, match=rf"RliacConfig\.sim\.{message}"):
        X.RliacConfig(sim=bad).validate()

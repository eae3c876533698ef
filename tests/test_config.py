"""jaxrobot.config: the one YAML loader, `--set` parser and set of type rules, as used by `jr.make`
overrides, `jaxrobot train`, `jaxrobot experiment` and `jaxrobot render`; named errors for every
config input gap; the resolved config recorded by a run directory reads back equal."""
from __future__ import annotations

import dataclasses
import math
import os

import pytest
import yaml
from hypothesis import given, settings, strategies as st

from _hyp import examples
from jaxrobot import cli
from jaxrobot import config as J
from jaxrobot.agents import config as C
from jaxrobot.agents.ppo import PPOConfig
from jaxrobot.envs.base import apply_overrides
from jaxrobot.envs.registry import default_config
from jaxrobot.experiments import _common
from jaxrobot.experiments.curious_george import CuriousGeorgeConfig
from jaxrobot.experiments.informed_search import InformedSearchConfig
from jaxrobot.experiments.rliac import RliacConfig
from jaxrobot.experiments.rliac_ppo import RliacPPOConfig


# ------------------------------------------------------------------------ number spellings
@pytest.mark.parametrize("text, want", [
    ("1e-3", 1e-3), ("1E-3", 1e-3), ("1.0e3", 1000.0), ("1.5e-3", 1.5e-3), ("-1e3", -1000.0),
    ("+2.5E+2", 250.0), (".5", 0.5), ("-.5", -0.5), ("1_000", 1000), ("1_000.5", 1000.5), ("3", 3),
    ("0.001", 0.001), ("1e3", 1000.0),
])
def test_yaml_number_spellings(text, want):
    got = J.parse_yaml(text)
    assert got == want and type(got) is type(want), (text, got)
    (path, value), = [J.parse_set(f"a.b={text}")]
    assert path == ("a", "b") and value == want and type(value) is type(want)


def test_non_numbers_stay_strings():
    for text in ("abc", "1e", "e3", "1.2.3", "1e-3x", "inf"):
        assert isinstance(J.parse_yaml(text), str), text
    assert J.parse_yaml(".inf") == math.inf and J.parse_yaml("true") is True


@settings(max_examples=examples(200), deadline=None)
@given(st.floats(allow_nan=False, allow_infinity=False, width=64))
def test_every_python_float_spelling_reads_back(x):
    for text in (repr(x), f"{x:e}", f"{x:E}", f"{x:.17e}"):
        assert J.parse_yaml(text) == float(text), text
    assert J.convert(f"{x:E}", float, "k") == float(f"{x:E}")


@pytest.mark.parametrize("spelling", ["1e-3", "1E-3", "0.001", "1.0e-3", "10e-4"])
def test_number_spellings_work_everywhere(spelling, tmp_path):
    want = float(spelling)
    # jaxrobot train: --set and a config file, for env and ppo sections alike
    spec = C.load(None, [f"env.step_penalty={spelling}", f"ppo.learning_rate={spelling}"])
    assert spec.env_config.step_penalty == want and spec.ppo.learning_rate == want
    f = tmp_path / "t.yaml"
    f.write_text(f"env:\n  name: TMazeSearch\n  step_penalty: {spelling}\nppo:\n  learning_rate: {spelling}\n")
    spec = C.load(str(f))
    assert spec.env_config.step_penalty == want and spec.ppo.learning_rate == want
    # jr.make's overrides: a numeric string is read as a number
    cfg = apply_overrides(default_config("TMazeSearch"), {"step_penalty": spelling}, "TMazeSearch")
    assert cfg.step_penalty == want and isinstance(cfg.step_penalty, float)
    # jaxrobot experiment
    rc = _common.parse_config(RliacConfig, None, [f"sim.lr={spelling}"])
    assert rc.sim.lr == want
    # jaxrobot render
    r = J.build(cli.RenderConfig, {"fps": J.parse_yaml(spelling)}, "render config")
    assert r.fps == want


def test_set_env_step_penalty_is_accepted():
    spec = C.load(None, ["env.step_penalty=1e-3"])
    assert spec.env_overrides["step_penalty"] == 1e-3
    assert spec.raw["env"]["step_penalty"] == 1e-3


def test_integral_numbers_for_int_fields():
    assert _common.parse_config(RliacConfig, None, ["runs=1e1", "sim.memory=2_048"]).runs == 10
    assert C.load(None, ["ppo.num_envs=1.6e1"]).ppo.num_envs == 16
    with pytest.raises(J.ConfigError, match=r"RliacConfig\.runs must be an integer, got 1\.5"):
        _common.parse_config(RliacConfig, None, ["runs=1.5"])


# ------------------------------------------------------------------------------- type rules
@dataclasses.dataclass(frozen=True)
class Cam:
    width: int = 32
    hfov: float = 1.0


@dataclasses.dataclass(frozen=True)
class Robot:
    camera: Cam = Cam()
    radius: float = 0.15
    name: str = "r"
    fast: bool = False
    sizes: tuple = (64, 64)
    names: tuple[str, ...] = ()
    pair: tuple[int, float] = (1, 2.0)
    options: tuple = ()
    colours: tuple = ((1, 2, 3), (4, 5, 6))
    limit: int | None = None

    def __post_init__(self):
        if self.radius <= 0:
            raise ValueError(f"radius must be > 0, got {self.radius}")


def test_nested_dataclasses_are_embedded():
    r = J.build(Robot, J.parse_sets(["camera.width=64", "radius=.2"]), "robot")
    assert r.camera == Cam(64, 1.0) and r.radius == 0.2
    r2 = J.replace(r, {"camera": {"hfov": 2}}, "robot")
    assert r2.camera == Cam(64, 2.0)  # the other nested field is kept
    with pytest.raises(J.UnknownKeyError, match=r"\['widht'\] in robot\.camera; known keys: \['hfov', 'width'\]"):
        J.build(Robot, {"camera": {"widht": 3}}, "robot")
    with pytest.raises(J.ConfigError, match="robot.camera must be a mapping"):
        J.build(Robot, {"camera": 3}, "robot")


def test_type_rules_convert_and_name_the_key():
    r = J.build(Robot, {"sizes": [8, 4.0], "names": ["a", "b"], "pair": [3, 4], "options": {"b": 1, "a": [1, 2]},
                        "colours": [[7, 8, 9]], "limit": 5, "fast": True}, "robot")
    assert r.sizes == (8, 4) and all(type(v) is int for v in r.sizes)
    assert r.names == ("a", "b") and r.pair == (3, 4.0) and type(r.pair[1]) is float
    assert r.options == (("a", (1, 2)), ("b", 1))  # a mapping -> sorted (key, value) pairs
    assert r.colours == ((7, 8, 9),) and r.limit == 5 and r.fast is True
    assert J.build(Robot, {"limit": None}, "robot").limit is None
    for values, needle in [({"fast": 1}, "robot.fast must be true or false"),
                           ({"radius": "abc"}, "robot.radius must be a number, got 'abc'"),
                           ({"radius": True}, "robot.radius must be a number"),
                           ({"name": 3}, "robot.name must be a string"),
                           ({"sizes": 3}, "robot.sizes must be a list"),
                           ({"sizes": [1.5]}, r"robot.sizes\[0\] must be an integer"),
                           ({"pair": [1]}, "robot.pair must have 2 entries"),
                           ({"names": [1]}, r"robot.names\[0\] must be a string"),
                           ({"radius": -1}, "robot: radius must be > 0, got -1.0")]:
        with pytest.raises(J.ConfigError, match=needle):
            J.build(Robot, values, "robot")
    with pytest.raises(J.UnknownKeyError) as e:
        J.build(Robot, {"radios": 1}, "robot")
    assert isinstance(e.value, KeyError) and isinstance(e.value, ValueError)
    assert str(e.value).startswith("unknown key(s) ['radios'] in robot; known keys: ['camera', 'colours'")


@settings(max_examples=examples(50), deadline=None)
@given(num_envs=st.integers(1, 4096), lr=st.floats(1e-8, 1.0), gamma=st.floats(0, 1),
       hidden=st.lists(st.integers(1, 512), min_size=1, max_size=4), norm=st.booleans(),
       act=st.sampled_from(["tanh", "relu"]))
def test_to_dict_build_round_trip(num_envs, lr, gamma, hidden, norm, act):
    p = PPOConfig(num_envs=num_envs, learning_rate=lr, gamma=gamma, hidden_sizes=tuple(hidden), normalize_obs=norm,
                  activation=act)
    text = yaml.safe_dump(J.to_dict(p))
    assert J.build(PPOConfig, J.parse_yaml(text), "ppo") == p


def test_set_parser_errors():
    with pytest.raises(J.ConfigError, match="key=value"):
        J.parse_set("novalue")
    with pytest.raises(J.ConfigError, match="bad key"):
        J.parse_set("a..b=1")
    with pytest.raises(J.ConfigError, match="not valid YAML"):
        J.parse_set("a=[1")
    with pytest.raises(J.ConfigError, match="'a' is not a section"):
        J.apply_sets({"a": 3}, ["a.b=1"])
    assert J.apply_sets({"a": {"x": 1}}, ["a.y=2", "a.x=3"]) == {"a": {"x": 3, "y": 2}}


# --------------------------------------------------------------------- unreadable config files
BAD_FILES = [
    (b"", "is empty"),
    (b"# only a comment\n\n  # another\n", "has only comments"),
    (b"{}\n", "is an empty mapping"),
    (b"ppo: {learning_rate: 1.0}\n# caf\xe9\n", "is not UTF-8 text"),
    (b"ppo: [unclosed\n", "is not valid YAML"),
    (b"- a\n- b\n", "must be a mapping of key: value at the top level, got a list"),
    (b"just text\n", "got a str"),
]


@pytest.mark.parametrize("data, needle", BAD_FILES)
def test_unreadable_configs_are_named_errors_everywhere(tmp_path, data, needle):
    f = tmp_path / "bad.yaml"
    f.write_bytes(data)
    for load in (J.load_yaml, C.load, lambda p: _common.parse_config(RliacConfig, p, [])):
        with pytest.raises(J.ConfigError, match=needle) as e:
            load(str(f))
        assert str(f) in str(e.value)
    with pytest.raises(SystemExit) as e:
        cli.main(["render", "--config", str(f)])
    assert str(f) in str(e.value.code) and needle.split()[-1] in str(e.value.code)
    with pytest.raises(SystemExit) as e:
        cli.main(["train", "--config", str(f), "--out", str(tmp_path / "run")])
    assert str(f) in str(e.value.code) and not (tmp_path / "run").exists()


def test_empty_config_does_not_train_on_builtin_defaults(tmp_path):
    f = tmp_path / "empty.yaml"
    f.write_text("")
    with pytest.raises(J.ConfigError, match="holds no settings.*omit the config to use the packaged default"):
        C.load(str(f))


def test_missing_and_directory_configs(tmp_path):
    with pytest.raises(J.ConfigError, match="config file not found"):
        J.load_yaml(tmp_path / "nope.yaml")
    with pytest.raises(J.ConfigError, match="is not a file"):
        J.load_yaml(tmp_path)
    with pytest.raises(J.UnknownKeyError, match="no packaged config named 'nope'; packaged: .*slayo_tmaze"):
        J.packaged_text("nope")


# ------------------------------------------------------------------- the recorded config
@pytest.mark.parametrize("name", ["slayo_tmaze", "slayo_paper", "slayo_gpu", "slayo_ablation", "slayo_pixels", "object_search",
                                  "object_search_gpu", "saliency_exploration", "saliency_exploration_gpu"])
def test_recorded_train_config_round_trips(name, tmp_path):
    spec = C.load(None, ["env.step_penalty=2e-3"] if name.startswith("slayo") else [], default=name)
    # every field of every section is recorded, defaults included
    env_fields = {f.name for f in dataclasses.fields(spec.env_config)}
    assert set(spec.raw["env"]) == env_fields | {"name"}
    assert set(spec.raw["ppo"]) == {f.name for f in dataclasses.fields(PPOConfig)} - {"episode_length"}
    assert set(spec.raw["run"]) == set(C.RUN_DEFAULTS)
    path = tmp_path / "config.yaml"
    J.dump_yaml(spec.raw, path)  # what a run directory holds
    again = C.load(str(path))
    assert again.env_config == spec.env_config and again.ppo == spec.ppo and again.run == spec.run
    assert again.sweep == spec.sweep and again.raw == spec.raw and again.env_name == spec.env_name


@pytest.mark.parametrize("cls", [RliacConfig, RliacPPOConfig, InformedSearchConfig, CuriousGeorgeConfig])
def test_experiment_out_dir_records_the_resolved_config(cls, tmp_path):
    sets = {RliacConfig: ["runs=2", "sim.lr=5e-3"], RliacPPOConfig: ["run_dirs=[runs/a, runs/b]", "runs=3"],
            InformedSearchConfig: ["env_set=[step_penalty=1e-3]", "runs=3"], CuriousGeorgeConfig: ["time_budget=10"]}
    cfg = _common.parse_config(cls, None, sets[cls])
    out = _common.out_dir(str(tmp_path / "x"), "x", cfg)
    recorded = J.load_yaml(os.path.join(out, "config.yaml"))
    assert set(recorded) == {f.name for f in dataclasses.fields(cls)}
    if cls is RliacConfig:  # the embedded simulation config: every field, as a mapping
        assert set(recorded["sim"]) == {f.name for f in dataclasses.fields(cfg.sim)} and recorded["sim"]["lr"] == 5e-3
    assert _common.parse_config(cls, os.path.join(out, "config.yaml"), []) == cfg


def test_search_env_overrides_use_the_set_parser():
    cfg = _common.parse_config(InformedSearchConfig, None, ["env_set=[step_penalty=1e-3, camera_z=1.2E0]"])
    over = J.apply_sets({}, cfg.env_set)
    ecfg = apply_overrides(default_config("ObjectSearch"), over, "ObjectSearch")
    assert ecfg.step_penalty == 1e-3 and ecfg.camera_z == 1.2

"""jaxrobot's config system: one YAML loader, one `--set key.sub=value` parser and one set of type
rules that turn mappings into (nested) frozen dataclasses. `jr.make` overrides, `jaxrobot train`,
`jaxrobot experiment` and `jaxrobot render` all go through it; it imports nothing from the rest of
jaxrobot except the leaf `_errors`.

    load_yaml(path)                 -> dict     a config file (errors name the file and the problem)
    parse_yaml(text, source)        -> value    YAML text, with every number spelling of YAML 1.2
    parse_sets(["a.b=1e-3", ...])   -> dict     {"a": {"b": 0.001}}; apply_sets(mapping, items)
    build(Cls, mapping, where)      -> Cls      unknown keys and wrong types named; nested dataclasses
    replace(obj, mapping, where)    -> obj'     build() starting from an existing instance
    to_dict(obj)                    -> dict     every field (defaults included), YAML-safe; build()
                                                of it gives an equal object
    packaged_text(name)             -> str      a config shipped with the package (top-level configs/)

Type rules (the field's annotation, else the type of its default): bool fields take only true /
false; int fields take integers and integral floats (`1e3`); float fields take any number; numbers
may be spelt `1e-3`, `1E-3`, `.5`, `1_000`, `1.0e3` in files, in `--set` and as numeric strings in
Python; str fields take strings; `tuple[X, ...]` / `tuple[A, B]` convert each entry; a bare `tuple`
turns lists into tuples (recursively; entries take the type of the default's entries when those all
share one) and a mapping into its sorted (key, value) pairs; `X | None` takes None; a dataclass
field takes a mapping of its own fields (embedded, not flattened: `--set camera.width=64`).
"""
from __future__ import annotations

import copy
import dataclasses
import math
import os
import re
import types
import typing
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np
import yaml

from ._errors import ConfigError

__all__ = ["ConfigError", "UnknownKeyError", "Loader", "parse_yaml", "load_yaml", "read_mapping",
           "packaged_dir", "packaged_names", "packaged_text", "packaged_path", "parse_set", "parse_sets",
           "apply_sets", "merge", "field_types", "convert", "build", "replace", "to_dict", "dump_yaml"]


class UnknownKeyError(ConfigError, KeyError):
    """A config names a key (or section, or environment) that does not exist; the message lists
    the known ones. Both a ConfigError and a KeyError."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


# ------------------------------------------------------------------------------------------ YAML
class Loader(yaml.SafeLoader):
    """PyYAML's safe loader, reading every YAML 1.2 float spelling as a float (PyYAML's YAML 1.1
    rules read `1e-3`, `1E-3` and `1.0e3` as strings)."""


Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?(?:[eE][-+]?[0-9]+)
                    |[-+]?\.[0-9][0-9_]*(?:[eE][-+]?[0-9]+)?)$""", re.X),
    list("-+0123456789."))


def parse_yaml(text: str, source: str = "<string>"):
    """The value of YAML `text` (any type; None for an empty document); ConfigError naming `source`
    when it is not valid YAML."""
    try:
        return yaml.load(text, Loader=Loader)
    except yaml.YAMLError as e:
        raise ConfigError(f"config {source} is not valid YAML: {e}") from None


def _read_text(path) -> str:
    path = os.fspath(path)
    if not os.path.exists(path):
        raise ConfigError(f"config file not found: {path}")
    if not os.path.isfile(path):
        raise ConfigError(f"config {path} is not a file")
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as e:
        raise ConfigError(f"config {path} cannot be read: {e.strerror or e}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(f"config {path} is not UTF-8 text (byte 0x{data[e.start]:02x} at offset "
                          f"{e.start}); save it as UTF-8") from None


def _mapping(text: str, source: str) -> dict:
    value = parse_yaml(text, source)
    if value is None or value == {}:
        what = ("is an empty mapping" if value == {} else "has only comments" if text.strip()
                else "is empty")
        raise ConfigError(f"config {source} {what}: it holds no settings (omit the config to use the "
                          "packaged default, or write the keys to set)")
    if not isinstance(value, dict):
        raise ConfigError(f"config {source} must be a mapping of key: value at the top level, got a "
                          f"{type(value).__name__}")
    return value


def load_yaml(path) -> dict:
    """The top-level mapping of YAML file `path`. ConfigError naming the file when it is missing, not
    a file, not UTF-8, empty (no text, only comments, or `{}`: a file that sets nothing is taken
    for a mistake, never for "the defaults"), not valid YAML, or not a mapping at the top level."""
    return _mapping(_read_text(path), os.fspath(path))


# ------------------------------------------------------------------------------ packaged configs
def packaged_dir() -> Path:
    """The folder of the configs shipped with jaxrobot: `jaxrobot/configs/` inside an installed
    wheel, else the repository's top-level `configs/` (a source checkout or editable install)."""
    here = Path(__file__).resolve().parent
    for d in (here / "configs", here.parent / "configs"):
        if d.is_dir():
            return d
    raise ConfigError(f"the packaged configs are missing (looked in {here / 'configs'} and "
                      f"{here.parent / 'configs'})")


def packaged_names() -> list[str]:
    """Names (without `.yaml`) of every packaged config."""
    return sorted(p.stem for p in packaged_dir().glob("*.yaml"))


def packaged_path(name: str) -> Path:
    """Path of packaged config `name` (`<packaged_dir>/<name>.yaml`); ConfigError listing the known
    names when there is none."""
    p = packaged_dir() / f"{name}.yaml"
    if not p.is_file():
        raise UnknownKeyError(f"no packaged config named {name!r}; packaged: {packaged_names()}")
    return p


def packaged_text(name: str) -> str:
    """Text of packaged config `name`."""
    return _read_text(packaged_path(name))


def read_mapping(path, default: str | None = None) -> tuple[dict, str]:
    """(mapping, source) of config file `path`, or of packaged config `default` when `path` is None
    (({}, "defaults") when both are None). Errors as `load_yaml`."""
    if path is not None:
        return load_yaml(path), os.fspath(path)
    if default is None:
        return {}, "defaults"
    src = f"<packaged {default}.yaml>"
    return _mapping(packaged_text(default), src), src


# -------------------------------------------------------------------------------------- --set
def parse_set(item: str) -> tuple[tuple[str, ...], Any]:
    """`"a.b.c=value"` -> (("a", "b", "c"), value), the value read as YAML (so `1e-3` is a float,
    `[8, 4]` a list, `{k: v}` a mapping, `true` a bool). ConfigError naming the item when it has no
    `=`, an empty key part, or a value that is not valid YAML."""
    if not isinstance(item, str) or "=" not in item:
        raise ConfigError(f"--set expects key=value, got {item!r}")
    key, text = item.split("=", 1)
    parts = tuple(p.strip() for p in key.strip().split("."))
    if not all(parts):
        raise ConfigError(f"--set: bad key {key!r} in {item!r} (dotted names, e.g. ppo.learning_rate)")
    try:
        value = yaml.load(text, Loader=Loader)
    except yaml.YAMLError as e:
        raise ConfigError(f"--set {key}: value {text!r} is not valid YAML: {e}") from None
    return parts, value


def apply_sets(mapping: Mapping | None, items: Iterable[str]) -> dict:
    """A copy of `mapping` with every `key.sub=value` of `items` applied in order (later items win;
    dotted keys create nested mappings). ConfigError when a dotted key passes through a value that
    is not a mapping."""
    out = copy.deepcopy(dict(mapping or {}))
    for item in items:
        parts, value = parse_set(item)
        node = out
        for i, p in enumerate(parts[:-1]):
            nxt = node.get(p)
            if nxt is None:
                nxt = node[p] = {}
            elif not isinstance(nxt, dict):
                raise ConfigError(f"--set {'.'.join(parts)}: {'.'.join(parts[:i + 1])!r} is not a section "
                                  f"(it is {nxt!r})")
            node = nxt
        node[parts[-1]] = value
    return out


def parse_sets(items: Iterable[str]) -> dict:
    """`apply_sets({}, items)`: the nested mapping of `key.sub=value` items."""
    return apply_sets({}, items)


def merge(base: Mapping | None, over: Mapping | None) -> dict:
    """Deep merge: `over`'s keys win; mappings present in both are merged recursively."""
    out = copy.deepcopy(dict(base or {}))
    for k, v in (over or {}).items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


# ------------------------------------------------------------------------------------ type rules
_MISSING = object()


def field_types(cls) -> dict[str, Any]:
    """{field name: annotation} of dataclass `cls`, resolved (string annotations evaluated); a field
    whose annotation cannot be resolved maps to None (its default's type is used instead)."""
    try:
        hints = typing.get_type_hints(cls)
    except Exception:  # an annotation naming something not importable here
        hints = {}
    return {f.name: hints.get(f.name) for f in dataclasses.fields(cls)}


def _number(value):
    """A number from a numeric string (`"1e-3"`, `"1_000"`), else `value` unchanged."""
    if isinstance(value, str):
        try:
            v = yaml.load(value, Loader=Loader)
        except yaml.YAMLError:
            return value
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            return v
    return value


def _is_num(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def _tuple_like(value, default, where: str):
    """Bare `tuple` fields: lists -> tuples recursively, mapping -> sorted (key, value) pairs; entries
    take the type of the default's entries when those all share one (int, float, str, tuple)."""
    if isinstance(value, Mapping):
        value = tuple(sorted(value.items(), key=lambda kv: str(kv[0])))
    if not isinstance(value, (list, tuple)):
        raise ConfigError(f"{where} must be a list, got {value!r}")
    proto = None
    if isinstance(default, tuple) and default:
        kinds = {type(d) for d in default}
        if len(kinds) == 1 and next(iter(kinds)) in (int, float, str, bool, tuple):
            proto = default[0]
    out = []
    for i, v in enumerate(value):
        if proto is not None:
            v = convert(v, None, f"{where}[{i}]", proto)
        elif isinstance(v, (list, tuple, Mapping)) and not isinstance(v, str):
            v = _tuple_like(v, (), f"{where}[{i}]")
        out.append(v)
    return tuple(out)


def convert(value, typ, where: str, default=_MISSING):
    """`value` converted to the type `typ` (an annotation; None: the type of `default`) by the type
    rules of the module docstring; ConfigError naming `where` when it is not one."""
    if typ is None or typ is typing.Any:
        if default is _MISSING or default is None:
            return value
        typ = type(default)
    origin = typing.get_origin(typ)
    args = typing.get_args(typ)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        rest = [a for a in args if a is not type(None)]
        errors = []
        for a in rest:
            try:
                return convert(value, a, where, _MISSING if default is None else default)
            except ConfigError as e:
                errors.append(str(e))
        raise ConfigError(errors[0] if len(errors) == 1 else f"{where}: {value!r} matches none of {rest}")
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(f"{where} must be one of {list(args)}, got {value!r}")
        return value
    if dataclasses.is_dataclass(typ) and isinstance(typ, type):
        if isinstance(value, typ):
            return value
        base = default if isinstance(default, typ) else None
        return build(typ, value, where, base=base)
    if typ is bool or typ is np.bool_:
        if not isinstance(value, (bool, np.bool_)):
            raise ConfigError(f"{where} must be true or false, got {value!r}")
        return bool(value)
    if typ is int:
        value = _number(value)
        if isinstance(value, (bool, np.bool_)) or not _is_num(value) or not math.isfinite(float(value)) \
                or float(value) != int(value):
            raise ConfigError(f"{where} must be an integer, got {value!r}")
        return int(value)
    if typ is float:
        value = _number(value)
        if not _is_num(value):
            raise ConfigError(f"{where} must be a number, got {value!r}")
        return float(value)
    if typ is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where} must be a string, got {value!r}")
        return value
    if typ is tuple or origin is tuple:
        if origin is tuple and args and not (len(args) == 2 and args[1] is Ellipsis):
            if not isinstance(value, (list, tuple)):
                raise ConfigError(f"{where} must be a list of {len(args)} entries, got {value!r}")
            if len(value) != len(args):
                raise ConfigError(f"{where} must have {len(args)} entries, got {value!r}")
            return tuple(convert(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
        if origin is tuple and args:
            if not isinstance(value, (list, tuple)):
                raise ConfigError(f"{where} must be a list, got {value!r}")
            return tuple(convert(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
        return _tuple_like(value, default if default is not _MISSING else (), where)
    if typ is list or origin is list:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where} must be a list, got {value!r}")
        return [convert(v, args[0], f"{where}[{i}]") if args else v for i, v in enumerate(value)]
    if typ is dict or origin is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where} must be a mapping of key: value, got {value!r}")
        return dict(value)
    return value


def build(cls, values: Mapping | None, where: str, base=None):
    """An instance of frozen dataclass `cls`: `base` (default `cls()`) with the entries of `values`
    converted to the field types (see the module docstring; nested dataclass fields take mappings).
    Unknown keys raise UnknownKeyError listing the known ones; wrong types, and the ValueErrors of
    the class's own checks (`__post_init__`, `validate()`), raise ConfigError naming `where`."""
    if values is None:
        values = {}
    if isinstance(values, cls):
        return values
    if not isinstance(values, Mapping):
        raise ConfigError(f"{where} must be a mapping of key: value, got {values!r}")
    fields = [f for f in dataclasses.fields(cls) if f.init]
    names = [f.name for f in fields]
    bad = sorted(str(k) for k in set(values) - set(names))
    if bad:
        raise UnknownKeyError(f"unknown key(s) {bad} in {where}; known keys: {sorted(names)}")
    hints = field_types(cls)
    if base is None:
        required = [f.name for f in fields if f.default is dataclasses.MISSING
                    and f.default_factory is dataclasses.MISSING and f.name not in values]
        if required:
            raise ConfigError(f"{where}: missing key(s) {required}")
    kw = {}
    for k, v in values.items():
        f = next(f for f in fields if f.name == k)
        if base is not None:
            d = getattr(base, k)
        elif f.default is not dataclasses.MISSING:
            d = f.default
        elif f.default_factory is not dataclasses.MISSING:
            d = f.default_factory()
        else:
            d = _MISSING
        kw[k] = convert(v, hints.get(k), f"{where}.{k}", d)
    try:
        obj = dataclasses.replace(base, **kw) if base is not None else cls(**kw)
        check = getattr(obj, "validate", None)
        if callable(check):
            check()
    except ConfigError:
        raise
    except (ValueError, TypeError) as e:
        raise ConfigError(f"{where}: {e}") from e
    return obj


def replace(obj, values: Mapping | None, where: str):
    """`build(type(obj), values, where, base=obj)`: `obj` with `values` applied by the type rules."""
    if not (dataclasses.is_dataclass(obj) and not isinstance(obj, type)):
        raise TypeError(f"replace: expected a dataclass instance, got {type(obj).__name__}")
    return build(type(obj), values, where, base=obj)


def to_dict(obj) -> Any:
    """Plain YAML/JSON-safe data of `obj`: a dataclass becomes a mapping of EVERY field (nested
    dataclasses as mappings), tuples become lists, numpy scalars Python numbers. `build(cls,
    to_dict(x), ...) == x` for the configs of jaxrobot."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, Mapping):
        return {str(k): to_dict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    return obj


def dump_yaml(data, path) -> None:
    """Write `to_dict(data)` as YAML to `path` (key order kept)."""
    with open(path, "w", encoding="utf-8") as f:
        yaml.safe_dump(to_dict(data), f, sort_keys=False)

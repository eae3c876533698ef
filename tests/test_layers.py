"""The package's import architecture, checked statically over `jaxrobot/` (AST only, nothing imported):

(a) no import cycle between modules (nor between top-level units),
(b) no upward import in the layer order (`LAYERS`; a unit imports only from its own layer or below),
(c) no import of another module's private name, by import (`from m import _x`, a private module of
    another package) or by attribute (`m._x`, `obj._x` other than self / cls),
(d) no import inside a function, except the optional heavy extras (`HEAVY`), which stay lazy so that
    `import jaxrobot` stays quiet and fast.

Each failure names the file, the line and the rule. The checker itself is tested on small synthetic
packages, one per rule, so that the architecture test can fail.
"""
from __future__ import annotations

import ast
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent / "jaxrobot"

# layer of each top-level unit of the package (module or sub-package); lower imports nothing higher.
# Top-level private modules (`_geometry`, `_errors`) are package-internal leaves that any layer may import.
LAYERS = {
    "_*": 0, "config": 0,
    "worlds": 1,
    "robot": 2, "physics": 2, "sensors": 2,
    "perception": 3, "mapping": 3, "planning": 3, "curiosity": 3, "viz": 3,
    "rewards": 4,
    "tasks": 5,
    "envs": 6,
    "agents": 7,
    "experiments": 8,
    "cli": 9, "__main__": 9, "__init__": 9,
}
HEAVY = {"brax", "mujoco", "mujoco_playground", "gymnasium", "matplotlib", "cv2", "orbax", "tensorboardX", "PIL",
         "imageio"}
# attributes of other objects that are public API despite the underscore (NamedTuple, sys)
PUBLIC_UNDERSCORE = {"_replace", "_fields", "_asdict", "_make", "_field_defaults", "_getframe", "_exit"}
# known violations, each allowed until fixed; each entry must still occur
# (test_known_exceptions_still_occur), so it is deleted once fixed. None today.
KNOWN: set[str] = set()


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


class _Module:
    def __init__(self, root: Path, path: Path, package: str):
        rel = path.relative_to(root.parent).with_suffix("")
        parts = list(rel.parts)
        self.is_pkg = parts[-1] == "__init__"
        self.name = ".".join(parts[:-1] if self.is_pkg else parts)
        self.pkg = self.name if self.is_pkg else self.name.rsplit(".", 1)[0]
        self.path = path
        self.display = os.path.relpath(path, root.parent)
        self.tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        top = parts[1] if len(parts) > 1 else "__init__"
        self.unit = top
        self.package = package

    def layer(self):
        if _private(self.unit) and "__" not in self.unit:
            return LAYERS["_*"]
        return LAYERS.get(self.unit)


def _modules(root: Path, package: str) -> dict[str, _Module]:
    mods = {}
    for p in sorted(root.rglob("*.py")):
        m = _Module(root, p, package)
        mods[m.name] = m
    return mods


def _resolve(mod: _Module, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    base = mod.pkg.split(".")
    base = base[: len(base) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(mod: _Module, mods: dict):
    """(lineno, target module, imported name or None, in a function, node) for every import."""
    out = []

    def visit(node, in_fn):
        for ch in ast.iter_child_nodes(node):
            fn = in_fn or isinstance(ch, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            if isinstance(ch, ast.Import):
                for a in ch.names:
                    out.append((ch.lineno, a.name, None, in_fn, ch))
            elif isinstance(ch, ast.ImportFrom):
                base = _resolve(mod, ch)
                for a in ch.names:
                    sub = f"{base}.{a.name}"
                    if sub in mods:  # `from pkg import submodule`
                        out.append((ch.lineno, sub, None, in_fn, ch))
                    else:
                        out.append((ch.lineno, base, a.name, in_fn, ch))
            visit(ch, fn)

    visit(mod.tree, False)
    return out


def _target(name: str, mods: dict) -> str | None:
    """The module of `mods` that an import of `name` loads last (longest existing prefix)."""
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        cand = ".".join(parts[:k])
        if cand in mods:
            return cand
    return None


def _cycles(edges: dict[str, set]) -> list[list[str]]:
    index, low, stack, on, out, n = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = n[0]
        n[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def check(root: Path, package: str | None = None) -> list[str]:
    """Every violation of rules (a)-(d) in the package at `root`, as 'file:line: rule (x): message'."""
    package = package or root.name
    mods = _modules(root, package)
    errors = []
    edges: dict[str, set] = {}
    first_line: dict[tuple, tuple] = {}
    for m in mods.values():
        if m.layer() is None:
            errors.append(f"{m.display}:1: rule (b): unit {m.unit!r} has no layer; add it to LAYERS in "
                          "tests/test_layers.py")
        aliases = {}  # local names bound to modules of the package
        for line, name, imported, in_fn, node in _imports(m, mods):
            top = name.split(".")[0]
            # (d) imports inside functions
            if in_fn and not (top in HEAVY and not getattr(node, "level", 0)):
                what = name + ("." + imported if imported else "")
                errors.append(f"{m.display}:{line}: rule (d): import of {what!r} "
                              "inside a function; move it to the module top (only heavy extras stay lazy: "
                              f"{sorted(HEAVY)})")
            if top != package:
                continue
            tgt = _target(name, mods)
            if tgt is None:
                continue
            t = mods[tgt]
            # alias bookkeeping for rule (c) by attribute
            if isinstance(node, ast.Import):
                for a in node.names:
                    if a.name == name:
                        aliases[a.asname or a.name.split(".")[0]] = a.asname is not None
            elif imported is None:
                for a in node.names:
                    if tgt.endswith("." + a.name):
                        aliases[a.asname or a.name] = True
            # (c) private names and private modules of other packages
            if imported is not None and _private(imported) and tgt != m.name:
                errors.append(f"{m.display}:{line}: rule (c): imports private name {imported!r} of {tgt}; "
                              "make it public where it belongs")
            comps = tgt.split(".")
            for k in range(2, len(comps) + 1):
                if _private(comps[k - 1]):
                    owner = ".".join(comps[: k - 1])
                    if k == 2 or m.name == owner or m.name.startswith(owner + "."):
                        continue  # top-level `jaxrobot._x`, or a private module of the importer's own package
                    errors.append(f"{m.display}:{line}: rule (c): imports private module {'.'.join(comps[:k])} "
                                  f"from outside {owner}; make it public or move it")
                    break
            if tgt != m.name:
                edges.setdefault(m.name, set()).add(tgt)
                first_line.setdefault((m.name, tgt), (m.display, line))
            # (b) upward imports
            lo, hi = m.layer(), t.layer()
            if lo is not None and hi is not None and hi > lo:
                errors.append(f"{m.display}:{line}: rule (b): {m.unit} (layer {lo}) imports {tgt} "
                              f"({t.unit}, layer {hi}): upward in the layer order")
        # (c) private attributes of modules and of other objects
        for node in ast.walk(m.tree):
            if isinstance(node, ast.Attribute) and _private(node.attr) and node.attr not in PUBLIC_UNDERSCORE:
                base = node.value
                if isinstance(base, ast.Name) and base.id in ("self", "cls"):
                    continue
                if isinstance(base, ast.Call) and isinstance(base.func, ast.Name) and base.func.id == "super":
                    continue
                root_name = base
                while isinstance(root_name, ast.Attribute):
                    root_name = root_name.value
                what = "module" if isinstance(root_name, ast.Name) and root_name.id in aliases else "object"
                errors.append(f"{m.display}:{node.lineno}: rule (c): reads private attribute "
                              f"{ast.unparse(node)!r} of another {what}; give it a public name")
    # (a) cycles between modules, and between top-level units
    for comp in _cycles(edges):
        where = next((first_line[(a, b)] for a in comp for b in comp if (a, b) in first_line), ("?", 0))
        errors.append(f"{where[0]}:{where[1]}: rule (a): import cycle among modules {', '.join(comp)}")
    unit_edges: dict[str, set] = {}
    unit_line: dict[tuple, tuple] = {}
    for (a, b), loc in first_line.items():
        ua, ub = mods[a].unit, mods[b].unit
        if ua != ub and ua != "__init__":
            unit_edges.setdefault(ua, set()).add(ub)
            unit_line.setdefault((ua, ub), loc)
    for comp in _cycles(unit_edges):
        where = next((unit_line[(a, b)] for a in comp for b in comp if (a, b) in unit_line), ("?", 0))
        errors.append(f"{where[0]}:{where[1]}: rule (a): import cycle among units {', '.join(comp)}")
    return errors


def _key(error: str) -> str:
    """A violation without its line number and advice: 'file: rule (x): what'."""
    where, rest = error.split(": rule", 1)
    return where.rsplit(":", 1)[0] + ": rule" + rest.split(";")[0]


def test_jaxrobot_layers_no_cycles_no_private_reach_ins_no_function_imports():
    errors = [e for e in check(ROOT) if _key(e) not in KNOWN]
    assert not errors, f"{len(errors)} architecture violation(s):\n" + "\n".join(errors)


def test_known_exceptions_still_occur():
    found = {_key(e) for e in check(ROOT)}
    gone = sorted(KNOWN - found)
    assert not gone, f"fixed, so delete from KNOWN in tests/test_layers.py: {gone}"


def test_every_unit_has_a_layer_and_the_order_is_the_documented_one():
    units = {p.stem if p.is_file() else p.name for p in ROOT.iterdir()
             if (p.suffix == ".py" or (p.is_dir() and (p / "__init__.py").exists()))}
    assert {u for u in units if not _private(u) or u.startswith("__")} <= set(LAYERS)
    order = ["worlds", "robot", "perception", "rewards", "tasks", "envs", "agents", "experiments", "cli"]
    assert [LAYERS[u] for u in order] == sorted(LAYERS[u] for u in order)
    assert LAYERS["viz"] == LAYERS["perception"] == LAYERS["mapping"] < LAYERS["envs"] < LAYERS["agents"]
    assert LAYERS["sensors"] == LAYERS["robot"] > LAYERS["worlds"] > LAYERS["_*"]


# ---------------------------------------------------------------------------------------------------
# the checker on synthetic packages: each rule fires, with file, line and rule in the message


def _pkg(tmp_path: Path, files: dict[str, str]) -> Path:
    root = tmp_path / "jaxrobot"
    for rel, text in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    for d in [root, *[p for p in root.rglob("*") if p.is_dir()]]:
        (d / "__init__.py").touch()
    return root


def test_checker_flags_a_module_cycle(tmp_path):
    root = _pkg(tmp_path, {"worlds/a.py": "from . import b\n", "worlds/b.py": "x = 1\nfrom .a import y\n"})
    errs = check(root)
    assert any("rule (a)" in e and "jaxrobot.worlds.a" in e and "jaxrobot.worlds.b" in e for e in errs), errs
    assert all("rule (a)" in e for e in errs), errs


def test_checker_flags_a_unit_cycle_and_an_upward_import(tmp_path):
    root = _pkg(tmp_path, {"worlds/bank.py": "import numpy\nfrom ..robot import wrap\n",
                           "robot.py": "from .worlds.types import World\n", "worlds/types.py": "World = 1\n"})
    errs = check(root)
    up = [e for e in errs if "rule (b)" in e]
    assert len(up) == 1 and up[0].startswith(os.path.join("jaxrobot", "worlds", "bank.py") + ":2:"), errs
    assert any("rule (a)" in e and "units robot, worlds" in e for e in errs), errs


def test_checker_flags_viz_importing_envs(tmp_path):
    root = _pkg(tmp_path, {"viz/topdown.py": "\n\nfrom ..envs import base\n", "envs/base.py": "x = 1\n"})
    errs = check(root)
    assert len(errs) == 1 and "rule (b)" in errs[0] and errs[0].startswith(
        os.path.join("jaxrobot", "viz", "topdown.py") + ":3:"), errs


def test_checker_flags_private_names_modules_and_attributes(tmp_path):
    root = _pkg(tmp_path, {
        "perception/_cc.py": "def label(x):\n    return x\n",
        "perception/detector.py": "from ._cc import label\n",  # own package: allowed
        "mapping/frontiers.py": "from ..perception._cc import label\n",  # another package's private module
        "sensors/camera.py": "def _cast():\n    pass\n",
        "perception/colour.py": "from ..sensors.camera import _cast\nfrom ..sensors import camera\n"
                                "def f(trainer):\n    return camera._cast, trainer._init, trainer._replace\n",
        "_geometry.py": "def box_t():\n    pass\n",
        "robot.py": "from ._geometry import box_t\n",  # top-level private module: allowed
    })
    errs = sorted(check(root))
    assert len(errs) == 4, errs
    assert all("rule (c)" in e for e in errs), errs
    text = "\n".join(errs)
    assert os.path.join("jaxrobot", "mapping", "frontiers.py") + ":1:" in text and "private module" in text
    assert os.path.join("jaxrobot", "perception", "colour.py") + ":1:" in text and "'_cast'" in text
    assert "'camera._cast' of another module" in text and "'trainer._init' of another object" in text


def test_checker_flags_function_level_imports_but_not_heavy_extras(tmp_path):
    root = _pkg(tmp_path, {"worlds/grid.py": "def f():\n    import cv2\n    import matplotlib.pyplot as plt\n"
                                             "    from . import types\n    import json\n",
                           "worlds/types.py": "x = 1\n"})
    errs = check(root)
    assert len(errs) == 2 and all("rule (d)" in e for e in errs), errs
    assert {e.split(": rule")[0] for e in errs} == {os.path.join("jaxrobot", "worlds", "grid.py") + f":{n}"
                                                    for n in (4, 5)}


@pytest.mark.parametrize("layer_of", [("tasks", "envs"), ("envs", "agents"), ("agents", "experiments")])
def test_checker_allows_downward_and_rejects_upward_for_each_adjacent_pair(tmp_path, layer_of):
    low, high = layer_of
    root = _pkg(tmp_path, {f"{low}/a.py": "y = 1\n", f"{high}/b.py": f"from ..{low}.a import y\n"})
    assert check(root) == []
    (root / low / "a.py").write_text(f"from ..{high} import b\n")
    errs = check(root)
    assert any("rule (b)" in e for e in errs) and any("rule (a)" in e for e in errs), errs

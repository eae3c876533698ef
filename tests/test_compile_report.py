"""eval/compile_report.py: HLO instruction counts and the contributor tables (which module, which
unrolled Python loop, which scan, which line is traced at several shapes)."""
from __future__ import annotations

import os
import sys

import jax
import jax.numpy as jnp
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "eval"))
import compile_report as R  # noqa: E402


def _program(x):
    for k in range(5):  # an unrolled Python loop: 5 x (mul, add)
        x = x * 2.0 + k
    y = jax.lax.scan(lambda c, _: (c * 0.5, None), x, None, length=7)[0]
    return jnp.sum(y) + jnp.sum(jnp.ones((3,)) * 2.0)  # the line of ones / sum runs at two shapes


def test_hlo_instruction_count_matches_a_hand_written_module():
    text = """HloModule m

ENTRY %main (p: f32[3]) -> f32[3] {
  %p = f32[3]{0} parameter(0)
  %c = f32[] constant(2)
  %b = f32[3]{0} broadcast(%c), dimensions={}
  ROOT %m = f32[3]{0} multiply(%p, %b)
}
"""
    assert R.hlo_instructions(text) == 4
    assert R.hlo_instructions_mlir("%0 = stablehlo.sine %arg0 : tensor<3xf32>\n"
                                   "%1 = stablehlo.add %0, %0 : tensor<3xf32>\nreturn %1\n") == 2


def test_contributors_of_a_small_program():
    r = R.measure(jax.jit(_program), (jax.ShapeDtypeStruct((4,), jnp.float32),))
    assert r["compile_s"] > 0 and r["lowering_s"] > 0 and r["hlo_instructions"] > 3
    me = "tests/test_compile_report.py"
    assert r["by_module"][me] >= 1  # optimised instructions carry this file as their source
    loop_line = _program.__code__.co_firstlineno + 1
    assert r["unrolled"][(me, loop_line)] == 10  # 5 iterations x (mul, add)
    (scan,) = r["loops"]
    assert scan["kind"] == "scan" and scan["length"] == 7 and scan["unroll"] == 1 and scan["body_eqns"] == 1
    multi = {line for (mod, line, _fn) in r["multi_shape"] if mod == me}
    assert loop_line + 3 in multi and loop_line + 1 not in multi
    assert r["eqns"] == sum(r["lines"].values()) == 17  # every equation (the scan too) is on a line of this file


@pytest.mark.slow
def test_report_of_the_cpu_default_at_batch_8(tmp_path, capsys):
    out = R.main(["--config", "default", "--batch", "8", "--programs", "init", "--json", str(tmp_path / "r.json")])
    p = out["programs"]["init"]
    assert out["batch"] == 8 and p["compile_s"] > 0 and p["hlo_instructions"] > 1000
    text = capsys.readouterr().out
    assert "sensors/lidar.py" in text and "Python loops unrolled" in text
    assert (tmp_path / "r.json").is_file()

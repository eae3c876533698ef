"""`import jaxrobot` is quiet and light: nothing on stdout or stderr, and neither Brax nor MuJoCo is
imported until an env or trainer that needs them is used (their import costs seconds and prints)."""
import pytest
import subprocess
import sys

HEAVY = ("brax", "mujoco", "gymnasium", "matplotlib", "cv2", "orbax", "tensorboardX")


def test_import_jaxrobot_prints_nothing_and_imports_no_heavy_extra():
    code = ("import sys, jaxrobot; "
            f"print(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r})), file=sys.stderr)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout == ""
    assert out.stderr.strip() == "[]", f"stderr or heavy imports at `import jaxrobot`: {out.stderr!r}"


@pytest.mark.slow
def test_envs_run_without_brax_and_brax_wrappers_still_accept_them():
    code = ("import sys, jax, jax.numpy as jnp, jaxrobot as jr; "
            "e = jr.make('TMazeSearch'); s = e.step(e.reset(jax.random.PRNGKey(0)), jnp.zeros(2)); "
            "assert 'brax' not in sys.modules; "
            "from brax.envs.wrappers import training; "
            "w = training.wrap(e, episode_length=4); s = jax.jit(w.reset)(jax.random.split(jax.random.PRNGKey(0), 2)); "
            "s = jax.jit(w.step)(s, jnp.zeros((2, 2))); print(s.obs.shape, int(s.info['steps'][0]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "(2, 22) 1"

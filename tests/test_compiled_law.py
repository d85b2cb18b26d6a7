"""A compiled law is one file, registered from outside the package.

``examples/native_controller.py`` (a user's PD law) and the recipe of docs/architecture.md
("... a compiled law") are run the way a user runs them, each in its own process (what they
register stays out of this one): the kernel equals its numpy twin to 1e-12 on random states,
the law runs inside ``mj_step``, in the CLI (``--import``), in ``compare``, in the env by its
name and on the leaderboard, and no file of the package names it.
"""

import json
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "native_controller.py"
RTOL = 1e-12  # relative: the kernel is the numpy law's arithmetic, compiled

#: Loads a law's file as its own module, then compares kernel and numpy law on 25 random
#: states (time, joints, estimator and leader states) and runs it in the env by its name.
_CHECK = textwrap.dedent("""
    import importlib.util, json, sys, zlib
    import numpy as np
    sys.path.insert(0, "tests")  # kernel_check (the working directory is the repository)
    from kernel_check import law_errors, scramble
    path, module, name = sys.argv[1:4]
    spec = importlib.util.spec_from_file_location(module, path)
    law_module = importlib.util.module_from_spec(spec)
    sys.modules[module] = law_module
    spec.loader.exec_module(law_module)
    from ftf_mj.config import apply_overrides
    from ftf_mj.controllers import make_controller, native_law_of
    from ftf_mj.scenarios import get_scenario
    from ftf_mj.sim.loop import Simulation
    sc = apply_overrides(get_scenario("agents"), ["sim.duration=0.5", f"controller={name}"])
    graph = Simulation(sc).graph
    sim = Simulation(sc, graph, law=make_controller(sc, graph))
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    worst = 0.0
    for _ in range(25):
        scramble(sim, rng)
        worst = max(worst, *law_errors(sim)[0].values())
    import gymnasium as gym
    env = gym.make("ftf_mj/FormationNoFaults-v1", controller=name, duration=0.2)
    env.reset(seed=0)
    steps = 0
    while True:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        steps += 1
        if terminated or truncated:
            break
    law = native_law_of("agents", sim.law)
    status = float(sim.data.userdata[sim.native.userdata["status"]])
    print(json.dumps({"worst": worst, "status": status,
                      "plugin": sim.native.plugin, "kernel_file": law.sources[0],
                      "env_steps": steps, "env_law": type(env.unwrapped.simulation.law).__name__}))
""")


def check_law(path: Path, module: str, name: str) -> dict:
    proc = subprocess.run([sys.executable, "-c", _CHECK, str(path), module, name],
                          capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.splitlines()[-1])


def package_mentions(*words: str) -> list[str]:
    """Files of the package that name any of ``words``."""
    hits = []
    for path in sorted((ROOT / "ftf_mj").rglob("*.py")):
        text = path.read_text()
        hits += [f"{path.relative_to(ROOT)}: {w}" for w in words if w in text]
    return hits


def test_the_example_law_equals_its_numpy_twin_from_outside_the_package():
    result = check_law(EXAMPLE, "native_controller", "native-pd")
    assert result["worst"] <= RTOL and result["status"] == 0.0
    assert result["plugin"] == "ftf_mj.agents.native-pd"
    assert Path(result["kernel_file"]) == EXAMPLE  # compiled from the example's own file
    assert result["env_law"] == "NativePD" and result["env_steps"] == 20
    assert not package_mentions("native-pd", "native_pd_kernel", "NativePD")


def test_the_example_runs_under_mj_step_the_cli_compare_and_the_leaderboard():
    proc = subprocess.run([sys.executable, str(EXAMPLE)], capture_output=True, text=True,
                          timeout=900, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = proc.stdout
    assert "mj_step: t = 5.00 s" in out
    assert re.search(r"^native-pd\s+converged", out, flags=re.MULTILINE), out  # compare
    assert "status: converged" in out and "leaderboard: native-pd return" in out


def test_the_cli_imports_a_law_from_a_file(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "ftf_mj.run", "agents", "--import",
                           str(EXAMPLE), "--controller", "native-pd", "--duration", "0.2",
                           "--quiet", "--out", str(tmp_path / "run")],
                          capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (tmp_path / "run" / "trajectory.npz").exists()
    listed = subprocess.run([sys.executable, "-m", "ftf_mj.run", "--import", str(EXAMPLE),
                             "--list"], capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert re.search(r"^\s+native-pd\s.*\[agents\]", listed.stdout, flags=re.MULTILINE)
    bad = subprocess.run([sys.executable, "-m", "ftf_mj.run", "agents", "--import",
                          "no_such_module_here", "--quiet"], capture_output=True, text=True,
                         timeout=900, cwd=ROOT)
    assert bad.returncode == 2 and "--import no_such_module_here" in bad.stderr


def test_the_architecture_recipe_is_a_whole_compiled_law(tmp_path):
    """docs/architecture.md's "... a compiled law" block, saved as a file, is a law."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    blocks = [b for b in re.findall(r"```python\n(.*?)```", text, flags=re.DOTALL)
              if b.startswith("# recipe: a compiled law in one file")]
    assert len(blocks) == 1
    path = tmp_path / "recipe_law.py"
    path.write_text(blocks[0])
    result = check_law(path, "recipe_law", "recipe")
    assert result["worst"] <= RTOL and result["status"] == 0.0
    assert result["plugin"] == "ftf_mj.agents.recipe" and result["env_law"] == "Recipe"


def test_a_law_must_start_with_the_estimators_state():
    from ftf_mj.controllers.compiled import NativeLaw, register_native_law
    from ftf_mj.controllers.formation import formation_kernel
    from ftf_mj.errors import ConfigError
    from ftf_mj.native.layout import Fields

    with pytest.raises(ConfigError, match="must start with the estimator's fields"):
        register_native_law(NativeLaw(name="broken", domain="agents", reference=object,
                                      state=Fields(("kappa", ())), signals=Fields(),
                                      kernel=formation_kernel, gains=lambda law: ()))

"""docs/architecture.md's recipes are whole files: a domain (a toy team, "sliders") and a fault
kind ("fade"), registered from outside the package, run through the CLI, the env and the
suite, their kernels equal to their numpy references.

Each runs in its own process (what a recipe registers stays out of this one): the blocks are
saved as files and imported as a user would (``--import``, or by path). Tolerance: a kernel is
its numpy reference's arithmetic, compiled (1e-12 relative, as tests/test_native.py).
"""

import csv
import json
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RTOL = 1e-12
FADE_SET = 'faults.faults=[{"kind": "fade", "start": 1.0, "period": 2.0}]'

#: Loads both recipes by path, then: the domain's world and law against their references on
#: random states, a run of its preset, the fault kind against its reference on Example A, an
#: env episode of the base env on the new domain (its v1 task numbers added to the private
#: table, which the package does not let a domain declare yet).
_CHECK = textwrap.dedent("""
    import importlib.util, json, sys, zlib
    import mujoco, numpy as np
    sys.path.insert(0, "tests")  # kernel_check (the working directory is the repository)
    from kernel_check import law_errors, relative_error as err, scramble

    def load(path, name):
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)

    load(sys.argv[1], "sliders")
    load(sys.argv[2], "fade")
    from ftf_mj.config import FaultSpec, apply_overrides, override
    from ftf_mj.controllers import make_controller
    from ftf_mj.faults import FaultInjector
    from ftf_mj.scenarios import get_scenario
    from ftf_mj.sim.loop import Simulation, rollout
    from ftf_mj.sim.metrics import compute_metrics

    out = {}
    sc = apply_overrides(get_scenario("sliders"), ["sim.duration=0.5"])
    graph = Simulation(sc).graph
    sim = Simulation(sc, graph, law=make_controller(sc, graph))
    rng = np.random.default_rng(zlib.crc32(b"sliders"))
    worst = 0.0
    for _ in range(25):
        scramble(sim, rng)
        worst = max(worst, *law_errors(sim)[0].values())
        q, qd = sim.joint_state()
        worst = max(worst, err(sim.frame().plant_force, sc.plant.force(sim.t, q, qd)))
    out["domain_worst"], out["domain_plugin"] = worst, sim.native.plugin
    out["domain_status"] = compute_metrics(rollout(override(sc, "sim.duration", 6.0)))["status"]

    spec = FaultSpec(kind="fade", actuators=("agent2",), start=0.5, end=3.0, period=0.7,
                     bias=0.3)
    agents = get_scenario("agents")
    faults = override(agents.faults, "faults", (FaultSpec(start=0.2), spec), text=False)
    sc = override(override(agents, "faults", faults, text=False), "sim.duration", 1.0,
                  text=False)
    sim = Simulation(sc)
    injector = FaultInjector(list(sim.index.actuator_names), sim.index.agent_of_actuator,
                             sim.index.dim_of_actuator, sc.faults)
    worst = 0.0
    for t in np.concatenate([np.linspace(0.0, 4.0, 41), [0.5, 3.0]]):
        sim.data.time = float(t)
        sim.data.qpos[:] = rng.normal(size=sim.model.nq)
        sim.data.qvel[:] = rng.normal(size=sim.model.nv)
        mujoco.mj_forward(sim.model, sim.data)
        frame = sim.frame()
        gain, bias, g = injector.evaluate(float(t), *sim.joint_state())
        worst = max(worst, err(frame.gain, gain), err(frame.bias, bias))
    out["fault_worst"], out["fault_plugin"] = worst, sim.native.plugin

    from ftf_mj.envs import tasks
    from ftf_mj.envs.gym_env import FtfEnvBase
    tasks._TASKS["sliders"] = tasks.TaskDefaults(
        action_bound=50.0, duration=1.0, tracking_scale=1.0, success_tolerance=0.1,
        position_noise=0.1, velocity_noise=0.1, avoid_singular=False, offset_field=True)
    for controller in (None, "paper"):
        env = FtfEnvBase("sliders", controller=controller, randomize=False)
        env.reset(seed=0)
        steps, done = 0, False
        while not done:
            _, reward, terminated, truncated, info = env.step(env.action_space.sample())
            steps += 1
            done = terminated or truncated or steps >= 1000
        out[f"env_{controller}"] = [steps, bool(np.isfinite(reward)), env.simulation.native.plugin]
    print(json.dumps(out))
""")


def recipe(title: str, tmp_path: Path, name: str) -> Path:
    """The docs/architecture.md block that starts with ``# recipe: <title>``, as a file."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    blocks = [b for b in re.findall(r"```python\n(.*?)```", text, flags=re.DOTALL)
              if b.startswith(f"# recipe: {title}")]
    assert len(blocks) == 1, title
    path = tmp_path / f"{name}.py"
    path.write_text(blocks[0])
    return path


def run(*args: str) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=1200,
                          cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


@pytest.fixture(scope="module")
def recipes(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("recipes")
    return (recipe("a domain in one file", tmp, "sliders"),
            recipe("a fault kind in one file", tmp, "fade"), tmp)


def test_the_recipes_register_from_outside_the_package(recipes):
    domain, fault, _ = recipes
    result = json.loads(run("-c", _CHECK, str(domain), str(fault)).stdout.splitlines()[-1])
    assert result["domain_worst"] <= RTOL and result["fault_worst"] <= RTOL
    assert result["domain_plugin"] == "ftf_mj.sliders.slider-pd"
    assert result["fault_plugin"] == "ftf_mj.agents+fade"  # compiled in where it is used
    assert result["domain_status"] == "converged"
    assert result["env_None"] == [100, True, "ftf_mj.sliders"]  # the action is ctrl
    assert result["env_paper"] == [100, True, "ftf_mj.sliders.slider-pd"]  # the law inside


def test_the_cli_runs_the_new_domain_with_the_new_fault_kind(recipes):
    domain, fault, tmp = recipes
    run("-m", "ftf_mj.run", "sliders", "--import", str(domain), "--import", str(fault),
        "--set", FADE_SET, "--duration", "3", "--quiet", "--out", str(tmp / "run"))
    metrics = json.loads((tmp / "run" / "metrics.json").read_text())
    assert metrics["kind"] == "sliders" and metrics["controller"] == "slider-pd"
    assert metrics["status"] in ("converged", "not_converged")  # completed, faulty inputs
    xml = tmp / "scene.xml"
    run("-m", "ftf_mj.run", "agents", "--import", str(fault), "--set", FADE_SET,
        "--export-xml", str(xml))
    assert 'plugin="ftf_mj.agents.paper-formation+fade"' in xml.read_text()
    loaded = run("-c", f"import importlib.util, sys; spec = importlib.util.spec_from_file_location("
                 f"'fade', {str(fault)!r}); m = importlib.util.module_from_spec(spec); "
                 f"sys.modules['fade'] = m; spec.loader.exec_module(m); import ftf_mj, mujoco; "
                 f"model, data = ftf_mj.load_model({str(xml)!r}); mujoco.mj_step(model, data, "
                 f"nstep=100); print(data.time)")
    assert abs(float(loaded.stdout.split()[-1]) - 100 * 5e-4) < 1e-12  # the preset's dt


def test_the_suite_draws_the_new_family_on_the_new_domain(recipes):
    domain, fault, tmp = recipes
    out = tmp / "suite"
    proc = run("-m", "ftf_mj.suite", "fade", "--import", str(domain), "--import", str(fault),
               "--domain", "sliders", "--level", "easy", "--runs", "2", "--threads", "1",
               "--out", str(out))
    assert "fade / sliders / easy / paper: 2 runs" in proc.stdout
    with open(out / "suite_fade_sliders_easy_paper.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["index"] for r in rows] == ["0", "1"]
    assert all(r["status"] == "converged" and r["success"] == "1" for r in rows), rows
    listed = run("-m", "ftf_mj.suite", "--list", "--import", str(domain), "--import", str(fault))
    assert "fade: every input fades" in listed.stdout and "sliders easy" in listed.stdout


def test_nothing_in_the_package_names_them():
    hits = []
    for path in sorted((ROOT / "ftf_mj").rglob("*.py")):
        text = path.read_text()
        hits += [f"{path.relative_to(ROOT)}: {w}" for w in ("sliders", "slider-pd", "fade")
                 if re.search(rf"\b{w}\b", text)]
    assert not hits

"""The CLI: outputs, schema, exit codes, one-line errors."""

import json
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from ftf_mj.run import main


def test_list(capsys):
    assert main(["--list"]) == 0
    out = capsys.readouterr().out
    for name in ("agents", "agents-paper", "manipulators", "manipulators-paper", "paper", "pd"):
        assert name in out


def test_run_writes_config_metrics_trajectory(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["agents", "--controller", "pd", "--duration", "0.2", "--out", str(out), "--quiet",
               "--set", "sim.record_every=10"])
    assert rc == 0
    assert "status:" in capsys.readouterr().out
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["sim"]["duration"] == 0.2 and cfg["sim"]["record_every"] == 10
    assert cfg["resolved_graph"]["edges"]
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("status", "diverged_at", "cause"):
        assert key in metrics
    assert len(metrics["per_agent"]) == 6
    for agent in metrics["per_agent"]:
        for key in ("estimation_settling_time", "rms_tracking_error", "max_abs_input",
                    "kappa_range"):
            assert key in agent
    with np.load(out / "trajectory.npz") as z:
        steps = round(0.2 / cfg["sim"]["dt"])  # every 10th physics step is recorded
        assert z["t"].shape[0] == z["position"].shape[0] == steps // 10


def test_diverging_run_exits_zero_with_status(tmp_path, capsys):
    # kappa(0) = 30 is beyond the range where exp(kappa^2) is finite: a guaranteed divergence
    rc = main(["agents", "--set", "initial.kappa=30", "--duration", "0.1", "--quiet",
               "--out", str(tmp_path)])
    assert rc == 0
    out = capsys.readouterr().out
    assert "DIVERGED at t =" in out and "kappa" in out
    assert json.loads((tmp_path / "metrics.json").read_text())["status"] == "diverged"


@pytest.mark.parametrize("argv, match", [
    (["nope"], "unknown scenario"),
    (["agents", "--set", "gains.kk=1"], "unknown override key"),
    (["agents", "--dt", "-1"], "dt"),
    (["agents", "--duration", "nan"], "duration"),
    (["agents", "--graph", "0-1,2-3"], "not reachable"),
    (["agents", "--set", "estimator.gamma=0.3"], "0.5, 1"),
    (["agents", "--controller", "lqr"], "unknown controller"),
    (["manipulators", "--set", "gains.alpha_x=0.5"], "alpha_x"),
    (["manipulators", "--set", "gains.k_s=0.5"], "k_s"),
])
def test_bad_input_is_one_line_exit_2(argv, match, capsys):
    assert main(argv + ["--duration", "0.1", "--quiet"] if "--duration" not in argv
                else argv + ["--quiet"]) == 2
    err = capsys.readouterr().err
    assert match in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_export_xml(tmp_path):
    """The compiled scene, declaring the engine plugin it runs with (registered in this
    process by the export; a fresh process: ``ftf_mj.load_model``, tests/test_plugin.py)."""
    path = tmp_path / "scene.xml"
    assert main(["manipulators", "--export-xml", str(path)]) == 0
    text = path.read_text()
    assert '<plugin plugin="ftf_mj.manipulators.paper-taskspace">' in text
    m = mujoco.MjModel.from_xml_string(text)
    assert m.nplugin == 1 and m.actuator("arm3/tau2").id >= 0
    assert m.nu == 12 + 6  # the arms' inputs, then one state actuator per arm


def test_module_entry_point(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "ftf_mj.run", "agents", "--duration", "0.05",
                           "--quiet", "--out", str(tmp_path)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "status:" in proc.stdout

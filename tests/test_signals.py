"""SIGTERM stops a single run, a sweep and a suite as Ctrl-C does, after saving what was
finished, with exit code 143 (``ftf_mj.entry``); a local Ray started by a backend ends with the
process that started it, even when that process is killed with SIGKILL."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from ftf_mj.run import main

ROOT = Path(__file__).resolve().parents[1]
LINUX = sys.platform.startswith("linux") and Path("/proc/self/stat").exists()


def _child(*argv, cwd: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]))
    return subprocess.Popen([sys.executable, *argv], cwd=cwd, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _wait(predicate, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


def test_sigterm_saves_a_single_run_and_exits_143(tmp_path, capsys, monkeypatch):
    """SIGTERM while the run is stepping (sent once the runner has started): exit 143, the
    partial run saved with its status and the signal in its cause."""
    from ftf_mj.sim import loop

    started = threading.Event()
    run_native = loop._run_native

    def run_and_flag(*args, **kwargs):
        started.set()
        return run_native(*args, **kwargs)

    monkeypatch.setattr(loop, "_run_native", run_and_flag)

    def terminate():
        if started.wait(60):
            time.sleep(0.3)
            os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=terminate, daemon=True).start()
    handler = signal.getsignal(signal.SIGTERM)
    rc = main(["manipulators", "--duration", "200", "--quiet", "--out", str(tmp_path), "--set",
               "sim.record_every=1000"])
    assert rc == 143
    assert capsys.readouterr().err.strip().splitlines()[-1].startswith("interrupted")
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["status"] == "interrupted" and metrics["partial"]
    assert "SIGTERM" in metrics["cause"]
    assert signal.getsignal(signal.SIGTERM) is handler  # the guard put it back


SWEEP = """[campaign]
name = "slow"
scenario = "agents"
samples = 4
batch = 1
[set]
"sim.duration" = 1.0
"sim.dt" = 5e-4
"sim.record_every" = 5
[grid]
controller = ["paper", "pd"]
[random]
"sim.seed" = { integers = [0, 1000] }
"""


@pytest.mark.skipif(not LINUX, reason="signals and /proc")
def test_sigterm_stops_a_sweep_with_what_is_done_saved(tmp_path):
    (tmp_path / "c.toml").write_text(SWEEP)
    out = tmp_path / "out"
    proc = _child("-m", "ftf_mj.run", "sweep", "c.toml", "--out", "out", "--workers", "2",
                  cwd=tmp_path)
    _wait(lambda: len(list((out / "runs").glob("*.json"))) >= 1, proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert "Traceback" not in err
    stored = {p.stem for p in (out / "runs").glob("*.json")}
    with open(out / "results.csv", newline="") as fh:
        rows = [r["run_id"] for r in csv.DictReader(fh)]
    assert set(rows) == stored and 1 <= len(stored) < 8
    resumed = _child("-m", "ftf_mj.run", "sweep", "c.toml", "--out", "out", cwd=tmp_path)
    _, err = resumed.communicate(timeout=300)
    assert resumed.returncode == 0, err
    assert f"{len(stored)} run(s) already done" in err


@pytest.mark.skipif(not LINUX, reason="signals")
def test_sigterm_stops_a_suite_with_its_rows_kept(tmp_path):
    proc = _child("-m", "ftf_mj.suite", "nominal", "--domain", "agents", "--runs", "12",
                  "--threads", "1", "--chunk", "1", "--set", "sim.duration=1.0", "--set",
                  "sim.dt=5e-4", "--out", "out", cwd=tmp_path)
    csv_path = tmp_path / "out" / "suite_nominal_agents_medium_paper.csv"
    _wait(lambda: csv_path.exists() and csv_path.read_bytes().count(b"\n") >= 2, proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert "Traceback" not in err and "rows written so far are kept" in err
    data = csv_path.read_bytes()
    assert data.endswith(b"\n")  # whole rows only
    with open(csv_path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert 1 <= len(rows) < 12 and all(r["config"] for r in rows)


def _tagged(token: str) -> list[int]:
    """Live processes whose environment carries the Ray session token."""
    marker = f"FTF_MJ_RAY_SESSION={token}".encode()
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            if (entry / "stat").read_text().rsplit(")", 1)[1].split()[0] in "ZX":
                continue
            if marker in (entry / "environ").read_bytes().split(b"\0"):
                found.append(int(entry.name))
        except OSError:
            continue
    return found


DRIVER = """
import sys, time
from ftf_mj import raycluster
raycluster.start()
print(raycluster.session_token(), flush=True)
time.sleep(600)
"""


@pytest.mark.ray
@pytest.mark.skipif(not LINUX, reason="/proc")
def test_a_killed_ray_driver_takes_its_local_ray_with_it(tmp_path):
    pytest.importorskip("ray")
    proc = _child("-c", DRIVER, cwd=tmp_path)
    token = proc.stdout.readline().strip()
    assert token, proc.communicate()
    _wait(lambda: len(_tagged(token)) >= 3, proc, timeout=60)  # GCS, raylet, agents, ...
    proc.kill()
    proc.communicate()
    deadline = time.monotonic() + 30
    while _tagged(token) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not _tagged(token), "Ray processes outlived their driver"

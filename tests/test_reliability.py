"""Bad input gives exit code 2 and one line naming the problem, before any work; outputs are
written safely; campaigns survive killed workers, a killed or interrupted main process, and
a second sweep into the same directory.

Each class of input has its tests: output paths, fault specs and overrides, sizes, seeds,
untrusted run directories (replay), safe writes, campaign files, campaign supervision, and
recording ids.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from cli_checks import one_line  # tests/ is on the path (pytest)

from ftf_mj import campaign
from ftf_mj.errors import ConfigError
from ftf_mj.run import main
from ftf_mj.sim import io as run_io
from ftf_mj.viz import replay

LINUX = sys.platform.startswith("linux") and Path("/proc/self/stat").exists()


one_line_error = one_line  # the shared check (cli_checks)


def _writable(path: Path) -> bool:
    try:
        (path / ".probe").touch()
    except OSError:
        return False
    (path / ".probe").unlink()
    return True


@pytest.fixture
def readonly_dir(tmp_path):
    """A directory nobody can create files in: mode 0o555, and immutable when running as root
    (which ignores the mode); skipped where neither works."""
    path = tmp_path / "readonly"
    path.mkdir()
    path.chmod(0o555)
    immutable = False
    if _writable(path):
        immutable = subprocess.run(["chattr", "+i", str(path)], capture_output=True,
                                   check=False).returncode == 0 if shutil.which("chattr") else False
        if not immutable or _writable(path):
            path.chmod(0o755)
            pytest.skip("cannot make a read-only directory here (root without chattr)")
    yield path
    if immutable:
        subprocess.run(["chattr", "-i", str(path)], check=False)
    path.chmod(0o755)


# -- 1. output paths, before any work ----------------------------------------------------------


def test_unwritable_out_fails_in_well_under_a_second(readonly_dir, capsys):
    start = time.perf_counter()
    rc = main(["agents", "--out", str(readonly_dir / "run"), "--quiet"])
    elapsed = time.perf_counter() - start
    assert rc == 2 and elapsed < 1.0, elapsed
    one_line_error(capsys, "--out")
    assert list(readonly_dir.iterdir()) == []


def test_unwritable_out_as_a_subprocess(readonly_dir):
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "ftf_mj.run", "agents", "--out",
                           str(readonly_dir), "--quiet"], capture_output=True, text=True,
                          check=False)
    elapsed = time.perf_counter() - start
    assert proc.returncode == 2, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "cannot write" in proc.stderr
    assert elapsed < 5.0  # interpreter start included; the check itself is milliseconds


@pytest.mark.parametrize("flag", ["--out", "--rerun", "--export-xml"])
def test_output_paths_are_checked_first(tmp_path, capsys, flag):
    a_file = tmp_path / "file.txt"
    a_file.write_text("keep")
    a_dir = tmp_path / "dir"
    a_dir.mkdir()
    cases = [a_file / "below"]  # a path under a file
    cases.append(a_file if flag == "--out" else a_dir)  # a file for a dir, a dir for a file
    for path in cases:
        start = time.perf_counter()
        rc = main(["agents", flag, str(path), "--quiet"])
        assert rc == 2 and time.perf_counter() - start < 1.0
        one_line_error(capsys, flag)
    assert a_file.read_text() == "keep" and list(a_dir.iterdir()) == []


@pytest.mark.parametrize("flag", ["--out", "--rerun", "--export-xml"])
def test_an_empty_path_is_rejected(tmp_path, monkeypatch, capsys, flag):
    monkeypatch.chdir(tmp_path)
    assert main(["agents", flag, "", "--duration", "0.01", "--quiet"]) == 2
    one_line_error(capsys, "empty path")
    assert list(tmp_path.iterdir()) == []  # nothing written into the current directory


def test_default_run_directory_is_checked_too(readonly_dir, monkeypatch, capsys):
    monkeypatch.chdir(readonly_dir)
    assert main(["agents", "--duration", "0.01", "--quiet"]) == 2
    one_line_error(capsys, "cannot write")


def test_a_directory_of_something_else_is_not_overwritten(tmp_path, capsys):
    (tmp_path / "config.json").write_text('{"mine": true}\n')
    assert main(["agents", "--duration", "0.01", "--quiet", "--out", str(tmp_path)]) == 2
    one_line_error(capsys, "not a run's")
    assert (tmp_path / "config.json").read_text() == '{"mine": true}\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["config.json"]


def test_a_run_directory_may_be_written_again(tmp_path, capsys):
    argv = ["agents", "--duration", "0.01", "--quiet", "--out", str(tmp_path)]
    assert main(argv) == 0 and main(argv) == 0
    capsys.readouterr()


@pytest.mark.parametrize("sub", ["replay", "sweep"])
def test_subcommand_outputs_are_checked_first(tmp_path, capsys, sub, saved_run):
    a_file = tmp_path / "file.txt"
    a_file.write_text("keep")
    target = str(saved_run) if sub == "replay" else str(_campaign_file(tmp_path, TINY))
    for out in (a_file, a_file / "below", ""):
        start = time.perf_counter()
        assert main([sub, target, "--out", str(out)]) == 2
        assert time.perf_counter() - start < 1.0
        one_line_error(capsys)
    assert a_file.read_text() == "keep"


def test_sweep_into_a_read_only_directory(readonly_dir, tmp_path, capsys):
    assert main(["sweep", str(_campaign_file(tmp_path, TINY)), "--out",
                 str(readonly_dir / "c")]) == 2
    one_line_error(capsys, "cannot write")


# -- 2. fault specs and overrides on the command line ------------------------------------------


def test_fault_specs_from_the_command_line_build_fault_specs(tmp_path, capsys):
    from ftf_mj.faults import FaultSpec

    out = tmp_path / "run"
    assert main(["agents", "--duration", "0.02", "--quiet", "--out", str(out), "--set",
                 'faults.faults=[{"kind":"constant","gain":0.5}, {"kind":"dead",'
                 '"actuators":["agent2"]}]', "--set", "faults.faults[0].start=0.01"]) == 0
    capsys.readouterr()
    faults = json.loads((out / "config.json").read_text())["faults"]["faults"]
    assert faults[0]["kind"] == "constant" and faults[0]["gain"] == 0.5
    assert faults[0]["start"] == 0.01 and faults[1]["actuators"] == ["agent2"]
    from ftf_mj.config import apply_overrides
    from ftf_mj.scenarios import get_scenario

    sc = apply_overrides(get_scenario("agents"), ['faults.faults=[{"kind":"constant"}]'])
    assert isinstance(sc.faults.faults[0], FaultSpec)


@pytest.mark.parametrize("pair, match", [
    ("faults.faults=5", "expected a list of tables of FaultSpec fields"),
    ('estimator.kappa="abc"', "expected a list of numbers"),
    ('faults.faults=[{"kind":"constant","gain":[1,2]}]', "faults.faults[0].gain: expected a "
                                                          "number"),
    ('faults.faults=[{"kind":"constant","gian":1}]', "FaultSpec has no field 'gian'"),
    ('faults.faults=[{"kind":"constant","start":-1}]', "FaultSpec.start must be >= 0"),
    ("faults.faults[0].start=-0.5", "FaultSpec.start must be >= 0"),
    ("faults.faults[4].start=1", "out of range"),
    ("faults.faults[0].nope=1", "has no field 'nope'"),
    ('faults.faults=[{"kind":"constant","actuators":["agent9"]}]', "agent9"),
    ("initial.kappa=nan", "expected a number, got nan"),
    ("graph.edges=[[0,1,2]]", "expected a list of 2 integers"),
    ("sim.record_every=2.5", "expected an integer"),
    ("faults..x=1", "cannot read key"),
])
def test_bad_overrides_are_one_line(pair, match, capsys):
    assert main(["agents", "--duration", "0.01", "--quiet", "--set", pair]) == 2
    one_line_error(capsys, match)


@pytest.mark.parametrize("key, value", [
    ("faults.faults", 5),
    ("estimator.kappa", "abc"),
    ("faults.faults", [{"kind": "constant", "gain": [1, 2]}]),
    ("faults.faults", [{"kind": "constant", "gian": 1}]),
    ("faults.faults", [{"kind": "constant", "start": -1.0}]),
    ("gains.k3", 1.0),
    ("sim.seed", -1),
])
def test_cli_and_campaign_give_the_same_error(tmp_path, capsys, key, value):
    cli = json.dumps(value) if not isinstance(value, str) else json.dumps(value)
    assert main(["agents", "--duration", "0.01", "--quiet", "--set", f"{key}={cli}"]) == 2
    message = one_line_error(capsys).removeprefix("error: ")
    with pytest.raises(ConfigError) as exc:
        campaign.plan_campaign({"campaign": {"scenario": "agents"}, "set": {key: value}})
    assert message in str(exc.value)
    with pytest.raises(ConfigError) as exc:  # the same key swept in a grid
        campaign.plan_campaign({"campaign": {"scenario": "agents"}, "grid": {key: [value]}})
    assert message in str(exc.value)


# -- 3. sizes bounded before allocating ----------------------------------------------------------


@pytest.mark.parametrize("argv", [["--duration", "1e9"], ["--dt", "1e-300"],
                                  ["--duration", "1e308", "--dt", "1e-300"],
                                  ["--duration", "30", "--max-memory", "0.001"]])
def test_runs_too_large_for_the_budget_are_refused(argv, capsys, tmp_path):
    start = time.perf_counter()
    assert main(["agents", "--quiet", "--out", str(tmp_path / "r"), *argv]) == 2
    assert time.perf_counter() - start < 1.0
    line = one_line_error(capsys, "memory budget")
    assert "--max-memory" in line
    assert not (tmp_path / "r").exists()


def test_max_memory_lifts_the_budget(capsys, tmp_path):
    argv = ["agents", "--quiet", "--duration", "0.02", "--out", str(tmp_path)]
    assert main([*argv, "--max-memory", "1e-6"]) == 2
    one_line_error(capsys, "1e-06 GiB")
    assert main([*argv, "--max-memory", "1"]) == 0
    capsys.readouterr()


@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf", "lots"])
def test_max_memory_must_be_a_positive_number(value, capsys):
    assert main(["agents", "--max-memory", value]) == 2
    one_line_error(capsys, "--max-memory")


@pytest.mark.parametrize("name", ["agents", "manipulators"])
def test_the_memory_estimate_is_an_upper_bound(name):
    from ftf_mj.config import apply_overrides
    from ftf_mj.run import trajectory_bytes
    from ftf_mj.scenarios import get_scenario
    from ftf_mj.sim.loop import rollout

    sc = apply_overrides(get_scenario(name), ["sim.duration=0.02", "sim.record_every=2"])
    result = rollout(sc)
    assert result.status == "completed"
    actual = sum(v.nbytes for v in result.trajectory.values())
    assert actual <= trajectory_bytes(sc) < 3 * actual


def test_a_campaign_too_large_for_the_budget_is_refused(tmp_path):
    spec = dict(TINY, set={**TINY["set"], "sim.duration": 1e6})
    with pytest.raises(ConfigError, match="memory budget"):
        campaign.run_campaign(spec, out=tmp_path / "c", log=quiet)
    assert not (tmp_path / "c").exists()


# -- 4. seeds ------------------------------------------------------------------------------------


def test_negative_seed_is_one_line(capsys):
    assert main(["agents", "--seed", "-1", "--quiet"]) == 2
    one_line_error(capsys, "seed")


@pytest.mark.parametrize("spec", [
    {"campaign": {"scenario": "agents", "seed": -1}},
    {"campaign": {"scenario": "agents"}, "set": {"sim.seed": -1}},
    {"campaign": {"scenario": "agents"}, "grid": {"sim.seed": [0, -3]}},
    {"campaign": {"scenario": "agents", "samples": 2},
     "random": {"sim.seed": {"integers": [-5, 0]}}},
])
def test_negative_seeds_in_campaigns(tmp_path, capsys, spec):
    path = _campaign_file(tmp_path, spec)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    one_line_error(capsys, "seed")
    assert not (tmp_path / "out").exists()


# -- 5. replay: a run directory is untrusted -----------------------------------------------------


@pytest.fixture(scope="module")
def saved_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("saved") / "run"
    assert main(["agents", "--duration", "0.05", "--quiet", "--out", str(out), "--set",
                 "sim.record_every=10"]) == 0
    return out


def _copy_run(saved: Path, dest: Path) -> Path:
    shutil.copytree(saved, dest)
    return dest


def _replay_fails(run_dir: Path, capsys, match: str | None = None) -> None:
    out = run_dir.parent / f"{run_dir.name}-out"
    assert replay.main([str(run_dir), "--rerun", str(out / "r.rrd")]) == 2
    one_line_error(capsys, match)
    assert not (out / "r.rrd").exists()


def _columns(run_dir: Path) -> dict[str, np.ndarray]:
    with np.load(run_dir / "trajectory.npz") as z:
        return {k: z[k] for k in z.files}


def _write_columns(run_dir: Path, columns: dict) -> None:
    np.savez_compressed(run_dir / "trajectory.npz", **columns)


def test_truncated_trajectories(saved_run, tmp_path, capsys):
    data = (saved_run / "trajectory.npz").read_bytes()
    for cut in (0, 10, len(data) // 3, len(data) // 2, len(data) - 30, len(data) - 1):
        run = _copy_run(saved_run, tmp_path / f"cut{cut}")
        (run / "trajectory.npz").write_bytes(data[:cut])
        _replay_fails(run, capsys, "trajectory.npz")


def test_bit_flipped_trajectories_fail_or_load_intact(saved_run, tmp_path, capsys):
    data = (saved_run / "trajectory.npz").read_bytes()
    original = _columns(saved_run)
    run = _copy_run(saved_run, tmp_path / "flipped")
    failures = 0
    for pos in np.random.default_rng(0).choice(len(data), size=60, replace=False):
        flipped = bytearray(data)
        flipped[pos] ^= 0x04
        (run / "trajectory.npz").write_bytes(bytes(flipped))
        try:
            columns = replay.load(run)[4]
        except ConfigError:
            failures += 1
            continue
        # a flip in a field nobody reads (a time stamp, say): the data must be intact
        assert columns.keys() == original.keys()
        for key, value in columns.items():
            np.testing.assert_array_equal(value, original[key])
    assert failures > 30
    flipped = bytearray(data)
    flipped[len(data) // 2] ^= 0xFF
    (run / "trajectory.npz").write_bytes(bytes(flipped))
    _replay_fails(run, capsys, "corrupt")


@pytest.mark.parametrize("change, match", [
    (lambda c: c.pop("position"), "lacks the column(s) position"),
    (lambda c: c.update(position=c["position"][:, :5]), "'position' has shape"),
    (lambda c: c.update(velocity=c["velocity"][:-1]), "'velocity' has shape"),
    (lambda c: c.update(t=c["t"][::-1].copy()), "non-decreasing"),
    (lambda c: c.update(t=np.full_like(c["t"], np.nan)), "finite"),
    (lambda c: c.update(t=c["t"][:0]), "non-empty"),
    (lambda c: c.update({"state/kappa": np.zeros((len(c["t"]), 7))}), "'state/kappa'"),
    (lambda c: c.update(gain=c["gain"].astype(complex)), "not a numeric array"),
])
def test_inconsistent_columns(saved_run, tmp_path, capsys, change, match):
    run = _copy_run(saved_run, tmp_path / "run")
    columns = _columns(run)
    change(columns)
    _write_columns(run, columns)
    _replay_fails(run, capsys, match)


def test_object_arrays_and_oversized_headers(saved_run, tmp_path, capsys):
    run = _copy_run(saved_run, tmp_path / "objects")
    columns = _columns(run)
    columns["extra"] = np.array([{"a": 1}], dtype=object)
    np.savez(run / "trajectory.npz", **columns)
    _replay_fails(run, capsys, "not a numeric array")
    run = _copy_run(saved_run, tmp_path / "huge")
    data = (run / "trajectory.npz").read_bytes()
    import io
    import zipfile

    buf = io.BytesIO()
    header = b"\x93NUMPY\x01\x00" + b"v\x00"
    text = "{'descr': '<f8', 'fortran_order': False, 'shape': (100000000000,), }"
    text = text.ljust(118 - len(header)) + "\n"
    header = b"\x93NUMPY\x01\x00" + len(text).to_bytes(2, "little") + text.encode()
    with zipfile.ZipFile(io.BytesIO(data)) as src, zipfile.ZipFile(buf, "w") as dst:
        for info in src.infolist():
            dst.writestr(info.filename, src.read(info.filename))
        dst.writestr("big.npy", header + b"\x00" * 64)
    (run / "trajectory.npz").write_bytes(buf.getvalue())
    _replay_fails(run, capsys, "declares shape")


@pytest.mark.parametrize("edit, match", [
    (lambda c: c["plant"].update(theta=[[0.1, 0.2]] * 5000, offsets=[[0.0, 0.0]] * 5000),
     "5000 followers"),
    (lambda c: c["resolved_graph"].update(n_followers=100000), "resolved_graph"),
    (lambda c: c["resolved_graph"].update(edges=[["a", "b"]]), "resolved_graph"),
    (lambda c: c["sim"].update(dt="fast"), "SimConfig.dt"),
    (lambda c: c.update(kind="boats"), "kind"),
    (lambda c: c.update(extra=1), "extra"),
])
def test_bad_configs(saved_run, tmp_path, capsys, edit, match):
    run = _copy_run(saved_run, tmp_path / "run")
    config = json.loads((run / "config.json").read_text())
    edit(config)
    (run / "config.json").write_text(json.dumps(config))
    _replay_fails(run, capsys, match)


@pytest.mark.parametrize("name, content", [
    ("config.json", b"{ truncated"), ("config.json", b"[1, 2]"),
    ("metrics.json", b"\xff\xfe not utf-8"), ("metrics.json", b"5"),
])
def test_bad_json_files(saved_run, tmp_path, capsys, name, content):
    run = _copy_run(saved_run, tmp_path / "run")
    (run / name).write_bytes(content)
    _replay_fails(run, capsys, name)


def test_replay_replaces_a_symlinked_recording_and_never_writes_through_it(saved_run, tmp_path):
    run = _copy_run(saved_run, tmp_path / "run")
    victim = tmp_path / "victim.txt"
    victim.write_text("do not touch")
    (run / replay.RECORDING_NAME).symlink_to(victim)
    assert replay.main([str(run), "--rerun"]) == 0
    assert victim.read_text() == "do not touch"
    rrd = run / replay.RECORDING_NAME
    assert not rrd.is_symlink() and rrd.is_file() and rrd.stat().st_size > 1000
    assert not [p for p in run.iterdir() if run_io.is_temporary(p)]


def test_figures_are_never_written_through_a_symlink(saved_run, tmp_path, capsys):
    run = _copy_run(saved_run, tmp_path / "run")
    victim = tmp_path / "victim.png"
    victim.write_bytes(b"keep")
    (run / replay.FIGURES_DIR).mkdir(exist_ok=True)
    (run / replay.FIGURES_DIR / "fig.png").symlink_to(victim)
    assert replay.main([str(run), "--plots"]) == 2
    one_line_error(capsys, "symbolic link")
    assert main(["agents", "--duration", "0.01", "--quiet", "--plots", "--out", str(run)]) == 2
    one_line_error(capsys, "symbolic link")
    assert victim.read_bytes() == b"keep"


# -- 6. safe writes ------------------------------------------------------------------------------


def test_atomic_write_replaces_a_symlink_not_its_target(tmp_path):
    victim = tmp_path / "victim"
    victim.write_text("keep")
    link = tmp_path / "link.json"
    link.symlink_to(victim)
    run_io.write_json(link, {"a": 1})
    assert victim.read_text() == "keep"
    assert not link.is_symlink() and json.loads(link.read_text()) == {"a": 1}


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o027, 0o640), (0o077, 0o600)])
def test_file_modes_follow_the_umask(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        run_io.atomic_write_bytes(tmp_path / "f.bin", b"x")
        assert stat.S_IMODE((tmp_path / "f.bin").stat().st_mode) == mode
    finally:
        os.umask(old)


def test_a_failed_write_leaves_nothing_behind(tmp_path):
    (tmp_path / "f").write_text("old")
    with pytest.raises(RuntimeError), run_io.atomic_file(tmp_path / "f") as fh:
        fh.write(b"half")
        raise RuntimeError("disk full")
    assert (tmp_path / "f").read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["f"]


def test_save_run_refuses_foreign_and_symlinked_files(tmp_path, saved_run):
    from ftf_mj.sim.loop import RunResult  # noqa: F401 - only to get a result below

    config, metrics, trajectory = run_io.load_run(saved_run)
    result = _fake_result(saved_run)
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "metrics.json").write_text("{}")
    with pytest.raises(ConfigError, match="not a run's"):
        run_io.save_run(tmp_path / "a", result, metrics)
    assert (tmp_path / "a" / "metrics.json").read_text() == "{}"
    b = _copy_run(saved_run, tmp_path / "b")
    (b / "metrics.json").unlink()
    (b / "metrics.json").symlink_to(tmp_path / "elsewhere.json")
    with pytest.raises(ConfigError, match="not a regular file"):
        run_io.save_run(b, result, metrics)
    assert not (tmp_path / "elsewhere.json").exists()
    run_io.save_run(_copy_run(saved_run, tmp_path / "c"), result, metrics)  # a run's: fine


def _fake_result(run_dir: Path):
    scenario, graph, config, metrics, trajectory = replay.load(run_dir)

    class Result:
        pass

    result = Result()
    result.scenario, result.graph, result.controller = scenario, graph, config["controller"]
    result.trajectory = trajectory
    return result


# -- 7. campaign files -----------------------------------------------------------------------------

#: Six runs of 0.05 s (coarse dt): plumbing, not physics.
TINY = {
    "campaign": {"name": "tiny", "scenario": "agents", "seed": 3, "samples": 3, "batch": 1},
    "set": {"sim.duration": 0.05, "sim.dt": 5e-4, "sim.record_every": 5},
    "grid": {"controller": ["paper", "pd"]},
    "random": {"sim.seed": {"integers": [0, 1000]}},
}


def quiet(msg):
    pass


def _toml_value(value) -> str:
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{json.dumps(k)} = {_toml_value(v)}"
                                for k, v in value.items()) + " }"
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return json.dumps(value)


def _campaign_file(folder: Path, spec: dict, name: str = "c.toml") -> Path:
    lines = []
    for table, values in spec.items():
        lines.append(f"[{table}]")
        lines += [f"{json.dumps(k)} = {_toml_value(v)}" for k, v in values.items()]
    path = folder / name
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("text, match", [
    ("campaign = 5\n", "[campaign] must be a table"),
    ("set = [1, 2]\n", "[set] must be a table"),
    ('[campaign]\nscenario = "agents"\n[grid]\ncontroller = 5\n', "must be a list"),
    ('[campaign]\nscenario = "agents"\n[set]\n"faults.faults" = [{ kind = "constant", '
     'gain = [1, 2] }]\n', "faults.faults[0].gain: expected a number"),
    ('[campaign]\nscenario = "agents"\n[set]\n"faults.faults" = [{ kind = "dead", '
     'actuators = ["agent7"] }]\n', "'agent7', which does not exist"),
    ('[campaign]\nscenario = "agents"\n[grid]\n"faults.faults" = [[{ kind = "dead", '
     'actuators = ["arm1"] }]]\n', "'arm1', which does not exist"),
    ('[campaign]\nscenario = "agents"\nname = ""\n', "campaign.name"),
    ("[campaign\n", "campaign file"),
])
def test_bad_campaign_files(tmp_path, capsys, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    one_line_error(capsys, match)
    assert not (tmp_path / "out").exists()


def test_non_utf8_campaign_file(tmp_path, capsys):
    path = tmp_path / "latin1.toml"
    path.write_bytes('[campaign]\nscenario = "agents"\nname = "caf\xe9"\n'.encode("latin-1"))
    assert main(["sweep", str(path)]) == 2
    one_line_error(capsys, "not UTF-8")


@pytest.mark.parametrize("argv, match", [(["--workers", "0"], "--workers"),
                                         (["--batch", "-2"], "--batch"),
                                         (["--max-memory", "0"], "--max-memory")])
def test_bad_sweep_flags(tmp_path, capsys, argv, match):
    assert main(["sweep", str(_campaign_file(tmp_path, TINY)), *argv]) == 2
    one_line_error(capsys, match)


def test_actuator_names_match_the_compiled_scene():
    from ftf_mj.config import apply_overrides
    from ftf_mj.scenarios import get_scenario
    from ftf_mj.sim.loop import Simulation

    for name in ("agents", "manipulators"):
        sc = apply_overrides(get_scenario(name), ["sim.duration=0.01"])
        index = Simulation(sc).index
        names, follower, dim = campaign.actuators(sc.kind, sc.n_followers)
        assert names == list(index.actuator_names)
        np.testing.assert_array_equal(follower, index.agent_of_actuator)
        np.testing.assert_array_equal(dim, index.dim_of_actuator)


def test_a_foreign_results_table_is_not_overwritten(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "results.csv").write_text("mine\n")
    assert main(["sweep", str(_campaign_file(tmp_path, TINY)), "--out", str(out)]) == 2
    one_line_error(capsys, "no campaign.json")
    assert (out / "results.csv").read_text() == "mine\n"


# -- 8. campaign supervision ---------------------------------------------------------------------


def _stat(pid: int) -> tuple[str, int] | None:
    """(state, parent pid) of a process, None when it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()
    return fields[0], int(fields[1])


def _descendants(pid: int) -> set[int]:
    """Live descendants of ``pid`` (zombies excluded)."""
    parents: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            info = _stat(int(entry.name))
            if info is not None and info[0] not in "ZX":
                parents[int(entry.name)] = info[1]
    found, frontier = set(), {pid}
    while frontier:
        frontier = {p for p, parent in parents.items() if parent in frontier} - found
        found |= frontier
    return found


def _workers(pid: int) -> list[int]:
    """The campaign worker processes among the children of ``pid``."""
    out = []
    for child in _descendants(pid):
        with contextlib.suppress(OSError):
            cmd = Path(f"/proc/{child}/cmdline").read_bytes()
            if b"spawn_main" in cmd and _stat(child)[1] == pid:
                out.append(child)
    return out


def _gone(pids, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        alive = [p for p in pids if (s := _stat(p)) is not None and s[0] not in "ZX"]
        if not alive:
            return True
        time.sleep(0.05)
    return False


def _run_ids(csv_text: str) -> list[str]:
    import csv
    import io

    return [row["run_id"] for row in csv.DictReader(io.StringIO(csv_text))]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted sweep of TINY: its results.csv (in this process: a run's numbers do
    not depend on where it runs)."""
    out = tmp_path_factory.mktemp("reference")
    result = campaign.run_campaign(TINY, out=out, log=quiet)
    assert len(result.rows) == 6 and all(r["status"] != "error" for r in result.rows)
    return (out / "results.csv").read_text()


@pytest.mark.skipif(not LINUX, reason="finds worker processes in /proc")
def test_a_killed_worker_is_replaced_and_its_batch_run_again(tmp_path, reference):
    lines, killed = [], []

    def log(msg):
        lines.append(msg)
        if not killed and msg.startswith("[1/"):
            for pid in _workers(os.getpid()):
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)

    result = campaign.run_campaign(TINY, out=tmp_path, workers=2, log=log)
    assert killed and any("killed by SIGKILL" in m and "again (1/2)" in m for m in lines), lines
    assert (tmp_path / "results.csv").read_text() == reference
    assert sorted(_run_ids(reference)) == sorted({r["run_id"] for r in result.rows})
    assert _gone(killed) and not _workers(os.getpid())


@pytest.mark.skipif(not LINUX, reason="finds worker processes in /proc")
def test_a_batch_whose_worker_always_dies_becomes_error_rows(tmp_path, reference):
    spec = dict(TINY, campaign={**TINY["campaign"], "samples": 1})  # two runs, two batches
    stop = threading.Event()

    def killer():
        while not stop.is_set():
            for pid in _workers(os.getpid()):
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
            time.sleep(0.02)

    thread = threading.Thread(target=killer, daemon=True)
    thread.start()
    try:
        result = campaign.run_campaign(spec, out=tmp_path, workers=2, log=quiet)
    finally:
        stop.set()
        thread.join()
    assert [r["status"] for r in result.rows] == ["error", "error"]
    assert all(f"killed by SIGKILL ({campaign.MAX_RETRIES + 1} attempts)" in r["cause"]
               for r in result.rows)
    assert not list((tmp_path / "runs").glob("*.json"))  # not stored: a restart runs them
    again = campaign.run_campaign(spec, out=tmp_path, workers=2, log=quiet)
    assert again.ran == 2 and all(r["status"] != "error" for r in again.rows)
    assert not _workers(os.getpid())


@pytest.fixture
def ctrl_c():
    """SIGINT as Python's default (KeyboardInterrupt) for the test, restored after: a process
    started in the background (``nohup cmd &``) ignores SIGINT, and a child inherits that, so a
    Ctrl-C test would test the shell, not the code."""
    saved = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, saved)


def _sweep(path: Path, out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "ftf_mj.run", "sweep", str(path), "--out",
                             str(out), "--workers", "2", *extra], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _stored_runs(out: Path) -> list[Path]:
    """The run records a sweep has stored (a write under way is a temporary ``.*.tmp.json``,
    which a kill can leave behind and the next sweep removes)."""
    return [p for p in (out / "runs").glob("*.json") if not run_io.is_temporary(p)]


def _wait_for_runs(out: Path, n: int, proc: subprocess.Popen, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while len(_stored_runs(out)) < n:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.01)


#: Longer runs than TINY, so that a sweep can be stopped half way.
SLOW = dict(TINY, set={**TINY["set"], "sim.duration": 1.0}, campaign={
    **TINY["campaign"], "name": "slow", "samples": 4})


@pytest.fixture(scope="module")
def slow_reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("slow_reference")
    campaign.run_campaign(SLOW, out=out, log=quiet)
    return (out / "results.csv").read_text()


@pytest.mark.skipif(not LINUX, reason="finds worker processes in /proc")
def test_killing_the_main_process_leaves_no_orphans_and_resumes_exactly(tmp_path,
                                                                        slow_reference):
    path, out = _campaign_file(tmp_path, SLOW), tmp_path / "out"
    proc = _sweep(path, out)
    _wait_for_runs(out, 2, proc)
    children = _descendants(proc.pid)
    assert len([p for p in children if _stat(p)[1] == proc.pid]) >= 2
    proc.kill()
    proc.communicate()
    assert _gone(children), "orphaned worker processes"
    done = len(_stored_runs(out))
    assert 2 <= done < 8, done
    resumed = campaign.run_campaign(SLOW, out=out, log=quiet)
    assert resumed.skipped == done and resumed.ran == 8 - done
    text = (out / "results.csv").read_text()
    assert text == slow_reference
    assert len(_run_ids(text)) == len(set(_run_ids(text))) == 8
    assert not [p for p in (out / "runs").iterdir() if run_io.is_temporary(p)]


@pytest.mark.skipif(not LINUX, reason="finds worker processes in /proc")
def test_ctrl_c_stops_a_sweep_with_what_is_done_saved(tmp_path, slow_reference, ctrl_c):
    path, out = _campaign_file(tmp_path, SLOW), tmp_path / "out"
    proc = _sweep(path, out)
    _wait_for_runs(out, 1, proc)
    children = _descendants(proc.pid)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1].startswith("interrupted")
    assert _gone(children)
    stored = {p.stem for p in _stored_runs(out)}
    partial = _run_ids((out / "results.csv").read_text())
    assert set(partial) == stored and len(partial) == len(stored) < 8
    campaign.run_campaign(SLOW, out=out, log=quiet)
    assert (out / "results.csv").read_text() == slow_reference


def test_a_second_sweep_into_the_same_directory_refuses(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    with campaign.exclusive(out):
        start = time.perf_counter()
        assert main(["sweep", str(_campaign_file(tmp_path, TINY)), "--out", str(out)]) == 2
        assert time.perf_counter() - start < 5.0
        one_line_error(capsys, f"another sweep (pid {os.getpid()})")
    assert not (out / "runs").exists()
    assert main(["sweep", str(_campaign_file(tmp_path, TINY)), "--out", str(out)]) == 0
    capsys.readouterr()


def test_a_single_run_interrupted_by_ctrl_c_exits_130(tmp_path, capsys, monkeypatch, ctrl_c):
    """Ctrl-C while the run is stepping (sent once the runner has started, whatever the
    machine's load): exit 130, the partial run saved with its status."""
    from ftf_mj.sim import loop

    started = threading.Event()
    run_native = loop._run_native

    def run_and_flag(*args, **kwargs):
        started.set()
        return run_native(*args, **kwargs)

    monkeypatch.setattr(loop, "_run_native", run_and_flag)

    def interrupt():
        if started.wait(60):
            time.sleep(0.3)
            os.kill(os.getpid(), signal.SIGINT)

    timer = threading.Thread(target=interrupt, daemon=True)
    timer.start()
    rc = main(["manipulators", "--duration", "200", "--quiet", "--out", str(tmp_path), "--set",
               "sim.record_every=1000"])
    assert rc == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err and err[-1].startswith("interrupted")
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["status"] == "interrupted" and metrics["partial"]


# -- 9. recording ids ----------------------------------------------------------------------------


def test_two_different_runs_have_different_recording_ids():
    from ftf_mj.config import apply_overrides
    from ftf_mj.graph import build_graph
    from ftf_mj.scenarios import get_scenario
    from ftf_mj.viz.rerun_recorder import RerunRecorder

    base = get_scenario("agents")
    other = apply_overrides(base, ["gains.k2=41"])  # same name, controller and seed
    ids = {}
    for name, sc in (("base", base), ("again", get_scenario("agents")), ("other", other)):
        graph = build_graph(sc.graph, sc.n_followers, sc.sim.seed)
        ids[name] = RerunRecorder(sc, graph).recording_id
        assert ids[name] == run_io.recording_id(sc, sc.controller, graph)
    assert ids["base"] == ids["again"] != ids["other"]
    assert ids["base"].startswith("agents-paper-")


def test_replay_keeps_the_recording_id(saved_run, tmp_path):
    from rerun import chunk as rr_chunk

    from ftf_mj.viz.rerun_recorder import record_run

    scenario, graph, config, metrics, trajectory = replay.load(saved_run)
    first = record_run(trajectory, metrics, tmp_path / "a.rrd", scenario=scenario, graph=graph)
    assert replay.main([str(saved_run), "--rerun", str(tmp_path / "b.rrd")]) == 0
    a = rr_chunk.RrdReader(str(first)).recordings()
    b = rr_chunk.RrdReader(str(tmp_path / "b.rrd")).recordings()
    assert a == b and a[0].recording_id == run_io.recording_id(scenario, config["controller"],
                                                               graph)


def test_compare_checks_its_output_before_running(tmp_path, capsys):
    """compare --out at a file: exit 2 and one line, before any controller runs."""
    from ftf_mj.run import main as run_main

    target = tmp_path / "a_file"
    target.write_text("x")
    start = time.perf_counter()
    rc = run_main(["compare", "agents", "--out", str(target), "--duration", "0.1"])
    assert rc == 2 and time.perf_counter() - start < 1.0  # nothing simulated
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--out" in err[0]

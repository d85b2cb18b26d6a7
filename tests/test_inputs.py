"""Every entry point checks its whole input before any work, with the one-line ConfigError
(exit code 2): the resolved config, campaign files, the suite's and the leaderboard's
arguments and outputs, env arguments, ``make_model``, Ray addresses; and what a user names is
what runs (``--duration`` with ``--dt``, ``--video`` with the run's flags)."""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from cli_checks import TINY, one_line  # tests/ is on the path (pytest)

import ftf_mj
from ftf_mj.errors import ConfigError
from ftf_mj.run import main


@pytest.fixture
def readonly_dir(tmp_path):
    """A directory nobody can create files in (immutable as root); skipped where impossible."""
    path = tmp_path / "readonly"
    path.mkdir()
    path.chmod(0o555)
    immutable = os.geteuid() == 0 and shutil.which("chattr") and subprocess.run(
        ["chattr", "+i", str(path)], capture_output=True, check=False).returncode == 0
    probe = path / ".probe"
    try:
        probe.touch()
        probe.unlink()
        writable = True
    except OSError:
        writable = False
    if writable:
        pytest.skip("cannot make a read-only directory here")
    yield path
    if immutable:
        subprocess.run(["chattr", "-i", str(path)], check=False)
    path.chmod(0o755)


# -- the whole config -----------------------------------------------------------------------------


@pytest.mark.parametrize("scenario, sets, match", [
    ("agents", ["kind=manipulators"], "Scenario.kind is 'manipulators' but plant is"),
    ("manipulators", ["kind=agents"], "Scenario.kind is 'agents'"),
    ("agents", ['plant={"theta": [], "offsets": []}'], "no followers"),
    ("manipulators", ["arms=[]"], "no followers"),
    ("manipulators", ["arms[0].m1=-1"], "ArmParams.m1 must be a finite positive"),
    ("manipulators", ["arms[0].l1=0"], "ArmParams.l1 must be a finite positive"),
    ("manipulators", ["arms[2].I2=0"], "ArmParams.I2"),
    ("manipulators", ["arms[0].lc1=-0.5"], "ArmParams.lc1 must be a finite non-negative"),
    ("agents", ["faults.coefficient.p=[1]"], "faults.coefficient.p has 1 entries"),
    ("agents", ['graph.faults=[{"kind": "switch", "preset": "random", "seed": -1}]'],
     "switch.seed must be a non-negative integer"),
    ("agents", ["graph.extra_edges=-2"], "extra_edges"),
    ("agents", ["name=.."], "Scenario.name must be one path component"),
    ("agents", ["name=a/b"], "one path component"),
    ("agents", ["name=" + "x" * 300], "300 characters"),
    ("agents", ["name="], "Scenario.name must be a non-empty"),
])
def test_bad_configs_are_one_line_before_any_work(tmp_path, monkeypatch, capsys, scenario,
                                                  sets, match):
    monkeypatch.chdir(tmp_path)
    argv = [scenario, *TINY]
    for pair in sets:
        argv += ["--set", pair]
    start = time.perf_counter()
    assert main(argv) == 2
    assert time.perf_counter() - start < 2.0
    one_line(capsys, match)
    assert list(tmp_path.iterdir()) == []  # nothing written, not even runs/


def test_replay_of_a_config_with_a_bad_seed_is_one_line(tmp_path, capsys):
    from ftf_mj.viz import replay

    run = tmp_path / "run"
    assert main(["agents", *TINY, "--out", str(run)]) == 0
    capsys.readouterr()
    config = json.loads((run / "config.json").read_text())
    config["graph"]["faults"] = [{"kind": "switch", "preset": "random", "seed": -1}]
    (run / "config.json").write_text(json.dumps(config))
    (run / "manifest.json").unlink()  # as an older version saved it
    assert replay.main([str(run), "--rerun", str(tmp_path / "r.rrd")]) == 2
    one_line(capsys, "switch.seed")


def test_duration_and_dt_are_applied_together(tmp_path, capsys):
    assert main(["agents", "--duration", "2.5e-4", "--dt", "2.5e-4", "--quiet", "--out",
                 str(tmp_path)]) == 0
    capsys.readouterr()
    sim = json.loads((tmp_path / "config.json").read_text())["sim"]
    assert sim["duration"] == 2.5e-4 and sim["dt"] == 2.5e-4
    assert main(["agents", "--duration", "2.5e-4", "--quiet"]) == 2  # dt 5e-4: still refused
    one_line(capsys, "--duration 0.00025: SimConfig.dt (0.0005) must not exceed duration")


def test_an_empty_graph_is_not_the_default(capsys):
    assert main(["agents", *TINY, "--graph", ""]) == 2
    one_line(capsys, "--graph: empty")


def test_video_runs_what_the_flags_say(tmp_path, monkeypatch, capsys):
    from ftf_mj.envs import video

    seen = {}

    def fake(scenario, path, **kwargs):
        seen.update(kwargs, controller=scenario.controller)
        return path

    monkeypatch.setattr(video, "write_video", fake)
    assert main(["agents", "--video", str(tmp_path / "v.gif"), "--duration", "0.04",
                 "--controller", "pd", "--dt", "5e-4"]) == 0
    capsys.readouterr()
    assert seen["policy"] == "pd" and seen["duration"] == 0.04
    assert seen["env_kwargs"] == {"dt": 5e-4}
    assert main(["agents", "--video", str(tmp_path / "v.gif")]) == 0
    capsys.readouterr()
    assert seen["policy"] == "paper" and seen["duration"] is None  # the task's own


@pytest.mark.parametrize("call, match", [
    (lambda: ftf_mj.make_model(None), "make_model: scenario must be a preset name"),
    (lambda: ftf_mj.make_model(42), "make_model: scenario"),
    (lambda: ftf_mj.make_model("agents", overrides="sim.duration=1"),
     "write ['sim.duration=1']"),
    (lambda: ftf_mj.make_model("agents", overrides=[3]), "'key=value' strings"),
])
def test_make_model_checks_its_arguments(call, match):
    with pytest.raises(ConfigError, match=match.replace("[", r"\[").replace("(", r"\(")):
        call()


# -- env arguments --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def env():
    import gymnasium as gym

    e = gym.make("ftf_mj/Formation-v1")
    yield e
    e.close()


@pytest.mark.parametrize("action, match", [
    (np.zeros((2, 6), np.float32), r"shape \(6, 2\), got \(2, 6\)"),
    (np.zeros(12, np.float32), r"shape \(6, 2\), got \(12,\)"),
    (np.zeros((6, 2), complex), "real numbers, got dtype complex128"),
    (np.zeros((6, 2), bool), "real numbers, got dtype bool"),
    ([["a", "b"]] * 6, "real numbers"),
    ([[1, 2], [3]], "must be an array of shape"),
])
def test_actions_of_the_wrong_shape_or_dtype_are_refused(env, action, match):
    env.reset(seed=0)
    with pytest.raises(ConfigError, match=match):
        env.step(action)
    env.step(np.zeros((6, 2), np.float32))  # the env is still usable


@pytest.mark.parametrize("options, match", [
    ([("qpos", 1)], "reset options must be a dict"),
    ({"qpos": np.zeros((6, 2), complex)}, "real numbers"),
    ({"qpos": np.zeros((2, 6))}, r"shape \(6, 2\)"),
    ({"qpos": np.full((6, 2), np.nan)}, "finite"),
    ({"nope": 1}, "unknown reset option"),
])
def test_reset_options_are_checked(env, options, match):
    with pytest.raises(ConfigError, match=match):
        env.reset(seed=0, options=options)


def test_frame_skip_is_bounded_by_the_episode():
    import gymnasium as gym

    start = time.perf_counter()
    with pytest.raises(ConfigError, match="frame_skip = 1000000000 physics steps"):
        gym.make("ftf_mj/Formation-v1", frame_skip=10**9)
    assert time.perf_counter() - start < 5.0


def test_parallel_env_actions_are_exact():
    from ftf_mj.envs import formation_v1

    penv = formation_v1.parallel_env()
    penv.reset(seed=0)
    actions = {a: np.zeros(2, np.float32) for a in penv.agents}
    actions[penv.agents[0]] = np.zeros((1, 2), np.float32)
    with pytest.raises(ConfigError, match=r"shape \(2,\)"):
        penv.step(actions)
    with pytest.raises(ConfigError, match="must be a dict"):
        penv.step([np.zeros(2)] * 6)
    penv.close()


# -- campaign files -------------------------------------------------------------------------------


def _campaign(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "c.toml"
    path.write_text('[campaign]\nscenario = "agents"\n' + text)
    return path


@pytest.mark.parametrize("text, match", [
    ('name = "a\\u0000b"\n', "campaign.name must be one path component"),
    (f'name = "{"n" * 300}"\n', "300 characters"),
    ('name = "../up"\n', "one path component"),
    ('out = "x\\u0000y"\n', "NUL byte"),
    ("samples = 1000000000\n[random]\n\"sim.seed\" = { integers = [0, 9] }\n",
     "campaign.samples = 1000000000 is above the limit"),
    ("workers = 100000\n", "campaign.workers = 100000 is above the limit"),
    ("batch = 100000000\n", "campaign.batch"),
    ('[grid]\ncontroller = ["pd", "pd"]\n', "grid.controller lists 'pd' twice"),
    ('[grid]\n"gains.k2" = [40, 41, 40.0]\n', "twice"),
    ("[grid]\n" + "\n".join(f'"gains.{k}" = {list(range(1, 16))}' for k in
                            ("k1", "k2", "k_kappa", "gamma_eps", "gamma_theta", "delta0")),
     "the campaign plans 11,390,625 runs"),
])
def test_bad_campaign_files_are_one_line(tmp_path, capsys, text, match):
    start = time.perf_counter()
    assert main(["sweep", str(_campaign(tmp_path, text)), "--out", str(tmp_path / "o")]) == 2
    assert time.perf_counter() - start < 3.0  # refused before planning
    one_line(capsys, match)
    assert not (tmp_path / "o").exists()


def test_a_campaign_path_with_a_nul_byte(capsys):
    assert main(["sweep", "a\0b.toml"]) == 2
    one_line(capsys, "NUL byte")


#: Two runs of 0.05 s: plumbing, not physics.
TINY_CAMPAIGN = {"campaign": {"name": "tiny", "scenario": "agents", "batch": 1},
                 "set": {"sim.duration": 0.05, "sim.dt": 5e-4, "sim.record_every": 5},
                 "grid": {"controller": ["paper", "pd"]}}


def test_a_damaged_record_is_run_again(tmp_path):
    from ftf_mj import campaign

    first = campaign.run_campaign(TINY_CAMPAIGN, out=tmp_path, log=lambda m: None)
    table = (tmp_path / "results.csv").read_text()
    records = sorted((tmp_path / "runs").glob("*.json"))
    assert len(records) == 2 and first.ran == 2
    records[0].write_text("[1, 2]")  # a JSON list
    damaged = json.loads(records[1].read_text())
    del damaged["row"]
    records[1].write_text(json.dumps(damaged))
    again = campaign.run_campaign(TINY_CAMPAIGN, out=tmp_path, log=lambda m: None)
    assert again.ran == 2 and again.skipped == 0
    assert (tmp_path / "results.csv").read_text() == table  # the same runs, the same table
    assert all("row" in json.loads(r.read_text()) for r in records)


def test_another_campaign_into_an_out_is_refused(tmp_path, capsys):
    from ftf_mj import campaign

    campaign.run_campaign(TINY_CAMPAIGN, out=tmp_path, log=lambda m: None)
    before = (tmp_path / "results.csv").read_bytes()
    other = dict(TINY_CAMPAIGN, campaign={**TINY_CAMPAIGN["campaign"], "name": "other"})
    with pytest.raises(ConfigError, match="holds the campaign 'tiny', not 'other'"):
        campaign.run_campaign(other, out=tmp_path, log=lambda m: None)
    assert (tmp_path / "results.csv").read_bytes() == before
    (tmp_path / "runs").rename(tmp_path / "elsewhere")
    (tmp_path / "runs").write_text("a file")
    with pytest.raises(ConfigError, match="runs is a file, not a directory"):
        campaign.run_campaign(TINY_CAMPAIGN, out=tmp_path, log=lambda m: None)


# -- the suite ------------------------------------------------------------------------------------

SUITE = ["nominal", "--domain", "agents", "--runs", "2", "--threads", "1", "--set",
         "sim.duration=0.05", "--set", "sim.dt=5e-4"]


def test_suite_out_onto_a_file_or_a_read_only_directory(tmp_path, readonly_dir, capsys):
    from ftf_mj import suite

    (tmp_path / "file").write_text("keep")
    for out, match in ((tmp_path / "file", "is a file, not a directory"),
                       (readonly_dir / "o", "cannot write"), (tmp_path / "file" / "x", "file")):
        start = time.perf_counter()
        assert suite.main([*SUITE, "--out", str(out)]) == 2
        assert time.perf_counter() - start < 2.0
        one_line(capsys, match)
    assert (tmp_path / "file").read_text() == "keep"


def test_a_second_suite_into_the_same_folder_refuses(tmp_path, capsys):
    from ftf_mj import outputs, suite

    with outputs.exclusive(tmp_path, "suite"):
        assert suite.main([*SUITE, "--out", str(tmp_path)]) == 2
        one_line(capsys, f"another suite (pid {os.getpid()}) is writing into")
    assert not list(tmp_path.glob("suite_*.csv"))


@pytest.mark.parametrize("content, match", [
    (b"key,family\n\xff\xfe,x\n", "not UTF-8"),
    (b"key,family\n" + b"x" * 200_000 + b",y\n", "field larger than field limit"),
])
def test_suite_report_of_a_damaged_csv_is_one_line(tmp_path, capsys, content, match):
    from ftf_mj import suite

    (tmp_path / "suite_x.csv").write_bytes(content)
    assert suite.main(["report", str(tmp_path)]) == 2
    one_line(capsys, match)


@pytest.mark.parametrize("argv, match", [(["--runs", "many"], "--runs"),
                                         (["--level", "extreme"], "--level")])
def test_bad_suite_flags_are_one_line(argv, match, capsys):
    from ftf_mj import suite

    assert suite.main(["nominal", *argv]) == 2
    one_line(capsys, match)


# -- the leaderboard ------------------------------------------------------------------------------


@pytest.mark.parametrize("argv, match", [
    (["--tasks", "bogus"], "--tasks: unknown task 'bogus'"),
    (["--tasks"], "--tasks: give at least one task"),
    (["--policies", "nope"], "--policies: unknown policy 'nope'"),
    (["--policies"], "--policies: give at least one policy"),
    (["--seeds", "-1"], "expected an integer >= 1"),
    (["--seeds", "x"], "expected an integer"),
    (["--seed-start", "-3"], "expected an integer >= 0"),
    (["--workers", "0"], "expected an integer >= 1"),
    (["--import", "no_such_module_xyz"], "--import no_such_module_xyz: No module named"),
    (["--import", "missing_plugin.py"], "--import missing_plugin.py: no such file"),
    (["--out", ""], "empty path"),
])
def test_bad_leaderboard_arguments_are_one_line(tmp_path, monkeypatch, capsys, argv, match):
    from ftf_mj.leaderboard.cli import main as leaderboard_main

    monkeypatch.chdir(tmp_path)
    start = time.perf_counter()
    assert leaderboard_main(argv) == 2
    assert time.perf_counter() - start < 5.0  # nothing evaluated
    one_line(capsys, match)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("content, match", [
    ('{ not json\n{"task": 1}\n', "is not a JSON row"),
    ('[1, 2]\n', "expected the episodes"),
    ('{"task": 1}\n', "expected the episodes"), ("", "expected the episodes")])
def test_a_corrupt_store_is_one_line(tmp_path, capsys, content, match):
    from ftf_mj.leaderboard.cli import main as leaderboard_main

    (tmp_path / "rows.jsonl").write_text(content)
    assert leaderboard_main(["--from-store", str(tmp_path / "rows.jsonl"),
                             "--out", str(tmp_path / "p.md"),
                             "--figure", str(tmp_path / "f.png")]) == 2
    one_line(capsys, match)
    assert not (tmp_path / "p.md").exists()


def test_leaderboard_outputs_are_checked_before_it_evaluates(readonly_dir, capsys):
    from ftf_mj.leaderboard.cli import main as leaderboard_main

    for flag in ("--out", "--figure", "--json", "--calibration", "--store"):
        start = time.perf_counter()
        assert leaderboard_main([flag, str(readonly_dir / "x")]) == 2
        assert time.perf_counter() - start < 5.0
        one_line(capsys, flag)


# -- Ray addresses --------------------------------------------------------------------------------


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_unreachable_ray_address_is_one_line_and_fast(tmp_path, capsys):
    pytest.importorskip("ray")
    from ftf_mj import suite

    address = f"127.0.0.1:{_closed_port()}"
    for argv in ([*SUITE, "--backend", "ray", "--address", address],
                 ["sweep", str(_campaign(tmp_path, f'backend = "ray"\naddress = "{address}"\n'))]):
        start = time.perf_counter()
        rc = suite.main(argv) if argv[0] != "sweep" else main(argv)
        assert rc == 2 and time.perf_counter() - start < 10.0
        one_line(capsys, "no Ray cluster answers there")


@pytest.mark.parametrize("address", ["nohost", "host:port", "h:99999", ""])
def test_malformed_ray_addresses(address):
    from ftf_mj import raycluster

    with pytest.raises(ConfigError):
        raycluster.check_address(address)


# -- what ships -----------------------------------------------------------------------------------


def test_the_trained_models_are_package_data():
    import fnmatch

    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib

    from ftf_mj import leaderboard

    package = Path(leaderboard.__file__).resolve().parents[1]
    assert leaderboard.PPO_DIR.resolve().is_relative_to(package)
    root = package.parent
    patterns = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"][
        "package-data"]["ftf_mj.assets.models"]
    for task in leaderboard.BASE_TASKS:
        model = leaderboard.ppo_model_path(task)
        for path in (model, model.with_suffix(".json"), model.with_suffix(".norm.npz")):
            assert path.is_file(), path
            assert any(fnmatch.fnmatch(path.name, p) for p in patterns), path.name
    assert (leaderboard.PPO_DIR / "__init__.py").is_file()  # a package: found by setuptools


def test_the_viewer_tests_skip_with_a_reason_and_fail_in_ci(monkeypatch):
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "viewer_tests", Path(__file__).with_name("test_viewer.py"))
    viewer_tests = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(viewer_tests)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.setattr(shutil, "which", lambda name: None)
    monkeypatch.delenv(viewer_tests.REQUIRE, raising=False)
    with pytest.raises(pytest.skip.Exception, match="no xvfb-run"):
        viewer_tests._display_command(["x"])
    monkeypatch.setenv(viewer_tests.REQUIRE, "1")
    with pytest.raises(pytest.fail.Exception, match="FTF_MJ_REQUIRE_VIEWER=1"):
        viewer_tests._display_command(["x"])

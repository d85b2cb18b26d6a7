"""Campaigns (ftf_mj.campaign): expansion, validation before running, resume, backends."""

import copy
import csv
import importlib.util
from pathlib import Path

import pytest

from ftf_mj import campaign
from ftf_mj.campaign import plan_campaign, run_campaign
from ftf_mj.errors import ConfigError

CAMPAIGNS = Path(__file__).resolve().parent.parent / "campaigns"

#: 2 controllers x 2 random samples of a 0.05 s agents run (coarse dt: this is plumbing).
TINY = {
    "campaign": {"name": "tiny", "scenario": "agents", "seed": 3, "samples": 2, "batch": 4},
    "set": {"sim.duration": 0.05, "sim.dt": 5e-4, "sim.record_every": 5,
            "faults.faults": [{"kind": "paper"},
                              {"kind": "sign_reversal", "actuators": ["agent1"], "start": 0.02}]},
    "grid": {"controller": ["paper", "pd"]},
    "random": {"sim.seed": {"integers": [0, 1000]},
               "graph": {"spanning_tree": {"extra_edges": 0}},
               "faults.faults[1].start": {"uniform": [0.01, 0.04]},
               "faults.faults[1].actuators": {"choice": [["agent1"], ["agent2"], ["agent3"]]}},
}


def tiny(**changes):
    spec = copy.deepcopy(TINY)
    for dotted, value in changes.items():
        table, _, key = dotted.partition("__")  # table__field__sub -> [table] "field.sub"
        key = key.replace("__", ".")
        if value is None:
            spec[table].pop(key, None)
        else:
            spec.setdefault(table, {})[key] = value
    return spec


def quiet(msg):
    pass


def test_expansion_grid_times_samples_and_paired_draws():
    plan = plan_campaign(TINY)
    assert len(plan.runs) == 4
    assert [r.params["controller"] for r in plan.runs] == ["paper", "paper", "pd", "pd"]
    # every grid point sees the same random scenarios (sample s is the same draw)
    for a, b in zip(plan.runs[:2], plan.runs[2:]):
        assert {k: v for k, v in a.params.items() if k != "controller"} == \
               {k: v for k, v in b.params.items() if k != "controller"}
    # a draw depends on (seed, sample, key) only: adding a key changes no other draw
    more = plan_campaign(tiny(random__initial__kappa={"uniform": [0.0, 0.1]}))
    for a, b in zip(plan.runs, more.runs):
        for key in a.params:
            assert a.params[key] == b.params[key]
    # spanning trees rooted at the leader: N edges, one parent per follower
    for run in plan.runs:
        edges = run.config["resolved_graph"]["edges"]
        assert len(edges) == 6 and sorted(i for _, i, _ in edges) == [1, 2, 3, 4, 5, 6]
        assert run.scenario.faults.faults[1].kind == "sign_reversal"
        assert 0.01 <= run.scenario.faults.faults[1].start < 0.04


def test_local_batched_sweep_equals_the_serial_one_and_writes_the_files(tmp_path):
    batched = run_campaign(TINY, out=tmp_path / "a", log=quiet)
    serial = run_campaign(TINY, out=tmp_path / "b", batch=1, log=quiet)
    assert batched.rows == serial.rows
    assert len(batched.rows) == 4 and {r["status"] for r in batched.rows} <= set(campaign.STATUSES)
    with open(tmp_path / "a" / "results.csv") as fh:
        table = list(csv.DictReader(fh))
    assert [row["run_id"] for row in table] == [r["run_id"] for r in batched.rows]
    assert {"controller", "status", "max_rms_tracking_error", "graph_edges",
            "faults.faults[1].start"} <= set(table[0])
    for name in ("summary.json", "summary.txt", "summary.png", "campaign.json"):
        assert (tmp_path / "a" / name).is_file()
    assert len(list((tmp_path / "a" / "runs").glob("*.json"))) == 4
    assert {s["controller"] for s in batched.summary} == {"paper", "pd"}
    assert all(s["runs"] == 2 for s in batched.summary)
    if importlib.util.find_spec("pyarrow"):
        import pyarrow.parquet as pq

        assert pq.read_table(tmp_path / "a" / "results.parquet").num_rows == 4


def test_process_pool_gives_the_same_rows(tmp_path):
    one = run_campaign(TINY, out=tmp_path / "one", log=quiet)
    pool = run_campaign(TINY, out=tmp_path / "pool", workers=2, batch=2, log=quiet)
    assert pool.rows == one.rows


def test_restart_skips_what_is_done(tmp_path):
    first = run_campaign(TINY, out=tmp_path, log=quiet)
    assert first.ran == 4 and first.skipped == 0
    (tmp_path / "runs" / f"{first.rows[1]['run_id']}.json").unlink()
    (tmp_path / "runs" / f"{first.rows[2]['run_id']}.json").write_text("{ truncated")
    again = run_campaign(TINY, out=tmp_path, log=quiet)
    assert again.ran == 2 and again.skipped == 2
    assert again.rows == first.rows


def test_failed_and_diverged_runs_are_rows_not_crashes(tmp_path):
    spec = {"campaign": {"name": "fails", "scenario": "manipulators"},
            "set": {"sim.duration": 0.02, "sim.dt": 5e-4, "controller": "pd"},
            "grid": {"initial.start_offset": [[0.0, -0.3], [5.0, 5.0]],  # 2nd: out of reach
                     "faults.faults": [[{"kind": "paper"}],
                                       [{"kind": "constant", "gain": 1e12}]]}}
    result = run_campaign(spec, out=tmp_path, log=quiet)
    status = [r["status"] for r in result.rows]
    assert len(status) == 4
    assert status[2] == status[3] == "error"  # unreachable start: ConfigError while building
    assert "out of reach" in result.rows[2]["cause"]
    assert status[1] == "diverged" and result.rows[1]["diverged_quantity"] == "qacc"


@pytest.mark.parametrize("spec, match", [
    (tiny(campaign__speed=2), "unknown campaign option"),
    (dict(tiny(), extra={"a": 1}), "unknown table"),
    (tiny(set__gains__nonsense=1.0), "has no field 'nonsense'"),
    (tiny(grid__gains__k3=[1.0, 2.0]), "has no field 'k3'"),
    (tiny(random__estimator__bogus={"uniform": [0.0, 1.0]}), "has no field 'bogus'"),
    (tiny(grid__controller=[]), "empty"),
    (dict(tiny(), grid={}), "empty"),
    (tiny(campaign__samples=0), "samples"),
    (tiny(random__initial__kappa={"gaussian": [0.0, 1.0]}), "one of uniform"),
    (tiny(random__graph={"spanning_tree": {"depth": 2}}), "extra_edges"),
    (tiny(grid__gains__k2=[-1.0]), "k2"),
    (tiny(grid__controller=["nope"]), "unknown controller"),
    (tiny(campaign__backend="dask"), "unknown backend"),
    (tiny(campaign__scenario="nope"), "unknown scenario"),
    (tiny(**{"random__faults.faults[5].start": {"uniform": [0.0, 1.0]}}), "out of range"),
])
def test_bad_campaigns_fail_before_anything_runs(tmp_path, spec, match):
    with pytest.raises(ConfigError, match=match):
        run_campaign(spec, out=tmp_path / "out", log=quiet)
    assert not (tmp_path / "out").exists()


def test_missing_backend_is_a_clear_error_before_running(tmp_path, monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(campaign.importlib.util, "find_spec",
                        lambda name, *a: None if name == "ray" else real(name, *a))
    with pytest.raises(ConfigError, match=r"pip install 'ftf_mj\[ray\]'"):
        run_campaign(TINY, backend="ray", out=tmp_path / "out", log=quiet)
    assert not (tmp_path / "out").exists()


def test_cli_exit_codes(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[campaign]\nscenario = "agents"\n[grid]\ncontroller = []\n')
    assert campaign.main([str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "empty" in capsys.readouterr().err
    good = tmp_path / "good.toml"
    good.write_text('[campaign]\nscenario = "agents"\n[set]\n"sim.duration" = 0.01\n'
                    '"sim.dt" = 5e-4\n[grid]\ncontroller = ["pd"]\n')
    assert campaign.main([str(good), "--out", str(tmp_path / "g")]) == 0
    assert "campaign good: 1 runs" in capsys.readouterr().out


@pytest.mark.parametrize("name, runs", [("agents_sweep", 64), ("manipulators_sweep", 64),
                                        ("small_ray", 8)])
def test_shipped_campaign_files_are_valid(name, runs):
    plan = plan_campaign(CAMPAIGNS / f"{name}.toml", backend="local")
    assert len(plan.runs) == runs
    assert len({r.run_id for r in plan.runs}) == runs  # no two runs are the same config


@pytest.mark.ray
def test_ray_backend_gives_the_local_rows(tmp_path):
    ray = pytest.importorskip("ray", reason="ray is not installed (pip install 'ftf_mj[ray]')")
    local = run_campaign(TINY, out=tmp_path / "local", log=quiet)
    ray.init(num_cpus=2, include_dashboard=False)
    try:
        remote = run_campaign(TINY, backend="ray", out=tmp_path / "ray", log=quiet)
    finally:
        ray.shutdown()
    assert remote.rows == local.rows


def test_controllers_by_registry_name_and_alias(tmp_path):
    """``paper`` and the domain's law name plan the same runs; a law of another domain is
    refused before anything runs."""
    from ftf_mj.domains import domain_of

    law = domain_of("agents").law
    alias = plan_campaign(tiny(grid__controller=["paper"]))
    named = plan_campaign(tiny(grid__controller=[law]))
    assert [r.scenario.controller for r in named.runs] == [law] * 2
    assert [r.params["sim.seed"] for r in alias.runs] == [r.params["sim.seed"]
                                                           for r in named.runs]
    other = domain_of("manipulators").law
    with pytest.raises(ConfigError, match=f"unknown controller '{other}' for agents"):
        plan_campaign(tiny(grid__controller=[other]))


def test_batches_follow_the_scene():
    """Runs are cut into batches along ``scene_key`` (``ftf_mj.sim.batch.plan_batches``): one
    batch never mixes time steps, members keep their order, no batch is larger than asked."""
    from ftf_mj.sim.batch import plan_batches

    plan = plan_campaign(tiny(grid__sim__dt=[5e-4, 1e-3], grid__controller=None))
    scenarios = [r.scenario for r in plan.runs]
    batches = plan_batches(scenarios, 1)
    assert batches == [[0], [1], [2], [3]]
    batches = plan_batches(scenarios, 4)
    assert batches == [[0, 1], [2, 3]]  # the grid's dt is the slow axis: two scenes
    assert all(len({scenarios[k].sim.dt for k in b}) == 1 for b in batches)


def test_module_entry_point(tmp_path):
    """``python -m ftf_mj.campaign`` is ``python -m ftf_mj.run sweep``."""
    import subprocess
    import sys

    good = tmp_path / "good.toml"
    good.write_text('[campaign]\nscenario = "agents"\n[grid]\ncontroller = ["pd", "paper"]\n')
    proc = subprocess.run([sys.executable, "-m", "ftf_mj.campaign", str(good), "--dry-run"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert len(proc.stdout.splitlines()) == 2 and "2 runs" in proc.stderr
    bad = subprocess.run([sys.executable, "-m", "ftf_mj.campaign", str(tmp_path / "no.toml")],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1

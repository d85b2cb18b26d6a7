"""The benchmark suite: families seeded, deterministic, within their documented ranges; a tiny
end-to-end run producing rows, resuming, the CLI and the atlas report."""

from __future__ import annotations

import csv
import math

import pytest

from ftf_mj import suite
from ftf_mj.domains import domain_names, domain_of
from ftf_mj.errors import ConfigError

N = 3


def _check_ranges(fam, run):
    spec = fam.levels[run.level]
    for k, dist in spec.items():
        assert dist.contains(run.params[k]), (fam.name, run.level, k, run.params[k], str(dist))
    s = domain_of(run.domain).shift_scale(run.level)
    assert -s <= run.params["ic_dx"] <= s and -s <= run.params["ic_dy"] <= s
    assert run.scenario.sim.duration == fam.duration
    assert run.scenario.controller == run.controller
    assert 1 <= run.params["depth"] <= suite.N_FOLLOWERS


@pytest.mark.parametrize("name", list(suite.FAMILIES))
@pytest.mark.parametrize("domain", domain_names())
def test_family_seeded_deterministic_in_range(name, domain):
    fam = suite.FAMILIES[name]
    if fam.domains and domain not in fam.domains:  # e.g. the ladder: its two domains only
        with pytest.raises(ConfigError, match="has no runs for domain"):
            fam.scenarios(domain, 1)
        return
    for level in suite.LEVELS:
        a = fam.scenarios(domain, N, seed=7, level=level)
        b = fam.scenarios(domain, N, seed=7, level=level)
        assert [r.params for r in a] == [r.params for r in b]
        assert [r.scenario for r in a] == [r.scenario for r in b]
        assert len({r.key for r in a}) == N
        for run in a:
            _check_ranges(fam, run)
        c = fam.scenarios(domain, N, seed=8, level=level)
        assert [r.params for r in a] != [r.params for r in c]  # ic shift at least differs


def test_run_index_independent_of_count_and_controller():
    fam = suite.FAMILIES["loss"]
    short = fam.scenarios("manipulators", 2, seed=3)
    longer = fam.scenarios("manipulators", 4, seed=3)
    tail = fam.scenarios("manipulators", 2, seed=3, start=2)
    assert [r.params for r in short] == [r.params for r in longer[:2]]
    assert [r.params for r in tail] == [r.params for r in longer[2:]]
    pd = fam.scenarios("manipulators", 2, seed=3, controller="pd")
    assert [r.params for r in pd] == [r.params for r in short]
    assert all(r.scenario.controller == "pd" for r in pd)


def test_builders_reflect_parameters():
    run = suite.make_run("loss", "manipulators", "hard", 0, 0)
    (spec,) = run.scenario.faults.faults
    assert spec.kind == "step" and spec.gain == run.params["phi"] <= 0.2
    assert spec.start == run.params["onset"] and len(spec.actuators) == run.params["n_agents"]
    assert run.params["faulty"] == ";".join(a[3:] for a in spec.actuators)

    run = suite.make_run("nominal", "agents", "medium", 0, 1)
    assert not run.scenario.faults.enabled

    run = suite.make_run("sign-flip", "manipulators", "easy", 0, 2)
    (spec,) = run.scenario.faults.faults
    assert spec.kind == "sign_reversal" and spec.start == run.params["t_flip"]
    assert run.scenario.sim.duration == 60.0
    depths = suite.graph_depths(run.scenario)
    assert run.params["depth"] == depths[int(run.params["faulty"])]

    run = suite.make_run("time-varying-direction", "agents", "medium", 0, 0)
    (spec,) = run.scenario.faults.faults
    assert spec.kind == "sinusoid" and spec.amplitude > spec.gain > 0  # phi changes sign

    run = suite.make_run("stuck", "manipulators", "hard", 0, 0)
    assert all(s.kind == "stuck" and math.isinf(s.end) for s in run.scenario.faults.faults)
    assert all("/tau" in s.actuators[0] for s in run.scenario.faults.faults)

    run = suite.make_run("paper+random-graph", "manipulators", "hard", 0, 0)
    assert run.scenario.graph.preset == "random" and run.scenario.graph.extra_edges == 0
    assert run.scenario.sim.seed == run.params["graph_seed"]
    assert [s.kind for s in run.scenario.faults.faults] == ["paper"]

    run = suite.make_run("loss+float", "agents", "medium", 0, 0)
    assert [s.kind for s in run.scenario.faults.faults] == ["step", "step"]
    assert "float.onset" in run.params

    x0 = run.scenario.initial.positions[0]
    base = suite.make_run("nominal", "agents", "medium", 0, 0)
    assert x0 != base.scenario.initial.positions[0] or run.params == base.params


@pytest.mark.parametrize("domain", domain_names())
def test_initial_shift_is_the_domains(domain):
    """The suite shifts the start through the domain (``Domain.shift_initial``), nothing else."""
    from ftf_mj.scenarios import get_scenario

    preset = get_scenario(domain)
    run = suite.make_run("nominal", domain, "hard", 0, 0)
    shifted = domain_of(domain).shift_initial(preset, run.params["ic_dx"], run.params["ic_dy"])
    assert run.scenario.initial == shifted.initial != preset.initial
    with pytest.raises(ConfigError, match="unknown domain 'nope'; domains: " + ", ".join(
            domain_names())):
        suite.make_run("nominal", "nope", "hard", 0, 0)


def test_registry_and_list():
    text = suite.list_families()
    for name in suite.FAMILIES:
        assert name in text
    assert suite.get_family("stuck+random-graph").duration == 30.0
    with pytest.raises(ConfigError):
        suite.get_family("nope")
    with pytest.raises(ConfigError):
        suite.make_run("loss", "manipulators", "extreme", 0, 0)


def test_cause_classes():
    assert suite.cause_class("diverged", "kappa", False) == "kappa_overflow"
    assert suite.cause_class("diverged", "J_hat", False) == "singular_J_hat"
    for q in ("qacc", "qvel", "qpos", "ctrl"):
        assert suite.cause_class("diverged", q, False) == "state_blowup"
    assert suite.cause_class("not_converged", None, False) == "not_converged"
    assert suite.cause_class("converged", None, True) == "converged"
    assert suite.cause_class("error", None, False) == "error"


def test_wilson_interval_matches_the_closed_form_values():
    """The atlas's 95 % interval of a success rate. Reference values of the Wilson score
    interval (z = 1.96): 50/100 -> (0.4038, 0.5962); 0/n -> (0, z^2 / (n + z^2)), the upper
    bound that replaces the "rule of three"; n/n mirrors it. Tolerance 1e-4: the printed
    digits of the reference values."""
    lo, hi = suite.wilson_interval(50, 100)
    assert abs(lo - 0.4038) < 1e-4 and abs(hi - 0.5962) < 1e-4
    z2 = 1.959964 ** 2
    assert suite.wilson_interval(0, 500) == (0.0, pytest.approx(z2 / (500 + z2)))
    lo, hi = suite.wilson_interval(500, 500)
    assert hi == 1.0 and lo == pytest.approx(1 - z2 / (500 + z2))
    # more runs, narrower interval, always around the observed rate
    a, b = suite.wilson_interval(46, 50), suite.wilson_interval(460, 500)
    assert a[0] < b[0] < 0.92 < b[1] < a[1]
    assert suite.wilson_interval(0, 0) is None
    rows = [{"success": "1", "status": "converged", "cause_class": "converged",
             "settling_time": "1", "rms_error_last10": "0.01", "peak_effort": "1",
             "kappa_max": "1"}] * 3 + [{"success": "0", "status": "diverged",
                                          "cause_class": "state_blowup", "settling_time": "",
                                          "rms_error_last10": "", "peak_effort": "",
                                          "kappa_max": "9"}]
    s = suite.summarize(rows)
    assert s["success_rate"] == 0.75
    assert s["success_ci95"] == pytest.approx(list(suite.wilson_interval(3, 4)))
    assert "(95 % CI 30%–95%)" in suite.format_summary("t", s)


def test_run_family_end_to_end_resume_cli_report(tmp_path, capsys):
    sets = ["sim.duration=0.2"]
    seen = []
    rows = suite.run_family("paper", "manipulators", 2, 0, "medium", out=tmp_path, nthread=2,
                            overrides=sets, progress=seen.append)
    assert len(rows) == 2
    assert all(r["status"] in ("converged", "not_converged", "diverged") for r in rows)
    assert all(r["overrides"] == "sim.duration=0.2" for r in rows)
    assert seen and "2/2 runs" in seen[-1]
    path = suite.csv_path(tmp_path, "paper", "manipulators", "medium", "paper")
    stored = list(csv.DictReader(open(path)))
    assert len(stored) == 2 and {r["key"] for r in stored} == {r["key"] for r in rows}
    assert all(r["cause_class"] and r["peak_effort"] for r in stored)
    # resume: nothing runs again, one more run appends one row
    seen.clear()
    suite.run_family("paper", "manipulators", 3, 0, "medium", out=tmp_path, nthread=2,
                     overrides=sets, progress=seen.append)
    assert "(2 skipped)" in seen[-1]
    assert len(list(csv.DictReader(open(path)))) == 3

    assert suite.main(["--list"]) == 0
    assert suite.main(["loss", "--runs", "1", "--set", "sim.duration=0.2", "--out",
                       str(tmp_path), "--controller", "paper,pd", "--threads", "2"]) == 0
    out = capsys.readouterr().out
    assert "loss / manipulators / medium / pd: 1 runs" in out
    assert suite.csv_path(tmp_path, "loss", "manipulators", "medium", "pd").with_suffix(
        ".json").exists()
    table = suite.report(tmp_path, figures=tmp_path / "fig", json_out=tmp_path / "atlas.json")
    assert "| loss (`sim.duration=0.2`) | medium | pd | 1 |" in table
    assert "earlier configuration" not in table
    # a row of another configuration (a preset changed since) is left out, and said so
    stored = list(csv.DictReader(open(path)))
    stored[0]["config"] = "0" * 16
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(stored[0]))
        w.writeheader()
        w.writerows(stored)
    table = suite.report(tmp_path)
    assert "| paper (`sim.duration=0.2`) | medium | paper | 2 |" in table
    assert f"1 in `{path.name}`" in table
    assert list((tmp_path / "fig").glob("benchmark_manipulators_loss_medium_*.png"))
    assert suite.main(["nope"]) == 2
    # other overrides are other runs: nothing skipped
    seen.clear()
    suite.run_family("paper", "manipulators", 1, 0, "medium", out=tmp_path, nthread=1,
                     overrides=["sim.duration=0.1"], progress=seen.append)
    assert "(0 skipped)" in seen[-1]


def test_resume_reruns_rows_made_under_another_configuration(tmp_path):
    """A resumed file never mixes configurations: every row carries the hash of its resolved
    scenario, and a row whose hash is not the current one (a preset changed since) is dropped
    and run again, while the matching rows are kept as they are."""
    kw = dict(n_runs=3, seed=0, level="medium", out=tmp_path, nthread=1, progress=None,
              overrides=["sim.duration=0.1"])
    first = suite.run_family("nominal", "agents", **kw)
    path = suite.csv_path(tmp_path, "nominal", "agents", "medium", "paper")
    stored = list(csv.DictReader(open(path)))
    runs = suite.get_family("nominal").scenarios("agents", 3, 0, "medium",
                                                  overrides=kw["overrides"])
    assert [r["config"] for r in stored] == [r.config for r in runs]
    assert len({r.config for r in runs}) == 3  # each run its own draw, its own hash
    # the row of run 1 as if an older preset had written it
    stored[1]["config"], stored[1]["rms_error_last10"] = "0123456789abcdef", "99"
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(stored[0]))
        w.writeheader()
        w.writerows(stored)
    seen = []
    again = suite.run_family("nominal", "agents", **{**kw, "progress": seen.append})
    assert any("1 rows made under another configuration are run again" in m for m in seen)
    assert "(2 skipped)" in seen[-1]
    after = {r["key"]: r for r in csv.DictReader(open(path))}
    assert len(after) == 3 and "0123456789abcdef" not in {r["config"] for r in after.values()}
    assert ([suite._fmt(a["rms_error_last10"]) for a in again]
            == [suite._fmt(f["rms_error_last10"]) for f in first])  # run 1 ran again, the same
    assert not path.with_suffix(".csv.tmp").exists()


def test_resumed_campaign_summarises_like_a_fresh_one_and_like_report(tmp_path):
    """The summary a campaign prints and writes is the same, digit for digit, whether it ran
    in one go or was resumed, and equals the summary of its rows read back (what `report`
    computes): the rows returned for a file are the rows as written."""
    kw = dict(seed=0, level="medium", nthread=1, progress=None, overrides=["sim.duration=0.2"])
    fresh = suite.run_family("loss", "agents", 3, out=tmp_path / "fresh", **kw)
    suite.run_family("loss", "agents", 1, out=tmp_path / "resumed", **kw)
    resumed = suite.run_family("loss", "agents", 3, out=tmp_path / "resumed", **kw)
    back = suite.read_rows(suite.csv_path(tmp_path / "fresh", "loss", "agents", "medium",
                                          "paper"))
    def timeless(rows):  # wall_time is the one column that differs from run to run
        return [{k: v for k, v in r.items() if k != "wall_time"} for r in rows]
    assert timeless(fresh) == timeless(resumed) == timeless(back)
    assert suite.summarize(fresh) == suite.summarize(resumed) == suite.summarize(back)


def test_resume_refuses_a_file_without_the_config_column(tmp_path):
    path = suite.csv_path(tmp_path, "nominal", "agents", "medium", "paper")
    path.write_text("key,family,domain\nnominal/agents/medium/paper/0/0,nominal,agents\n")
    with pytest.raises(ConfigError, match="has other columns than this family's rows "
                                          r"\(missing: .*config\)"):
        suite.run_family("nominal", "agents", 1, out=tmp_path, progress=None)
    assert path.read_text().startswith("key,family,domain\n")  # left as it was


def test_docs_document_every_family():
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "benchmark.md").read_text()
    for name in suite.FAMILIES:
        assert f"`{name}`" in doc, name


def test_communication_families_are_registered():
    """``link-loss`` and ``switching`` come from ftf_mj.comm and are listed like the others."""
    assert {"link-loss", "switching"} <= set(suite.FAMILIES)
    listing = suite.list_families()
    assert "link-loss:" in listing and "switching:" in listing


@pytest.mark.parametrize("kwargs, match", [
    ({"n_runs": 0}, "suite runs must be an integer >= 1, got 0"),
    ({"n_runs": 2.5}, "suite runs must be an integer >= 1"),
    ({"seed": -1}, "suite seed must be an integer >= 0, got -1"),
    ({"nthread": 0}, "suite threads must be an integer >= 1, got 0"),
    ({"chunk": 0}, "suite chunk must be an integer >= 1, got 0"),
])
def test_bad_counts_are_refused_before_work(tmp_path, kwargs, match):
    """Counts are checked before any file is written (a negative seed used to reach numpy's
    traceback, zero runs a formatting crash in the summary)."""
    kw = {"n_runs": 1, **kwargs}
    with pytest.raises(ConfigError, match=match):
        suite.run_family("nominal", "agents", out=tmp_path, progress=None, **kw)
    assert not list(tmp_path.iterdir())


def test_cli_refuses_bad_input_in_one_line(tmp_path, capsys):
    assert suite.main(["loss", "--runs", "0"]) == 2
    assert suite.main(["loss", "--controller", ","]) == 2
    assert suite.main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: suite runs must be an integer >= 1, got 0",
                   "error: --controller names no controller (see --help)",
                   f"error: no suite_*.csv under {tmp_path} (run a family with --out first)"]


def test_unknown_backend_is_one_line():
    with pytest.raises(ConfigError, match="suite backend must be one of local, ray"):
        suite.run_family("nominal", "agents", 1, backend="dask", progress=None)


@pytest.mark.ray
def test_ray_backend_gives_the_local_rows(tmp_path):
    """The same family on Ray tasks writes the local backend's rows, in the same order; only
    the wall-clock column differs."""
    ray = pytest.importorskip("ray", reason="ray is not installed (pip install 'ftf_mj[ray]')")
    kw = dict(n_runs=3, seed=5, level="hard", overrides=["sim.duration=0.3"], progress=None,
              chunk=1)
    local = suite.run_family("loss", "agents", out=tmp_path / "local", nthread=1, **kw)
    ray.init(num_cpus=2, include_dashboard=False)
    try:
        remote = suite.run_family("loss", "agents", out=tmp_path / "ray", backend="ray", **kw)
    finally:
        ray.shutdown()

    def strip(rows):
        return [{k: v for k, v in r.items() if k != "wall_time"} for r in rows]

    assert strip(remote) == strip(local) and len(local) == 3
    files = [suite.csv_path(tmp_path / b, "loss", "agents", "hard", "paper")
             for b in ("local", "ray")]
    read = [strip(suite.read_rows(f)) for f in files]
    assert read[0] == read[1]


# -- env-facing policies (the learned policy's path: one env episode per run) ---------------


def test_an_env_policy_runs_the_drawn_scenario_through_the_env():
    """The zero policy on two Example A runs of 1 s: each row is the env episode of exactly the
    drawn scenario (its shifted initial state: the first tracking errors equal rollout's of
    that scenario) and its RMS is the one of the env's per-step errors over the run."""
    import numpy as np

    from ftf_mj.config import override
    from ftf_mj.sim.loop import rollout
    from ftf_mj.sim.metrics import tracking_errors
    from ftf_mj.suite import policies as suite_policies

    rows = suite.run_family("paper", "agents", 2, controller="zero", progress=None,
                            overrides=["sim.duration=1"])
    runs = suite.get_family("paper").scenarios("agents", 2, controller="zero",
                                               overrides=["sim.duration=1"])
    assert [r["key"] for r in rows] == [r.key for r in runs]
    for row, run in zip(rows, runs):
        # the status vocabulary of the controllers' rows, so summaries count it as completed
        assert row["status"] == ("converged" if row["max_rms_error"] < 0.05
                                 else "not_converged") and row["controller"] == "zero"
        assert row["peak_effort"] == 0.0 and row["kappa_max"] is None
        assert row["simulated_time"] == pytest.approx(1.0, abs=1e-9)
        env = suite_policies.make_env(run, suite_policies.base_task("agents"))
        env.reset(seed=run.seed)
        done = False
        while not done:
            *_, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape,
                                                             np.float32))
            done = terminated or truncated
        t, e = env.unwrapped.tracking_log()
        env.close()
        assert t.size == 101  # the reset and 100 steps of 10 ms
        # the whole run lies inside the last 10 s: the RMS over every step, to rounding
        assert row["rms_error_last10"] == pytest.approx(float(np.sqrt(np.mean(e ** 2, 0)).max()),
                                                        rel=1e-12)
        first = tracking_errors(rollout(override(run.scenario, "sim.duration", 0.01,
                                                 text=False)))[0][0]
        np.testing.assert_allclose(e[0], first, rtol=1e-12)  # the drawn initial state
    assert rows[0]["rms_error_last10"] != rows[1]["rms_error_last10"]
    assert suite.summarize(rows)["rms_error_last10"][1] is not None  # completed runs counted


def test_unknown_controllers_and_policy_domains_are_one_line_errors(capsys):
    with pytest.raises(ConfigError, match="unknown controller 'nope' for domain 'agents'"):
        suite.run_family("paper", "agents", 1, controller="nope", progress=None)
    with pytest.raises(ConfigError, match="domain 'mixed' has no base task"):
        suite.run_family("paper", "mixed", 1, controller="zero", progress=None)
    assert suite.main(["paper", "--domain", "agents", "--controller", "nope", "--runs",
                       "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: unknown controller 'nope'")


def test_the_learned_policy_runs_on_the_suite():
    pytest.importorskip("stable_baselines3", reason="the rl extra (the trained PPO policy)")
    rows = suite.run_family("nominal", "manipulators", 1, controller="ppo", progress=None,
                            overrides=["sim.duration=0.5"])
    assert rows[0]["status"] in ("converged", "not_converged", "diverged")
    assert rows[0]["peak_effort"] > 0  # it acts

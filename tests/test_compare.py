"""``python -m ftf_mj.run compare``: every registered controller, one table, CSV and JSON."""

import csv
import json

import pytest

from ftf_mj import compare, run
from ftf_mj.controllers import distinct_controllers
from ftf_mj.domains import domain_of


@pytest.mark.parametrize("scenario", ["agents", "manipulators"])
def test_compare_runs_every_controller_and_writes_csv_and_json(scenario, tmp_path, capsys):
    out = tmp_path / "cmp"
    # 0.02 s = 200 physics steps per controller
    assert run.main(["compare", scenario, "--duration", "0.02", "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    for column in compare.COLUMNS:
        assert column in printed
    names = distinct_controllers(scenario)
    # the alias "paper" stands for the domain's law: the law runs once, under the alias
    assert names[0] == "paper" and {"pd", "consensus"} <= set(names)
    assert domain_of(scenario).law not in names
    with open(out / "comparison.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["controller"] for r in rows] == names
    assert list(rows[0])[:len(compare.COLUMNS)] == list(compare.COLUMNS)
    data = json.loads((out / "comparison.json").read_text())
    assert [r["controller"] for r in data["rows"]] == names
    assert set(data["metrics"]) == set(names)
    assert data["config"]["sim"]["duration"] == 0.02
    for r in data["rows"]:
        assert r["status"] in ("converged", "not_converged", "diverged")
        assert r["wall_time"] >= 0
        assert (r["diverged_at"] is not None) == (r["status"] == "diverged")
        assert r["has_estimator"] == (r["controller"] not in ("consensus", "nussbaum-consensus"))
        line = next(ln for ln in printed.splitlines() if ln.startswith(r["controller"] + " "))
        assert r["status"] in line


def test_compare_subset_same_seed_is_deterministic(tmp_path):
    rows = []
    for k in range(2):
        out = tmp_path / str(k)
        assert compare.main(["agents", "--duration", "0.01", "--controllers", "pd,consensus",
                             "--seed", "3", "--out", str(out), "--quiet"]) == 0
        data = json.loads((out / "comparison.json").read_text())
        rows.append([(r["controller"], r["status"], r["worst_rms"], r["max_abs_u"])
                     for r in data["rows"]])
    assert rows[0] == rows[1] and [r[0] for r in rows[0]] == ["pd", "consensus"]


def test_compare_bad_input_exits_2(tmp_path, capsys):
    assert compare.main(["agents", "--controllers", "nope", "--out", str(tmp_path)]) == 2
    assert "nope" in capsys.readouterr().err
    assert compare.main(["nowhere", "--out", str(tmp_path)]) == 2
    # a law of the other domain is not available here
    assert compare.main(["agents", "--controllers", domain_of("manipulators").law,
                         "--out", str(tmp_path)]) == 2
    assert "unknown controller(s) paper-taskspace for agents" in capsys.readouterr().err


def test_the_paper_alias_is_the_domains_law(tmp_path):
    """``paper`` and the domain's own law name run the very same law: equal numbers."""
    for scenario in ("agents", "manipulators"):
        law = domain_of(scenario).law
        out = tmp_path / scenario
        assert compare.main([scenario, "--duration", "0.01", "--controllers", f"paper,{law}",
                             "--out", str(out), "--quiet"]) == 0
        rows = json.loads((out / "comparison.json").read_text())["rows"]
        assert [r["controller"] for r in rows] == ["paper", law]
        assert rows[0]["worst_rms"] == rows[1]["worst_rms"] is not None
        assert rows[0]["max_abs_u"] == rows[1]["max_abs_u"]
    assert run.main(["compare", "agents", "--set", "gains.k22=1", "--out", str(tmp_path)]) == 2

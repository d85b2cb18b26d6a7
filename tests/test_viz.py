"""Rerun recording, figures and replay, on short runs of both scenario kinds.

The recording is read back with ``rerun.chunk.RrdReader`` (pyarrow only): entity paths, one
sample per Trajectory row for every time series, values equal to the metrics' own error
functions, the default blueprint's views, and fault highlighting. Figures are checked to exist
for both kinds and to be reproduced byte for byte by ``replay`` from the saved run directory.
"""

from __future__ import annotations

import sys

import numpy as np
import pyarrow as pa
import pytest
from rerun import chunk as rr_chunk

from ftf_mj.config import apply_overrides
from ftf_mj.domains import domain_of
from ftf_mj.scenarios import get_scenario
from ftf_mj.sim.io import save_run
from ftf_mj.sim.loop import rollout
from ftf_mj.sim.metrics import compute_metrics, tracking_errors
from ftf_mj.sim.trajectory import fault_active, frames, link_points
from ftf_mj.viz import figures, replay
from ftf_mj.viz.rerun_recorder import _FAULT_RGBA, RerunRecorder, record_run

# Short runs keep the suite fast: 1 s simulated, one recorded row every 50 steps (200 rows).
DURATION = 1.0
RECORD_EVERY = 50


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """One short run per kind, its metrics, saved run directory and .rrd."""
    out = {}
    root = tmp_path_factory.mktemp("viz")
    for kind in ("agents", "manipulators"):
        sc = apply_overrides(get_scenario(kind), [f"sim.duration={DURATION}",
                                                  f"sim.record_every={RECORD_EVERY}"])
        result = rollout(sc)
        metrics = compute_metrics(result)
        run_dir = save_run(root / kind, result, metrics)
        rrd = record_run(result, metrics, root / f"{kind}.rrd")
        out[kind] = {"result": result, "metrics": metrics, "run_dir": run_dir, "rrd": rrd}
    return out


def _chunks(path, entity: str, static: bool = False):
    reader = rr_chunk.RrdReader(str(path))
    return [c for c in reader.store().stream().to_chunks()
            if c.entity_path == entity and c.is_static == static]


def _table(path, entity: str, static: bool = False):
    chunks = _chunks(path, entity, static)
    return pa.Table.from_batches([c.to_record_batch() for c in chunks]) if chunks else None


def _expected_series(kind: str, n_theta: int) -> list[str]:
    series = ["/series/estimation/error_1", "/series/estimation/error_2",
              "/series/tracking/position", "/series/tracking/velocity",
              "/series/nussbaum/kappa", "/series/nussbaum/N",
              "/series/adaptive/eps_hat/1", "/series/adaptive/eps_hat/2"]
    series += [f"/series/adaptive/theta_hat/{c}" for c in range(1, n_theta + 1)]
    if kind == "manipulators":
        series += [f"/series/adaptive/a_hat/{c}" for c in range(1, 5)]
    for q in ("inputs/commanded", "inputs/applied", "faults/gain", "faults/phi", "faults/bias",
              "faults/sign", "faults/active"):
        series += [f"/series/{q}/1", f"/series/{q}/2"]
    return series


SCENE = ["/world", "/world/leader", "/world/followers/points", "/world/followers/targets",
         "/world/followers/actuators", "/world/trails", "/world/graph", "/world/reference",
         "/topology", "/docs/config", "/docs/metrics"]


@pytest.mark.parametrize("kind", ["agents", "manipulators"])
def test_recording_entities_and_sample_counts(runs, kind):
    run = runs[kind]
    result, path = run["result"], run["rrd"]
    reader = rr_chunk.RrdReader(str(path))
    (entry,) = reader.recordings()
    assert entry.application_id == "ftf_mj"
    sc = result.scenario
    from ftf_mj.sim.io import recording_id  # one id per resolved config (name + its hash)

    assert entry.recording_id == recording_id(sc, result.controller, result.graph)
    assert entry.recording_id.startswith(sc.name)
    schema = reader.store().schema()
    paths = set(schema.entity_paths())
    rows = result.trajectory["t"].size
    n_theta = result.trajectory["state/theta_hat"].shape[-1]
    series = _expected_series(kind, n_theta)
    expected = set(series) | set(SCENE) | ({"/world/followers/links"}
                                           if kind == "manipulators" else set())
    assert expected <= paths, sorted(expected - paths)
    # deterministic content: simulated time only, no wall-clock log_time timeline
    assert [c.name for c in schema.index_columns()] == ["sim"]
    n = sc.n_followers
    for entity in series:
        tbl = _table(path, entity)
        assert tbl.num_rows == rows, entity  # one sample per Trajectory row
        sim = tbl.column("sim").cast(pa.int64()).to_numpy()
        np.testing.assert_array_equal(sim, np.round(result.trajectory["t"] * 1e9).astype(int))
        assert all(len(v) == n for v in tbl.column("Scalars:scalars").to_pylist())
    # 3D poses: decimated, at least the first and the last row, never more than the rows
    frames = _table(path, "/world/followers/points").num_rows
    assert min(rows, 2) <= frames <= rows
    assert _table(path, "/world/graph").num_rows == frames


@pytest.mark.parametrize("kind", ["agents", "manipulators"])
def test_recorded_errors_match_metrics(runs, kind):
    """The recorded tracking error is the metrics module's own, sample for sample."""
    result = runs[kind]["result"]
    pos_err, _ = tracking_errors(result)
    tbl = _table(runs[kind]["rrd"], "/series/tracking/position")
    got = np.array(tbl.column("Scalars:scalars").to_pylist(), dtype=float)
    np.testing.assert_allclose(got, np.where(np.isfinite(pos_err), pos_err, np.nan),
                               rtol=0, atol=0, equal_nan=True)


def test_blueprint_is_stored(runs):
    path = runs["manipulators"]["rrd"]
    reader = rr_chunk.RrdReader(str(path))
    (bp,) = reader.blueprints()
    views = []
    for chunk in reader.store(store=bp).stream().to_chunks():
        batch = chunk.to_record_batch()
        if "ViewBlueprint:class_identifier" in batch.schema.names:
            kind = batch.column(batch.schema.get_field_index("ViewBlueprint:class_identifier"))
            origin = batch.column(batch.schema.get_field_index("ViewBlueprint:space_origin"))
            views.append((kind[0].as_py()[0], origin[0].as_py()[0]))
    assert ("3D", "/world") in views
    origins = {o for k, o in views if k == "TimeSeries"}
    assert {"/series/estimation/error_1", "/series/tracking/position", "/series/nussbaum/kappa",
            "/series/adaptive/a_hat", "/series/faults/gain"} <= origins
    assert ("TextDocument", "/docs/metrics") in views and ("Graph", "/topology") in views


def test_documents_hold_config_and_metrics(runs):
    run = runs["agents"]
    for entity, needle in (("/docs/config", '"record_every": 50'),
                           ("/docs/metrics", f'"status": "{run["metrics"]["status"]}"')):
        text = _table(run["rrd"], entity, static=True).column("TextDocument:text")[0].as_py()[0]
        assert needle in text, entity


def test_arm_links_reach_the_measured_tip(runs):
    """Oracle: links drawn from q and Table I end where MuJoCo's site says the tip is."""
    result = runs["manipulators"]["result"]
    sc, tr = result.scenario, result.trajectory
    tip = link_points(sc, tr["q"])[..., -1, :]  # (K, N, 3): the last point of the links
    plane = list(domain_of(sc).task_plane)
    task = (tip - frames(sc)[1:])[..., plane] * np.asarray(sc.plant.scale)
    np.testing.assert_allclose(task, tr["position"], atol=1e-9)  # metres; round-off only
    assert link_points(runs["agents"]["result"].scenario, tr["q"]) is None  # point masses


def test_faulty_actuators_are_highlighted(runs, tmp_path):
    """A fault that starts half-way (gain halved, bias added) colours the joints from then on."""
    result = runs["manipulators"]["result"]
    tr = {k: v.copy() for k, v in result.trajectory.items()}
    tr["gain"], tr["bias"] = tr["coefficient"].copy(), np.zeros_like(tr["bias"])
    half = tr["t"].size // 2
    tr["gain"][half:, 0] *= 0.5  # arm 1 shoulder: loss of effectiveness
    tr["bias"][half:, 3] = 2.0  # arm 2 elbow: bias
    active = fault_active(tr)
    assert not active[:half].any() and active[half:, 0].all() and active[half:, 3].all()
    assert active[half:].sum(1).max() == 2
    with RerunRecorder(result.scenario, result.graph) as rec:
        rec.log_trajectory(tr)
        path = rec.save(tmp_path / "fault.rrd")
    tbl = _table(path, "/world/followers/actuators")
    sim = tbl.column("sim").cast(pa.int64()).to_numpy() * 1e-9
    r, g, b, a = _FAULT_RGBA
    red = (r << 24) | (g << 16) | (b << 8) | a  # Rerun packs colours as 0xRRGGBBAA
    t_fault = tr["t"][half]
    for t, row in zip(sim, tbl.column("Points3D:colors").to_pylist()):
        faulty = [k for k, c in enumerate(row) if c == red]  # (arm, joint) order
        assert faulty == ([0, 3] if t >= t_fault else []), t
    events = [e for row in _table(path, "/events").column("TextLog:text").to_pylist()
              for e in row]
    assert any("arm1/τ1" in e and "arm2/τ2" in e for e in events)


def test_spawn_without_display_is_graceful(runs, tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if not sys.platform.startswith("linux"):
        pytest.skip("the no-display check is Linux-only")
    run = runs["agents"]
    path = record_run(run["result"], run["metrics"], tmp_path / "a.rrd", spawn=True)
    assert path.is_file()
    assert "not opening the viewer" in capsys.readouterr().err


@pytest.fixture(scope="module")
def figure_paths(runs, tmp_path_factory):
    """Each kind's figures, written once from the in-memory RunResult."""
    root = tmp_path_factory.mktemp("figures")
    return {kind: figures.write_figures(run["result"].scenario, run["result"].trajectory,
                                        root / kind)
            for kind, run in runs.items()}


@pytest.mark.parametrize("kind", ["agents", "manipulators"])
def test_figures_are_written(figure_paths, kind):
    paths = figure_paths[kind]
    names = sorted(p.name for p in paths)
    expected = (["fig1_topology.png", "fig2_leader_estimates.png", "fig3_formation.png",
                 "fig4_tracking_errors.png", "fig5_adaptive.png"] if kind == "agents" else
                ["fig1_topology.png", "fig6_task_estimates.png", "fig7_end_effectors.png",
                 "fig8_paths.png", "fig9_parameters.png"])
    assert names == expected
    for p in paths:
        data = p.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000, p.name


def test_figures_survive_a_diverged_trajectory(runs, tmp_path):
    """One row, NaN and inf values (what a run that blows up at once leaves behind)."""
    for kind in ("agents", "manipulators"):
        result = runs[kind]["result"]
        tr = {k: v[:1].copy() for k, v in result.trajectory.items()}
        tr["position"][0, 0] = np.inf
        tr["state/kappa"][0, 1] = np.nan
        paths = figures.write_figures(result.scenario, tr, tmp_path / kind)
        assert len(paths) == 5 and all(p.stat().st_size > 5_000 for p in paths)


def test_replay_reproduces_figures_and_recording(runs, figure_paths, tmp_path):
    run = runs["manipulators"]
    assert replay.main([str(run["run_dir"]), "--plots", "--rerun", "--out",
                        str(tmp_path / "replayed")]) == 0
    for p in figure_paths["manipulators"]:
        again = tmp_path / "replayed" / "figures" / p.name
        assert again.read_bytes() == p.read_bytes(), p.name  # same trajectory, same bytes
    rrd = tmp_path / "replayed" / replay.RECORDING_NAME
    reader = rr_chunk.RrdReader(str(rrd))
    original = rr_chunk.RrdReader(str(run["rrd"]))
    assert reader.recordings() == original.recordings()
    assert set(reader.store().schema().entity_paths()) == set(
        original.store().schema().entity_paths())
    a = _table(rrd, "/series/tracking/velocity").column("Scalars:scalars").to_pylist()
    b = _table(run["rrd"], "/series/tracking/velocity").column("Scalars:scalars").to_pylist()
    np.testing.assert_array_equal(np.array(a, float), np.array(b, float))


def test_replay_rejects_a_non_run_directory(tmp_path, capsys):
    assert replay.main([str(tmp_path)]) == 2
    assert "not a run directory" in capsys.readouterr().err


def test_cli_writes_a_recording(tmp_path):
    from ftf_mj.run import main

    out, rrd = tmp_path / "run", tmp_path / "cli.rrd"
    assert main(["agents", "--duration", "0.2", "--set", "sim.record_every=50", "--quiet",
                 "--out", str(out), "--rerun", str(rrd)]) == 0
    reader = rr_chunk.RrdReader(str(rrd))
    assert reader.blueprints() and "/series/tracking/position" in reader.store().schema(
        ).entity_paths()

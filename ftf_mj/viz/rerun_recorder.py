"""Rerun recording of a run: 3D scene, communication graph, faults and every time series.

The only module that imports ``rerun``. Recording happens *after* a run, from the Trajectory's
numpy columns, with one columnar ``send_columns`` call per entity (a per-step ``log`` costs
100-400 us), so it adds little to the run's cost
(``benchmarks/bench_rerun.py``). The errors, world positions, links and fault flags are
``ftf_mj.sim.trajectory``'s (the metrics' and the figures' own); what differs between the
teams (frames, links, marker size, labels, viewpoint) is the scenario's domain's
(``ftf_mj.domains``).

Entity tree (timeline ``sim``: simulated time, a duration)
---------------------------------------------------------
=================================  ===========================================================
``/world``                         view coordinates (right handed, z up), static
``/world/reference``               leader path (agents) / desired circles x_d (arms), static
``/world/leader``                  leader node 0: y_0(t) (agents), x_d(t) drawn one arm spacing
                                   left of arm 1 (arms, the "virtual" node 0)
``/world/followers/points``        agent positions / end-effector tips, labelled 1..N
``/world/followers/targets``       y_0 + Delta_i (agents) / x_d(t) in each arm's frame (arms)
``/world/followers/links``         followers with links (arms): base -> elbow -> tip strips
                                   from q (the domain's kinematics, ``Domain.links``)
``/world/followers/actuators``     one marker per actuator, red while its fault is active:
                                   with links the joints (shoulder, elbow), else an arrow per
                                   axis pointing along sign(g phi) (the true control direction)
``/world/trails``                  last ``trail_seconds`` of every node's path (leader first)
``/world/graph``                   one strip per in-edge j -> i between node positions
``/topology``                      the digraph as GraphNodes / GraphEdges, static
``/series/estimation/error_k``     ||x_hat_{i,k} - x_{0,k}|| (k = 1, 2), one line per agent
``/series/tracking/position``      ||e_{i,1}|| = ||y_i - y_0 - Delta_i|| / ||x_i - x_d||
``/series/tracking/velocity``      ||e_{i,2}||
``/series/nussbaum/kappa``, ``N``  kappa_i and N(kappa_i)
``/series/adaptive/<state>/<c>``   eps_hat, theta_hat, a_hat, component c = 1, 2, ...
``/series/inputs/commanded/<c>``   u_i (commanded), ``applied/<c>`` g phi u + g psi (actuator c)
``/series/faults/<q>/<c>``         q = gain (g phi), phi (effectiveness = gain / g), bias
                                   (g psi), sign (of g phi), active (1 while faulty)
``/events``                        TextLog: fault onsets / recoveries, divergence
``/docs/config``, ``/docs/metrics``  TextDocuments: the resolved config, the final metrics
=================================  ===========================================================

Every time series has one row per Trajectory row; the 3D entities are decimated to
``scene_rate`` Hz of simulated time. An actuator is *faulty* while its gain differs from the
healthy gain g (``coefficient``) or its bias is non-zero.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import networkx as nx
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from ftf_mj.domains import domain_of
from ftf_mj.errors import ConfigError
from ftf_mj.graph import build_graph
from ftf_mj.outputs import atomic_write_bytes
from ftf_mj.sim import trajectory as trj
from ftf_mj.sim.io import _clean, scenario_config
from ftf_mj.sim.io import recording_id as resolved_id
from ftf_mj.sim.metrics import format_table
from ftf_mj.sim.trajectory import by_agent, fault_active, fault_events, node_positions
from ftf_mj.viz.figures import AGENT_COLORS, LEADER_COLOR

APPLICATION_ID = "ftf_mj"
SCENE_RATE = 25.0  # Hz of simulated time for 3D poses (smooth to look at, small files)
TRAIL_SECONDS = 2.0
#: Longest Rerun's encoder may take to hand over a recording's bytes (s): a bound, so that a
#: stuck encoder is an error, never a hang.
FLUSH_TIMEOUT = 300.0
ARROW_LENGTH = 0.35  # m, agents' actuator arrows

_FAULT_RGBA = (230, 20, 60, 255)
_HEALTHY_RGBA = (70, 70, 80, 255)
_EDGE_RGBA = (120, 120, 130, 200)
_PINNED_EDGE_RGBA = (200, 60, 60, 220)


def _rgba(hex_color: str, alpha: int = 255, lighten: float = 0.0) -> tuple[int, int, int, int]:
    h = hex_color.lstrip("#")
    rgb = np.array([int(h[k:k + 2], 16) for k in (0, 2, 4)], dtype=float)
    rgb = rgb + (255.0 - rgb) * lighten
    return (*(round(v) for v in rgb), alpha)


def agent_rgba(i: int, component: int = 0, alpha: int = 255) -> tuple[int, int, int, int]:
    """Colour of follower i (0-based), lightened for vector components after the first."""
    return _rgba(AGENT_COLORS[i % len(AGENT_COLORS)], alpha, lighten=min(0.6, 0.3 * component))


_finite = trj.finite


# -- drawing helpers (numpy only; the derived quantities are ftf_mj.sim.trajectory's) ----------


def trail_windows(n_frames: int, length: int) -> np.ndarray:
    """(F, length) frame indices of each frame's trail, oldest first, clamped at frame 0."""
    return np.clip(np.arange(n_frames)[:, None] - np.arange(length)[None, ::-1], 0, None)


def edge_strips(nodes: np.ndarray, edges: list[tuple[int, int]], bulge: np.ndarray | None,
                samples: int = 9) -> np.ndarray:
    """(F * E, P, 3) strips j -> i between node positions; arcs when ``bulge`` (E, 3) is given
    (arms: the tips lie on one line, straight edges would overlap)."""
    src = nodes[:, [j for j, _ in edges]]  # (F, E, 3)
    dst = nodes[:, [i for _, i in edges]]
    if bulge is None:
        strips = np.stack([src, dst], 2)
    else:
        s = np.linspace(0.0, 1.0, samples)[None, None, :, None]
        strips = (1 - s) * src[:, :, None] + s * dst[:, :, None] + 4 * s * (1 - s) * bulge[
            None, :, None]
    return strips.reshape(-1, strips.shape[2], 3)


# -- the recorder -----------------------------------------------------------------------------


class RerunRecorder:
    """A Rerun recording of one scenario: ``log_trajectory`` (the whole Trajectory, columnar),
    ``log_config``, ``log_metrics``, then ``save(path)`` and/or ``spawn()``; ``close()``
    finishes the file (also on leaving a ``with`` block).

    Data logged before ``save`` is buffered in memory and written when the file sink is set,
    so the order of ``save`` and the ``log_*`` calls does not matter. The recording id is the
    scenario name, the controller and a hash of the resolved config (``ftf_mj.sim.io.
    recording_id``: two different runs never share one), and the wall-clock ``log_time``
    timeline is off, so two recordings of the same run hold the same data.
    """

    def __init__(self, scenario, graph=None, *, controller: str | None = None,
                 recording_id: str | None = None, application_id: str = APPLICATION_ID,
                 scene_rate: float = SCENE_RATE, trail_seconds: float = TRAIL_SECONDS):
        self.scenario = scenario
        self.domain = domain_of(scenario)
        self.graph = graph if graph is not None else build_graph(
            scenario.graph, scenario.n_followers, scenario.sim.seed)
        self.controller = controller or scenario.controller
        self.n = scenario.n_followers
        self.scene_rate = float(scene_rate)
        self.trail_seconds = float(trail_seconds)
        # default: the scenario, the controller and a hash of the resolved config
        self.recording_id = recording_id or resolved_id(scenario, self.controller, self.graph)
        self.rec = rr.RecordingStream(application_id, recording_id=self.recording_id,
                                      send_properties=False)
        if hasattr(self.rec, "set_log_time_enabled"):
            self.rec.set_log_time_enabled(False)
        self.rec.send_recording_name(self.recording_id)
        self._entities: set[str] = set()
        self.path: Path | None = None
        self._stream = None  # the recording's bytes, after ``save``
        self._chunks: list[bytes] = []
        self._log_static()

    # -- static parts -----------------------------------------------------------------------
    def _log_static(self) -> None:
        rec = self.rec
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        n = self.n
        labels = [str(i) for i in range(1, n + 1)]
        colors = [agent_rgba(i) for i in range(n)]
        rec.log("world/followers/points", rr.Points3D.from_fields(
            radii=[self.domain.marker_radius] * n, colors=colors, labels=labels,
            show_labels=True), static=True)
        rec.log("world/followers/targets", rr.Points3D.from_fields(
            radii=[0.05] * n, colors=[agent_rgba(i, alpha=130) for i in range(n)]), static=True)
        rec.log("world/leader", rr.Points3D.from_fields(
            radii=[0.15], colors=[_rgba(LEADER_COLOR)], labels=["leader"], show_labels=True),
            static=True)
        if self.domain.links is not None:
            rec.log("world/followers/links", rr.LineStrips3D.from_fields(
                radii=[0.06] * n, colors=colors), static=True)
        edges = [(j, i) for j, i, _ in self.graph.edges]
        self._edges = edges
        rec.log("world/graph", rr.LineStrips3D.from_fields(
            radii=[0.02] * len(edges),
            colors=[_PINNED_EDGE_RGBA if j == 0 else _EDGE_RGBA for j, _ in edges],
            labels=[f"{j}→{i}" for j, i in edges], show_labels=False), static=True)
        trail_colors = [_rgba(LEADER_COLOR, 160)] + [agent_rgba(i, alpha=160) for i in range(n)]
        rec.log("world/trails", rr.LineStrips3D.from_fields(
            radii=[0.025] * (n + 1), colors=trail_colors), static=True)
        self._log_topology()
        path, closed = trj.reference_path(self.scenario)
        if closed:  # a fixed curve (the circle x_d): drawn now; a leader's path with the run
            self._log_reference(path, closed)

    def _log_topology(self) -> None:
        """The digraph in a 2D graph view: node 0 on the left, followers by hop depth."""
        depth = nx.single_source_shortest_path_length(self.graph.digraph, 0)
        layers: dict[int, list[int]] = {}
        for node in sorted(depth):
            layers.setdefault(depth[node], []).append(node)
        pos = {}
        for d, nodes in layers.items():
            for r, node in enumerate(nodes):
                pos[node] = (120.0 * d, 80.0 * (r - (len(nodes) - 1) / 2))
        ids = [str(v) for v in range(self.n + 1)]
        colors = [_rgba(LEADER_COLOR)] + [agent_rgba(i) for i in range(self.n)]
        self.rec.log("topology", rr.GraphNodes(
            ids, positions=[pos.get(v, (0.0, 0.0)) for v in range(self.n + 1)], colors=colors,
            labels=["leader 0"] + [f"follower {i}" for i in range(1, self.n + 1)]), static=True)
        self.rec.log("topology", rr.GraphEdges([(str(j), str(i)) for j, i in self._edges],
                                               graph_type="directed"), static=True)

    def _log_reference(self, path: np.ndarray, closed: bool) -> None:
        """The reference path (task space) in every distinct frame: the circle x_d in the
        virtual leader's frame and in each arm's; the leader's path once, in the world."""
        if path.shape[0] < 2:
            return
        strips = [trj.to_world(self.scenario, path, origin)
                  for origin in trj.distinct_frames(self.scenario)]
        if closed:
            radii, colors = 0.015, [(40, 160, 70, 200)] * len(strips)
        else:
            radii, colors = 0.012, [_rgba(LEADER_COLOR, 110)] * len(strips)
        self.rec.log("world/reference", rr.LineStrips3D(strips, radii=radii, colors=colors),
                     static=True)

    # -- the trajectory ---------------------------------------------------------------------
    def log_trajectory(self, trajectory: dict[str, np.ndarray]) -> None:
        """Send a Trajectory (``RunResult.trajectory`` or ``load_run``'s columns): every time
        series at full recorded rate, the 3D scene decimated to ``scene_rate``."""
        traj = {k: np.asarray(v) for k, v in trajectory.items()}
        if "t" not in traj or traj["t"].size == 0:
            return
        self._log_series(traj)
        self._log_scene(traj)
        self._log_events(traj)

    def _send(self, entity: str, t: np.ndarray, columns) -> None:
        self.rec.send_columns(entity, indexes=[rr.TimeColumn("sim", duration=t)],
                              columns=columns)
        self._entities.add("/" + entity)

    def _scalars(self, entity: str, t: np.ndarray, values: np.ndarray, names: list[str],
                 colors: list) -> None:
        self.rec.log(entity, rr.SeriesLines(names=names, colors=colors, widths=1.5),
                     static=True)
        self._send(entity, t, rr.Scalars.columns(scalars=_finite(values)))

    def _per_agent(self, entity: str, t: np.ndarray, values: np.ndarray,
                   component_names: list[str] | None = None) -> None:
        """(K, N) -> one entity; (K, N, d) -> d entities ``entity/1..d``; one line per agent."""
        n = self.n
        if values.ndim == 2:
            self._scalars(entity, t, values, [f"i={i}" for i in range(1, n + 1)],
                          [agent_rgba(i) for i in range(n)])
            return
        d = values.shape[-1]
        for c in range(d):
            cname = component_names[c] if component_names else str(c + 1)
            self._scalars(f"{entity}/{c + 1}", t, values[..., c],
                          [f"i={i}, {cname}" for i in range(1, n + 1)],
                          [agent_rgba(i, component=c) for i in range(n)])

    def _log_series(self, traj: dict) -> None:
        t = traj["t"]
        n = self.n
        for name, values in trj.error_norms(self.scenario, traj).items():
            self._per_agent(f"series/{name}", t, values)
        if "state/kappa" in traj:
            self._per_agent("series/nussbaum/kappa", t, traj["state/kappa"])
        if "signal/nussbaum" in traj:
            self._per_agent("series/nussbaum/N", t, traj["signal/nussbaum"])
        for key, _ in self.domain.adaptive_labels:
            if f"state/{key}" in traj:
                v = traj[f"state/{key}"]
                self._per_agent(f"series/adaptive/{key}", t, v.reshape(v.shape[0], n, -1))
        dim_names = list(self.domain.input_labels)
        if "u" in traj:
            self._per_agent("series/inputs/commanded", t, traj["u"], dim_names)
        if "applied" in traj:
            self._per_agent("series/inputs/applied", t, by_agent(traj["applied"], n), dim_names)
        active = fault_active(traj)
        if active is not None:
            g = traj["coefficient"]
            with np.errstate(divide="ignore", invalid="ignore"):
                phi = np.where(g != 0, traj["gain"] / np.where(g != 0, g, 1.0), np.nan)
            faults = {"gain": traj["gain"], "phi": phi, "bias": traj["bias"],
                      "sign": np.sign(traj["gain"]), "active": active.astype(float)}
            for key, v in faults.items():
                self._per_agent(f"series/faults/{key}", t, by_agent(v, n), dim_names)

    def _frames(self, t: np.ndarray) -> np.ndarray:
        """Row indices of the 3D frames: every ``1 / scene_rate`` s of simulated time."""
        if t.size < 2:
            return np.arange(t.size)
        dt = float(np.median(np.diff(t)))
        stride = max(1, round(1.0 / (self.scene_rate * dt))) if dt > 0 else 1
        idx = np.arange(0, t.size, stride)
        if idx[-1] != t.size - 1:
            idx = np.append(idx, t.size - 1)  # always show the final state
        return idx

    def _log_scene(self, traj: dict) -> None:
        if "leader" not in traj or "position" not in traj:
            return
        n = self.n
        idx = self._frames(traj["t"])
        t = traj["t"][idx]
        f = idx.size
        sub = {k: v[idx] for k, v in traj.items() if v.ndim >= 1 and v.shape[0] == traj["t"].size}
        nodes = _finite(node_positions(self.scenario, sub))  # (F, N + 1, 3)
        self._send("world/leader", t, rr.Points3D.columns(positions=nodes[:, 0]))
        self._send("world/followers/points", t, rr.Points3D.columns(
            positions=nodes[:, 1:].reshape(-1, 3)).partition([n] * f))
        active = fault_active(sub)
        if self.domain.links is not None:
            if "q" in sub:
                self._log_links(t, trj.link_points(self.scenario, sub["q"]), active)
        elif active is not None:
            self._log_arrows(t, nodes, sub["gain"], active)
        path, closed = trj.reference_path(self.scenario, traj)
        if not closed:  # the leader's path: as far as the run went, then continued
            self._log_reference(path, closed)
        targets = trj.target_positions(self.scenario, sub)
        bulge = (np.array([[0.0, -0.5 * abs(i - j), 0.35 + 0.3 * (abs(i - j) - 1)]
                           for j, i in self._edges]) if self.domain.graph_arcs else None)
        self._send("world/followers/targets", t, rr.Points3D.columns(
            positions=_finite(targets).reshape(-1, 3)).partition([n] * f))
        length = max(2, round(self.trail_seconds * self.scene_rate) + 1)
        win = trail_windows(f, length)  # (F, P)
        trails = nodes[win]  # (F, P, N + 1, 3)
        trails = np.moveaxis(trails, 1, 2).reshape(-1, length, 3)
        self._send("world/trails", t, rr.LineStrips3D.columns(strips=trails).partition(
            [n + 1] * f))
        if self._edges:
            strips = edge_strips(nodes, self._edges, bulge)
            self._send("world/graph", t, rr.LineStrips3D.columns(strips=strips).partition(
                [len(self._edges)] * f))

    def _log_links(self, t: np.ndarray, links: np.ndarray, active: np.ndarray | None) -> None:
        """Each follower's links (F, N, P, 3) as a strip; its actuators at the first two link
        points (shoulder and elbow joints), red while faulty."""
        n, f = self.n, t.size
        strips = _finite(links).reshape(-1, links.shape[-2], 3)
        self._send("world/followers/links", t, rr.LineStrips3D.columns(
            strips=strips).partition([n] * f))
        if active is None:
            return
        joints = _finite(links[..., :2, :]).reshape(-1, 3)  # (follower, actuator) order
        colors = np.where(active.reshape(-1, 1), np.array(_FAULT_RGBA),
                          np.array(_HEALTHY_RGBA)).astype(np.uint8)
        self._send("world/followers/actuators", t, rr.Points3D.columns(
            positions=joints, colors=colors,
            radii=np.full(joints.shape[0], 0.11, np.float32)).partition([2 * n] * f))

    def _log_arrows(self, t: np.ndarray, nodes: np.ndarray, gain: np.ndarray,
                    active: np.ndarray) -> None:
        """Followers without links: an arrow per input along its task axis, pointing along
        sign(g phi) (the true control direction), red while faulty."""
        n, f = self.n, t.size
        sign = np.sign(by_agent(gain, n))  # (F, N, 2)
        sign = np.where(sign == 0, 1.0, sign)
        vectors = np.zeros((f, n, 2, 3))
        for c, axis in enumerate(self.domain.task_plane):
            vectors[..., c, axis] = ARROW_LENGTH * sign[..., c]
        origins = np.repeat(nodes[:, 1:, None], 2, axis=2)
        colors = np.where(active.reshape(-1, 1), np.array(_FAULT_RGBA),
                          np.array(_HEALTHY_RGBA)).astype(np.uint8)
        self._send("world/followers/actuators", t, rr.Arrows3D.columns(
            vectors=vectors.reshape(-1, 3), origins=origins.reshape(-1, 3),
            colors=colors, radii=np.full(2 * n * f, 0.025, np.float32)).partition([2 * n] * f))

    def _log_events(self, traj: dict) -> None:
        active = fault_active(traj)
        if active is None:
            return
        events = fault_events(traj["t"], active, trj.actuator_labels(self.scenario))
        if events:
            self._send("events", np.array([e[0] for e in events]), rr.TextLog.columns(
                text=[e[1] for e in events], level=["WARN"] * len(events)))

    # -- documents, status ------------------------------------------------------------------
    def log_config(self, config: dict | None = None) -> None:
        """The resolved configuration (``config.json``'s content) as a markdown document."""
        if config is None:
            config = scenario_config(self.scenario, self.graph, self.controller)
        text = (f"# {self.scenario.name}: resolved configuration\n\n"
                f"```json\n{json.dumps(_clean(config), indent=2)}\n```\n")
        self.rec.log("docs/config", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN),
                     static=True)

    def log_metrics(self, metrics: dict | None) -> None:
        """Final metrics: the CLI's table plus the full ``metrics.json``; divergence as an
        event at its time."""
        if not metrics:
            return
        try:
            table = f"```\n{format_table(metrics)}\n```\n\n"
        except (KeyError, TypeError, ValueError):
            table = ""
        text = (f"# {metrics.get('scenario', self.scenario.name)}: metrics\n\n{table}"
                f"```json\n{json.dumps(_clean(metrics), indent=2)}\n```\n")
        self.rec.log("docs/metrics", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN),
                     static=True)
        if metrics.get("status") == "diverged" and metrics.get("diverged_at") is not None:
            t = float(metrics["diverged_at"])
            who = f"agent {metrics['diverged_agent']} " if metrics.get("diverged_agent") else ""
            self._send("events", np.array([t]), rr.TextLog.columns(
                text=[(f"diverged: {who}{metrics.get('diverged_quantity') or ''}: "
                      f"{metrics.get('cause')}")], level=["ERROR"]))

    # -- blueprint and sinks ----------------------------------------------------------------
    def blueprint(self) -> rrb.Blueprint:
        """3D scene + documents on the left, grouped time series tabs on the right."""
        e1, e2, x1, x2 = self.domain.error_labels
        unit = self.domain.input_unit

        def ts(origin: str, name: str) -> rrb.TimeSeriesView:
            return rrb.TimeSeriesView(origin=origin, name=name,
                                      plot_legend=rrb.PlotLegend(visible=True))

        errors = rrb.Vertical(ts("/series/estimation/error_1", x1),
                              ts("/series/estimation/error_2", x2),
                              ts("/series/tracking/position", e1),
                              ts("/series/tracking/velocity", e2), name="errors")
        adaptive = [ts("/series/nussbaum/kappa", "κ_i"), ts("/series/nussbaum/N", "N(κ_i)")]
        adaptive += [ts(f"/series/adaptive/{key}", label)
                     for key, label in self.domain.adaptive_labels]
        inputs = rrb.Vertical(ts("/series/inputs/commanded", f"commanded u_i ({unit})"),
                              ts("/series/inputs/applied", f"applied g φ u + g ψ ({unit})"),
                              name="inputs")
        faults = rrb.Vertical(ts("/series/faults/gain", "actuator gain g φ"),
                              ts("/series/faults/phi", "effectiveness φ = gain / g"),
                              ts("/series/faults/bias", f"actuator bias g ψ ({unit})"),
                              ts("/series/faults/sign", "sign(g φ)"),
                              ts("/series/faults/active", "fault active"), name="faults")
        eye = self._eye()
        scene = rrb.Spatial3DView(origin="/world", name="scene", eye_controls=eye,
                                  line_grid=rrb.LineGrid3D(visible=True, spacing=1.0))
        docs = rrb.Tabs(rrb.TextDocumentView(origin="/docs/metrics", name="metrics"),
                        rrb.TextDocumentView(origin="/docs/config", name="config"),
                        rrb.GraphView(origin="/topology", name="graph"),
                        rrb.TextLogView(origin="/events", name="events"))
        return rrb.Blueprint(
            rrb.Horizontal(
                rrb.Vertical(scene, docs, row_shares=[3, 1]),
                rrb.Tabs(errors, rrb.Vertical(*adaptive, name="adaptation"), inputs, faults),
                column_shares=[3, 2]),
            rrb.TimePanel(timeline="sim", state="expanded"),
            collapse_panels=True)

    def _eye(self) -> rrb.EyeControls3D:
        """The domain's viewpoint; one that follows the leader tracks ``/world/leader``."""
        position, target, follow = self.domain.viewpoint(self.n)
        extra = {"tracking_entity": "/world/leader"} if follow else {}
        return rrb.EyeControls3D(position=list(position), look_target=list(target),
                                 eye_up=[0, 0, 1], **extra)

    @property
    def entities(self) -> list[str]:
        """Entity paths sent by ``log_trajectory`` so far (sorted)."""
        return sorted(self._entities)

    def save(self, path: str | Path) -> Path:
        """Send everything (logged so far and later, until ``close``) to the .rrd ``path``,
        with the default blueprint. The encoded bytes are collected in memory and written by
        ``close`` through ``ftf_mj.outputs`` (temp then rename): a full disk or a file-size
        limit is one line naming the file, never a hang or a truncated recording."""
        path = Path(path)
        self._stream = self.rec.binary_stream()
        self.rec.send_blueprint(self.blueprint(), make_active=False, make_default=True)
        self.path = path
        return path

    def _write_file(self) -> None:
        """Write what the stream holds so far to ``self.path`` (the whole recording)."""
        if self._stream is None:
            return
        try:
            data = self._stream.read(flush=True, flush_timeout_sec=FLUSH_TIMEOUT)
        except Exception as exc:  # noqa: BLE001 - Rerun's encoder: bounded, one line
            raise ConfigError(f"cannot write {self.path}: the recording did not finish "
                              f"encoding within {FLUSH_TIMEOUT:g} s ({exc})") from None
        self._chunks.append(data or b"")
        atomic_write_bytes(self.path, b"".join(self._chunks), "--rerun")

    def spawn(self) -> bool:
        """Open the Rerun viewer: on the saved file (after ``save``; shows what was logged so
        far) or live. False, with a message on stderr, where no viewer can start (no display,
        missing binary): the viewer is optional and never fails a run."""
        if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                     or os.environ.get("WAYLAND_DISPLAY")):
            print("rerun: no display (DISPLAY/WAYLAND_DISPLAY unset); not opening the viewer"
                  + (f"; open the recording later with `rerun {self.path}`" if self.path else "")
                  + ".", file=sys.stderr)
            return False
        try:
            if self.path is not None:
                self._write_file()
                subprocess.Popen([sys.executable, "-m", "rerun", str(self.path)],
                                 stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL, start_new_session=True)
            else:
                self.rec.spawn(default_blueprint=self.blueprint())
        except Exception as exc:  # noqa: BLE001 - any viewer failure is reported, not raised
            print(f"rerun: could not open the viewer ({type(exc).__name__}: {exc}).",
                  file=sys.stderr)
            return False
        return True

    def close(self) -> None:
        """Flush, write the recording file (after ``save``) and disconnect."""
        try:
            self._write_file()
            if self._stream is None:
                try:
                    self.rec.flush(timeout_sec=FLUSH_TIMEOUT)
                except RuntimeError as exc:  # a live viewer that went away
                    print(f"rerun: {exc}", file=sys.stderr)
        finally:
            self._stream = None
            self.rec.disconnect()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def record_run(result_or_columns, metrics: dict | None, path: str | Path | None,
               spawn: bool = False, *, scenario=None, graph=None, config: dict | None = None
               ) -> Path | None:
    """Write a run's recording to ``path`` (.rrd) and/or open the viewer.

    ``result_or_columns`` is a ``RunResult`` or a Trajectory dict; with a dict, pass
    ``scenario`` (and ``graph``, ``config`` when known, e.g. from a saved run directory).
    Returns the path written, or None when nothing was written (``path`` None).
    """
    if isinstance(result_or_columns, dict):
        if scenario is None:
            raise ValueError("record_run: a trajectory dict needs scenario=")
        trajectory, controller = result_or_columns, None
    else:
        result = result_or_columns
        trajectory = result.trajectory
        scenario = scenario or result.scenario
        graph = graph or result.graph
        controller = result.controller
    recorder = RerunRecorder(scenario, graph, controller=controller)
    recorder.log_config(config)
    recorder.log_metrics(metrics)
    recorder.log_trajectory(trajectory)
    written = recorder.save(path) if path is not None else None
    if spawn:
        recorder.spawn()
    recorder.close()
    return written


__all__ = ["APPLICATION_ID", "SCENE_RATE", "TRAIL_SECONDS", "RerunRecorder", "agent_rgba",
           "edge_strips", "record_run", "trail_windows"]

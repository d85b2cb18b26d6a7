"""Rerun recording of a run: 3D scene, communication graph, faults and every time series.

The only module that imports ``rerun``. Recording happens *after* a run, from the Trajectory's
numpy columns, with one columnar ``send_columns`` call per entity (a per-step ``log`` costs
100-400 us), so it adds little to the run's cost
(``benchmarks/bench_rerun.py``).

Entity tree (timeline ``sim``: simulated time, a duration)
---------------------------------------------------------
=================================  ===========================================================
``/world``                         view coordinates (right handed, z up), static
``/world/reference``               leader path (agents) / desired circles x_d (arms), static
``/world/leader``                  leader node 0: y_0(t) (agents), x_d(t) drawn one arm spacing
                                   left of arm 1 (arms, the "virtual" node 0)
``/world/followers/points``        agent positions / end-effector tips, labelled 1..N
``/world/followers/targets``       y_0 + Delta_i (agents) / x_d(t) in each arm's frame (arms)
``/world/followers/links``         arms: base -> elbow -> tip strips from q and Table I
``/world/followers/actuators``     one marker per actuator, red while its fault is active:
                                   arms the shoulder / elbow joints, agents an arrow per axis
                                   pointing along sign(g phi) (the true control direction)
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
import math
import os
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from ftf_mj.viz.figures import AGENT_COLORS, LEADER_COLOR

APPLICATION_ID = "ftf_mj"
SCENE_RATE = 25.0  # Hz of simulated time for 3D poses (smooth to look at, small files)
TRAIL_SECONDS = 2.0
FAULT_TOL = 1e-9  # |g phi - g| or |g psi| above this (relative to max(1, |g|)) = faulty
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


def _finite(a: np.ndarray) -> np.ndarray:
    """Non-finite -> NaN (a gap in a plot, never an infinite axis)."""
    a = np.asarray(a, dtype=float)
    return np.where(np.isfinite(a), a, np.nan)


# -- derived quantities (numpy only) ----------------------------------------------------------


def actuator_layout(nu: int, kind: str) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(agent (nu,), dim (nu,), per-dim names): actuator k drives agent k // 2, input k % 2."""
    k = np.arange(nu)
    names = ["τ1", "τ2"] if kind == "manipulators" else ["x", "y"]
    return k // 2, k % 2, names


def by_agent(values: np.ndarray, n: int) -> np.ndarray:
    """(K, nu) actuator columns -> (K, N, 2) in (agent, input) order."""
    return np.asarray(values).reshape(values.shape[0], n, -1)


def fault_active(traj: dict) -> np.ndarray | None:
    """(K, nu) bool: gain != healthy gain g or bias != 0."""
    if not {"gain", "bias", "coefficient"} <= traj.keys():
        return None
    g, gain, bias = traj["coefficient"], traj["gain"], traj["bias"]
    scale = np.maximum(1.0, np.abs(g))
    with np.errstate(invalid="ignore"):
        return (np.abs(gain - g) > FAULT_TOL * scale) | (np.abs(bias) > FAULT_TOL * scale)


def error_norms(scenario, traj: dict) -> dict[str, np.ndarray]:
    """Estimation (per order) and tracking error norms, (K, N) each."""
    from ftf_mj.sim.metrics import tracking_errors

    out = {}
    if "leader" in traj and "position" in traj:
        pos, vel = tracking_errors(SimpleNamespace(trajectory=traj, scenario=scenario))
        out["tracking/position"], out["tracking/velocity"] = pos, vel
    if "state/xhat" in traj and "leader" in traj:
        diff = traj["state/xhat"] - traj["leader"][:, None]
        norms = np.linalg.norm(diff, axis=-1)  # (K, N, m)
        for k in range(norms.shape[-1]):
            out[f"estimation/error_{k + 1}"] = norms[..., k]
    return out


def arm_geometry(scenario, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World (base, elbow, tip) positions (..., N, 3) of the arms from q (..., N, 2) and Table
    I; arm i (0-based) has its base at (ARM_SPACING i, 0, 0) and moves in the world x-z plane."""
    from ftf_mj.dynamics import link_lengths

    base = arm_bases(scenario)
    lengths = link_lengths(scenario.arms)  # (N, 2)
    q1, q12 = q[..., 0], q[..., 0] + q[..., 1]
    zero = np.zeros_like(q1)
    elbow = base + lengths[:, 0, None] * np.stack([np.cos(q1), zero, np.sin(q1)], -1)
    tip = elbow + lengths[:, 1, None] * np.stack([np.cos(q12), zero, np.sin(q12)], -1)
    return np.broadcast_to(base, tip.shape), elbow, tip


def arm_bases(scenario) -> np.ndarray:
    from ftf_mj.domains.manipulators import ARM_SPACING

    n = scenario.n_followers
    return np.stack([ARM_SPACING * np.arange(n), np.zeros(n), np.zeros(n)], -1)


def task_to_world(scenario, x: np.ndarray, base: np.ndarray) -> np.ndarray:
    """Task-space points x (..., 2) (scaled by v1, v2) -> world points (..., 3) about ``base``."""
    v = np.asarray(scenario.plant.scale, dtype=float)
    p = np.asarray(x, dtype=float) / v
    return base + np.stack([p[..., 0], np.zeros(p.shape[:-1]), p[..., 1]], -1)


def node_positions(scenario, traj: dict) -> np.ndarray:
    """(K, N + 1, 3) world positions of the graph's nodes: leader (node 0), then followers."""
    from ftf_mj.domains.manipulators import ARM_SPACING

    lead = traj["leader"][:, 0]
    if scenario.kind == "manipulators":
        leader = task_to_world(scenario, lead, np.array([-ARM_SPACING, 0.0, 0.0]))
        if "q" in traj:
            followers = arm_geometry(scenario, traj["q"])[2]
        else:
            followers = task_to_world(scenario, traj["position"], arm_bases(scenario))
    else:
        leader = np.concatenate([lead, np.zeros((lead.shape[0], 1))], -1)
        p = traj["position"]
        followers = np.concatenate([p, np.zeros(p.shape[:-1] + (1,))], -1)
    return np.concatenate([leader[:, None], followers], 1)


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


def fault_events(t: np.ndarray, active: np.ndarray, labels: list[str]) -> list[tuple[float, str]]:
    """(time, text) at each change of the set of faulty actuators."""
    events = []
    prev = np.zeros(active.shape[1], dtype=bool)
    for k in range(active.shape[0]):
        on = active[k] & ~prev
        off = prev & ~active[k]
        if on.any():
            events.append((float(t[k]), "fault active: " + ", ".join(
                labels[a] for a in np.flatnonzero(on))))
        if off.any():
            events.append((float(t[k]), "fault cleared: " + ", ".join(
                labels[a] for a in np.flatnonzero(off))))
        prev = active[k]
    return events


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
        from ftf_mj.graph import build_graph

        self.scenario = scenario
        self.graph = graph if graph is not None else build_graph(
            scenario.graph, scenario.n_followers, scenario.sim.seed)
        self.controller = controller or scenario.controller
        self.n = scenario.n_followers
        self.is_arms = scenario.kind == "manipulators"
        self.scene_rate = float(scene_rate)
        self.trail_seconds = float(trail_seconds)
        from ftf_mj.sim.io import recording_id as resolved_id  # a hash of the resolved config
        self.recording_id = recording_id or resolved_id(scenario, self.controller, self.graph)
        self.rec = rr.RecordingStream(application_id, recording_id=self.recording_id,
                                      send_properties=False)
        if hasattr(self.rec, "set_log_time_enabled"):
            self.rec.set_log_time_enabled(False)
        self.rec.send_recording_name(self.recording_id)
        self._entities: set[str] = set()
        self.path: Path | None = None
        self._log_static()

    # -- static parts -----------------------------------------------------------------------
    def _log_static(self) -> None:
        rec = self.rec
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        n = self.n
        labels = [str(i) for i in range(1, n + 1)]
        colors = [agent_rgba(i) for i in range(n)]
        rec.log("world/followers/points", rr.Points3D.from_fields(
            radii=[0.12 if not self.is_arms else 0.1] * n, colors=colors, labels=labels,
            show_labels=True), static=True)
        rec.log("world/followers/targets", rr.Points3D.from_fields(
            radii=[0.05] * n, colors=[agent_rgba(i, alpha=130) for i in range(n)]), static=True)
        rec.log("world/leader", rr.Points3D.from_fields(
            radii=[0.15], colors=[_rgba(LEADER_COLOR)], labels=["leader"], show_labels=True),
            static=True)
        if self.is_arms:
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
        if self.is_arms:
            self._log_circles()

    def _log_topology(self) -> None:
        """The digraph in a 2D graph view: node 0 on the left, followers by hop depth."""
        import networkx as nx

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

    def _log_circles(self) -> None:
        from ftf_mj.domains.manipulators import ARM_SPACING

        ref = self.scenario.reference
        a = np.linspace(0.0, 2 * math.pi, 73)
        circle = np.asarray(ref.center) + ref.radius * np.stack([np.sin(a), np.cos(a)], -1)
        bases = np.concatenate([[[-ARM_SPACING, 0.0, 0.0]], arm_bases(self.scenario)])
        strips = [task_to_world(self.scenario, circle, b) for b in bases]
        self.rec.log("world/reference", rr.LineStrips3D(
            strips, radii=0.015, colors=[(40, 160, 70, 200)] * len(strips)), static=True)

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
        for name, values in error_norms(self.scenario, traj).items():
            self._per_agent(f"series/{name}", t, values)
        if "state/kappa" in traj:
            self._per_agent("series/nussbaum/kappa", t, traj["state/kappa"])
        if "signal/nussbaum" in traj:
            self._per_agent("series/nussbaum/N", t, traj["signal/nussbaum"])
        for key in ("eps_hat", "theta_hat", "a_hat"):
            if f"state/{key}" in traj:
                v = traj[f"state/{key}"]
                self._per_agent(f"series/adaptive/{key}", t, v.reshape(v.shape[0], n, -1))
        _, _, dim_names = actuator_layout(2 * n, self.scenario.kind)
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
        lead = sub["leader"][:, 0]
        active = fault_active(sub)
        if self.is_arms:
            bases = arm_bases(self.scenario)
            targets = task_to_world(self.scenario, lead[:, None], bases[None])
            if "q" in sub:
                base, elbow, tip = arm_geometry(self.scenario, sub["q"])
                strips = _finite(np.stack([base, elbow, tip], 2)).reshape(-1, 3, 3)
                self._send("world/followers/links", t, rr.LineStrips3D.columns(
                    strips=strips).partition([n] * f))
                joints = _finite(np.stack([base, elbow], 2)).reshape(-1, 3)  # (agent, joint)
                if active is not None:
                    colors = np.where(active.reshape(-1, 1), np.array(_FAULT_RGBA),
                                      np.array(_HEALTHY_RGBA)).astype(np.uint8)
                    self._send("world/followers/actuators", t, rr.Points3D.columns(
                        positions=joints, colors=colors,
                        radii=np.full(joints.shape[0], 0.11, np.float32)).partition([2 * n] * f))
            bulge = np.array([[0.0, -0.5 * abs(i - j), 0.35 + 0.3 * (abs(i - j) - 1)]
                              for j, i in self._edges])
        else:
            offsets = np.asarray(self.scenario.plant.offsets, dtype=float)
            targets = np.concatenate([lead[:, None] + offsets[None],
                                      np.zeros((f, n, 1))], -1)
            self._log_static_path(traj)
            if active is not None and "gain" in sub:
                sign = np.sign(by_agent(sub["gain"], n))  # (F, N, 2)
                sign = np.where(sign == 0, 1.0, sign)
                vectors = np.zeros((f, n, 2, 3))
                vectors[..., 0, 0] = ARROW_LENGTH * sign[..., 0]
                vectors[..., 1, 1] = ARROW_LENGTH * sign[..., 1]
                origins = np.repeat(nodes[:, 1:, None], 2, axis=2)
                colors = np.where(active.reshape(-1, 1), np.array(_FAULT_RGBA),
                                  np.array(_HEALTHY_RGBA)).astype(np.uint8)
                self._send("world/followers/actuators", t, rr.Arrows3D.columns(
                    vectors=vectors.reshape(-1, 3), origins=origins.reshape(-1, 3),
                    colors=colors, radii=np.full(2 * n * f, 0.025, np.float32)
                ).partition([2 * n] * f))
            bulge = None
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

    def _log_static_path(self, traj: dict) -> None:
        """Agents: the leader's whole path as a static strip (the 'desired trajectory'). A run
        that stopped early (diverged) gets the rest of the leader's path up to the scenario's
        duration, integrated from its last recorded state (RK4, 10 ms steps: a drawing)."""
        from ftf_mj.reference import make_reference

        lead = _finite(traj["leader"][:, 0])
        rows = np.flatnonzero(np.isfinite(traj["leader"]).all((1, 2)))
        if rows.size:
            k = rows[-1]
            t, state = float(traj["t"][k]), np.array(traj["leader"][k], dtype=float)
            ref, h = make_reference(self.scenario.reference), 0.01
            extra = []
            while t < self.scenario.sim.duration - 1e-9:
                state = ref.step(t, state, h)
                t += h
                extra.append(state[0].copy())
            if extra:
                lead = np.concatenate([lead, np.array(extra)])
        path = np.concatenate([lead, np.zeros((lead.shape[0], 1))], -1)
        path = path[np.isfinite(path).all(-1)]
        if path.shape[0] >= 2:
            self.rec.log("world/reference", rr.LineStrips3D(
                [path], radii=0.012, colors=[_rgba(LEADER_COLOR, 110)]), static=True)

    def _log_events(self, traj: dict) -> None:
        active = fault_active(traj)
        if active is None:
            return
        agent, dim, names = actuator_layout(active.shape[1], self.scenario.kind)
        prefix = "arm" if self.is_arms else "agent"
        labels = [f"{prefix}{a + 1}/{names[d]}" for a, d in zip(agent, dim)]
        events = fault_events(traj["t"], active, labels)
        if events:
            self._send("events", np.array([e[0] for e in events]), rr.TextLog.columns(
                text=[e[1] for e in events], level=["WARN"] * len(events)))

    # -- documents, status ------------------------------------------------------------------
    def log_config(self, config: dict | None = None) -> None:
        """The resolved configuration (``config.json``'s content) as a markdown document."""
        if config is None:
            from ftf_mj.sim.io import scenario_config

            config = scenario_config(self.scenario, self.graph, self.controller)
        from ftf_mj.sim.io import _clean

        text = (f"# {self.scenario.name}: resolved configuration\n\n"
                f"```json\n{json.dumps(_clean(config), indent=2)}\n```\n")
        self.rec.log("docs/config", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN),
                     static=True)

    def log_metrics(self, metrics: dict | None) -> None:
        """Final metrics: the CLI's table plus the full ``metrics.json``; divergence as an
        event at its time."""
        if not metrics:
            return
        from ftf_mj.sim.io import _clean

        try:
            from ftf_mj.sim.metrics import format_table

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
        sym = ({"e1": "‖x̃_i‖ = ‖x_i − x_d‖ (m)", "e2": "‖ẋ_i − ẋ_d‖ (m/s)",
                "x1": "‖χ̃_i‖ = ‖χ_i − x_d‖ (m)",
                "x2": "velocity estimate error ‖x̂_{i,2} − ẋ_d‖ (m/s)"}
               if self.is_arms else
               {"e1": "‖e_{i,1}‖ formation error (m)", "e2": "‖e_{i,2}‖ velocity error (m/s)",
                "x1": "‖x̃_{i,1}‖ = ‖x̂_{i,1} − x_{0,1}‖ (m)",
                "x2": "‖x̃_{i,2}‖ = ‖x̂_{i,2} − x_{0,2}‖ (m/s)"})

        def ts(origin: str, name: str) -> rrb.TimeSeriesView:
            return rrb.TimeSeriesView(origin=origin, name=name,
                                      plot_legend=rrb.PlotLegend(visible=True))

        errors = rrb.Vertical(ts("/series/estimation/error_1", sym["x1"]),
                              ts("/series/estimation/error_2", sym["x2"]),
                              ts("/series/tracking/position", sym["e1"]),
                              ts("/series/tracking/velocity", sym["e2"]), name="errors")
        adaptive = [ts("/series/nussbaum/kappa", "κ_i"), ts("/series/nussbaum/N", "N(κ_i)"),
                    ts("/series/adaptive/eps_hat", "ε̂_i")]
        adaptive.append(ts("/series/adaptive/theta_hat", "θ̂_i"))
        if self.is_arms:
            adaptive.append(ts("/series/adaptive/a_hat", "â_i (m)"))
        unit = "N m" if self.is_arms else "N"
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
        from ftf_mj.domains.manipulators import ARM_SPACING

        if self.is_arms:
            cx = ARM_SPACING * (self.n - 2) / 2
            return rrb.EyeControls3D(position=[cx, -3.0 * ARM_SPACING * self.n / 2, 6.0],
                                     look_target=[cx, 0.0, 0.5], eye_up=[0, 0, 1])
        # agents: the formation travels with the leader, so the camera follows it
        return rrb.EyeControls3D(position=[0.0, -12.0, 14.0], look_target=[0.0, 0.0, 0.0],
                                 eye_up=[0, 0, 1], tracking_entity="/world/leader")

    @property
    def entities(self) -> list[str]:
        """Entity paths sent by ``log_trajectory`` so far (sorted)."""
        return sorted(self._entities)

    def save(self, path: str | Path) -> Path:
        """Stream everything (logged so far and later, until ``close``) to the .rrd ``path``,
        with the default blueprint."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        self.rec.save(str(path), default_blueprint=self.blueprint())
        self.path = path
        return path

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
                import subprocess

                self.rec.flush()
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
        """Flush and disconnect (writes the file's footer)."""
        try:
            self.rec.flush()
        except RuntimeError as exc:  # a live viewer that went away; the file sink is unaffected
            print(f"rerun: {exc}", file=sys.stderr)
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


__all__ = [
    "APPLICATION_ID",
    "SCENE_RATE",
    "TRAIL_SECONDS",
    "RerunRecorder",
    "arm_geometry",
    "error_norms",
    "fault_active",
    "node_positions",
    "record_run",
]

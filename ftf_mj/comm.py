"""Communication faults: ``GraphConfig.faults`` resolved into piecewise-constant graphs, with
Assumption 4 checked on every interval (an extension: the paper's graph is fixed).

The schedule is a partition of time, t_0 = 0 < t_1 < ... < t_K = inf, and one weighted digraph
per interval [t_k, t_{k+1}). On it the estimator (E0)-(Fb) uses a_ij(t) = a_ij^(k) and
a_i0(t) = a_i0^(k) (``ftf_mj.controllers.estimator``, compiled in the same way). The graph of an
interval at time t is built from the nominal graph (``GraphConfig.preset``) by, in order:

1. ``switch`` faults active at t (start <= t < end): the topology is the switch's edge set (the
   last active one listed wins);
2. ``link_loss`` faults active at t: edge (j, i) removed;
3. ``silent`` faults active at t: every out-edge of node j removed (j = 0: the leader's).

``stale`` faults do not change the graph: follower j's broadcast (xhat_j, eta_j), what its
out-neighbours receive, is a sample-and-hold refreshed every tau = ``period`` seconds from the
fault's start (``StaleBroadcast``); outside [start, end) the broadcast is live.

Symbols (paper -> code):

    t_k                 intervals[k].start          (t_{k+1} = intervals[k].end)
    a_ij(t), a_i0(t)    schedule.adjacency[k], schedule.pinning[k]   for t in [t_k, t_{k+1})
    tau                 StaleBroadcast.period       hold time of a stale broadcast

Assumption 4 per interval: ``violations()`` lists the intervals whose graph has no spanning tree
rooted at the leader and the followers cut off (unreachable from node 0). Such a schedule is
allowed (the run goes on: a cut-off follower's estimate drifts) and flagged: ``warning`` gives
the one-line CLI message, ``report`` the record kept in ``RunResult.extra["assumption4"]``.

The suite families ``link-loss`` and ``switching`` that draw such schedules are
``ftf_mj.families`` (``link_loss_family``, ``switching_family``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ftf_mj.config import GraphConfig, LinkFault
from ftf_mj.errors import ConfigError
from ftf_mj.graph import CommGraph, preset_edges


@dataclass(frozen=True, eq=False)
class Interval:
    """[start, end) and the graph that holds on it."""

    start: float
    end: float
    graph: CommGraph

    @property
    def cut_off(self) -> tuple[int, ...]:
        """Followers (1-based) the leader cannot reach on this interval (Assumption 4 fails
        iff non-empty)."""
        return tuple(self.graph.cut_off())


@dataclass(frozen=True)
class StaleBroadcast:
    """Follower ``agent`` (1-based) broadcasts a sample-and-hold of (xhat, eta) on [start, end),
    refreshed at start + k ``period`` (k = 0, 1, ...)."""

    agent: int
    start: float
    end: float
    period: float

    def active(self, t: float) -> bool:
        return self.start <= t < self.end


@dataclass(frozen=True, eq=False)
class CommSchedule:
    """The resolved schedule: contiguous intervals from t = 0 to inf, and the stale broadcasts."""

    intervals: tuple[Interval, ...]
    stale: tuple[StaleBroadcast, ...] = ()
    starts: np.ndarray = field(init=False, repr=False)
    adjacency: np.ndarray = field(init=False, repr=False)  # (K, N, N)
    pinning: np.ndarray = field(init=False, repr=False)  # (K, N)

    def __post_init__(self) -> None:
        starts = np.array([iv.start for iv in self.intervals])
        adjacency = np.stack([iv.graph.adjacency for iv in self.intervals])
        pinning = np.stack([iv.graph.pinning for iv in self.intervals])
        for name, value in (("starts", starts), ("adjacency", adjacency), ("pinning", pinning)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @property
    def n_followers(self) -> int:
        return self.intervals[0].graph.n_followers

    def index(self, t: float) -> int:
        """k with t_k <= t < t_{k+1} (0 for t < 0)."""
        return max(0, int(np.searchsorted(self.starts, t, side="right")) - 1)

    def graph_at(self, t: float) -> CommGraph:
        return self.intervals[self.index(t)].graph

    def violations(self) -> tuple[Interval, ...]:
        """The intervals that break Assumption 4 (no spanning tree rooted at the leader)."""
        return tuple(iv for iv in self.intervals if iv.cut_off)

    def stale_rows(self, t: float) -> dict[int, int]:
        """Follower (0-based row) -> index into ``stale`` of its active hold at t (the last
        listed wins where two overlap)."""
        return {s.agent - 1: k for k, s in enumerate(self.stale) if s.active(t)}

    def broadcast(self, state: dict, held: np.ndarray, t: float) -> dict[str, np.ndarray]:
        """What each follower's out-neighbours receive at t: ``state``'s (xhat, eta), with the
        rows of followers with an active stale hold replaced by ``held[k]`` (the held
        (xhat_1, xhat_2, eta) of stale row k, shape (n_stale, 6), the act layout)."""
        xhat = np.array(state["xhat"], dtype=float)
        eta = np.array(state["eta"], dtype=float)
        for row, k in self.stale_rows(t).items():
            xhat[row] = np.asarray(held[k][:4]).reshape(2, 2)
            eta[row] = held[k][4:6]
        return {"xhat": xhat, "eta": eta}

    def report(self) -> dict:
        """JSON-ready Assumption-4 record: holds on every interval?, the failing intervals and
        their cut-off followers."""
        bad = self.violations()
        return {"holds": not bad, "n_intervals": len(self.intervals),
                "violations": [{"start": iv.start, "end": iv.end, "cut_off": list(iv.cut_off)}
                               for iv in bad]}

    def to_dict(self) -> dict:
        return {"intervals": [{"start": iv.start, "end": iv.end,
                               "edges": [[j, i, w] for j, i, w in iv.graph.edges],
                               "cut_off": list(iv.cut_off)} for iv in self.intervals],
                "stale": [{"agent": s.agent, "start": s.start, "end": s.end,
                           "period": s.period} for s in self.stale]}


def _interval_text(iv: Interval) -> str:
    who = ", ".join(str(v) for v in iv.cut_off)
    end = "inf" if math.isinf(iv.end) else f"{iv.end:g}"
    return f"[{iv.start:g}, {end}) s follower{'s' if len(iv.cut_off) > 1 else ''} {who}"


def assumption4_report(graph: CommGraph) -> dict | None:
    """The schedule's Assumption-4 record (None: a fixed graph, checked at construction)."""
    return graph.schedule.report() if graph.schedule is not None else None


def warning(graph: CommGraph) -> str | None:
    """One line for the CLI when some interval breaks Assumption 4, else None."""
    if graph.schedule is None:
        return None
    bad = graph.schedule.violations()
    if not bad:
        return None
    parts = "; ".join(_interval_text(iv) for iv in bad)
    return (f"warning: Assumption 4 fails on {len(bad)} interval{'s' if len(bad) > 1 else ''} "
            f"of the communication schedule (no spanning tree rooted at the leader): {parts} "
            f"cut off; the run goes on")


# -- resolution ----------------------------------------------------------------------------------


def _node(fault_no: int, what: str, v: int, n: int, lo: int) -> None:
    if not lo <= v <= n:
        raise ConfigError(f"GraphConfig.faults[{fault_no}]: {what} {v} is outside {lo}..{n} "
                          f"(leader 0, followers 1..{n})")


def _edge_dict(edges, weight: float) -> dict[tuple[int, int], float]:
    return {(int(e[0]), int(e[1])): float(e[2]) if len(e) == 3 else float(weight) for e in edges}


def _switch_edges(config: GraphConfig, fault: LinkFault, n: int, k: int) -> dict:
    edges = preset_edges(config, fault.preset, n, fault.seed) if fault.preset else fault.edges
    # validates nodes, loops, duplicates and weights (Assumption 4 is checked per interval)
    try:
        graph = CommGraph.from_edges(edges, n, config.weight, require_spanning_tree=False)
    except ConfigError as exc:
        raise ConfigError(f"GraphConfig.faults[{k}] (switch): {exc}") from None
    return {(j, i): w for j, i, w in graph.edges}


def resolve_schedule(base: CommGraph, config: GraphConfig) -> CommSchedule:
    """``config.faults`` on the nominal graph ``base`` as intervals (see the module docstring);
    adjacent intervals with the same graph are merged. ConfigError names the faulty entry."""
    n = base.n_followers
    nominal = {(j, i): w for j, i, w in base.edges}
    switches: list[tuple[LinkFault, dict]] = []
    known = set(nominal)
    stale = []
    for k, f in enumerate(config.faults):
        if f.kind == "link_loss":
            _node(k, "edge node", f.edge[0], n, 0)
            _node(k, "edge node", f.edge[1], n, 1)
        elif f.kind in ("silent", "stale"):
            _node(k, "agent", f.agent, n, 0 if f.kind == "silent" else 1)
        if f.kind == "switch":
            edges = _switch_edges(config, f, n, k)
            switches.append((f, edges))
            known |= set(edges)
        elif f.kind == "stale":
            stale.append(StaleBroadcast(f.agent, f.start, f.end, f.period))
    for k, f in enumerate(config.faults):
        if f.kind == "link_loss" and tuple(f.edge) not in known:
            raise ConfigError(f"GraphConfig.faults[{k}]: link_loss edge {list(f.edge)} is in "
                              f"neither the graph nor any switch topology (edges are [from, "
                              f"to]: 'to' hears 'from')")
    times = {0.0}
    for f in config.faults:
        if f.kind != "stale":
            times.add(f.start)
            if math.isfinite(f.end):
                times.add(f.end)
    times = sorted(times)
    segments: list[tuple[float, float, dict]] = []
    for a, b in zip(times, times[1:] + [math.inf]):
        edges = dict(nominal)
        for f, topology in switches:
            if f.start <= a < f.end:
                edges = dict(topology)
        for f in config.faults:
            if not f.start <= a < f.end:
                continue
            if f.kind == "link_loss":
                edges.pop(tuple(f.edge), None)
            elif f.kind == "silent":
                edges = {e: w for e, w in edges.items() if e[0] != f.agent}
        if segments and segments[-1][2] == edges:
            segments[-1] = (segments[-1][0], b, edges)
        else:
            segments.append((a, b, edges))
    intervals = tuple(
        Interval(a, b, CommGraph.from_edges([(j, i, w) for (j, i), w in sorted(edges.items())],
                                            n, require_spanning_tree=False))
        for a, b, edges in segments)
    return CommSchedule(intervals, tuple(stale))


__all__ = ["CommSchedule", "Interval", "StaleBroadcast", "assumption4_report",
           "resolve_schedule", "warning"]

"""Leader-follower communication digraph, Section II-B (A, L = D - A, B, H = L + B, Lemma 2).

Node 0 is the leader and nodes 1..N are the followers, as in the paper. Arrays are indexed
by follower with 0-based rows: row ``i - 1`` of ``adjacency``/``pinning`` belongs to follower
``i``. An edge (j, i) means that information flows from j to i (i hears j), so a_ij > 0.

Symbols (paper -> code):

    a_ij          adjacency[i-1, j-1]    weight of edge j -> i between followers
    a_i0          pinning[i-1]           weight of edge leader -> i (diagonal of B)
    D             diag(adjacency.sum(1)) in-degree matrix among followers
    L = D - A     laplacian
    H = L + B     H                      information exchange matrix (Lemma 2: H > 0 ...)
    pi            pi = (H^T)^-1 1_N      weights of the Lyapunov functions of Theorem 1

Assumption 4 (a spanning tree rooted at the leader) is checked at construction. A graph with
communication faults (``GraphConfig.faults``) carries its resolved schedule (``CommSchedule``:
one graph per piecewise-constant interval, ``resolve_schedule``; the rules are in
``ftf_mj.comm``, with the Assumption-4 reports) in ``schedule``; its own matrices stay those of
the nominal graph. An interval's graph may break Assumption 4 (it is built with
``require_spanning_tree=False``; its ``pi`` is then NaN, H being singular).

Presets (``build_graph``): the paper's Fig. 1 is missing, so ``default`` is our choice. For
N = 6 it is 0->1, 1->2, 2->3, 1->4, 4->5, 5->6: a single pinned agent makes the estimator's
information genuinely distributed (five followers never see the leader) and the depth-4 branch
1->4->5->6 shows the finite-time cascade of Theorem 1. For other N the same shape is kept:
0->1 and two chains hanging from follower 1 (the first with floor((N-1)/2) followers).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import networkx as nx
import numpy as np

from ftf_mj.config import GraphConfig, LinkFault
from ftf_mj.errors import ConfigError

LEADER = 0


@dataclass(frozen=True, eq=False)
class CommGraph:
    """Weighted digraph over nodes 0..N (0 = leader); edge (j, i) with weight a_ij: i hears j.

    Build it with ``CommGraph.from_edges`` (which validates) or ``build_graph``; the matrices
    are computed once and are read-only. ``schedule``: the communication faults resolved into
    intervals (None: the graph is fixed).
    """

    digraph: nx.DiGraph
    n_followers: int
    adjacency: np.ndarray = field(init=False, repr=False)
    pinning: np.ndarray = field(init=False, repr=False)
    laplacian: np.ndarray = field(init=False, repr=False)
    H: np.ndarray = field(init=False, repr=False)
    pi: np.ndarray = field(init=False, repr=False)
    schedule: CommSchedule | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        n = self.n_followers
        adjacency = np.zeros((n, n))
        pinning = np.zeros(n)
        for j, i, w in self.digraph.edges(data="weight", default=1.0):
            if j == LEADER:
                pinning[i - 1] = w
            else:
                adjacency[i - 1, j - 1] = w
        laplacian = np.diag(adjacency.sum(axis=1)) - adjacency
        H = laplacian + np.diag(pinning)
        try:
            pi = np.linalg.solve(H.T, np.ones(n))  # Lemma 2
        except np.linalg.LinAlgError:  # no spanning tree (a faulty interval): H is singular
            pi = np.full(n, np.nan)
        for name, value in (("adjacency", adjacency), ("pinning", pinning),
                            ("laplacian", laplacian), ("H", H), ("pi", pi)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @classmethod
    def from_edges(cls, edges: Iterable[Sequence[float]], n_followers: int,
                   weight: float = 1.0, *, require_spanning_tree: bool = True) -> CommGraph:
        """Graph from (j, i) pairs (weight ``weight``) or (j, i, w) triples; checks Assumption 4.

        Raises ConfigError on node indices outside 0..N, self loops, edges into the leader,
        duplicate edges, non-positive weights, or (``require_spanning_tree``) followers the
        leader cannot reach.
        """
        if not isinstance(n_followers, (int, np.integer)) or n_followers < 1:
            raise ConfigError(f"n_followers must be a positive integer, got {n_followers!r}")
        n = int(n_followers)
        g = nx.DiGraph()
        g.add_nodes_from(range(n + 1))
        for edge in edges:
            if len(edge) not in (2, 3):
                raise ConfigError(f"graph edge {tuple(edge)!r} must be (from, to) or "
                                  f"(from, to, weight)")
            j, i = int(edge[0]), int(edge[1])
            w = float(edge[2]) if len(edge) == 3 else float(weight)
            if not (0 <= j <= n and 0 <= i <= n):
                raise ConfigError(f"graph edge ({j}, {i}) has a node outside 0..{n} "
                                  f"(leader 0, followers 1..{n})")
            if i == j:
                raise ConfigError(f"graph edge ({j}, {i}) is a self loop")
            if i == LEADER:
                raise ConfigError(f"graph edge ({j}, {i}) points into the leader (node 0); "
                                  f"the leader hears nobody")
            if not (np.isfinite(w) and w > 0):
                raise ConfigError(f"graph edge ({j}, {i}) needs a finite positive weight, "
                                  f"got {w!r}")
            if g.has_edge(j, i):
                raise ConfigError(f"graph edge ({j}, {i}) is given twice")
            g.add_edge(j, i, weight=w)
        unreachable = sorted(set(range(1, n + 1)) - nx.descendants(g, LEADER))
        if unreachable and require_spanning_tree:
            names = ", ".join(str(v) for v in unreachable)
            plural = "followers" if len(unreachable) > 1 else "follower"
            verb = "are" if len(unreachable) > 1 else "is"
            raise ConfigError(f"{plural} {names} {verb} not reachable from the leader (node 0):"
                              f" Assumption 4 needs a spanning tree rooted at the leader")
        return cls(g, n)

    def cut_off(self) -> list[int]:
        """Followers (1-based) the leader cannot reach: empty iff Assumption 4 holds."""
        return sorted(set(range(1, self.n_followers + 1)) - nx.descendants(self.digraph, LEADER))

    def in_neighbours(self, i: int) -> list[int]:
        """Nodes that follower ``i`` (1-based) hears, sorted; contains 0 if i is pinned."""
        if not 1 <= i <= self.n_followers:
            raise ConfigError(f"follower index {i} outside 1..{self.n_followers}")
        return sorted(self.digraph.predecessors(i))

    @property
    def edges(self) -> list[tuple[int, int, float]]:
        """Sorted (from, to, weight) triples."""
        return sorted((int(j), int(i), float(w))
                      for j, i, w in self.digraph.edges(data="weight", default=1.0))

    def to_dict(self) -> dict:
        """JSON-ready description for logging: follower count and (from, to, weight) edges
        (and, with communication faults, the schedule's intervals)."""
        out = {"n_followers": self.n_followers,
               "edges": [[j, i, w] for j, i, w in self.edges]}
        if self.schedule is not None:
            out["schedule"] = self.schedule.to_dict()
        return out


def _default_edges(n: int) -> list[tuple[int, int]]:
    # 0 -> 1, then two chains hanging from follower 1 (see the module docstring).
    edges = [(0, 1)]
    rest = list(range(2, n + 1))
    split = (n - 1) // 2
    for branch in (rest[:split], rest[split:]):
        parent = 1
        for node in branch:
            edges.append((parent, node))
            parent = node
    return edges


def _random_edges(n: int, extra: int, rng: np.random.Generator) -> list[tuple[int, int]]:
    # Random recursive tree rooted at the leader: each follower, in random order, hears one
    # node already in the tree; then ``extra`` distinct follower -> follower edges.
    order = rng.permutation(np.arange(1, n + 1))
    placed = [LEADER]
    edges = []
    for node in order:
        parent = placed[int(rng.integers(len(placed)))]
        edges.append((int(parent), int(node)))
        placed.append(int(node))
    present = set(edges)
    candidates = [(j, i) for j in range(1, n + 1) for i in range(1, n + 1)
                  if j != i and (j, i) not in present]
    if extra > len(candidates):
        raise ConfigError(f"GraphConfig.extra_edges = {extra} but only {len(candidates)} "
                          f"follower -> follower edges are free for N = {n}")
    picks = rng.choice(len(candidates), size=extra, replace=False) if extra else []
    edges.extend(candidates[int(k)] for k in sorted(picks))
    return edges


def preset_edges(config: GraphConfig, preset: str, n: int, seed: int) -> list[tuple]:
    """The edge list of ``preset`` for N followers (``seed`` only for ``random``)."""
    if preset == "default":
        return _default_edges(n)
    if preset == "chain":
        return [(k, k + 1) for k in range(n)]
    if preset == "star":
        return [(0, k) for k in range(1, n + 1)]
    if preset == "random":
        if config.extra_edges < 0:
            raise ConfigError(f"GraphConfig.extra_edges must be >= 0, got {config.extra_edges}")
        return _random_edges(n, int(config.extra_edges), np.random.default_rng(seed))
    if preset == "custom":
        return list(config.edges)
    # GraphConfig validates the name; kept for a clear message if that ever changes
    raise ConfigError(f"unknown graph preset {preset!r}")


def build_graph(config: GraphConfig, n_followers: int, seed: int) -> CommGraph:
    """The graph named by ``config.preset`` for N followers (``seed`` only for ``random``),
    with ``config.faults`` resolved into its schedule (``resolve_schedule``)."""
    n = int(n_followers)
    if n < 1:
        raise ConfigError(f"n_followers must be a positive integer, got {n_followers!r}")
    graph = CommGraph.from_edges(preset_edges(config, config.preset, n, seed), n,
                                 weight=config.weight)
    if not config.faults:
        return graph
    return CommGraph(graph.digraph, n, schedule=resolve_schedule(graph, config))


# -- the communication-fault schedule (ftf_mj.comm documents its rules) ------------------------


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


__all__ = ["LEADER", "CommGraph", "CommSchedule", "Interval", "StaleBroadcast", "build_graph",
           "preset_edges", "resolve_schedule"]

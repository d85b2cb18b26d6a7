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

The schedule itself (``CommSchedule``, ``Interval``, ``StaleBroadcast``, ``resolve_schedule``)
is built where the graph is (``ftf_mj.graph.build_graph``, re-exported here), so that the graph
never imports this module. The suite families ``link-loss`` and ``switching`` that draw such
schedules are ``ftf_mj.families`` (``link_loss_family``, ``switching_family``).
"""

from __future__ import annotations

import math

from ftf_mj.graph import CommGraph, CommSchedule, Interval, StaleBroadcast, resolve_schedule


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


__all__ = ["CommSchedule", "Interval", "StaleBroadcast", "assumption4_report",
           "resolve_schedule", "warning"]

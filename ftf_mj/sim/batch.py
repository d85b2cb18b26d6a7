"""B simulations at once: the one runner (``ftf_mj.sim.loop.rollout``) over a thread pool.

With the law compiled inside MuJoCo, a simulation's whole closed loop runs in ``mj_step``,
which releases the GIL, so B simulations advance in parallel threads with nothing shared but
the read-only compiled plugin; each member has its own MjModel (its own faults, graph and
gains are data of that model) and MjData. Member b's result is ``rollout(scenarios[b])``
exactly: the same code runs it, and a thread changes no arithmetic (``tests/test_batch.py``
checks equality with ``==``). Python controllers (baselines, the numpy law) run the same way;
they hold the GIL between their steps, so they gain little from threads.

``scene_key`` groups scenarios that compile to the same scene; ``plan_batches`` cuts a list
of scenarios into batches along it (campaigns run one batch per task, so that one batch
shares one scene layout).
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

from ftf_mj.config import Scenario
from ftf_mj.controllers import make_controller
from ftf_mj.domains import domain_of
from ftf_mj.graph import CommGraph, build_graph
from ftf_mj.sim.loop import STOP, RunResult, rollout

#: Fields that shape the compiled scene (members that share them share one scene layout),
#: plus the domain's own (``Domain.scene_fields``).
SCENE_FIELDS = ("kind", "n_followers", "sim.dt", "sim.integrator", "sim.record_every")


def _get(scenario: Scenario, dotted: str):
    obj = scenario
    for part in dotted.split("."):
        obj = getattr(obj, part)
    return obj


def scene_key(scenario: Scenario) -> tuple:
    """The fields that shape the compiled scene, as (name, value) pairs."""
    fields = SCENE_FIELDS + domain_of(scenario).scene_fields
    return tuple((f, _get(scenario, f)) for f in fields)


def plan_batches(scenarios: Sequence[Scenario], size: int) -> list[list[int]]:
    """Indices into ``scenarios`` grouped by ``scene_key`` (groups in order of first
    appearance, members in order) and cut into batches of at most ``size``."""
    groups: dict[tuple, list[int]] = {}
    for k, scenario in enumerate(scenarios):
        key = tuple((name, str(value)) for name, value in scene_key(scenario))
        groups.setdefault(key, []).append(k)
    return [members[i:i + size] for members in groups.values()
            for i in range(0, len(members), size)]


def _one(scenario: Scenario, graph: CommGraph | None) -> RunResult:
    try:
        graph = graph if graph is not None else build_graph(
            scenario.graph, scenario.n_followers, scenario.sim.seed)
        return rollout(scenario, make_controller(scenario, graph), graph=graph)
    except KeyboardInterrupt:
        raise
    except Exception as exc:  # a member's error is its status, the others go on
        result = RunResult(scenario, scenario.controller, graph, {})
        result.status = "error"
        result.cause = f"{type(exc).__name__}: {exc}"
        return result


def batch_rollout(scenarios: Sequence[Scenario], *, graphs: Sequence[CommGraph] | None = None,
                  nthread: int | None = None, progress: bool = False) -> list[RunResult]:
    """Run B scenarios, ``nthread`` at a time (default: the CPU count); result b equals
    ``rollout(scenarios[b])`` exactly.

    Divergence of a member stops that member only; an exception other than Divergence
    raised for one member (a bad config, a MuJoCo error) makes that member's status "error"
    with the message as its cause. ``extra["batch"]`` records the batch size and wall time.
    Ctrl-C stops every running member at its next recorded frame (``loop.STOP``), cancels
    the members not started and raises KeyboardInterrupt at once.
    """
    scenarios = list(scenarios)
    graphs = list(graphs) if graphs is not None else [None] * len(scenarios)
    threads = max(1, min(len(scenarios), nthread or os.cpu_count() or 1))
    start = time.perf_counter()
    STOP.clear()
    if threads == 1:
        results = []
        for sc, g in zip(scenarios, graphs):
            results.append(_one(sc, g))
            if results[-1].status == "interrupted":  # Ctrl-C ends the batch, not one member
                raise KeyboardInterrupt
    else:
        pool = ThreadPoolExecutor(threads)
        futures = [pool.submit(_one, sc, g) for sc, g in zip(scenarios, graphs)]
        try:
            results = [f.result() for f in futures]
        except KeyboardInterrupt:
            STOP.set()  # the running members end at their next frame
            pool.shutdown(wait=True, cancel_futures=True)
            STOP.clear()
            raise
        pool.shutdown()
    wall = time.perf_counter() - start
    for r in results:
        r.extra["batch"] = {"size": len(scenarios), "threads": threads, "wall_time": wall}
    del progress
    return results


__all__ = ["SCENE_FIELDS", "batch_rollout", "plan_batches", "scene_key"]

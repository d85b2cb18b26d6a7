"""Property-based checks (hypothesis) where many random cases pay: the compiled fault profiles
against the numpy injector for arbitrary specs, and Lemma 2 on arbitrary leader-rooted graphs.

Seeds are hypothesis's own (derandomised: the same examples on every run, so a failure
reproduces); the example counts keep the file under a few seconds.
"""

import mujoco
import numpy as np
import pytest
from conftest import short
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ftf_mj.config import override
from ftf_mj.errors import ConfigError
from ftf_mj.faults import COEFFICIENT_KINDS, FAULT_KINDS, FaultConfig, FaultInjector, FaultSpec
from ftf_mj.graph import CommGraph
from ftf_mj.sim.loop import Simulation

SETTINGS = settings(max_examples=40, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])
finite = st.floats(-5.0, 5.0, allow_nan=False)


@st.composite
def fault_specs(draw):
    kind = draw(st.sampled_from([k for k, v in FAULT_KINDS.items() if v.kernel is None]))
    start = draw(st.floats(0.0, 8.0))
    end = start + draw(st.floats(0.05, 8.0))
    target = draw(st.sampled_from(["all", "agent1", "agent4", "agent2/fy", "agent6/fx"]))
    return FaultSpec(kind=kind, actuators=(target,), start=start, end=end, gain=draw(finite),
                     bias=draw(finite), amplitude=draw(finite),
                     frequency=draw(st.floats(0.0, 5.0)), phase=draw(finite),
                     period=draw(st.floats(0.05, 2.0)), duty=draw(st.floats(0.0, 1.0)))


@SETTINGS
@given(specs=st.lists(fault_specs(), min_size=1, max_size=3),
       coefficient=st.sampled_from(COEFFICIENT_KINDS), enabled=st.booleans(),
       times=st.lists(st.floats(0.0, 16.0), min_size=3, max_size=6))
def test_compiled_faults_equal_the_injector_for_any_specs(specs, coefficient, enabled, times):
    """gain g phi, bias g psi and g of the compiled kernel equal FaultInjector.evaluate
    (tolerance 1e-12 relative plus 1e-12 absolute: the same arithmetic, compiled)."""
    from ftf_mj.faults import CoefficientSpec

    config = FaultConfig(enabled=enabled, coefficient=CoefficientSpec(kind=coefficient),
                         faults=tuple(specs))
    sim = Simulation(override(short("agents", 1.0), "faults", config))
    idx = sim.index
    injector = FaultInjector(list(idx.actuator_names), idx.agent_of_actuator,
                             idx.dim_of_actuator, config)
    rng = np.random.default_rng(0)
    for t in times:
        sim.data.time = t
        sim.data.qpos[:] = rng.normal(size=sim.model.nq)
        sim.data.qvel[:] = rng.normal(size=sim.model.nv)
        mujoco.mj_forward(sim.model, sim.data)
        frame = sim.frame()
        q, qd = sim.joint_state()
        want = injector.evaluate(t, q, qd)
        for got, exp in zip((frame.gain, frame.bias, frame.coefficient), want):
            np.testing.assert_allclose(got, exp, rtol=1e-12, atol=1e-12)


@st.composite
def rooted_graphs(draw):
    """A random spanning tree rooted at the leader plus random extra edges (j -> i)."""
    n = draw(st.integers(1, 8))
    parents = [draw(st.integers(0, i - 1)) for i in range(1, n + 1)]  # node i hears a parent
    edges = {(p, i) for i, p in zip(range(1, n + 1), parents)}
    for _ in range(draw(st.integers(0, 2 * n))):
        j, i = draw(st.integers(0, n)), draw(st.integers(1, n))
        if j != i:
            edges.add((j, i))
    weights = draw(st.lists(st.floats(0.1, 5.0), min_size=len(edges), max_size=len(edges)))
    return n, [(j, i, w) for (j, i), w in zip(sorted(edges), weights)]


@SETTINGS
@given(graph=rooted_graphs())
def test_lemma_2_holds_on_every_leader_rooted_graph(graph):
    """Assumption 4 holds by construction, so H = L + B is a nonsingular M-matrix: its
    eigenvalues have positive real parts and pi = (H^T)^-1 1 > 0 (Lemma 2)."""
    n, edges = graph
    g = CommGraph.from_edges(edges, n)
    assert np.all(np.linalg.eigvals(g.H).real > 1e-9)
    assert np.all(g.pi > 0)


@SETTINGS
@given(graph=rooted_graphs(), drop=st.integers(1, 8))
def test_a_follower_cut_off_from_the_leader_is_rejected(graph, drop):
    """Remove every edge into one follower: Assumption 4 fails, with a one-line ConfigError."""
    n, edges = graph
    drop = 1 + (drop - 1) % n
    kept = [e for e in edges if e[1] != drop]
    with pytest.raises(ConfigError, match="not reachable from the leader"):
        CommGraph.from_edges(kept, n)

"""End-to-end reproductions of Section V through the MuJoCo loop.

The default suite runs them at reduced duration; ``-m slow`` runs the full 30 s. Tolerances:
estimation error < 1e-3 within 2 s (finite-time
estimator, Theorems 1 and 3), RMS formation error over the last 5 s < 0.05 (hexagon of radius 1),
RMS task-space error over the last 10 s < 0.02 m (circle of radius 0.5 m).
"""

import numpy as np
import pytest
from conftest import short

from ftf_mj.sim.loop import rollout
from ftf_mj.sim.metrics import compute_metrics, tracking_errors


def _check_estimator(metrics, limit=2.0):
    for agent in metrics["per_agent"]:
        st = agent["estimation_settling_time"]
        assert st is not None and st < limit, agent


def test_agents_reduced_duration():
    """8 s: the estimator has settled, the formation error has come down by an order of
    magnitude from its initial value (~2-3), kappa stays on N's first lobes, nothing diverged."""
    result = rollout(short("agents", 8.0))
    m = compute_metrics(result)
    assert result.status == "completed", m["cause"]
    _check_estimator(m)
    pos_err, _ = tracking_errors(result)
    assert pos_err[0].max() > 1.0
    assert pos_err[-1].max() < 0.15
    for agent in m["per_agent"]:
        assert max(abs(v) for v in agent["kappa_range"]) < 3.0


def test_agents_paper_diverges_clearly():
    """The printed Example A (g crossing zero, k_kappa = 1) must end with a diverged status
    naming the agent and quantity, and metrics up to that time."""
    result = rollout(short("agents-paper", 2.0))
    m = compute_metrics(result)
    assert m["status"] == "diverged"
    assert m["diverged_at"] is not None and m["diverged_at"] < 2.0
    assert m["diverged_agent"] in range(1, 7) and m["diverged_quantity"]
    assert len(m["per_agent"]) == 6


@pytest.mark.slow
def test_agents_full_30s_converges():
    result = rollout(short("agents", 30.0))
    m = compute_metrics(result)
    assert m["status"] == "converged", m
    _check_estimator(m)
    assert m["max_rms_tracking_error"] < 0.05


def test_manipulators_reduced_duration():
    """5 s with the t = 3 s fault onset: estimator settled within 2 s, every arm within 5 cm
    of the circle at the end (initial offset 7 cm, transients at the onset), the negative-
    coefficient arms (1, 3, 5) have found a negative N(kappa)."""
    result = rollout(short("manipulators", 5.0))
    m = compute_metrics(result)
    assert result.status == "completed", m["cause"]
    _check_estimator(m)
    pos_err, _ = tracking_errors(result)
    assert pos_err[-1].max() < 0.05
    nus = result.trajectory["signal/nussbaum"][-1]
    assert np.all(nus[[0, 2, 4]] < 0) and np.all(nus[[1, 3, 5]] > 0)


def test_manipulators_paper_nussbaum_diverges_clearly():
    result = rollout(short("manipulators-paper", 4.0))
    m = compute_metrics(result)
    assert m["status"] == "diverged" and m["diverged_agent"] in range(1, 7)
    assert m["cause"]


@pytest.mark.slow
@pytest.mark.parametrize("extra", [(), ("faults.enabled=false",)])
def test_manipulators_full_30s_converges(extra):
    result = rollout(short("manipulators", 30.0, *extra))
    m = compute_metrics(result)
    assert m["status"] == "converged", m
    _check_estimator(m)
    assert m["max_rms_tracking_error"] < 0.02
    if not extra:  # the faults, including negative coefficients, were active
        gain = result.trajectory["gain"]
        assert (gain < 0).any() and (result.trajectory["bias"] != 0).any()


@pytest.mark.slow
def test_pd_baseline_fails_on_the_faulty_scenario():
    m = compute_metrics(rollout(short("manipulators", 30.0, "controller=pd")))
    assert m["status"] in ("diverged", "not_converged")

"""Nussbaum functions: the defining property, the overflow guard, shapes, the registry."""

from __future__ import annotations

import numpy as np
import pytest

from ftf_mj.controllers.nussbaum import NUSSBAUM_FUNCTIONS, NussbaumFunction, get_nussbaum
from ftf_mj.errors import ConfigError, Divergence

# Largest kappa to integrate over and the thresholds the running mean must pass, per function:
# as far as N stays finite (paper: 26), or as far as a fine grid stays cheap (polynomial ones).
HORIZON = {"paper": (26.0, (10.0, 1e3, 1e6, 1e100)),
           "kappa2_cos": (2000.0, (10.0, 100.0, 1000.0)),
           "sqrt_cos": (40000.0, (10.0, 50.0, 200.0))}


def running_mean(fn, k_max, n=400_001):
    """(1/k) int_0^k N(s) ds on a uniform grid of [0, k_max] (trapezoid rule), k > 0."""
    k = np.linspace(0.0, k_max, n)
    values = fn(k)
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (values[1:] + values[:-1]) * np.diff(k))])
    return k[1:], integral[1:] / k[1:]


def swings(fn, k_max, thresholds):
    """True if sup and inf of the running mean pass +-M for every M, ever later in kappa."""
    k, mean = running_mean(fn, k_max)
    up = [k[np.argmax(mean > m)] if np.any(mean > m) else np.inf for m in thresholds]
    down = [k[np.argmax(mean < -m)] if np.any(mean < -m) else np.inf for m in thresholds]
    return all(np.isfinite(up + down)) and up == sorted(up) and down == sorted(down)


@pytest.mark.parametrize("name", sorted(NUSSBAUM_FUNCTIONS))
def test_defining_property(name):
    # Thresholds are a decade or more apart, far above the trapezoid error (grid step <= 0.1,
    # relative error of the integral < 1e-3 on these smooth lobes), so the check is robust.
    k_max, thresholds = HORIZON[name]
    assert swings(get_nussbaum(name), k_max, thresholds)


def test_property_check_can_fail():
    # kappa^2 grows without bound but never swings negative: not a Nussbaum function
    assert not swings(lambda k: k * k, 2000.0, (10.0, 100.0))


def test_paper_formula():
    fn = get_nussbaum("paper")
    k = np.array([-2.5, 0.0, 0.5, 1.0, 3.3])
    np.testing.assert_allclose(fn(k), np.exp(k ** 2) * np.cos(np.pi * k / 2) + 1, rtol=1e-14)
    assert fn(0.0) == 2.0


@pytest.mark.parametrize("name", sorted(NUSSBAUM_FUNCTIONS))
def test_derivative_matches_finite_difference(name):
    fn = get_nussbaum(name, scale=0.5)
    k = np.linspace(-4.0, 4.0, 41) + 0.0123  # off the non-smooth point 0 of sqrt|kappa|
    h = 1e-6
    numeric = (fn(k + h) - fn(k - h)) / (2 * h)
    np.testing.assert_allclose(fn.derivative(k), numeric, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("name", sorted(NUSSBAUM_FUNCTIONS))
def test_guard_raises_instead_of_overflowing(name):
    fn = get_nussbaum(name)
    edge = np.array([-fn.kappa_max, fn.kappa_max])
    assert np.all(np.isfinite(fn(edge))) and np.all(np.isfinite(fn.derivative(edge)))
    with pytest.raises(Divergence) as info:
        fn(np.array([[0.0, 0.5, 1.01 * fn.kappa_max, 0.0]]))
    assert info.value.quantity == "kappa" and info.value.agent == 3
    with pytest.raises(Divergence) as info:
        fn(-2 * fn.kappa_max)
    assert info.value.agent is None
    with pytest.raises(Divergence):
        fn.derivative(np.array([np.nan, 0.0]))


def test_paper_guard_below_overflow():
    # exp(kappa^2) overflows float64 near kappa = 26.64; the guard must trip first
    fn = get_nussbaum("paper")
    assert fn.kappa_max < np.sqrt(np.log(np.finfo(float).max))
    with np.errstate(over="raise"):
        fn(fn.kappa_max)


def test_vectorised_shapes():
    fn = get_nussbaum("kappa2_cos", scale=0.01)
    kappa = np.random.default_rng(0).uniform(-5, 5, size=(3, 6))
    out = fn(kappa)
    assert out.shape == (3, 6)
    np.testing.assert_array_equal(out, [[fn(float(k)) for k in row] for row in kappa])
    assert fn.derivative(kappa).shape == (3, 6)


def test_registry_and_scale():
    assert set(NUSSBAUM_FUNCTIONS) >= {"paper", "kappa2_cos", "sqrt_cos"}
    assert get_nussbaum("kappa2_cos", scale=3.0)(2.0) == pytest.approx(3.0 * 4.0 * np.cos(2.0))
    with pytest.raises(ConfigError, match="valid names: kappa2_cos, paper, sqrt_cos"):
        get_nussbaum("nope")
    with pytest.raises(ConfigError, match="scale"):
        get_nussbaum("paper", scale=-1.0)
    assert isinstance(get_nussbaum("sqrt_cos"), NussbaumFunction)

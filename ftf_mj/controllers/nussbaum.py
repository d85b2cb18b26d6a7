"""Nussbaum functions N(kappa) for the gains of Eqs. (S11) and (B7), with an overflow guard.

A Nussbaum function is smooth with

    lim sup_{k -> inf} (1/k) int_0^k N(s) ds = +inf,  lim inf_{k -> inf} (same) = -inf

(Section III-B; Nussbaum, Systems & Control Letters 3(5), 1983). Registered families, each
``N(kappa) = scale * core(kappa) + offset``:

    paper       core = exp(kappa^2) cos(pi kappa / 2),  offset 1   the paper's (S11)/(B7)
    kappa2_cos  core = kappa^2 cos(kappa)                          polynomial lobes (Example B,
                                                                   docs/deviations.md)
    sqrt_cos    core = kappa cos(sqrt|kappa|)                      linear growth

kappa^2 cos(kappa) and kappa cos(sqrt(kappa)) are the two classic examples of the adaptive
control literature (they go back to Mudgett & Morse, IEEE TAC 30(6), 1985, and are listed e.g.
in Z. Chen, "Nussbaum functions in adaptive control with time-varying unknown control
coefficients", Automatica 102, 2019; citations from memory, the property itself is what
``tests/test_nussbaum.py`` checks numerically). The paper's boundedness proof for time-varying
coefficients is written for ``paper`` only, so results with the other two are empirical.

Overflow guard: ``N(kappa)`` raises ``Divergence(quantity="kappa")`` when |kappa| > kappa_max
(or kappa is not finite) instead of returning inf. For ``paper``, exp(kappa^2) < 1e300 needs
|kappa| < 26.28, so kappa_max = 26 (N ~ 1e293 there; the closed loop is hopeless long before).
For the polynomial families kappa_max only keeps N(kappa) finite in products with u-bar.

Symbols: kappa (the Nussbaum gain state kappa_i, (..., N)), N = N(kappa), dN = dN/dkappa,
scale (``FormationGains.nussbaum_scale``), offset (constant added to N).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ftf_mj.errors import ConfigError, Divergence
from ftf_mj.native.common import jit
from ftf_mj.native.layout import NUSSBAUM_CODES


@dataclass(frozen=True)
class NussbaumFunction:
    """N(kappa) = scale * core(kappa) + offset, guarded by |kappa| <= kappa_max."""

    name: str
    kappa_max: float
    core: Callable[[np.ndarray], np.ndarray]
    dcore: Callable[[np.ndarray], np.ndarray]
    scale: float = 1.0
    offset: float = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.scale) and self.scale > 0):
            raise ConfigError(f"Nussbaum function {self.name!r}: scale must be a finite "
                              f"positive number, got {self.scale!r}")
        if not (np.isfinite(self.kappa_max) and self.kappa_max > 0):
            raise ConfigError(f"Nussbaum function {self.name!r}: kappa_max must be finite "
                              f"and positive, got {self.kappa_max!r}")

    def check(self, kappa: np.ndarray) -> np.ndarray:
        """Return kappa as an array, or raise Divergence if it leaves [-kappa_max, kappa_max].

        For an (..., N) array the error names the first offending agent (1-based).
        """
        kappa = np.asarray(kappa, dtype=float)
        if np.count_nonzero(np.abs(kappa) <= self.kappa_max) == kappa.size:  # not NaN either
            return kappa
        bad = ~(np.abs(kappa) <= self.kappa_max)  # also catches NaN
        if np.any(bad):
            where = np.argwhere(bad)[0] if kappa.ndim else ()
            value = float(kappa[tuple(where)])
            agent = int(where[-1]) + 1 if kappa.ndim else None
            raise Divergence(f"|kappa| = {value:.4g} is beyond kappa_max = {self.kappa_max:g} "
                             f"of Nussbaum function {self.name!r} (N(kappa) would overflow)",
                             agent=agent, quantity="kappa")
        return kappa

    def __call__(self, kappa: np.ndarray) -> np.ndarray:
        """N(kappa), elementwise; raises Divergence beyond kappa_max."""
        kappa = np.asarray(kappa, dtype=float)
        if np.count_nonzero(np.abs(kappa) <= self.kappa_max) != kappa.size:  # check(), inlined
            self.check(kappa)
        core = self.core(kappa)
        return (core if self.scale == 1.0 else self.scale * core) + self.offset  # 1 x = x

    def derivative(self, kappa: np.ndarray) -> np.ndarray:
        """dN/dkappa, elementwise; raises Divergence beyond kappa_max."""
        kappa = self.check(kappa)
        return self.scale * self.dcore(kappa)


NUSSBAUM_FUNCTIONS: dict[str, Callable[[float], NussbaumFunction]] = {}


def _register(name: str):
    def add(factory: Callable[[float], NussbaumFunction]):
        NUSSBAUM_FUNCTIONS[name] = factory
        return factory
    return add


def _paper_core(k):
    return np.exp(k * k) * np.cos(0.5 * np.pi * k)


def _paper_dcore(k):
    e = np.exp(k * k)
    return e * (2.0 * k * np.cos(0.5 * np.pi * k) - 0.5 * np.pi * np.sin(0.5 * np.pi * k))


@_register("paper")
def paper(scale: float = 1.0) -> NussbaumFunction:
    """N = scale * exp(kappa^2) cos(pi kappa / 2) + 1, Eq. (S11) (scale = 1 is the paper)."""
    return NussbaumFunction("paper", 26.0, _paper_core, _paper_dcore, scale=scale, offset=1.0)


@_register("kappa2_cos")
def kappa2_cos(scale: float = 1.0) -> NussbaumFunction:
    """N = scale * kappa^2 cos(kappa); the running mean of N oscillates like +-kappa."""
    return NussbaumFunction("kappa2_cos", 1e4, lambda k: k * k * np.cos(k),
                            lambda k: 2.0 * k * np.cos(k) - k * k * np.sin(k), scale=scale)


def _sqrt_cos_dcore(k):
    r = np.sqrt(np.abs(k))
    # d/dk [k cos(sqrt|k|)] = cos(r) - (r / 2) sin(r), even in k; finite at k = 0
    return np.cos(r) - 0.5 * r * np.sin(r)


@_register("sqrt_cos")
def sqrt_cos(scale: float = 1.0) -> NussbaumFunction:
    """N = scale * kappa cos(sqrt|kappa|); the running mean oscillates like +-2 sqrt(kappa)."""
    return NussbaumFunction("sqrt_cos", 1e6, lambda k: k * np.cos(np.sqrt(np.abs(k))),
                            _sqrt_cos_dcore, scale=scale)


def get_nussbaum(name: str, scale: float = 1.0) -> NussbaumFunction:
    """The registered Nussbaum function ``name`` with parameter ``scale``."""
    if name not in NUSSBAUM_FUNCTIONS:
        raise ConfigError(f"unknown Nussbaum function {name!r}; valid names: "
                          f"{', '.join(sorted(NUSSBAUM_FUNCTIONS))}")
    return NUSSBAUM_FUNCTIONS[name](scale)


def compiled_row(fn: NussbaumFunction) -> tuple[float, float, float, float]:
    """(code, scale, kappa_max, offset): ``fn`` in a compiled law's section of the parameter
    block, read by ``nussbaum_kernel``."""
    if fn.name not in NUSSBAUM_CODES:
        raise ConfigError(f"Nussbaum function {fn.name!r} has no compiled kernel; compiled: "
                          f"{', '.join(NUSSBAUM_CODES)}")
    return NUSSBAUM_CODES[fn.name], fn.scale, fn.kappa_max, fn.offset


__all__ = ["NussbaumFunction", "NUSSBAUM_FUNCTIONS", "compiled_row", "get_nussbaum"]


# -- the compiled twin (ftf_mj.native: runs inside MuJoCo; tests/test_native.py checks it) --

@jit
def nussbaum_kernel(code, scale, offset, kappa):
    """N(kappa) of the registered families (``ftf_mj.controllers.nussbaum``)."""
    if code == 1:  # paper: exp(k^2) cos(pi k / 2)
        core = math.exp(kappa * kappa) * math.cos(0.5 * math.pi * kappa)
    elif code == 2:  # kappa2_cos
        core = kappa * kappa * math.cos(kappa)
    else:  # sqrt_cos
        core = kappa * math.cos(math.sqrt(abs(kappa)))
    return scale * core + offset

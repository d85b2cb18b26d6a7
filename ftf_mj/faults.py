"""Actuator faults u_a = phi(t) u + psi(t) times an unknown control coefficient g(x, t), Eqs. (Fault),
(FaultManipulator) and Section V, applied inside MuJoCo through the actuators' gain and bias.

Before every physics step the ``FaultInjector`` writes, for each actuator k of follower i,

    actuator_gainprm[k, 0] = g_i(x_i, t) * phi_k(t)
    actuator_biasprm[k, 0] = g_i(x_i, t) * psi_k(t)

so MuJoCo's affine actuator applies force = g phi ctrl + g psi with ctrl = u (the designed input).

Symbols
-------
phi    loss of effectiveness (paper: 0 < phi <= 1; here any real, so benchmarks can break it)
psi    float (bias) fault, in input units
g      control coefficient of follower i: p_i cos(|x_{i,1}|^2 + |x_{i,2}|^2) (Example A), or
       p_i (cos t + 1.2) (Example B), p_i = (-1)^i 0.1 i; its sign is unknown to the controller

Fault kinds (``FaultSpec.kind``), each restricted to ``actuators`` and to start <= t < end:

=============  ===========================================================================
paper          the paper's piecewise profile (both examples): healthy for t < 3;
               phi = 0.2 sin t + 0.4, psi = (2, 2 cos t) on 3 <= t < 6;
               phi = 0.3 cos t + 0.6, psi = (sin 0.1 t, 3) for t >= 6
constant       phi *= gain, psi += bias
step           the same, meant with ``start`` = t* (abrupt onset)
ramp           phi *= 1 + (gain - 1) r, psi += bias r, r = (t - start)/(end - start) in [0, 1],
               held at r = 1 after ``end``
sinusoid       phi *= gain + amplitude sin(2 pi frequency t + phase), psi += bias
sign_reversal  phi *= -1, psi *= -1 (the control direction flips at t = start)
stuck          phi = 0, psi = bias (actuator frozen at output ``bias``)
dead           phi = 0, psi = 0
intermittent   as ``constant`` during the first ``duty`` fraction of every ``period`` after start
=============  ===========================================================================

Specs compose in the order given. Coefficient kinds (``CoefficientSpec.kind``): ``none`` (g = 1),
``constant`` (g = p_i), ``paper_agents`` (Example A as printed: p_i cos(|x1|^2 + |x2|^2), crosses
zero), ``shifted_agents`` (p_i (cos(|x1|^2 + |x2|^2) + offset), sign fixed), ``paper_arms``
(p_i (cos t + offset), Example B).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ftf_mj.errors import ConfigError

FAULT_KINDS = ("paper", "constant", "step", "ramp", "sinusoid", "sign_reversal", "stuck", "dead",
               "intermittent")
COEFFICIENT_KINDS = ("none", "constant", "paper_agents", "shifted_agents", "paper_arms")


def paper_p(n_followers: int) -> tuple[float, ...]:
    """p_i = (-1)^i 0.1 i, i = 1..N (Section V): -0.1, 0.2, -0.3, 0.4, -0.5, 0.6."""
    return tuple((-1) ** i * 0.1 * i for i in range(1, n_followers + 1))


@dataclass(frozen=True)
class FaultSpec:
    """One fault, declared as data (see the module docstring for the kinds)."""

    kind: str = "paper"
    actuators: tuple[str, ...] = ("all",)  # "all", an agent prefix ("arm3"), or "arm3/tau1"
    start: float = 0.0
    end: float = math.inf
    gain: float = 1.0
    bias: float = 0.0
    amplitude: float = 0.0
    frequency: float = 1.0
    phase: float = 0.0
    period: float = 1.0
    duty: float = 0.5

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise ConfigError(f"unknown fault kind {self.kind!r}; valid kinds: "
                              f"{', '.join(FAULT_KINDS)}")
        if isinstance(self.actuators, str):
            object.__setattr__(self, "actuators", (self.actuators,))
        for name in ("start", "gain", "bias", "amplitude", "frequency", "phase"):
            if not math.isfinite(getattr(self, name)):
                raise ConfigError(f"FaultSpec.{name} must be finite, got {getattr(self, name)!r}")
        if math.isnan(self.end) or self.end <= self.start:
            raise ConfigError(f"FaultSpec.end ({self.end}) must be after start ({self.start})")
        if self.kind == "ramp" and not math.isfinite(self.end):
            raise ConfigError("FaultSpec.end must be finite for a ramp (the ramp's end time)")
        if not (self.period > 0 and math.isfinite(self.period)):
            raise ConfigError(f"FaultSpec.period must be positive, got {self.period!r}")
        if not 0.0 <= self.duty <= 1.0:
            raise ConfigError(f"FaultSpec.duty must lie in [0, 1], got {self.duty!r}")


@dataclass(frozen=True)
class CoefficientSpec:
    """The unknown control coefficient g_i(x, t) of each follower (shared by its actuators)."""

    kind: str = "none"
    p: tuple[float, ...] = ()  # per follower; empty = the paper's (-1)^i 0.1 i
    offset: float = 1.2

    def __post_init__(self) -> None:
        if self.kind not in COEFFICIENT_KINDS:
            raise ConfigError(f"unknown coefficient kind {self.kind!r}; valid kinds: "
                              f"{', '.join(COEFFICIENT_KINDS)}")
        object.__setattr__(self, "p", tuple(float(v) for v in self.p))
        if not all(math.isfinite(v) for v in self.p) or not math.isfinite(self.offset):
            raise ConfigError(f"CoefficientSpec.p and offset must be finite, got {self.p!r}, "
                              f"{self.offset!r}")


@dataclass(frozen=True)
class FaultConfig:
    """Faults of a scenario: ``enabled=False`` keeps g(x, t) but sets phi = 1, psi = 0."""

    enabled: bool = True
    coefficient: CoefficientSpec = field(default_factory=CoefficientSpec)
    faults: tuple[FaultSpec, ...] = (FaultSpec(kind="paper"),)


def _paper_phi_psi(t: float, dim: np.ndarray) -> tuple[float, np.ndarray | float]:
    """The paper's piecewise fault, Eqs. (gfunction)/(ggfunction); ``dim`` = 0/1 per actuator."""
    if t < 3.0:
        return 1.0, 0.0
    if t < 6.0:
        return 0.2 * math.sin(t) + 0.4, np.where(dim == 0, 2.0, 2.0 * math.cos(t))
    return 0.3 * math.cos(t) + 0.6, np.where(dim == 0, math.sin(0.1 * t), 3.0)


def _compile_spec(spec: FaultSpec, dims: np.ndarray) -> Callable[[float, np.ndarray, np.ndarray],
                                                                 None]:
    """Turn one spec into an in-place update of (phi, psi) on its actuators at time t."""
    k = spec.kind

    def active(t: float) -> bool:
        return spec.start <= t < spec.end or (k == "ramp" and t >= spec.end)

    def update(t: float, phi: np.ndarray, psi: np.ndarray, idx: np.ndarray) -> None:
        if not active(t):
            return
        if k == "paper":
            f, b = _paper_phi_psi(t, dims[idx])
            phi[idx] *= f
            psi[idx] += b
        elif k in ("constant", "step"):
            phi[idx] *= spec.gain
            psi[idx] += spec.bias
        elif k == "ramp":
            r = min(1.0, (t - spec.start) / (spec.end - spec.start))
            phi[idx] *= 1.0 + (spec.gain - 1.0) * r
            psi[idx] += spec.bias * r
        elif k == "sinusoid":
            phi[idx] *= spec.gain + spec.amplitude * math.sin(
                2 * math.pi * spec.frequency * t + spec.phase)
            psi[idx] += spec.bias
        elif k == "sign_reversal":
            phi[idx] *= -1.0
            psi[idx] *= -1.0
        elif k == "stuck":
            phi[idx] = 0.0
            psi[idx] = spec.bias
        elif k == "dead":
            phi[idx] = 0.0
            psi[idx] = 0.0
        elif k == "intermittent":
            if ((t - spec.start) % spec.period) < spec.duty * spec.period:
                phi[idx] *= spec.gain
                psi[idx] += spec.bias

    return update


class FaultInjector:
    """Evaluates g, phi, psi per actuator and writes them into the model (one per simulation).

    Args:
        actuator_names: names of the nu actuators in ctrl order (e.g. "arm1/tau1").
        agent_of_actuator: (nu,) 0-based follower index of each actuator.
        dim_of_actuator: (nu,) which component (0 = first input, 1 = second) each actuator drives.
        config: the scenario's FaultConfig.
    """

    def __init__(self, actuator_names: list[str], agent_of_actuator: np.ndarray,
                 dim_of_actuator: np.ndarray, config: FaultConfig):
        self.names = list(actuator_names)
        self.agent = np.asarray(agent_of_actuator, dtype=int)
        self.dim = np.asarray(dim_of_actuator, dtype=int)
        self.config = config
        self.n_followers = int(self.agent.max()) + 1
        coef = config.coefficient
        p = coef.p or paper_p(self.n_followers)
        if len(p) != self.n_followers:
            raise ConfigError(f"faults.coefficient.p has {len(p)} entries but the scene has "
                              f"{self.n_followers} followers")
        self._p = np.asarray(p, dtype=float)
        self._ops = []
        if config.enabled:
            for spec in config.faults:
                self._ops.append((_compile_spec(spec, self.dim), self._select(spec)))
        self._nu = len(self.names)

    def _select(self, spec: FaultSpec) -> np.ndarray:
        chosen = np.zeros(len(self.names), dtype=bool)
        for sel in spec.actuators:
            if sel == "all":
                chosen[:] = True
                continue
            hits = [k for k, n in enumerate(self.names) if n == sel or n.startswith(sel + "/")]
            if not hits:
                raise ConfigError(f"fault on actuator {sel!r}, which does not exist; actuators: "
                                  f"{', '.join(self.names)}")
            chosen[hits] = True
        return np.flatnonzero(chosen)

    def coefficient(self, t: float, position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """g_i(x_i, t) per follower, shape (N,)."""
        kind = self.config.coefficient.kind
        if kind == "none":
            return np.ones(self.n_followers)
        if kind == "constant":
            return self._p.copy()
        if kind == "paper_arms":
            return self._p * (math.cos(t) + self.config.coefficient.offset)
        r2 = np.sum(position * position, axis=-1) + np.sum(velocity * velocity, axis=-1)
        if kind == "paper_agents":
            return self._p * np.cos(r2)
        return self._p * (np.cos(r2) + self.config.coefficient.offset)  # shifted_agents

    def evaluate(self, t: float, position: np.ndarray, velocity: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (gain, bias, g) per actuator at time t for follower states (N, n)."""
        phi = np.ones(self._nu)
        psi = np.zeros(self._nu)
        for update, idx in self._ops:
            update(t, phi, psi, idx)
        g = self.coefficient(t, position, velocity)[self.agent]
        return g * phi, g * psi, g

    def is_faulty(self, t: float) -> np.ndarray:
        """(nu,) True where some fault spec is active at t (for highlighting in viewers)."""
        phi = np.ones(self._nu)
        psi = np.zeros(self._nu)
        for update, idx in self._ops:
            update(t, phi, psi, idx)
        return (phi != 1.0) | (psi != 0.0)

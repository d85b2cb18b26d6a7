"""Plant terms the paper adds outside the actuators (the numpy reference of the passive callback).

Example A (Eq. (SFollower), (disturbanc)): x_{i,2}' gets f_i(x_i)' theta_i + d_i(x_i, t) with
    f_i = [[-sin x^1_{i,1}, x^2_{i,2}], [x^1_{i,2}, -x^2_{i,1}]]   (r x n = 2 x 2)
    theta_i = (0.3 i, 0.5 i)   (the paper prints theta_{i,1} twice; docs/deviations.md)
    d_i = [0.1 sin(x^1_{i,1} + x^2_{i,1}) - 0.3 cos 0.3t,
           0.2 cos(x^1_{i,2} x^2_{i,2}) + 0.5 sin 0.5t]
Example B (Section V-B): -F_i(q, q') + d_i(t) with F = F_v tanh(q') + F_c sgn(q'),
    F_v = I, F_c = [[1, 1], [1, 1]] (kept as printed, docs/deviations.md), and
    d_i(t) = [0.2 sin(pi t/(10 i)) + 0.4 sin(pi t/(20 i)),
              0.4 cos(pi t/(10 i)) + 0.8 cos(pi t/(20 i))].

Inside MuJoCo the compiled twin (``ftf_mj.native.kernels.plant_force``) adds these terms to
``qfrc_passive`` from ``mjcb_passive`` at every integrator stage, so RK4 sees them exactly;
``qfrc_applied`` stays free for the user (e.g. the viewer's mouse perturbations use
``xfrc_applied``).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ftf_mj.errors import ConfigError

_C01, _C02 = np.array(0.1), np.array(0.2)  # d_i's factors as 0-d arrays (cheaper than floats)


def regressor_agents(position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """f_i(x_i), shape (..., N, r=2, n=2), rows = parameters, columns = dimensions.

    Example A's known f_i(x_i) = [[-sin x^1_{i,1}, x^2_{i,2}], [x^1_{i,2}, -x^2_{i,1}]]; the
    drift is f_i^T theta_i (the formation controller's regressor).
    """
    f = np.empty(position.shape[:-1] + (2, 2))
    np.negative(np.sin(position[..., 0]), out=f[..., 0, 0])
    f[..., 0, 1] = velocity[..., 1]
    f[..., 1, 0] = velocity[..., 0]
    np.negative(position[..., 1], out=f[..., 1, 1])
    return f


@dataclass(frozen=True)
class AgentsPlant:
    """Example A's follower drift and disturbance (and the formation offsets Delta_i)."""

    theta: tuple[tuple[float, float], ...] = tuple((0.3 * i, 0.5 * i) for i in range(1, 7))
    drift: bool = True
    disturbance: bool = True
    offsets: tuple[tuple[float, float], ...] = (
        (-1.0, 0.0), (-0.5, math.sqrt(3) / 2), (0.5, math.sqrt(3) / 2), (1.0, 0.0),
        (0.5, -math.sqrt(3) / 2), (-0.5, -math.sqrt(3) / 2))

    def __post_init__(self) -> None:
        object.__setattr__(self, "theta", tuple(tuple(float(v) for v in r) for r in self.theta))
        object.__setattr__(self, "offsets", tuple(tuple(float(v) for v in r)
                                                  for r in self.offsets))
        theta = np.asarray(self.theta, dtype=float).reshape(-1, 2)  # (0, 2) when empty
        object.__setattr__(self, "_minus_theta1", -theta[:, 0])  # -theta_{i,1}, (N,)
        object.__setattr__(self, "_theta1", theta[:, 0].copy())
        object.__setattr__(self, "_theta2", theta[:, 1].copy())  # theta_{i,2}
        if len(self.theta) != len(self.offsets):
            raise ConfigError(f"AgentsPlant.theta has {len(self.theta)} rows but offsets has "
                              f"{len(self.offsets)}: one per follower")

    @property
    def n(self) -> int:
        return len(self.theta)

    def force(self, t: float, position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """(..., N, 2) generalised force on the slides."""
        out = np.zeros(position.shape)
        p1, p2 = position[..., 0], position[..., 1]
        v1, v2 = velocity[..., 0], velocity[..., 1]
        f1, f2 = out[..., 0], out[..., 1]
        if self.drift:  # f^T theta written out (the einsum of regressor_agents, 3x cheaper)
            th1, th2 = self._theta1, self._theta2
            f1 = np.sin(p1) * self._minus_theta1 + v1 * th2  # -sin(p) th = sin(p) (-th)
            f2 = v2 * th1 - p2 * th2
        if self.disturbance:
            f1 = f1 + (_C01 * np.sin(p1 + p2) - 0.3 * math.cos(0.3 * t))
            f2 = f2 + (_C02 * np.cos(v1 * v2) + 0.5 * math.sin(0.5 * t))
        out[..., 0] = f1
        out[..., 1] = f2
        return out


@dataclass(frozen=True)
class ArmsPlant:
    """Example B's joint friction and disturbances, and the task-space scaling (v1, v2)."""

    friction_viscous: tuple[tuple[float, float], tuple[float, float]] = ((1.0, 0.0), (0.0, 1.0))
    friction_coulomb: tuple[tuple[float, float], tuple[float, float]] = ((1.0, 1.0), (1.0, 1.0))
    friction: bool = True
    disturbance: bool = True
    scale: tuple[float, float] = (1.0, 1.0)  # v1, v2 of Eq. (cartesian)

    def __post_init__(self) -> None:
        for name in ("friction_viscous", "friction_coulomb"):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != (2, 2) or not np.all(np.isfinite(a)):
                raise ConfigError(f"ArmsPlant.{name} must be a finite 2x2 matrix")
        if len(self.scale) != 2 or not all(v > 0 and math.isfinite(v) for v in self.scale):
            raise ConfigError(f"ArmsPlant.scale (v1, v2) must be two positive numbers, got "
                              f"{self.scale!r}")
        object.__setattr__(self, "_viscous_t", np.asarray(self.friction_viscous, float).T.copy())
        object.__setattr__(self, "_coulomb_t", np.asarray(self.friction_coulomb, float).T.copy())

    def force(self, t: float, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """(..., N, 2) joint torques -F(q') + d(t)."""
        out = np.zeros(q.shape)
        if self.friction:
            out -= np.tanh(qdot) @ self._viscous_t + np.sign(qdot) @ self._coulomb_t
        if self.disturbance:
            ten_i, twenty_i = _periods(q.shape[-2])
            w1, w2 = math.pi * t / ten_i, math.pi * t / twenty_i
            out[..., 0] += 0.2 * np.sin(w1) + 0.4 * np.sin(w2)
            out[..., 1] += 0.4 * np.cos(w1) + 0.8 * np.cos(w2)
        return out


@functools.lru_cache(maxsize=8)
def _periods(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(10 i, 20 i) for i = 1..N, the divisors of pi t in d_i(t) (read-only, shared)."""
    i = np.arange(1, n + 1, dtype=float)
    out = (10 * i, 20 * i)
    for a in out:
        a.flags.writeable = False
    return out

"""Plant terms the paper adds outside the actuators, applied as ``qfrc_applied`` each step.

Example A (Eq. (SFollower), (disturbanc)): x_{i,2}' gets f_i(x_i)' theta_i + d_i(x_i, t) with
    f_i = [[-sin x^1_{i,1}, x^2_{i,2}], [x^1_{i,2}, -x^2_{i,1}]]   (r x n = 2 x 2)
    theta_i = (0.3 i, 0.5 i)   (ERRATA: the paper prints theta_{i,1} twice)
    d_i = [0.1 sin(x^1_{i,1} + x^2_{i,1}) - 0.3 cos 0.3t, 0.2 cos(x^1_{i,2} x^2_{i,2}) + 0.5 sin 0.5t]
Example B (Section V-B): -F_i(q, q') + d_i(t) with F = F_v tanh(q') + F_c sgn(q'),
    F_v = I, F_c = [[1, 1], [1, 1]] (kept as printed, ERRATA), and
    d_i(t) = [0.2 sin(pi t/(10 i)) + 0.4 sin(pi t/(20 i)), 0.4 cos(pi t/(10 i)) + 0.8 cos(pi t/(20 i))].

``qfrc_applied`` persists in MuJoCo, so the loop overwrites it every step (platform notes §2).
The terms are held over the step (zero-order hold), like ctrl.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ftf_mj.errors import ConfigError


def regressor_agents(position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """f_i(x_i), shape (..., N, r=2, n=2), rows = parameters, columns = dimensions."""
    f = np.empty(position.shape[:-1] + (2, 2))
    f[..., 0, 0] = -np.sin(position[..., 0])
    f[..., 0, 1] = velocity[..., 1]
    f[..., 1, 0] = velocity[..., 0]
    f[..., 1, 1] = -position[..., 1]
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
        object.__setattr__(self, "_theta", np.asarray(self.theta, dtype=float))
        if len(self.theta) != len(self.offsets):
            raise ConfigError(f"AgentsPlant.theta has {len(self.theta)} rows but offsets has "
                              f"{len(self.offsets)}: one per follower")

    @property
    def n(self) -> int:
        return len(self.theta)

    def force(self, t: float, position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """(..., N, 2) generalised force on the slides."""
        out = np.zeros(position.shape)
        if self.drift:  # f^T theta written out (the einsum of regressor_agents, 3x cheaper)
            th = self._theta
            out[..., 0] = -np.sin(position[..., 0]) * th[:, 0] + velocity[..., 0] * th[:, 1]
            out[..., 1] = velocity[..., 1] * th[:, 0] - position[..., 1] * th[:, 1]
        if self.disturbance:
            out[..., 0] += 0.1 * np.sin(position[..., 0] + position[..., 1]) - 0.3 * math.cos(
                0.3 * t)
            out[..., 1] += 0.2 * np.cos(velocity[..., 0] * velocity[..., 1]) + 0.5 * math.sin(
                0.5 * t)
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

    def force(self, t: float, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """(..., N, 2) joint torques -F(q') + d(t)."""
        out = np.zeros(q.shape)
        if self.friction:
            fv = np.asarray(self.friction_viscous)
            fc = np.asarray(self.friction_coulomb)
            out -= np.tanh(qdot) @ fv.T + np.sign(qdot) @ fc.T
        if self.disturbance:
            i = np.arange(1, q.shape[-2] + 1, dtype=float)
            w1, w2 = math.pi * t / (10 * i), math.pi * t / (20 * i)
            out[..., 0] += 0.2 * np.sin(w1) + 0.4 * np.sin(w2)
            out[..., 1] += 0.4 * np.cos(w1) + 0.8 * np.cos(w2)
        return out

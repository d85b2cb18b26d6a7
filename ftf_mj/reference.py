"""The leader (Example A, Eqs. (leaderd)-(leaderinput)) and the desired task trajectory x_d(t)
(Example B, Eq. (Desiredtrajectory)).

Both are "references": a pure state machine with ``initial_state()``, ``output(t, s)`` giving the
leader state stacked as (m, n) = (x_{0,1}, x_{0,2}) and ``step(t, s, dt)``. The leader is never
in MuJoCo's qpos; the scene shows it as a mocap marker.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ftf_mj.errors import ConfigError


@dataclass(frozen=True)
class LeaderConfig:
    """Example A's nonlinear leader x0'' = o_0(x0, u0, t), integrated with classical RK4."""

    position0: tuple[float, float] = (0.0, -2.0)
    velocity0: tuple[float, float] = (1.0, 0.0)
    input_amplitude: float = 0.8  # u_0 = 0.8 (sin t, cos t)

    def __post_init__(self) -> None:
        for name in ("position0", "velocity0"):
            v = getattr(self, name)
            if len(v) != 2 or not all(math.isfinite(float(c)) for c in v):
                raise ConfigError(f"LeaderConfig.{name} must be two finite numbers, got {v!r}")


@dataclass(frozen=True)
class CircleConfig:
    """Example B's circle x_d(t) = center + radius (sin wt, cos wt)."""

    center: tuple[float, float] = (1.2, 1.0)
    radius: float = 0.5
    omega: float = 0.6

    def __post_init__(self) -> None:
        if not (self.radius > 0 and math.isfinite(self.radius)):
            raise ConfigError(f"CircleConfig.radius must be positive, got {self.radius!r}")
        if not math.isfinite(self.omega):
            raise ConfigError(f"CircleConfig.omega must be finite, got {self.omega!r}")


class Leader:
    """x0 = (x_{0,1}, x_{0,2}); x_{0,2}' = o_0 = [0.1 cos(0.1 x^1_{0,1} + x^2_{0,2}) + 0.8 sin t,
    0.2 sin(x^2_{0,1} + 0.2 x^1_{0,2}) + 0.8 cos t]  (leaderinput)."""

    order = 2

    def __init__(self, config: LeaderConfig):
        self.config = config

    def initial_state(self) -> np.ndarray:
        return np.array([self.config.position0, self.config.velocity0], dtype=float)

    def _input(self, t: float) -> tuple[float, float]:
        """u_0(t) = a (sin t, cos t)."""
        a = self.config.input_amplitude
        return a * math.sin(t), a * math.cos(t)

    @staticmethod
    def _accel(u: tuple[float, float], p1: float, p2: float, v1: float, v2: float
               ) -> tuple[float, float]:
        """o_0 for the input u = u_0(t)."""
        return (0.1 * math.cos(0.1 * p1 + v2) + u[0], 0.2 * math.sin(p2 + 0.2 * v1) + u[1])

    def acceleration(self, t: float, s: np.ndarray) -> np.ndarray:
        return np.array(self._accel(self._input(t), s[0, 0], s[0, 1], s[1, 0], s[1, 1]))

    def output(self, t: float, s: np.ndarray) -> np.ndarray:
        return s

    def step(self, t: float, s: np.ndarray, dt: float) -> np.ndarray:
        """Classical RK4 on (position, velocity), scalar arithmetic (it runs every step).

        o_0 is written out at each stage (``_accel``'s formula; function calls would cost
        more than the arithmetic); the input u_0 is shared by the two middle stages.
        """
        (p1, p2), (v1, v2) = s.tolist()
        cos, sin = math.cos, math.sin
        h = dt / 2
        u1, u2 = self._input(t)  # stage 1
        a1 = 0.1 * cos(0.1 * p1 + v2) + u1
        b1 = 0.2 * sin(p2 + 0.2 * v1) + u2
        u1, u2 = self._input(t + h)  # stages 2 and 3
        w1, w2 = v1 + h * a1, v2 + h * b1
        a2 = 0.1 * cos(0.1 * (p1 + h * v1) + w2) + u1
        b2 = 0.2 * sin((p2 + h * v2) + 0.2 * w1) + u2
        y1, y2 = v1 + h * a2, v2 + h * b2
        a3 = 0.1 * cos(0.1 * (p1 + h * w1) + y2) + u1
        b3 = 0.2 * sin((p2 + h * w2) + 0.2 * y1) + u2
        u1, u2 = self._input(t + dt)  # stage 4
        z1, z2 = v1 + dt * a3, v2 + dt * b3
        a4 = 0.1 * cos(0.1 * (p1 + dt * y1) + z2) + u1
        b4 = 0.2 * sin((p2 + dt * y2) + 0.2 * z1) + u2
        return np.array([
            [p1 + dt / 6 * (v1 + 2 * w1 + 2 * y1 + z1), p2 + dt / 6 * (v2 + 2 * w2 + 2 * y2 + z2)],
            [v1 + dt / 6 * (a1 + 2 * a2 + 2 * a3 + a4), v2 + dt / 6 * (b1 + 2 * b2 + 2 * b3 + b4)]])


class Circle:
    """x_d(t) = (1.2 + 0.5 sin 0.6 t, 1.0 + 0.5 cos 0.6 t), exact derivatives."""

    order = 2

    def __init__(self, config: CircleConfig):
        self.config = config

    def initial_state(self) -> np.ndarray:
        return np.zeros(0)

    def closed_path(self, samples: int) -> np.ndarray:
        """(samples, 2) the whole circle (drawn closed: first point = last)."""
        c, r = self.config.center, self.config.radius
        a = np.linspace(0.0, 2 * math.pi, samples)
        return np.asarray(c) + r * np.stack([np.sin(a), np.cos(a)], -1)

    def full(self, t: float) -> np.ndarray:
        """(3, 2): x_d, x_d', x_d''."""
        c, r, w = self.config.center, self.config.radius, self.config.omega
        s, co = math.sin(w * t), math.cos(w * t)
        return np.array([[c[0] + r * s, c[1] + r * co],
                         [r * w * co, -r * w * s],
                         [-r * w * w * s, -r * w * w * co]])

    def output(self, t: float, s: np.ndarray) -> np.ndarray:
        return self.full(t)[:2]

    def acceleration(self, t: float, s: np.ndarray) -> np.ndarray:
        return self.full(t)[2]

    def step(self, t: float, s: np.ndarray, dt: float) -> np.ndarray:
        return s


#: A reference's config dataclass -> its model (``register_reference`` adds one: a domain whose
#: leader is neither Example A's nor Example B's).
REFERENCES: dict[type, type] = {LeaderConfig: Leader, CircleConfig: Circle}


def register_reference(config_type: type, model: type) -> type:
    """Declare ``model(config)`` the reference model of configs of ``config_type`` (it has
    ``order``, ``initial_state``, ``output``, ``acceleration``, ``step`` as ``Leader`` and, if
    its path is known in closed form, ``closed_path(samples)``)."""
    REFERENCES[config_type] = model
    return model


def make_reference(config):
    """The reference model of a scenario's ``reference`` config."""
    model = REFERENCES.get(type(config))
    if model is None:
        raise ConfigError(f"unknown reference config {type(config).__name__} "
                          f"(ftf_mj.reference.register_reference)")
    return model(config)


__all__ = ["REFERENCES", "Circle", "CircleConfig", "Leader", "LeaderConfig", "make_reference",
           "register_reference"]

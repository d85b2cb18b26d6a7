"""Seeded distributions of the scenario generators (the suite's families, the ladder's rungs).

Each has ``draw(rng)`` (one value from a ``numpy.random.Generator``), ``contains(v)`` (the
tests check every draw against the documented range) and ``str`` (the documented form:
``U(a, b)``, ``U{a..b}``, ``+-1``, ``+-U(a, b)`` or the constant).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Uniform:
    lo: float
    hi: float

    def draw(self, rng: np.random.Generator):
        return float(rng.uniform(self.lo, self.hi)) if self.hi > self.lo else float(self.lo)

    def contains(self, v) -> bool:
        return self.lo <= v <= self.hi

    def __str__(self) -> str:
        return f"U({self.lo:g}, {self.hi:g})" if self.hi > self.lo else f"{self.lo:g}"


@dataclass(frozen=True)
class Integers:
    lo: int
    hi: int  # inclusive

    def draw(self, rng: np.random.Generator):
        return int(rng.integers(self.lo, self.hi + 1))

    def contains(self, v) -> bool:
        return float(v).is_integer() and self.lo <= v <= self.hi

    def __str__(self) -> str:
        return f"U{{{self.lo}..{self.hi}}}" if self.hi > self.lo else f"{self.lo}"


@dataclass(frozen=True)
class Sign:
    def draw(self, rng: np.random.Generator):
        return float(rng.choice([-1.0, 1.0]))

    def contains(self, v) -> bool:
        return v in (-1.0, 1.0)

    def __str__(self) -> str:
        return "+-1"


@dataclass(frozen=True)
class Const:
    value: float

    def draw(self, rng: np.random.Generator):
        return self.value

    def contains(self, v) -> bool:
        return v == self.value

    def __str__(self) -> str:
        return f"{self.value:g}"


@dataclass(frozen=True)
class Signed:
    """A magnitude U(lo, hi) with a fair random sign (``signed``) or always positive."""

    lo: float
    hi: float
    signed: bool = True

    def draw(self, rng: np.random.Generator):
        magnitude = float(rng.uniform(self.lo, self.hi))
        return magnitude * float(rng.choice([-1.0, 1.0])) if self.signed else magnitude

    def contains(self, v) -> bool:
        return self.lo <= abs(v) <= self.hi and (self.signed or v > 0)

    def __str__(self) -> str:
        return f"+-U({self.lo:g}, {self.hi:g})" if self.signed else f"U({self.lo:g}, {self.hi:g})"


Dist = Uniform | Integers | Sign | Const | Signed


__all__ = ["Const", "Dist", "Integers", "Sign", "Signed", "Uniform"]

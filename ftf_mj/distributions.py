"""Seeded distributions of every scenario generator: the suite's families, the ladder's rungs
and the campaigns' ``[random]`` tables (one set for all of them).

Each has ``draw(rng)`` (one value from a ``numpy.random.Generator``), ``contains(v)`` (the
tests check every draw against the documented range) and ``str`` (the documented form:
``U(a, b)``, ``U{a..b}``, ``+-1``, ``+-U(a, b)``, ``logU(a, b)``, ``N(m, s)``, a choice or the
constant). ``SpanningTree`` draws a whole graph (a campaign's ``graph = { spanning_tree = ...
}``).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from ftf_mj.config import GraphConfig
from ftf_mj.graph import build_graph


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


@dataclass(frozen=True)
class LogUniform:
    """exp(U(log lo, log hi)), 0 < lo < hi."""

    lo: float
    hi: float

    def draw(self, rng: np.random.Generator):
        return float(math.exp(rng.uniform(math.log(self.lo), math.log(self.hi))))

    def contains(self, v) -> bool:
        return self.lo <= v <= self.hi

    def __str__(self) -> str:
        return f"logU({self.lo:g}, {self.hi:g})"


@dataclass(frozen=True)
class Normal:
    mean: float
    std: float

    def draw(self, rng: np.random.Generator):
        return float(rng.normal(self.mean, self.std))

    def contains(self, v) -> bool:
        return math.isfinite(v)

    def __str__(self) -> str:
        return f"N({self.mean:g}, {self.std:g})"


@dataclass(frozen=True, eq=False)
class Choice:
    """One of ``values`` (any values, e.g. TOML tables), each as likely; a copy."""

    values: tuple

    def draw(self, rng: np.random.Generator):
        return copy.deepcopy(self.values[int(rng.integers(len(self.values)))])

    def contains(self, v) -> bool:
        return v in self.values

    def __str__(self) -> str:
        return "one of " + ", ".join(map(repr, self.values))


@dataclass(frozen=True)
class SpanningTree:
    """A random spanning tree of ``n_followers`` rooted at the leader plus ``extra_edges``
    follower edges (``graph.preset = random`` with a drawn seed), as a custom graph table."""

    extra_edges: int
    n_followers: int

    def draw(self, rng: np.random.Generator):
        graph = build_graph(GraphConfig(preset="random", extra_edges=int(self.extra_edges)),
                            self.n_followers, int(rng.integers(2**31)))
        return {"preset": "custom", "edges": [[j, i] for j, i, _ in graph.edges]}

    def contains(self, v) -> bool:
        return isinstance(v, dict) and v.get("preset") == "custom"

    def __str__(self) -> str:
        return f"spanning tree + {self.extra_edges} edges"


Dist = Uniform | Integers | Sign | Const | Signed | LogUniform | Normal | Choice | SpanningTree


__all__ = ["Choice", "Const", "Dist", "Integers", "LogUniform", "Normal", "Sign", "Signed",
           "SpanningTree", "Uniform"]

"""Errors the benchmark raises on purpose: bad input, and divergence of a run."""

from __future__ import annotations


class ConfigError(ValueError):
    """Bad user input (scenario, override, graph, gain, fault spec). The message names the field."""


class Divergence(RuntimeError):
    """A run left the range where its quantities are finite.

    Attributes name when, where and what: ``t`` (s), ``agent`` (1-based follower index as in the
    paper, or None), ``quantity`` (e.g. "kappa", "ctrl", "qacc") and ``cause`` (one line).
    """

    def __init__(self, cause: str, *, t: float | None = None, agent: int | None = None,
                 quantity: str | None = None):
        self.cause = cause
        self.t = t
        self.agent = agent
        self.quantity = quantity
        where = []
        if t is not None:
            where.append(f"t = {t:.4f} s")
        if agent is not None:
            where.append(f"agent {agent}")
        if quantity is not None:
            where.append(quantity)
        super().__init__(f"diverged at {', '.join(where)}: {cause}" if where else cause)

    def at(self, t: float) -> "Divergence":
        """Return a copy stamped with time ``t`` (controllers don't know the time they fail at)."""
        return Divergence(self.cause, t=t if self.t is None else self.t, agent=self.agent,
                          quantity=self.quantity)

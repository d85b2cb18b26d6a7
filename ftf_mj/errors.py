"""Errors the benchmark raises on purpose: bad input, and divergence of a run."""

from __future__ import annotations


class ConfigError(ValueError):
    """Bad user input (scenario, override, graph, gain, fault spec, output path, run directory).

    The message names the field or file, and is always one line (line breaks in what it quotes,
    e.g. a parser's message, become spaces): the command line prints it as its only output on
    stderr and exits with code 2.
    """

    def __init__(self, message: object = "", *args: object):
        super().__init__(" ".join(line.strip() for line in str(message).splitlines()), *args)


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

"""The follower teams (domains), one file each, and the lookup from a scenario to its domain."""

from __future__ import annotations

from ftf_mj.domains.agents import AGENTS
from ftf_mj.domains.base import Domain
from ftf_mj.domains.manipulators import MANIPULATORS
from ftf_mj.errors import ConfigError

DOMAINS: dict[str, Domain] = {d.name: d for d in (AGENTS, MANIPULATORS)}


def domain_of(scenario_or_kind) -> Domain:
    """The domain of a Scenario (or of a kind name)."""
    kind = scenario_or_kind if isinstance(scenario_or_kind, str) else scenario_or_kind.kind
    try:
        return DOMAINS[kind]
    except KeyError:
        raise ConfigError(f"unknown scenario kind {kind!r}; domains: "
                          f"{', '.join(DOMAINS)}") from None


__all__ = ["DOMAINS", "Domain", "domain_of"]

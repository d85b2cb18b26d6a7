"""The controller registry: one decorator and one mapping (dm_control ``suite`` style).

A controller is registered under a name with the domains it supports and a builder
``(scenario, graph) -> Controller`` per domain::

    @register_controller("mine", domains=(AGENTS,))
    def _build(scenario, graph): return MyController(...)

One name may hold builders for several domains (one decoration per domain, or one builder
for all of them): ``pd`` is the PD baseline on every domain. The alias ``"paper"`` resolves
to the law the scenario's domain declares (``Domain.law``: ``paper-formation`` for Example A,
``paper-taskspace`` for Example B). Nothing looks inside a controller: which domains it runs
on is what it declared here.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from ftf_mj.domains import Domain, domain_names, domain_of
from ftf_mj.errors import ConfigError

#: The name that always means "the scenario domain's own law" (``Domain.law``).
PAPER = "paper"
_ALIASES = {PAPER: "alias: Feng & Hu's law of the scenario's domain"}


@dataclass
class ControllerEntry:
    """A registered name: its builder per domain name and its one-line description."""

    name: str
    description: str
    builders: dict[str, Callable] = field(default_factory=dict)

    @property
    def domains(self) -> tuple[str, ...]:
        return tuple(self.builders)


#: Every registered controller by name, in registration order.
CONTROLLERS: dict[str, ControllerEntry] = {}


def _domain_name(domain: Domain | str) -> str:
    return domain.name if isinstance(domain, Domain) else domain_of(domain).name


def register_controller(name: str, domains: Sequence[Domain | str], description: str = ""):
    """Decorator: register ``fn(scenario, graph) -> Controller`` as ``name`` on ``domains``
    (Domain objects or their names). The first description given for a name is kept (default:
    the builder's docstring's first line)."""
    if name in _ALIASES:
        raise ConfigError(f"controller name {name!r} is reserved (an alias)")
    if not domains:
        raise ConfigError(f"controller {name!r} declares no domain")

    keys = [_domain_name(d) for d in domains]  # unknown domains fail before anything changes

    def deco(fn: Callable) -> Callable:
        doc = (fn.__doc__ or "").strip().splitlines()
        taken = [k for k in keys if k in CONTROLLERS.get(name, ControllerEntry(name, "")).builders]
        if taken:
            raise ConfigError(f"controller {name!r} is registered twice for {taken[0]}")
        entry = CONTROLLERS.setdefault(name, ControllerEntry(
            name, description or (doc[0] if doc else name)))
        for key in keys:
            entry.builders[key] = fn
        return fn

    return deco


def resolve_controller(name: str, domain: Domain | str) -> str:
    """The registered name ``name`` stands for on ``domain`` (aliases resolved)."""
    return domain_of(domain).law if name == PAPER else name


def controller_names(domain: Domain | str | None = None, *, aliases: bool = True) -> list[str]:
    """Names usable on ``domain`` (every name when None): the aliases first (when ``aliases``),
    then the registered controllers that declare it, in registration order."""
    key = None if domain is None else _domain_name(domain)
    names = [n for n, e in CONTROLLERS.items() if key is None or key in e.builders]
    return (list(_ALIASES) if aliases else []) + names


def distinct_controllers(domain: Domain | str) -> list[str]:
    """One name per distinct law usable on ``domain`` (an alias stands in for the law it
    resolves to): what ``compare`` runs by default."""
    laws = {resolve_controller(a, domain) for a in _ALIASES}
    return [n for n in controller_names(domain) if n in _ALIASES or n not in laws]


def describe_controllers() -> dict[str, str]:
    """Name -> one line: what it is and the domains it runs on."""
    out = {}
    for alias, text in _ALIASES.items():
        laws = ", ".join(f"{d}: {resolve_controller(alias, d)}" for d in domain_names())
        out[alias] = f"{text} ({laws})"
    for name, entry in CONTROLLERS.items():
        out[name] = f"{entry.description.rstrip('.')} [{', '.join(entry.domains)}]"
    return out


def make_controller(scenario, graph, name: str | None = None):
    """The controller registered as ``name`` (default ``scenario.controller``; ``"paper"``:
    the domain's law) for the scenario's domain, built for ``graph``."""
    domain = domain_of(scenario)
    wanted = name or scenario.controller
    entry = CONTROLLERS.get(resolve_controller(wanted, domain))
    if entry is None or domain.name not in entry.builders:
        raise ConfigError(f"unknown controller {wanted!r} for {domain.name}; available: "
                          f"{', '.join(controller_names(domain))}")
    return entry.builders[domain.name](scenario, graph)


__all__ = ["CONTROLLERS", "PAPER", "ControllerEntry", "controller_names",
           "describe_controllers", "distinct_controllers", "make_controller",
           "register_controller", "resolve_controller"]

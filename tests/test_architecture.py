"""The architecture's rules, checked on the source: the domains own what differs between the
teams (no scenario-kind literal elsewhere), the two laws have their own registry names and
``paper`` resolves per domain, every domain provides the whole interface (the imports' rules:
tests/test_imports.py; the recipes of docs/architecture.md: tests/test_recipes.py)."""

from __future__ import annotations

import ast
import dataclasses
import pkgutil
from pathlib import Path

import numpy as np
import pytest
from sources import docstring_ids

import ftf_mj.domains
from ftf_mj.config import apply_overrides
from ftf_mj.controllers import (
    CONTROLLERS,
    PAPER,
    controller_names,
    distinct_controllers,
    make_controller,
    register_controller,
    resolve_controller,
)
from ftf_mj.controllers.formation import FormationController
from ftf_mj.controllers.taskspace import TaskSpaceController
from ftf_mj.domains import DOMAINS, Domain, domain_names, domain_of, register_domain
from ftf_mj.errors import ConfigError
from ftf_mj.graph import build_graph
from ftf_mj.scenarios import get_scenario
from ftf_mj.sim.loop import native_law
from ftf_mj.suite import LEVELS
from ftf_mj.viz.figures import FIGURE_SETS

PACKAGE = Path(ftf_mj.domains.__file__).resolve().parents[1]
ROOT = PACKAGE.parent

#: Where a scenario kind may be named: the domains themselves and the presets.
OWNERS = ("ftf_mj/domains/", "ftf_mj/scenarios.py")
#: (file, literal): documented defaults that name a preset.
DOCUMENTED_DEFAULTS = {("ftf_mj/__init__.py", "manipulators")}  # make_model's default preset


def _sources(skip: tuple[str, ...]):
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        if not rel.startswith(skip):
            yield rel, ast.parse(path.read_text(), filename=rel)


def kind_literals(tree: ast.AST, rel: str) -> list[str]:
    """Where ``tree`` names a scenario kind or a domain's actuator in a string (docstrings
    aside), or tests ``is_arms``."""
    names = set(domain_names())
    names |= {inp for d in DOMAINS.values() for inp in d.inputs}
    docs = docstring_ids(tree)
    found = []
    for node in ast.walk(tree):
        if (isinstance(node, ast.Constant) and isinstance(node.value, str)
                and node.value in names and id(node) not in docs
                and (rel, node.value) not in DOCUMENTED_DEFAULTS):
            found.append(f"{rel}:{node.lineno}: {node.value!r}")
        elif isinstance(node, ast.Attribute) and node.attr == "is_arms":
            found.append(f"{rel}:{node.lineno}: .is_arms")
        elif isinstance(node, ast.Name) and node.id == "is_arms":
            found.append(f"{rel}:{node.lineno}: is_arms")
    return found


def test_no_scenario_kind_literal_outside_the_domains():
    found = [hit for rel, tree in _sources(OWNERS)
             for hit in kind_literals(tree, rel)]
    assert not found, "ask the scenario's domain (ftf_mj.domains.domain_of) instead:\n" + \
        "\n".join(found)


def test_the_literal_check_can_fail():
    """The checker flags what it is meant to flag (and leaves docstrings alone)."""
    tree = ast.parse('"""agents"""\nif sc.kind == "agents":\n    x = ("fx", obj.is_arms)\n')
    assert [h.split(": ", 1)[1] for h in kind_literals(tree, "x.py")] == \
        ["'agents'", "'fx'", ".is_arms"]


# -- the registry ---------------------------------------------------------------------------------


@pytest.mark.parametrize("name", domain_names())
def test_paper_resolves_to_the_domains_own_law(name):
    domain = domain_of(name)
    others = [d.law for d in DOMAINS.values() if d is not domain]
    assert resolve_controller(PAPER, domain) == domain.law and domain.law != PAPER
    assert CONTROLLERS[domain.law].domains == (name,)
    sc = apply_overrides(get_scenario(name), ["sim.duration=0.01"])
    graph = build_graph(sc.graph, sc.n_followers, sc.sim.seed)
    law = {"agents": FormationController, "manipulators": TaskSpaceController}.get(name)
    alias, named = make_controller(sc, graph, PAPER), make_controller(sc, graph, domain.law)
    assert type(alias) is type(named) and (law is None or isinstance(named, law))
    names = controller_names(domain)
    assert {PAPER, domain.law} <= set(names)
    if name in BASELINE_DOMAINS:  # the literature baselines exist for the paper's two examples
        assert {"pd", "consensus", "nussbaum-consensus"} <= set(names)
    assert not set(others) & set(names)
    assert distinct_controllers(domain).count(PAPER) == 1 and domain.law not in \
        distinct_controllers(domain)
    for other in others:
        with pytest.raises(ConfigError, match=f"unknown controller '{other}' for {name}"):
            make_controller(sc, graph, other)


#: domains with the PD, consensus and Nussbaum-consensus baselines (the mixed team has none yet)
BASELINE_DOMAINS = ("agents", "manipulators")


def test_only_a_class_that_declares_it_runs_compiled():
    """A compiled law is registered for the exact class whose arithmetic its kernel
    reproduces (``register_native_law``); a subclass that overrides something is run from
    Python unless it is declared again."""
    sc = get_scenario("agents")
    graph = build_graph(sc.graph, sc.n_followers, sc.sim.seed)
    law = make_controller(sc, graph, PAPER)
    assert native_law(sc, law)
    assert not native_law(apply_overrides(sc, ["sim.law=numpy"]), law)

    class Tweaked(FormationController):
        pass

    tweaked = Tweaked.__new__(Tweaked)
    tweaked.__dict__.update(law.__dict__)
    assert not native_law(sc, tweaked)
    assert not native_law(sc, make_controller(sc, graph, "pd"))


def test_the_two_laws_have_distinct_names():
    laws = [d.law for d in DOMAINS.values()]
    assert len(set(laws)) == len(laws) == len(DOMAINS)
    assert {"paper-formation", "paper-taskspace"} <= set(laws)
    for entry in CONTROLLERS.values():  # every controller declares its domains, all known
        assert entry.domains and set(entry.domains) <= set(DOMAINS)


def test_registry_refuses_aliases_and_duplicates():
    with pytest.raises(ConfigError, match="reserved"):
        register_controller(PAPER, domains=domain_names())(lambda sc, g: None)
    with pytest.raises(ConfigError, match="twice"):
        register_controller("pd", domains=domain_names()[:1])(lambda sc, g: None)
    with pytest.raises(ConfigError, match="unknown scenario kind"):
        register_controller("nowhere-law", domains=("nowhere",))(lambda sc, g: None)
    assert "nowhere-law" not in controller_names()


# -- the domains ---------------------------------------------------------------------------------


def test_every_domain_module_registers_one_domain():
    """A domain is one file: the package imports each module, and each registers itself."""
    modules = {m.name for m in pkgutil.iter_modules(ftf_mj.domains.__path__)} - {"base"}
    owners = {d.build_spec.__module__.rsplit(".", 1)[1] for d in DOMAINS.values()}
    assert owners == modules and len(DOMAINS) == len(modules)


@pytest.mark.parametrize("name", domain_names())
def test_every_domain_provides_the_interface(name):
    domain = domain_of(name)
    sc = get_scenario(name)
    n = sc.n_followers
    own = ("native_row", "native_plant")  # a team of parts writes its parts' instead
    parts = ("part_rows", "part_scenarios", "part_mocap")  # only a team of parts has them
    for f in dataclasses.fields(Domain):
        value = getattr(domain, f.name)
        # links None: a point; outputs None: the joints (Domain.output_map)
        optional = f.name in ("links", "outputs") or f.name in (own if domain.parts else parts)
        assert value is not None or optional, f.name
    assert [lv for lv, _ in domain.initial_shift] == list(LEVELS)
    for field, cls in domain.config_types:  # what config.json's sections are read back as
        assert type(getattr(sc, field)) is cls, field
    assert domain.figure_set in FIGURE_SETS
    assert domain.law in CONTROLLERS
    assert domain.frames(sc).shape == (n + 1, 3)
    assert len(domain.actuator_names(n)) == 2 * n == len(set(domain.actuator_names(n)))
    # task -> world: the task components land on the task plane, scaled by 1 / task_scale
    x = np.array([[0.3, -0.7]])
    w = domain.to_world(sc, x, np.zeros(3))
    np.testing.assert_array_equal(w[0, list(domain.task_plane)] * domain.task_scale(sc), x[0])
    if domain.links is not None:
        links = domain.links(sc, np.zeros((n, 2)))  # (N, P, 3): base .. tip of each follower
        assert links.ndim == 3 and links.shape[0] == n and links.shape[2] == 3
        np.testing.assert_array_equal(links[:, 0], domain.frames(sc)[1:])  # from the base
    shifted = domain.shift_initial(sc, 0.01, -0.02)
    assert shifted.initial != sc.initial and dataclasses.replace(
        shifted, initial=sc.initial) == sc
    position, target, follow = domain.viewpoint(n)
    assert len(position) == len(target) == 3 and isinstance(follow, bool)


def test_register_domain_refuses_a_second_one_of_a_name():
    clone = dataclasses.replace(next(iter(DOMAINS.values())))
    with pytest.raises(ConfigError, match="twice"):
        register_domain(clone)
    assert register_domain(DOMAINS[clone.name]) is DOMAINS[clone.name]  # idempotent


# -- the controllers' registry ----------------------------------------------------------------


def test_the_registry_docstring_lists_every_controller():
    """``ftf_mj.controllers``'s table restates the registered names: it must list them all."""
    import re

    import ftf_mj.controllers

    listed = re.findall(r"^``([\w-]+)``\s{2,}", ftf_mj.controllers.__doc__, flags=re.MULTILINE)
    assert listed == controller_names()


# -- one override engine ---------------------------------------------------------------------------


@pytest.mark.parametrize("key, value, message", [
    ("gains.k9", "1", "unknown override key 'gains.k9': FormationGains has no field 'k9'"),
    ("gains.k1", "-1", "FormationGains.k1 must be a finite positive number, got -1.0"),
])
def test_cli_campaign_and_env_give_the_same_error(key, value, message, capsys):
    """One engine (ftf_mj.config): the same bad key or value gives the same one line, whether it
    comes from ``--set``, a campaign's ``[set]`` table or an env's ``overrides``."""
    import gymnasium as gym

    from ftf_mj import run
    from ftf_mj.campaign import plan_campaign

    assert run.main(["agents", "--set", f"{key}={value}", "--quiet"]) == 2
    cli = capsys.readouterr().err.strip().splitlines()[-1]
    with pytest.raises(ConfigError) as campaign:
        plan_campaign({"campaign": {"name": "t", "scenario": "agents", "seed": 1, "samples": 1,
                                    "batch": 1}, "set": {key: float(value)}})
    with pytest.raises(ConfigError) as env:
        gym.make("ftf_mj/Formation-v1", overrides={key: value})
    assert cli == f"error: {message}" + cli.split(message, 1)[1]
    assert str(campaign.value) == "[set] " + cli.removeprefix("error: ")
    assert str(env.value) == cli.removeprefix("error: ")

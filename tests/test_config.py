"""Configuration: frozen presets, overrides by dotted key, JSON round trip."""

import dataclasses
import json

import pytest

from ftf_mj.config import apply_overrides, override, to_dict
from ftf_mj.errors import ConfigError
from ftf_mj.scenarios import SCENARIOS, get_scenario, scenario_from_dict
from ftf_mj.sim.io import _clean, _restore


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_json_round_trip(name):
    sc = get_scenario(name)
    text = json.dumps(_clean(to_dict(sc)))
    assert scenario_from_dict(_restore(json.loads(text))) == sc


def test_presets_are_frozen_and_fresh():
    sc = get_scenario("agents")
    with pytest.raises(dataclasses.FrozenInstanceError):
        sc.sim.dt = 1.0
    assert get_scenario("agents") == sc


def test_override_types():
    sc = apply_overrides(get_scenario("agents"), ["sim.duration=2", "gains.nussbaum=kappa2_cos",
                                                  "faults.enabled=off", "graph.preset=chain"])
    assert sc.sim.duration == 2.0 and isinstance(sc.sim.duration, float)
    assert sc.gains.nussbaum == "kappa2_cos" and sc.faults.enabled is False
    assert sc.graph.preset == "chain"
    sc = override(sc, "graph.edges", "[[0, 1], [1, 2]]")
    assert sc.graph.edges == ((0, 1), (1, 2))


@pytest.mark.parametrize("pair, match", [
    ("sim.seed=1.5", "integer"), ("faults.enabled=maybe", "boolean"), ("sim", "key=value"),
    ("sim=3", "is a group"), ("nosuch.x=1", "unknown override key 'nosuch"),
])
def test_override_errors(pair, match):
    with pytest.raises(ConfigError, match=match):
        apply_overrides(get_scenario("agents"), [pair])


def test_graph_faults_override():
    sc = apply_overrides(get_scenario("agents"), [
        'graph.faults=[{"kind":"link_loss","edge":[1,2],"start":5,"end":8}]',
        "graph.faults[0].start=4"])
    (fault,) = sc.graph.faults
    assert (fault.kind, fault.edge, fault.start, fault.end) == ("link_loss", (1, 2), 4.0, 8.0)
    with pytest.raises(ConfigError, match="GraphConfig.faults: unknown kind"):
        apply_overrides(sc, ['graph.faults=[{"kind":"jam"}]'])
    with pytest.raises(ConfigError, match="expected a list of tables of LinkFault"):
        apply_overrides(sc, ["graph.faults=3"])

"""What an env's episode is made of: the scenario resolved from the env's arguments, and the
per-episode draws from the reset seed (faults, graph, initial state).

``resolve_env_scenario`` turns a preset name (or a ``Scenario``) plus dotted-key overrides and
``duration``/``dt`` into a validated ``Scenario``, through the config's one override engine.
``draw_scenario`` and ``draw_initial_state`` are the v1 randomisation (``randomize`` parts,
``RANDOMIZE_PARTS``; the ladder's rung draw is ``ftf_mj.families.draw_scenario``), both from
the env's generator, so the same seed gives the same episode.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from ftf_mj.config import Scenario, override, set_fields
from ftf_mj.errors import ConfigError
from ftf_mj.faults import FaultSpec
from ftf_mj.native.estimate import ESTIMATE_SIZE
from ftf_mj.scenarios import get_scenario

#: What ``randomize`` may draw (``True`` = all of them).
RANDOMIZE_PARTS = ("initial", "faults", "graph")
#: Ranges of the randomised draws (uniform unless stated); the initial-state noise is the
#: domain's (``ftf_mj.envs.tasks.TaskDefaults``).
COEFFICIENT_RANGE = (0.1, 0.6)  # |p_i| of g_i, sign drawn fair
FAULT_GAIN_RANGE = (0.2, 1.0)  # extra step fault: phi multiplier on one follower
FAULT_BIAS = 2.0  # extra step fault: psi offset in [-FAULT_BIAS, FAULT_BIAS] (input units)
MAX_EXTRA_EDGES = 3  # random graph: 0..3 extra follower -> follower edges
RESET_OPTIONS = ("randomize", "qpos", "qvel")


def as_parts(value: Any, name: str, valid: tuple[str, ...] = RANDOMIZE_PARTS
             ) -> tuple[str, ...]:
    """``randomize`` (a bool, a part or parts) as the tuple of parts, in ``valid``'s order."""
    if value is True:
        return valid
    if value is False or value is None:
        return ()
    if isinstance(value, str):
        value = (value,)
    try:
        parts = tuple(value)
    except TypeError:
        raise ConfigError(f"{name} must be a bool or a list of {', '.join(valid)}, "
                          f"got {value!r}") from None
    bad = [p for p in parts if p not in valid]
    if bad:
        raise ConfigError(f"{name}: unknown part(s) {', '.join(map(repr, bad))}; valid parts: "
                          f"{', '.join(valid)}")
    return tuple(p for p in valid if p in parts)


def resolve_env_scenario(scenario: str | Scenario, overrides: Mapping[str, Any] | None,
                         duration: float | None, dt: float | None) -> Scenario:
    """Preset (by name) + dotted-key ``overrides`` + ``duration``/``dt`` -> a validated Scenario."""
    sc = get_scenario(scenario) if isinstance(scenario, str) else scenario
    if not isinstance(sc, Scenario):
        raise ConfigError(f"scenario must be a preset name or a Scenario, got {scenario!r}")
    overrides = {} if overrides is None else overrides
    if not isinstance(overrides, Mapping):
        raise ConfigError(f"overrides must be a dict of dotted keys, e.g. {{'gains.k2': 40}}, "
                          f"got {overrides!r}")
    for kwarg, key, value in (("duration", "sim.duration", duration), ("dt", "sim.dt", dt)):
        if value is not None and key in overrides:
            raise ConfigError(f"give either {kwarg}= or overrides['{key}'], not both")
    # One call of the config's override engine: the dotted keys grouped by their first
    # component, so fields validated together (graph.preset = "custom" with graph.edges) are
    # set together (``set_fields``), in any order.
    tables: dict[str, Any] = {}
    for key, value in overrides.items():
        if not isinstance(key, str):
            raise ConfigError(f"override keys must be dotted strings, got {key!r}")
        head, dot, rest = key.partition(".")
        if not dot:  # a whole field (e.g. "controller", or "gains" as a table)
            if head in tables:
                raise ConfigError(f"give either overrides[{head!r}] or its dotted keys, not both")
            tables[head] = value
        elif not isinstance(tables.setdefault(head, {}), dict) or head in overrides:
            raise ConfigError(f"give either overrides[{head!r}] or its dotted keys, not both")
        else:
            tables[head][rest] = value
    # dt first: the duration check (dt <= duration) then holds for short episodes
    if dt is not None:
        sc = override(sc, "sim.dt", float(dt))
    for head, table in tables.items():  # a string is read as the field's type, as --set
        if isinstance(table, dict) and dataclasses.is_dataclass(getattr(sc, head, None)):
            sc = override(sc, head, set_fields(getattr(sc, head), table, f"{head}.", text=True),
                          text=False)
        else:
            sc = set_fields(sc, {head: table}, text=True)
    if duration is not None:
        sc = override(sc, "sim.duration", float(duration))
    return sc


def faults_off(sc: Scenario) -> Scenario:
    """The scenario with healthy actuators: g_i = 1, phi = 1, psi = 0 (the nominal plant)."""
    coefficient = dataclasses.replace(sc.faults.coefficient, kind="none")
    return dataclasses.replace(sc, faults=dataclasses.replace(
        sc.faults, enabled=False, coefficient=coefficient))


def draw_scenario(sc: Scenario, parts: tuple[str, ...], rng: np.random.Generator, domain,
                  n: int) -> Scenario:
    """The episode's scenario: ``sc`` with the drawn "faults" (random coefficients and a step
    fault on one follower) and "graph" (a random leader-rooted digraph)."""
    if "faults" in parts:
        p = rng.uniform(*COEFFICIENT_RANGE, n) * rng.choice([-1.0, 1.0], n)
        who = int(rng.integers(1, n + 1))
        prefix = f"{domain.prefix}{who}"
        step = FaultSpec(kind="step", actuators=(prefix,),
                         start=float(rng.uniform(0.0, sc.sim.duration)),
                         gain=float(rng.uniform(*FAULT_GAIN_RANGE)),
                         bias=float(rng.uniform(-FAULT_BIAS, FAULT_BIAS)))
        coefficient = sc.faults.coefficient
        if coefficient.kind in ("none",):  # faults="off": random constant coefficients
            coefficient = dataclasses.replace(coefficient, kind="constant")
        coefficient = dataclasses.replace(coefficient, p=tuple(p.tolist()))
        sc = dataclasses.replace(sc, faults=dataclasses.replace(
            sc.faults, enabled=True, coefficient=coefficient,
            faults=tuple(sc.faults.faults) + (step,)))
    if "graph" in parts:
        extra = int(rng.integers(0, MAX_EXTRA_EDGES + 1))
        graph = dataclasses.replace(sc.graph, preset="random", extra_edges=extra)
        sim = dataclasses.replace(sc.sim, seed=int(rng.integers(0, 2 ** 31 - 1)))
        sc = dataclasses.replace(sc, graph=graph, sim=sim)
    return sc


def draw_initial_state(q0: np.ndarray, v0: np.ndarray, parts: tuple[str, ...], options: dict,
                       rng: np.random.Generator, task, n: int
                       ) -> tuple[np.ndarray, np.ndarray]:
    """The episode's (N, 2) joint positions and velocities: the scenario's ``q0``, ``v0`` plus
    the task's noise ("initial"), or the reset options ``qpos`` / ``qvel``."""
    q0, v0 = np.array(q0, dtype=float), np.array(v0, dtype=float)
    if "initial" in parts:
        dq, dv = task.position_noise, task.velocity_noise
        base = q0
        for _ in range(100):  # keep away from the singular stretched/folded arm
            q0 = base + rng.uniform(-dq, dq, (n, 2))
            if not task.avoid_singular or np.all(np.abs(np.sin(q0[:, 1])) > 0.05):
                break
        v0 = v0 + rng.uniform(-dv, dv, (n, 2))
    for key, default in (("qpos", q0), ("qvel", v0)):
        if key in options:
            value = real_array(options[key], (n, 2), f"options['{key}']")
            if not np.all(np.isfinite(value)):
                raise ConfigError(f"options['{key}'] must be a finite ({n}, 2) array")
            if key == "qpos":
                q0 = value
            else:
                v0 = value
    return q0, v0


def real_array(value, shape: tuple[int, ...], what: str) -> np.ndarray:
    """``value`` as a float64 array of exactly ``shape``; ConfigError for another shape (never
    reshaped: (2, 6) is not (6, 2)) or a dtype that is not a real number (bool, complex,
    object, text)."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:  # ragged lists, objects numpy cannot stack
        raise ConfigError(f"{what} must be an array of shape {shape}: {exc}") from None
    if arr.dtype.kind not in "fiu":
        raise ConfigError(f"{what} must hold real numbers, got dtype {arr.dtype}")
    if arr.shape != shape:
        raise ConfigError(f"{what} must have shape {shape}, got {arr.shape}")
    return arr.astype(float)


# -- the start of an episode ---------------------------------------------------------------------


def begin_episode(env, seed: int | None, options: dict | None) -> None:
    """A reset but for its observation: the episode's draws, the simulation at t = 0 (the
    law's and the estimator's initial states), this member's rows cleared."""
    if env._phase == "closed":
        raise RuntimeError(f"{type(env).__name__} is closed; make a new env")
    gym.Env.reset(env, seed=seed)
    if options is not None and not isinstance(options, Mapping):
        raise ConfigError(f"reset options must be a dict, got {type(options).__name__}")
    options = {} if options is None else dict(options)
    unknown = sorted(set(options) - set(RESET_OPTIONS), key=repr)
    if unknown:
        raise ConfigError(f"unknown reset option(s) {', '.join(map(repr, unknown))}; valid "
                          f"options: {', '.join(RESET_OPTIONS)}")
    parts = as_parts(options.get("randomize", env.randomize), "options['randomize']",
                     env.RANDOMIZE_PARTS)
    sc = env._draw_scenario(parts)
    core, k = env._core, env._k
    if sc != env.scenario or env.simulation.scenario != sc:
        env._close_renderer()
        env.scenario = sc
        env.simulation = env._make_simulation(sc)
        env._set_graph(env.simulation.graph)
        core.attach(k)
    qpos, qvel = env._initial_state(parts, options)
    sim = env.simulation
    sim.reset(qpos, qvel)
    if sim.law is not None:
        reset_law_state(env)
    env._phase = "running"
    env._divergence = None
    core.X[k] = 0.0
    core.steps[k] = 0
    core.ret[k] = 0.0
    o = sim.observe()  # the estimate starts at the followers' own (z_i, v_i)
    z = np.asarray(o.position) - env._offset_arr
    xhat0 = np.stack([z, np.asarray(o.velocity)], axis=-2)
    if env.estimator == "sampled":
        env._sampled_state = env._estimator.initial_state(xhat0)
        core.xhat4[k] = env._sampled_state["xhat"]
    else:
        for i, a in enumerate(sim.native.estimate_adr):
            sim.data.act[a:a + ESTIMATE_SIZE] = 0.0
            sim.data.act[a:a + 4] = xhat0[i].ravel()


def first_result(env):
    """The reset's (observation, info), once the core observed it."""
    core, k = env._core, env._k
    d = env.dict_observation()
    info = {"time": float(core.time[k, 0]), "tracking_error": core.e[k].copy(),
            "velocity_error": core.ev[k].copy(), "leader": core.leader[k].reshape(2, 2).copy(),
            # the episode's graph in fixed shapes (a random graph's edge count varies, and
            # Gymnasium's vector envs batch infos by shape)
            "graph_adjacency": d["adjacency"].astype(float),
            "graph_pinning": d["pinning"].astype(float)}
    return env._observation(), info


def reset_law_state(env) -> None:
    """The native law's state computed from the (possibly randomised) t = 0 observation,
    as ``Simulation`` does for its keyframe."""
    sim = env.simulation
    state = sim.law.initial_state(sim.observe())
    block = sim.native.pack_state(state)
    size = sim.native.state_size
    for i, adr in enumerate(sim.native.act_adr):
        sim.data.act[adr:adr + size] = block[i]
    mujoco.mj_forward(sim.model, sim.data)


__all__ = ["COEFFICIENT_RANGE", "FAULT_BIAS", "FAULT_GAIN_RANGE", "MAX_EXTRA_EDGES",
           "RANDOMIZE_PARTS", "RESET_OPTIONS", "as_parts", "draw_initial_state", "draw_scenario",
           "begin_episode", "faults_off", "first_result", "real_array",
           "reset_law_state", "resolve_env_scenario"]

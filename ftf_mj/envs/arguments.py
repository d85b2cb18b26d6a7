"""The env's arguments checked, and the defaults that depend on the scenario resolved.

``check_arguments`` is ``FtfEnvBase.__init__``'s validation (every argument, in one place:
unknown values are errors that name the valid ones); it returns the episode's base scenario
(the preset with the overrides, the task's duration and ``faults``), its domain, its task
numbers (``ftf_mj.envs.tasks``) and the action bound.
"""

from __future__ import annotations

import math

import numpy as np

from ftf_mj.config import override
from ftf_mj.controllers.compiled import native_law_names
from ftf_mj.controllers.registry import PAPER
from ftf_mj.domains import domain_of
from ftf_mj.envs.episodes import faults_off, resolve_env_scenario
from ftf_mj.envs.observation import OBSERVATIONS
from ftf_mj.envs.tasks import task_defaults
from ftf_mj.errors import ConfigError

FAULT_MODES = ("paper", "off")
#: where the env's distributed estimator runs: "sampled" (v1): explicit-Euler sub-steps in numpy
#: between env steps, the broadcasts held; "integrated" (v2): inside the physics, integrated
#: with the plant (``ftf_mj.native.estimate``)
ESTIMATORS = ("sampled", "integrated")


def check_arguments(cls, scenario, overrides, duration, dt, frame_skip, faults, controller,
                    observation, reward, estimator, tracking_scale, success_tolerance,
                    tracking_weight, velocity_weight, control_weight, divergence_penalty,
                    effort_weight, action_bound, observation_dtype, render_mode, camera, width,
                    height):
    """(scenario, domain, task numbers, action bound) of an env of class ``cls``, or a
    ConfigError naming the first bad argument."""
    scenario = cls.DEFAULT_SCENARIO if scenario is None else scenario
    if scenario is None:
        raise ConfigError("scenario is required (a preset name such as 'agents')")
    sc = resolve_env_scenario(scenario, overrides, duration, dt)
    domain = domain_of(sc)
    task = task_defaults(domain)
    if duration is None and not cls._legacy_duration() \
            and "sim.duration" not in (overrides or {}):
        sc = override(sc, "sim.duration", task.duration)
    if cls.DOMAIN is not None and domain != cls.DOMAIN:
        raise ConfigError(f"scenario {sc.name!r} is of kind {sc.kind!r}, but "
                          f"{cls.__name__} needs kind {cls.DOMAIN.name!r}")
    if not isinstance(frame_skip, (int, np.integer)) or isinstance(frame_skip, bool) \
            or frame_skip < 1:
        raise ConfigError(f"frame_skip must be an integer >= 1, got {frame_skip!r}")
    if frame_skip > sc.sim.n_steps:  # one env step would be longer than the episode
        raise ConfigError(f"frame_skip = {frame_skip} physics steps of dt = {sc.sim.dt:g} s "
                          f"is longer than the episode ({sc.sim.duration:g} s, "
                          f"{sc.sim.n_steps} steps)")
    if faults not in FAULT_MODES:
        raise ConfigError(f"faults must be one of {', '.join(FAULT_MODES)} (random faults: "
                          f"randomize=['initial', 'faults']), got {faults!r}")
    if controller not in (names := [None, PAPER] + native_law_names(domain)):
        raise ConfigError(f"controller must be one of {', '.join(map(repr, names))} (the "
                          f"laws compiled into the physics; PD and consensus act through "
                          f"ftf_mj.controllers.policies at the control period), got "
                          f"{controller!r}")
    if observation not in OBSERVATIONS:
        raise ConfigError(f"observation must be 'flat' or 'dict', got {observation!r}")
    if reward not in cls.REWARDS:
        raise ConfigError(f"reward must be one of {', '.join(map(repr, cls.REWARDS))}, got "
                          f"{reward!r}")
    if estimator not in ESTIMATORS:
        raise ConfigError(f"estimator must be one of {', '.join(map(repr, ESTIMATORS))}, got "
                          f"{estimator!r}")
    for name, value in (("tracking_weight", tracking_weight),
                        ("velocity_weight", velocity_weight),
                        ("control_weight", control_weight),
                        ("divergence_penalty", divergence_penalty),
                        ("effort_weight", effort_weight)):
        if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
            raise ConfigError(f"{name} must be a finite number >= 0, got {value!r}")
    for name, value in (("tracking_scale", tracking_scale),
                        ("success_tolerance", success_tolerance)):
        if value is not None and not (isinstance(value, (int, float))
                                      and math.isfinite(value) and value > 0):
            raise ConfigError(f"{name} must be a finite positive number or None, got "
                              f"{value!r}")
    bound = task.action_bound if action_bound is None else action_bound
    if not isinstance(bound, (int, float)) or not (math.isfinite(bound) and bound > 0):
        raise ConfigError(f"action_bound must be a finite positive number, got "
                          f"{action_bound!r}")
    if observation_dtype not in ("float32", "float64"):
        raise ConfigError(f"observation_dtype must be 'float32' or 'float64', got "
                          f"{observation_dtype!r}")
    if render_mode is not None and render_mode not in cls.metadata["render_modes"]:
        raise ConfigError(f"render_mode must be None or one of "
                          f"{cls.metadata['render_modes']}, got {render_mode!r}")
    if camera is not None and not isinstance(camera, str):
        raise ConfigError(f"camera must be None or a camera name, got {camera!r}")
    for name, value, limit in (("width", width, 1920), ("height", height, 1080)):
        if not isinstance(value, (int, np.integer)) or not 1 <= value <= limit:
            raise ConfigError(f"{name} must be an integer in 1..{limit}, got {value!r}")
    if faults == "off":
        sc = faults_off(sc)
    return sc, domain, task, float(bound)


__all__ = ["ESTIMATORS", "FAULT_MODES", "check_arguments"]

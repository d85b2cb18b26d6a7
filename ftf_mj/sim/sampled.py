"""A Python controller sampled at a control period: the one explicit-Euler step of the states a
Python loop advances (``integrate``) and the driver ``rollout`` and the envs'
``ControllerPolicy`` share (``Sampled``)."""

from __future__ import annotations

import numpy as np

from ftf_mj.controllers.base import Controller, Observation, State


def integrate(state: State, dstate: State, h: float) -> State:
    """One explicit-Euler step of h: ``state[key] + h * dstate[key]`` for every key of
    ``dstate`` (the others as they are), as a new dict. The one integrator of the states a
    Python loop advances: a sampled controller's (``Sampled``), the v1 env's estimator."""
    return {key: (value + h * dstate[key] if key in dstate else value)
            for key, value in state.items()}


class Sampled:
    """A Python controller sampled at a control period: its input held between samples, its
    state advanced by explicit Euler (``integrate``). The loop of ``rollout`` and of the envs'
    ``ControllerPolicy``::

        sampled.start(obs)          # the controller's initial state
        u = sampled(obs)            # at a sample: u, the state's derivative and signals
        ...                         # the plant runs for h with u held
        sampled.advance(h)          # state += h * dstate

    ``state`` is the state at the last sample (advanced once ``advance`` ran), ``signals``
    the controller's diagnostics there."""

    def __init__(self, controller: Controller):
        self.controller = controller
        self.state: State = {}
        self.signals: State = {}
        self._dstate: State | None = None

    def start(self, obs: Observation) -> State:
        self.state, self._dstate = self.controller.initial_state(obs), None
        return self.state

    def __call__(self, obs: Observation) -> np.ndarray:
        u, self._dstate, self.signals = self.controller(obs, self.state)
        return u

    def advance(self, h: float) -> None:
        """The state over the h the input was held (nothing before the first sample)."""
        if self._dstate is not None:
            self.state, self._dstate = integrate(self.state, self._dstate, h), None


__all__ = ["Sampled", "integrate"]

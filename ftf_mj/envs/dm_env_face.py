"""dm_env face: a scenario as a ``dm_env.Environment``, on the Gymnasium env's core.

``dm_environment(scenario, seed=0, **kwargs)`` (a preset name; kwargs as ``FtfEnvBase``). The
observation is the Gymnasium env's (``observation_spec()`` mirrors its flat ``Box`` as a
``specs.BoundedArray``, or the ``Box`` es of ``observation="dict"`` as ``specs.Array``),
the action spec is a ``BoundedArray`` (N, 2) float32 of the same bounds,
the reward is the same float64 scalar. Episode ends map as dm_env prescribes: divergence
(``terminated``) -> ``termination`` with discount 0, the time limit (``truncated``) ->
``truncation`` with discount 1. ``step`` on a fresh environment or after a LAST step starts a
new episode (and ignores its action). ``seed`` seeds the first reset; later resets continue
the same random stream, so two faces built with the same seed run the same episodes.
"""

from __future__ import annotations

import dm_env
import numpy as np
from dm_env import specs

from ftf_mj.domains.agents import AGENTS
from ftf_mj.envs.gym_env import FtfEnvBase, make_env


class FtfDmEnv(dm_env.Environment):
    """``dm_env.Environment`` around ``FtfEnvBase`` (see the module docstring)."""

    def __init__(self, scenario: str = AGENTS.name, *, seed: int | None = None, **kwargs):
        self.env: FtfEnvBase = make_env(scenario, **kwargs)
        self._seed = seed
        self._seeded = False
        self._reset_next = True
        space = self.env.observation_space
        if hasattr(space, "spaces"):
            self._observation_spec = {
                key: specs.Array(sub.shape, sub.dtype, name=key)
                for key, sub in space.spaces.items()}
        else:
            self._observation_spec = specs.BoundedArray(space.shape, space.dtype, space.low,
                                                        space.high, name="observation")
        box = self.env.action_space
        self._action_spec = specs.BoundedArray(box.shape, box.dtype, box.low, box.high,
                                               name="u")

    def reset(self) -> dm_env.TimeStep:
        seed = None if self._seeded else self._seed
        self._seeded = True
        obs, _ = self.env.reset(seed=seed)
        self._reset_next = False
        return dm_env.restart(obs)

    def step(self, action) -> dm_env.TimeStep:
        if self._reset_next:
            return self.reset()
        obs, reward, terminated, truncated, _ = self.env.step(np.asarray(action))
        if terminated:
            self._reset_next = True
            return dm_env.termination(float(reward), obs)
        if truncated:
            self._reset_next = True
            return dm_env.truncation(float(reward), obs)
        return dm_env.transition(float(reward), obs)

    def observation_spec(self):
        return self._observation_spec

    def action_spec(self):
        return self._action_spec

    def close(self) -> None:
        self.env.close()


def dm_environment(scenario_name: str = AGENTS.name, **kwargs) -> FtfDmEnv:
    """The dm_env.Environment of a scenario (``seed=`` and the Gymnasium env's kwargs)."""
    return FtfDmEnv(scenario_name, **kwargs)


__all__ = ["FtfDmEnv", "dm_environment"]

"""The v0 tasks, kept as registered: ``ftf_mj/Formation-v0``, ``ftf_mj/Manipulators-v0``.

v0 is the v1 class with v0's defaults (``V0_DEFAULTS``: the scenario's dt and duration, one
physics step per env step, the dictionary observation, the "cost" reward, raw inputs, no
randomisation); ``FtfEnvBase``'s Version History says what changed since.
"""

from __future__ import annotations

from ftf_mj.envs.gym_env import FormationEnv, ManipulatorsEnv

#: The v0 defaults (``FtfEnvBase`` Version History).
V0_DEFAULTS = {"dt": None, "frame_skip": 1, "randomize": False, "observation": "dict",
               "reward": "cost", "normalize_actions": False, "camera": "overview"}


class _V0:
    """Mixin: the v0 defaults; ``duration=None`` is the scenario's own duration."""

    def __init__(self, scenario=None, **kwargs):
        merged = {**V0_DEFAULTS, **kwargs}
        super().__init__(scenario, **merged)
        self._init_args = (scenario, kwargs)

    @classmethod
    def _legacy_duration(cls) -> bool:
        return True


class FormationEnvV0(_V0, FormationEnv):
    """``ftf_mj/Formation-v0`` (legacy defaults, see Version History)."""


class ManipulatorsEnvV0(_V0, ManipulatorsEnv):
    """``ftf_mj/Manipulators-v0`` (legacy defaults, see Version History)."""


__all__ = ["V0_DEFAULTS", "FormationEnvV0", "ManipulatorsEnvV0"]

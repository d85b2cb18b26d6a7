"""Shared fixtures: short versions of the presets (the default suite stays fast)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

try:  # the rl extra: load torch's compiler stack (and triton, where torch brings it) before
    # any test renders. Mesa's EGL loads its own LLVM, and importing triton after it segfaults
    # the process (measured with torch 2.14 from PyPI); before it, both coexist.
    import torch._dynamo  # noqa: F401
except ImportError:
    pass

import pytest  # noqa: E402

from ftf_mj.config import apply_overrides  # noqa: E402
from ftf_mj.scenarios import get_scenario  # noqa: E402


def short(name: str, duration: float = 0.5, *sets: str):
    """A preset shortened to ``duration`` seconds (plus extra ``key=value`` overrides)."""
    return apply_overrides(get_scenario(name), [f"sim.duration={duration}", *sets])


@pytest.fixture
def short_scenario():
    return short

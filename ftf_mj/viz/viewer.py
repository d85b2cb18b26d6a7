"""MuJoCo's interactive viewer on a scenario, with the paper's law running inside the physics.

The law is the model's own engine plugin, so the viewer's own ``mj_step`` loop runs the closed
loop as it is: double-click an arm or a point mass, Ctrl + right-drag to push it, and watch the
estimator and the Nussbaum controller bring it back. Backspace (the viewer's reset,
``mj_resetData``) restarts at the keyframe ``initial``: the plugin's reset restores it.
"""

from __future__ import annotations

import time

import mujoco
import mujoco.viewer

import ftf_mj
from ftf_mj.config import Scenario


def launch(scenario: Scenario) -> None:
    """Open the interactive viewer (blocks until the window is closed). The process should
    end with ``os._exit`` afterwards: the viewer's GL thread can crash or hang at interpreter
    teardown (seen under Xvfb)."""
    model, data = ftf_mj.make_model(scenario)
    mujoco.viewer.launch(model, data)


def run_passive(scenario: Scenario, seconds: float) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The viewer in passive mode for ``seconds`` of wall time, stepping in real time (for
    scripts and tests); returns the model and data it ran."""
    model, data = ftf_mj.make_model(scenario)
    with mujoco.viewer.launch_passive(model, data) as viewer:
        start = time.perf_counter()
        while viewer.is_running() and time.perf_counter() - start < seconds:
            target = time.perf_counter() - start
            while data.time < target:
                mujoco.mj_step(model, data)
            viewer.sync()
    return model, data


__all__ = ["launch", "run_passive"]

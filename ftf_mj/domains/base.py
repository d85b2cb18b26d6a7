"""What a domain is: the one place where the point-mass team and the arm team differ.

A domain owns its scene builder and element names, its actuator layout, its readouts (the
followers' output: positions, or task-space tip positions), its error against the leader, the
metric window and tolerance, and its compiled law (a kernel code of ``ftf_mj.native``). The
runner, the metrics, the envs and the viz ask the scenario's domain (``ftf_mj.domains.
domain_of``) and never test a kind string. Adding a domain is one file here plus a scenario.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np


@dataclass(frozen=True)
class Domain:
    """One kind of follower team (see the module docstring)."""

    name: str  # the scenario kind, e.g. "agents"
    prefix: str  # element prefix of follower i: f"{prefix}{i}/..."
    joints: tuple[str, str]  # the follower's joints, in input order
    inputs: tuple[str, str]  # the follower's actuators (its inputs u_i), in order
    input_labels: tuple[str, str]  # for plots and recordings
    input_unit: str  # "N" / "N m"
    error_unit: str  # unit of the tracking error ("" for the formation's dimensionless units)
    native_code: int  # the compiled law's domain code (ftf_mj.native.layout)
    metric_window: float  # seconds at the end of a run over which RMS errors are taken
    tracking_tol: float  # RMS error below which a run counts as converged
    joint_observation: bool  # whether the output differs from the joints (record q, qdot)
    scene_fields: tuple[str, ...]  # scenario fields compiled into the scene beyond the common
    build_spec: Callable  # (scenario) -> mujoco.MjSpec
    locate: Callable  # (model, n) -> (tip_site (N,), base (N, 3), mocap (K,))
    offsets: Callable  # (scenario) -> (N, 2) formation offsets Delta_i (zeros: none)
    initial_state: Callable  # (scenario) -> (N, 2) joint positions, (N, 2) velocities at t = 0

    def element(self, i: int, name: str) -> str:
        """Name of element ``name`` of follower i (0-based), e.g. "arm3/tau1"."""
        return f"{self.prefix}{i + 1}/{name}"

    def position_error(self, scenario, position: np.ndarray, leader_position: np.ndarray
                       ) -> np.ndarray:
        """y_i - y_0 - Delta_i (agents) or x_i - x_d (arms), (..., N, 2)."""
        return position - leader_position[..., None, :] - self.offsets(scenario)


def scene_model(domain: Domain, scenario) -> mujoco.MjModel:
    """The domain's scene for ``scenario``, compiled."""
    return domain.build_spec(scenario).compile()

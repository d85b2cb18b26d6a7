"""Bring your own compiled law: one file, registered from outside the package, run by mj_step.

    python examples/native_controller.py          # mj_step, the CLI, compare, the leaderboard
    python -m ftf_mj.run agents --import examples/native_controller.py --controller native-pd
    python -m ftf_mj.run compare agents --import examples/native_controller.py
    python -m ftf_mj.leaderboard --import examples/native_controller.py --policies native-pd

``NativePD`` is a PD law for the point masses (Example A) that assumes the nominal control
direction (g phi > 0) and tracks the paper's distributed estimate of the leader:

    u_i = xhat_{i,2}' - k_p (y_i - xhat_{i,1} - Delta_i) - k_d (v_i - xhat_{i,2})

``native_pd_kernel`` is its numba twin. ``register_native_law`` puts both in the controller
registry (``--controller native-pd``) and the kernel into MuJoCo's step: the engine plugin
``ftf_mj.agents.native-pd`` is compiled from it at the first scene that needs it. Nothing in
the package names this law. It knows nothing of the faults: it tracks where the coefficients
are positive (``SCENARIO_SETS`` below switches the faults and the signed coefficients off).
"""

from __future__ import annotations

import sys
from pathlib import Path

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import ftf_mj  # noqa: E402
from ftf_mj.controllers import register_native_law  # noqa: E402
from ftf_mj.controllers.base import Observation, State  # noqa: E402
from ftf_mj.controllers.compiled import NativeLaw  # noqa: E402
from ftf_mj.controllers.estimator import LeaderEstimator  # noqa: E402
from ftf_mj.controllers.policies import NativePolicy  # noqa: E402
from ftf_mj.domains.agents import AGENTS  # noqa: E402
from ftf_mj.leaderboard import register_policy  # noqa: E402
from ftf_mj.native.common import jit  # noqa: E402
from ftf_mj.native.layout import (  # noqa: E402
    A_ACT,
    A_OFFSET0,
    ESTIMATOR_STATE,
    H_AGENT,
    H_AGENT_WIDTH,
    H_LAW,
    H_N,
    X_XHAT,
    Fields,
)

NAME = "native-pd"
STATE = Fields(*ESTIMATOR_STATE)  # the estimator's states only: a PD has none of its own
SIGNALS = Fields(("e", (2,)),)  # y - xhat_1 - Delta
K_P, K_D = 0, 1  # the law section of the parameter block
#: A scenario where a nominal-direction PD can track: faults off, g = 1.
SCENARIO_SETS = ("faults.enabled=false", "faults.coefficient.kind=none")


class NativePD:
    """The numpy reference (``ftf_mj.controllers.base``: all state explicit)."""

    name = NAME

    def __init__(self, graph, estimator_gains, offsets, k_p: float = 400.0, k_d: float = 40.0):
        self.estimator = LeaderEstimator(graph, estimator_gains, order=2, dim=2)
        self.offsets = np.asarray(offsets, dtype=float)
        self.k_p, self.k_d = float(k_p), float(k_d)

    def initial_state(self, obs: Observation) -> State:
        """The estimate starts at the follower's own state (minus its offset)."""
        xhat0 = np.stack([np.asarray(obs.position) - self.offsets, obs.velocity], axis=-2)
        return self.estimator.initial_state(xhat0)

    def __call__(self, obs: Observation, state: State) -> tuple[np.ndarray, State, State]:
        dstate = self.estimator.derivative(state, obs.leader, obs.t)
        xhat, dxhat = state["xhat"], dstate["xhat"]
        e = obs.position - xhat[..., 0, :] - self.offsets
        u = dxhat[..., 1, :] - self.k_p * e - self.k_d * (obs.velocity - xhat[..., 1, :])
        return u, dstate, {"e": e}


@jit
def native_pd_kernel(P, t, position, velocity, q, qd, act, dstate, u, signals, ud):
    """The compiled twin: u (N, 2) and the signals (the estimator already wrote dstate)."""
    agent0, width = int(P[H_AGENT]), int(P[H_AGENT_WIDTH])
    k_p, k_d = P[int(P[H_LAW]) + K_P], P[int(P[H_LAW]) + K_D]
    for i in range(int(P[H_N])):
        row = agent0 + i * width
        base = int(P[row + A_ACT])
        for d in range(2):
            e = position[i, d] - act[base + X_XHAT + d] - P[row + A_OFFSET0 + d]
            ev = velocity[i, d] - act[base + X_XHAT + 2 + d]
            u[i, d] = dstate[i, X_XHAT + 2 + d] - k_p * e - k_d * ev
            signals[i, d] = e


def build(scenario, graph) -> NativePD:
    """The controller registry's builder: (scenario, graph) -> the law."""
    return NativePD(graph, scenario.estimator, np.asarray(scenario.plant.offsets))


NATIVE_PD = register_native_law(NativeLaw(
    name=NAME, domain=AGENTS, reference=NativePD, state=STATE, signals=SIGNALS,
    kernel=native_pd_kernel, gains=lambda law: (law.k_p, law.k_d),
    description="examples/native_controller.py: PD on the estimate, nominal direction"),
    build=build)
register_policy(NAME, NativePolicy.factory(NAME), env_kwargs=NativePolicy.env_kwargs_for(NAME),
                description="examples/native_controller.py: a compiled PD inside the physics",
                tasks=("ftf_mj/FormationNoFaults-v1",))


def main() -> int:
    from ftf_mj import compare, leaderboard, run

    sets = [f"controller={NAME}", "sim.duration=5", *SCENARIO_SETS]
    # 1. inside MuJoCo: any mj_step loop runs the law (a new MjData starts at t = 0)
    model, _ = ftf_mj.make_model("agents", sets)
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data, nstep=round(5.0 / model.opt.timestep))  # 5 s
    print(f"mj_step: t = {data.time:.2f} s, ctrl[:2] = {data.ctrl[:2]}")
    # 2. the CLI and 3. compare (the law is registered: this process imported it)
    flags = ["--quiet", "--duration", "5"] + [x for s in SCENARIO_SETS for x in ("--set", s)]
    out = Path("/tmp") / "ftf_mj_native_controller"
    code = run.main(["agents", "--controller", NAME, "--out", str(out / "run"), *flags])
    code |= compare.main(["agents", "--controllers", f"paper,{NAME}", "--out",
                          str(out / "compare"), *flags])
    # 4. the leaderboard (its own episodes: the env runs the law inside the physics)
    rows = leaderboard.evaluate(["ftf_mj/FormationNoFaults-v1"], [NAME], seeds=(0,),
                                env_kwargs={"duration": 1.0}, progress=False)
    print(f"leaderboard: {NAME} return {rows[0]['return']:.1f}")
    return code


if __name__ == "__main__":
    sys.exit(main())

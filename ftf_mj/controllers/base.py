"""The controller protocol: what a control law sees, what it returns (all its state explicit).

A controller is a pure function of (observation, state). It keeps nothing on ``self`` between
calls. The paper's laws also have compiled twins that run inside MuJoCo, their state in
``act``, integrated with the plant by MuJoCo's integrator (``ftf_mj.native``); any controller
run from Python (the numpy laws with ``sim.law = "numpy"``, the baselines, a user's own) is
sampled by the runner once per control period T, which owns the state and integrates it with
explicit Euler over the period:

    u, dstate, signals = controller(obs, state)   # ctrl = u held for T
    state[k] = state[k] + T * dstate[k]           for every key k

Array shapes carry a leading agent axis ``N`` (followers 1..N of the paper are rows 0..N-1) and
may carry any number of leading batch axes in front of it (``(..., N, n)``), so the same law
runs for one simulation or for a batch of B simulations (``(B, N, n)``).

Information pattern (Assumption 3 and Problem 1 of the paper): row i of ``Observation.leader``
holds the leader's state only where ``pinning[i] > 0`` (a_i0 > 0) and is exactly zero elsewhere;
the loop builds it that way, so a controller cannot read what agent i may not see. Neighbour
information is the controller's own state (the estimates x_hat_j that agents broadcast) combined
through the adjacency matrix A of the graph: a_ij = 0 means agent i does not hear agent j.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

State = dict[str, np.ndarray]


@dataclass(frozen=True)
class Observation:
    """Measurements available to the followers at time ``t``.

    Attributes:
        t: simulated time in seconds.
        position: (..., N, n) output y_i = x_{i,1}: point-mass position, or the arm's task-space
            end-effector position x_i = (v1 * tip_x, v2 * tip_y) in its own base frame.
        velocity: (..., N, n) x_{i,2}: point-mass velocity, or the measured task-space velocity.
        leader: (..., N, m, n) leader state (x_{0,1}, ..., x_{0,m}) as seen by each follower;
            rows with ``pinning[i] == 0`` are exactly zero.
        pinning: (N,) a_i0, the weight of the leader -> follower i edge (0 if none).
        q: (..., N, l) joint angles (arms only, else None).
        qdot: (..., N, l) joint velocities (arms only, else None).
    """

    t: float
    position: np.ndarray
    velocity: np.ndarray
    leader: np.ndarray
    pinning: np.ndarray
    q: np.ndarray | None = None
    qdot: np.ndarray | None = None


class Controller(Protocol):
    """A distributed control law for all N followers at once.

    ``initial_state`` returns the controller's state at t = 0 (estimator and adaptive states);
    ``__call__`` returns

    * ``u``: (..., N, n_u) designed input of each follower, *before* faults (u_i, or tau_i);
    * ``dstate``: the time derivative of every entry of ``state`` (same keys, same shapes);
    * ``signals``: diagnostics worth recording (e.g. ``"nussbaum"`` = N(kappa), errors), arrays
      with the same leading axes. May be empty.

    It must raise ``ftf_mj.errors.Divergence`` (never return inf/NaN) when a quantity leaves the
    range where it is finite (e.g. the Nussbaum function overflowing).
    """

    name: str

    def initial_state(self, obs: Observation) -> State: ...

    def __call__(self, obs: Observation, state: State) -> tuple[np.ndarray, State, State]: ...

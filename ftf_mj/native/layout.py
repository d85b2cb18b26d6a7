"""The data a native ftf_mj scene carries: parameters in the model, scratch in the data.

Everything the compiled callbacks need is data of the ``MjModel``, in its first custom numeric
field ``ftf_mj`` (the *parameter block*): the domain, the scene's addresses, the graph, the
gains, the fault schedule, the plant terms and the reference. A callback recognises an ftf_mj
model by the block's magic number and returns at once for any other model. Per-simulation
scratch lives in ``mjData.userdata`` (sized by the model's ``nuserdata``): the fault gains and
biases of the current integrator stage, the controller state derivatives (copied into
``act_dot`` by the act-dynamics callback), diagnostic signals, the plant force, the sample
clock of the zero-order-hold mode and the status word that reports a divergence.

The controller state of follower i is ``act[act_adr_i : act_adr_i + S]`` (one user-dynamics
actuator per follower, ``actdim = S``), laid out as ``STATE_FIELDS`` of its domain. The leader
of Example A is a user-dynamics actuator too (``actdim = 4``: position, velocity), so MuJoCo's
integrator integrates it with the plant.

All indices here are plain integers shared by the Python packer and the numba kernels.
"""

from __future__ import annotations

import math

import numpy as np

MAGIC = 7.3190271e17  # first word of an ftf_mj parameter block
MAX_CTRL = 1e10  # MuJoCo's mjMAXVAL: larger ctrl is silently zeroed (mjWARN_BADCTRL)
VERSION = 1.0

# domains and modes (MIXED: a team of both, ftf_mj.native.mixed_scene)
AGENTS, ARMS, MIXED = 1, 2, 3
EXTERNAL, CONTINUOUS, ZOH = 0, 1, 2

# -- header (indices into the parameter block) --------------------------------------------------
H_MAGIC, H_VERSION, H_DOMAIN, H_N, H_MODE, H_PERIOD, H_RK4, H_STATE = range(8)
H_AGENT, H_AGENT_WIDTH, H_ADJ, H_EST, H_LAW, H_FAULT, H_PLANT, H_REF = range(8, 16)
H_UD_STATUS, H_UD_GAIN, H_UD_BIAS, H_UD_COEF, H_UD_DSTATE, H_UD_SIGNAL = range(16, 22)
H_UD_PLANT, H_UD_ZOH, H_UD_LEADER, H_NUSERDATA, H_NSIGNAL = range(22, 27)
H_LEADER_ACT, H_LEADER_ACTUATOR, H_FIRST_LAW_ACTUATOR, H_DT = range(27, 31)
H_NUSSBAUM, H_NUSSBAUM_SCALE, H_KAPPA_MAX, H_NUSSBAUM_OFFSET, H_MAX_CTRL = range(31, 36)
H_NU, H_NQ, H_NV, H_NA, H_NSITE, H_NBODY, H_NMOCAP, H_UD_SCRATCH = range(36, 44)
H_COMM, H_UD_COMM = 44, 45  # 0: no communication faults (the fixed graph: H_ADJ, A_PINNING)
HEADER = 48

# -- one row per follower ------------------------------------------------------------------------
A_QPOS0, A_QPOS1, A_DOF0, A_DOF1, A_ACT, A_CTRL0, A_CTRL1, A_PINNING = range(8)
A_P, A_SITE, A_BODY, A_ROOT, A_BASE_X, A_BASE_Z, A_OFFSET0, A_OFFSET1 = range(8, 16)
A_THETA0, A_THETA1, A_MOCAP = range(16, 19)
AGENT_WIDTH = 20

# -- estimator gains -------------------------------------------------------------------------------
E_KAPPA1, E_KAPPA2, E_KAPPA_ETA, E_KAPPA_XI, E_KAPPA_RHO, E_ALPHA, E_BETA, E_GAMMA = range(8)
EST_WIDTH = 8

# -- law gains (per domain) ------------------------------------------------------------------------
# agents: Eq. (Controller)
L_K1, L_K2, L_K_KAPPA, L_GAMMA_EPS, L_GAMMA_THETA, L_DELTA0, L_DELTA_DECAY, L_FEEDFORWARD = range(8)
# arms: Eqs. (CController)-(KDAdaptiveLaw)
(T_ALPHA_X, T_ALPHA_R, T_K_S, T_GAMMA_THETA, T_LAMBDA_A, T_GAMMA_EPS, T_K_KAPPA, T_DELTA0,
 T_DELTA_DECAY, T_SINGULAR_TOL, T_GRAVITY) = range(11)
LAW_WIDTH = 12

# -- faults: [enabled, coefficient kind, offset, n specs, row width], then one row per spec -------
F_ENABLED, F_COEF_KIND, F_COEF_OFFSET, F_NSPEC, F_WIDTH = range(5)
FAULT_HEADER = 5
S_KIND, S_START, S_END, S_GAIN, S_BIAS, S_AMPLITUDE, S_FREQUENCY, S_PHASE, S_PERIOD, S_DUTY = \
    range(10)
SPEC_FIELDS = 10  # then one 0/1 mask entry per follower input (agent-major: 2 i + d)
FAULT_KINDS = {"paper": 1, "constant": 2, "step": 3, "ramp": 4, "sinusoid": 5,
               "sign_reversal": 6, "stuck": 7, "dead": 8, "intermittent": 9}
COEFFICIENT_KINDS = {"none": 0, "constant": 1, "paper_agents": 2, "shifted_agents": 3,
                     "paper_arms": 4}

# -- communication faults (ftf_mj.comm), only in a block whose graph has a schedule -----------
# [n intervals, n stale], then one row per interval [start, end, a_i0 (N), a_ij (N x N,
# row-major)], contiguous from t = 0 to inf, then one row per stale broadcast.
C_NINT, C_NSTALE = 0, 1
COMM_HEADER = 2
I_START, I_END = 0, 1
INTERVAL_FIELDS = 2  # then N pinning, then N * N adjacency
B_AGENT, B_START, B_END, B_PERIOD = range(4)  # B_AGENT: the follower's 0-based row
STALE_WIDTH = 4
# userdata of a schedule with stale broadcasts: [time of the last control callback, source (N):
# userdata index of follower j's held broadcast or -1 (live), then per stale row: next refresh
# time (0: not sampled yet), held (xhat_1, xhat_2, eta) in the act layout (X_XHAT, X_ETA)]
W_LAST, W_SOURCE = 0, 1
BROADCAST_SIZE = 6
HELD_WIDTH = 1 + BROADCAST_SIZE

# -- plant ----------------------------------------------------------------------------------------
P_ON1, P_ON2 = 0, 1  # agents: drift, disturbance; arms: friction, disturbance
P_FV, P_FC, P_SCALE = 2, 6, 10  # arms: F_v (2x2 row-major), F_c (2x2), scale (v1, v2)
PLANT_WIDTH = 12

# -- reference -------------------------------------------------------------------------------------
R_AMPLITUDE = 0  # agents: u_0 = a (sin t, cos t)
R_CENTER0, R_CENTER1, R_RADIUS, R_OMEGA = 0, 1, 2, 3  # arms: the circle
R_MOCAP = 4  # agents: the leader marker's mocap id
REF_WIDTH = 6

# -- Nussbaum functions ---------------------------------------------------------------------
NUSSBAUM_CODES = {"paper": 1, "kappa2_cos": 2, "sqrt_cos": 3}

# -- userdata ------------------------------------------------------------------------------
U_CODE, U_TIME, U_AGENT, U_QUANTITY, U_VALUE = range(5)
STATUS_WIDTH = 5
STATUS_OK, STATUS_DIVERGED = 0, 1
QUANTITIES = {1: "ctrl", 2: "kappa", 3: "J_hat", 4: "controller state", 5: "measurement"}
Q_CTRL, Q_KAPPA, Q_J_HAT, Q_STATE, Q_MEASUREMENT = 1, 2, 3, 4, 5
Z_NEXT, Z_LAST = 0, 1  # zero-order hold: next sample time, time of the last control call
ZOH_WIDTH = 2

# -- controller state per follower (act) and its signals -----------------------------------------
#: field -> (offset, shape) inside one follower's act block
STATE_FIELDS = {
    AGENTS: {"xhat": (0, (2, 2)), "eta": (4, (2,)), "xi": (6, (2,)), "rho": (8, (2,)),
             "kappa": (10, ()), "eps_hat": (11, (2,)), "theta_hat": (13, (2,))},
    ARMS: {"xhat": (0, (2, 2)), "eta": (4, (2,)), "xi": (6, (2,)), "rho": (8, (2,)),
           "int_sx": (10, (2,)), "kappa": (12, ()), "eps_hat": (13, (2,)),
           "theta_hat": (15, (5,)), "a_hat": (20, (4,))},
}
STATE_SIZE = {AGENTS: 15, ARMS: 24}
#: diagnostic signals per follower written by the law: name -> (offset, shape)
SIGNAL_FIELDS = {
    AGENTS: {"nussbaum": (0, ()), "z1": (1, (2,)), "z2_tilde": (3, (2,)), "u_bar": (5, (2,))},
    ARMS: {"nussbaum": (0, ()), "e_x": (1, (2,)), "s": (3, (2,)), "det_J_hat": (5, ())},
}
SIGNAL_SIZE = {AGENTS: 7, ARMS: 6}
LEADER_SIZE = 4  # Example A's leader in act: position (2), velocity (2)

# indices into the offsets tuple of ``ftf_mj.native.mjstruct.Offsets.as_array``
(O_NNUMERIC, O_NUSERDATA, O_NUMERIC_ADR, O_NUMERIC_SIZE, O_NUMERIC_DATA, O_TIME, O_QPOS, O_QVEL,
 O_ACT, O_ACT_DOT, O_CTRL, O_QFRC_PASSIVE, O_USERDATA, O_SITE_XPOS, O_CVEL, O_SUBTREE_COM,
 O_MOCAP_POS) = range(17)

# offsets of the fixed sections of the estimator part (shared by both domains)
X_XHAT, X_ETA, X_XI, X_RHO = 0, 4, 6, 8


def unpack_state(block: np.ndarray, domain) -> dict[str, np.ndarray]:
    """(..., N, S) act blocks -> the law's state dict (copies), shapes (..., N, *shape).
    ``domain``: a domain code, or one per follower row (a mixed team)."""
    if isinstance(domain, tuple):
        from ftf_mj.native.mixed_layout import unpack_rows
        return unpack_rows(block, domain)
    out = {}
    for name, (offset, shape) in STATE_FIELDS[domain].items():
        size = int(np.prod(shape)) if shape else 1
        part = block[..., offset:offset + size]
        out[name] = part.reshape(block.shape[:-1] + shape).copy()
    return out


def pack_state(state: dict[str, np.ndarray], domain) -> np.ndarray:
    """The inverse of ``unpack_state``: (..., N, S)."""
    if isinstance(domain, tuple):
        from ftf_mj.native.mixed_layout import pack_rows
        return pack_rows(state, domain)
    fields = STATE_FIELDS[domain]
    lead = np.shape(state["kappa"])  # (..., N)
    block = np.zeros(lead + (STATE_SIZE[domain],))
    for name, (offset, shape) in fields.items():
        size = int(np.prod(shape)) if shape else 1
        block[..., offset:offset + size] = np.reshape(state[name], lead + (size,))
    return block


def unpack_signals(block: np.ndarray, domain) -> dict[str, np.ndarray]:
    """(..., N, nsignal) signal rows -> dict of (..., N, *shape) arrays."""
    if isinstance(domain, tuple):
        from ftf_mj.native.mixed_layout import unpack_signal_rows
        return unpack_signal_rows(block, domain)
    out = {}
    for name, (offset, shape) in SIGNAL_FIELDS[domain].items():
        size = int(np.prod(shape)) if shape else 1
        out[name] = block[..., offset:offset + size].reshape(block.shape[:-1] + shape).copy()
    return out


class Block:
    """A growing float64 parameter block with named sections."""

    def __init__(self):
        self.header = np.zeros(HEADER)
        self.parts: list[np.ndarray] = []
        self.size = HEADER

    def add(self, slot: int, values) -> int:
        """Append a section and store its start index in header[slot]."""
        values = np.asarray(values, dtype=float).ravel()
        self.header[slot] = self.size
        self.parts.append(values)
        self.size += values.size
        return int(self.header[slot])

    def array(self) -> np.ndarray:
        return np.concatenate([self.header] + self.parts)


def finite_or(value: float, default: float) -> float:
    """``value`` if finite, else ``default`` (an open-ended fault end is stored as a large time)."""
    return value if math.isfinite(value) else default

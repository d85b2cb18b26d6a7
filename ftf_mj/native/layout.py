"""The data a native ftf_mj scene carries: parameters in the model, scratch in the data.

Everything the engine plugin (``ftf_mj.native.engine``) needs is data of the ``MjModel``, in a
custom numeric field (``ftf_mj``, the first numeric of a scene: the *parameter block*) that
names the plugin instance it belongs to (``H_INSTANCE``): the domain, the scene's addresses,
the graph, the law's gains (its own section, laid out by the law's file), the fault schedule,
the plant terms and the reference. Per-simulation scratch lives in ``mjData.userdata`` (sized by
the model's ``nuserdata``): the fault gains and biases of the current integrator stage, the
controller state derivatives (copied into ``act_dot`` by the plugin), diagnostic signals, the
plant force, the sample clock of the zero-order-hold mode and the status word that reports a
divergence.

The controller state of follower i is ``act[act_adr_i : act_adr_i + S]`` (one plugin actuator
per follower, ``actdim = S``), laid out as the law's ``state`` fields (``Fields``; the
estimator's ``xhat, eta, xi, rho`` first, at ``X_XHAT`` ...). The leader of Example A is a
plugin actuator too (``actdim = 4``: position, velocity), so MuJoCo's integrator integrates it
with the plant.

All indices here are plain integers shared by the Python packer and the numba kernels.
"""

from __future__ import annotations

import math

import numpy as np

MAGIC = 7.3190271e17  # first word of an ftf_mj parameter block
MAX_CTRL = 1e10  # MuJoCo's mjMAXVAL: larger ctrl is silently zeroed (mjWARN_BADCTRL)
VERSION = 1.0

# where ctrl comes from: outside (a Python controller, the envs), the law at every integrator
# stage, or the law sampled once per control period (zero-order hold)
EXTERNAL, CONTINUOUS, ZOH = 0, 1, 2

# -- header (indices into the parameter block) --------------------------------------------------
# (2: unused; the world's kernels are compiled into the scene's plugin, never looked up)
H_MAGIC, H_VERSION, H_N, H_MODE, H_PERIOD, H_RK4, H_STATE = 0, 1, 3, 4, 5, 6, 7
H_AGENT, H_AGENT_WIDTH, H_ADJ, H_EST, H_LAW, H_FAULT, H_PLANT, H_REF = range(8, 16)
H_UD_STATUS, H_UD_GAIN, H_UD_BIAS, H_UD_COEF, H_UD_DSTATE, H_UD_SIGNAL = range(16, 22)
H_UD_PLANT, H_UD_ZOH, H_UD_LEADER, H_NUSERDATA, H_NSIGNAL = range(22, 27)
H_LEADER_ACT, H_LEADER_ACTUATOR, H_FIRST_LAW_ACTUATOR, H_DT = range(27, 31)
H_ESTIMATE = 31  # the env's estimator, a sub-block (ftf_mj.native.estimate; 0: none)
H_MAX_CTRL = 35  # (32-34: unused; a law's Nussbaum function is in its own law section)
H_NU, H_NQ, H_NV, H_NA, H_NSITE, H_NBODY, H_NMOCAP, H_UD_SCRATCH = range(36, 44)
#: the kernels' scratch in userdata (H_UD_SCRATCH): the law's working arrays, LAW_SCRATCH words
#: per follower (position, velocity, q, qd, u), then the stage's leader (3, 2)
LAW_SCRATCH = 10
H_COMM, H_UD_COMM = 44, 45  # 0: no communication faults (the fixed graph: H_ADJ, A_PINNING)
# the plugin instance the block belongs to (its id in the model), and the keyframe that
# ``mj_resetData`` restores (-1: none yet; ``ftf_mj.sim.loop.Simulation`` sets it to "initial")
H_INSTANCE, H_RESET_KEY = 46, 47
HEADER = 48

# -- one row per follower ------------------------------------------------------------------------
A_QPOS0, A_QPOS1, A_DOF0, A_DOF1, A_ACT, A_CTRL0, A_CTRL1, A_PINNING = range(8)
A_P, A_SITE, A_BODY, A_ROOT, A_BASE_X, A_BASE_Z, A_OFFSET0, A_OFFSET1 = range(8, 16)
A_THETA0, A_THETA1, A_MOCAP = range(16, 19)
AGENT_WIDTH = 20

# -- estimator gains -------------------------------------------------------------------------------
E_KAPPA1, E_KAPPA2, E_KAPPA_ETA, E_KAPPA_XI, E_KAPPA_RHO, E_ALPHA, E_BETA, E_GAMMA = range(8)
EST_WIDTH = 8

# -- the law section (H_LAW): each compiled law lays out its own gains (its file) ------------------

# -- faults: [enabled, coefficient kind, offset, n specs, row width], then one row per spec -------
F_ENABLED, F_COEF_KIND, F_COEF_OFFSET, F_NSPEC, F_WIDTH = range(5)
FAULT_HEADER = 5
S_KIND, S_START, S_END, S_GAIN, S_BIAS, S_AMPLITUDE, S_FREQUENCY, S_PHASE, S_PERIOD, S_DUTY = \
    range(10)
SPEC_FIELDS = 10  # then one 0/1 mask entry per follower input (agent-major: 2 i + d)
# the fault kinds' codes (S_KIND; ``ftf_mj.faults`` documents each); a kind registered from
# outside the package (``ftf_mj.faults.register_fault_kind``) has a code >= K_REGISTERED
K_PAPER, K_CONSTANT, K_STEP, K_RAMP, K_SINUSOID, K_SIGN_REVERSAL, K_STUCK, K_DEAD, \
    K_INTERMITTENT = range(1, 10)
K_REGISTERED = 1000
FAULT_KINDS = {"paper": K_PAPER, "constant": K_CONSTANT, "step": K_STEP, "ramp": K_RAMP,
               "sinusoid": K_SINUSOID, "sign_reversal": K_SIGN_REVERSAL, "stuck": K_STUCK,
               "dead": K_DEAD, "intermittent": K_INTERMITTENT}
# the control coefficient's kinds (F_COEF_KIND)
G_NONE, G_CONSTANT, G_PAPER_AGENTS, G_SHIFTED_AGENTS, G_PAPER_ARMS = range(5)
COEFFICIENT_KINDS = {"none": G_NONE, "constant": G_CONSTANT, "paper_agents": G_PAPER_AGENTS,
                     "shifted_agents": G_SHIFTED_AGENTS, "paper_arms": G_PAPER_ARMS}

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

LEADER_SIZE = 4  # Example A's leader in act: position (2), velocity (2)

# indices into the offsets tuple of ``ftf_mj.native.mjstruct.Offsets.as_array``
(O_NNUMERIC, O_NUSERDATA, O_NUMERIC_ADR, O_NUMERIC_SIZE, O_NUMERIC_DATA, O_KEY_TIME, O_KEY_QPOS,
 O_KEY_QVEL, O_KEY_ACT, O_KEY_MPOS, O_KEY_MQUAT, O_KEY_CTRL, O_TIME, O_QPOS, O_QVEL, O_ACT,
 O_ACT_DOT, O_CTRL, O_QFRC_PASSIVE, O_USERDATA, O_SITE_XPOS, O_CVEL, O_SUBTREE_COM, O_MOCAP_POS,
 O_MOCAP_QUAT, O_ACTUATOR_FORCE, O_PLUGIN_DATA) = range(27)

# offsets of the fixed sections of the estimator part (shared by both domains)
X_XHAT, X_ETA, X_XI, X_RHO = 0, 4, 6, 8


class Fields:
    """A block's named fields in order (a follower's controller state in ``act``, or its
    signal row): ``Fields(("xhat", (2, 2)), ("kappa", ()), ...)``. Offsets follow the order;
    ``size`` is the total. ``unpack`` / ``pack`` convert (..., N, size) rows to and from the
    dict of (..., N, *shape) arrays the numpy laws use."""

    def __init__(self, *entries: tuple[str, tuple[int, ...]]):
        self.entries = tuple((str(name), tuple(int(n) for n in shape)) for name, shape in entries)
        self.offsets: dict[str, tuple[int, tuple[int, ...]]] = {}
        start = 0
        for name, shape in self.entries:
            if name in self.offsets:
                raise ValueError(f"field {name!r} declared twice")
            self.offsets[name] = (start, shape)
            start += int(np.prod(shape)) if shape else 1
        self.size = start

    def __repr__(self) -> str:
        return f"Fields{self.entries!r}"

    def __eq__(self, other) -> bool:
        return isinstance(other, Fields) and other.entries == self.entries

    def __hash__(self) -> int:
        return hash(self.entries)

    def items(self):
        return self.offsets.items()

    def __contains__(self, name) -> bool:
        return name in self.offsets

    def __iter__(self):
        return iter(self.offsets)

    def unpack(self, block: np.ndarray) -> dict[str, np.ndarray]:
        """(..., N, size) rows -> {name: (..., N, *shape)} (copies)."""
        out = {}
        for name, (offset, shape) in self.offsets.items():
            size = int(np.prod(shape)) if shape else 1
            part = block[..., offset:offset + size]
            out[name] = part.reshape(block.shape[:-1] + shape).copy()
        return out

    def pack(self, values: dict[str, np.ndarray]) -> np.ndarray:
        """The inverse of ``unpack``: (..., N, size)."""
        name, shape = self.entries[0]
        first = np.shape(values[name])
        lead = first[:len(first) - len(shape)]  # (..., N)
        block = np.zeros(lead + (self.size,))
        for name, (offset, shape) in self.offsets.items():
            size = int(np.prod(shape)) if shape else 1
            block[..., offset:offset + size] = np.reshape(values[name], lead + (size,))
        return block


#: The estimator's part of every compiled law's state (E0)-(Fb), m = 2, n = 2: first in act.
ESTIMATOR_STATE = (("xhat", (2, 2)), ("eta", (2,)), ("xi", (2,)), ("rho", (2,)))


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

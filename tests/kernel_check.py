"""The check every compiled law's test makes: a seeded random state, then the kernel's ctrl,
state derivatives and signals against the numpy law on the same observation.

Imported by the tests (``from kernel_check import ...``) and by the scripts they run in a
process of their own (with this folder on ``sys.path``), so that a law registered there stays
out of the test process.
"""

import mujoco
import numpy as np


def scramble(sim, rng, hold: tuple[str, ...] = ()) -> None:
    """A random state: time, joints, controller states (the fields in ``hold`` at 0) and, where
    the leader is a state, the leader's; then ``mj_forward`` (the kernels run in it)."""
    m, d = sim.model, sim.data
    sim.reset()
    d.time = rng.uniform(0, 12)
    d.qpos[:] += rng.normal(size=m.nq) * 0.3
    d.qvel[:] = rng.normal(size=m.nv)
    size = sim.native.state_size
    for a in sim.native.act_adr:
        d.act[a:a + size] += rng.normal(size=size) * 0.3
        for key in hold:
            d.act[a + sim.native.state.offsets[key][0]] = 0.0
    if sim.native.leader_act >= 0:
        d.act[sim.native.leader_act:sim.native.leader_act + 4] += rng.normal(size=4)
    mujoco.mj_forward(m, d)


def relative_error(got, want) -> float:
    """max |got - want| / max(|want|, 1e-9): relative, absolute near zero."""
    want = np.asarray(want, float)
    return float(np.max(np.abs(np.asarray(got) - want) / np.maximum(np.abs(want), 1e-9)))


def law_errors(sim) -> tuple[dict[str, float], tuple]:
    """The worst relative error of the kernel's outputs in the current state against the numpy
    law's (``ctrl``, each state field's derivative, each signal), and the numpy law's
    ``(u, dstate, signals)``."""
    u, dstate, signals = sim.law(sim.observe(), sim.controller_state())
    d, ud, size = sim.data, sim.native.userdata, sim.native.state_size
    errors = {"ctrl": relative_error(d.ctrl[sim.index.actuator_ids], u)}
    rows = d.userdata[ud["dstate"]:ud["dstate"] + sim.n * size].reshape(sim.n, size)
    for key, value in sim.native.unpack_state(rows).items():
        errors[f"d{key}"] = relative_error(value, dstate[key])
    for key, value in sim.signals().items():
        errors[key] = relative_error(value, signals[key])
    return errors, (u, dstate, signals)

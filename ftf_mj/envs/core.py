"""The one step of the env and of the vector env: K members' arrays and one native call.

``EnvCore`` holds K members (``FtfEnvBase`` envs of one task) and everything they read and
write per step in preallocated arrays, one row per member: the action handed in, the
estimate, the readouts, the input and the frame at the step's start, errors, reward terms,
the episode's log (``ftf_mj.native.envtask.x_layout``), the flat and the dictionary
observation. ``step(rows, nstep)`` is the loop both faces share (the single env is K = 1 and
calls ``step_one``, the same step with scalar indexing; dm_control's ``rl/control.py``
``Environment.step`` is its model)::

    before:  the members' step counters, and (estimator="sampled") their estimators advanced
    one native call (ftf_mj.native.envstep): per member input, nstep mj_step, the checks of
             ``Simulation.check``, mj_forward, then observation, errors, reward terms, log
    after:   the v1 reward's tanh (numpy's), the returns, the sampled estimators committed

Members that were reset in Python before (``observe(k, now=False)``, the autoreset of the
vector env) get their first observation in the same call. With ``nthread`` > 1 the members
with work are cut into ``nthread`` ranges, each stepped by the same compiled call in its own
thread (it holds no GIL, so the physics of several members runs at once; a numba
``prange`` over OpenMP was slower on a shared machine: its workers spin while they wait). A
member that diverged is left as the checks found it; the env names the divergence
(``Simulation.check``).
"""

from __future__ import annotations

import copy
from concurrent.futures import ThreadPoolExecutor
from types import SimpleNamespace
from typing import Any

import mujoco
import numpy as np

from ftf_mj.controllers.estimator import LeaderEstimator
from ftf_mj.envs.observation import dict_layout
from ftf_mj.envs.reward import REWARD_CODES, divergence_reward, episode_metrics, step_terms
from ftf_mj.errors import Divergence
from ftf_mj.native import envstep, envtask
from ftf_mj.native.envtask import X_FIELDS
from ftf_mj.native.estimate import ESTIMATE_SIZE
from ftf_mj.native.layout import ESTIMATOR_STATE, Fields
from ftf_mj.sim.checks import input_divergence
from ftf_mj.sim.sampled import integrate

_ESTIMATE = Fields(*ESTIMATOR_STATE)


class EnvCore:
    """K members' arrays and their step (module docstring). ``envs``: the members (their
    ``_core`` / ``_k`` are set to this core and their row); ``nthread``: threads of the native
    call (1: this thread)."""

    def __init__(self, envs: list, nthread: int = 1):
        self.envs = list(envs)
        first = self.envs[0]
        self.K, self.n = len(self.envs), first.n_agents
        self.nthread = int(nthread)
        self._pool = ThreadPoolExecutor(self.nthread - 1) if self.nthread > 1 else None
        self.layout = envtask.x_layout(self.n, first.episode_steps)
        self.dict_layout = dict_layout(first.observation_shapes())
        self.T = task_vector(first, self.layout, self.dict_layout)
        K, n = self.K, self.n
        self.X = np.zeros((K, self.layout["size"][0]))
        self.flat = np.zeros((K, max(1, n * first.n_features)), dtype=np.float32)
        self.dictbuf = np.zeros((K, self.dict_layout["size"][0]))
        self.I = np.zeros((K, envstep.int_row_width(n)), dtype=np.int64)
        self.F = np.zeros((K, envstep.float_row_width(n) + envtask.links_width(n, 1)))
        self.ops = np.zeros(K, dtype=np.int64)
        self.status = np.zeros(K, dtype=np.int64)
        self.steps = np.zeros(K, dtype=np.int64)
        self.ret = np.zeros(K)
        self.fns = envstep.functions()
        self.bounded = first.reward_mode == "bounded"
        self.sampled = first.estimator == "sampled"
        self._estimator = self._estimator_key = None
        self._pending: dict[int, dict] = {}  # sampled: member -> its estimate after the step
        self._observe_next: list[int] = []  # members reset in Python, observed in the next call
        for name, _ in X_FIELDS:  # (K, ...) views of the X rows
            start, size = self.layout[name]
            setattr(self, name, self.X[:, start:start + size])
        self.action3 = self.action.reshape(K, n, 2)
        self.xhat4 = self.xhat.reshape(K, n, 2, 2)
        for k, env in enumerate(self.envs):
            env._core, env._k = self, k
            self.attach(k)

    # -- members -------------------------------------------------------------------------------
    def attach(self, k: int) -> None:
        """Member k's rows from its (possibly new) simulation."""
        I, F = self.envs[k].simulation.step_tables()
        if F.size > self.F.shape[1]:  # a longer communication schedule: wider rows
            wider = np.zeros((self.K, F.size))
            wider[:, :self.F.shape[1]] = self.F
            self.F = wider
        self.I[k] = I
        self.F[k, :F.size] = F
        self.F[k, F.size:] = 0.0

    def row(self, name: str, k: int) -> np.ndarray:
        """Member k's segment ``name`` of X (a view)."""
        return getattr(self, name)[k]

    def dict_row(self, k: int, dtype) -> dict[str, np.ndarray]:
        """Member k's dictionary observation, cast to ``dtype`` (copies)."""
        buf = self.dictbuf[k]
        return {key: buf[a:a + int(np.prod(shape))].reshape(shape).astype(dtype)
                for key, (a, shape) in self.dict_layout["fields"].items()}

    # -- the step -----------------------------------------------------------------------------
    def _run(self, nstep: int) -> None:
        for k in self._observe_next:
            self.ops[k] = envstep.OBSERVE
        self._observe_next = []
        args = (self.ops, nstep, self.I, self.F, self.T, self.fns, self.status, self.X,
                self.flat, self.dictbuf)
        if self._pool is None:
            envstep.step(*args, 0, self.K)
            return
        busy = np.flatnonzero(self.ops)  # the members with work, split evenly
        if busy.size < 2:
            envstep.step(*args, 0, self.K)
            return
        cuts = np.array_split(busy, min(self.nthread, busy.size))
        futures = [self._pool.submit(envstep.step, *args, int(c[0]), int(c[-1]) + 1)
                   for c in cuts[1:]]
        envstep.step(*args, int(cuts[0][0]), int(cuts[0][-1]) + 1)  # this thread's share
        for future in futures:
            future.result()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def observe(self, k: int, now: bool = True) -> None:
        """Member k's observation at its current state (after a reset): now, or in the next
        native call (``now=False``, the vector env's autoreset)."""
        self.log_index[k] = 0
        if not now:
            self._observe_next.append(k)
            return
        self.ops[:] = envstep.SKIP
        self._observe_next.append(k)
        self._run(0)

    def observe_pending(self) -> None:
        """The observations of the members ``observe(k, now=False)`` left for later."""
        if self._observe_next:
            self.ops[:] = envstep.SKIP
            self._run(0)

    def step(self, rows: np.ndarray, nstep: int) -> np.ndarray:
        """One env step of the members ``rows`` (their actions already in ``action``); returns
        the rows that did not diverge."""
        self.log_index[rows, 0] = self.steps[rows] + 1
        if self.sampled:
            self._advance_sampled(rows)
        self.ops[:] = envstep.SKIP
        self.ops[rows] = envstep.STEP
        self._run(nstep)
        self.steps[rows] += 1
        ok = rows[self.status[rows] == envstep.OK]
        if self.bounded and ok.size:  # the tracking term with numpy's tanh (envtask)
            s = self.envs[0].tracking_scale
            tracking = -np.mean(np.tanh((self.e[ok] / s) ** 2), axis=-1)
            self.terms[ok, 0] = tracking
            self.terms[ok, 3] = tracking + self.terms[ok, 1]
        self.ret[ok] += self.terms[ok, 3]
        if self.sampled:
            for k in ok:
                self.envs[k]._sampled_state = self._pending[int(k)]
            self._pending = {}
        return ok

    def step_one(self, k: int, nstep: int) -> bool:
        """``step`` of member k alone (the single env's): the same numbers, scalar indexing;
        whether it did not diverge."""
        if self.sampled:
            return self.step(np.array([k]), nstep).size > 0
        self.log_index[k, 0] = self.steps[k] + 1
        ops = self.ops
        ops[:] = envstep.SKIP
        ops[k] = envstep.STEP
        self._run(nstep)
        self.steps[k] += 1
        if self.status[k] != envstep.OK:
            return False
        terms = self.terms[k]
        if self.bounded:  # the tracking term with numpy's tanh (envtask)
            s = self.envs[0].tracking_scale
            tracking = -np.mean(np.tanh((self.e[k:k + 1] / s) ** 2), axis=-1)[0]
            terms[0] = tracking
            terms[3] = tracking + terms[1]
        self.ret[k] += terms[3]
        return True

    # -- the sampled estimator (estimator="sampled", the v1 tasks) -------------------------------
    def _advance_sampled(self, rows: np.ndarray) -> None:
        """Each member's numpy estimator over the coming control period (``FtfEnvBase.
        advance_estimator``), into ``xhat``; one batch over the members' stacked graphs where
        they share gains and time step and have no communication schedule (the same numbers:
        the batch is the same operations on arrays with a leading member axis)."""
        estimator = self._batch_estimator()
        envs = self.envs
        if estimator is None or rows.size < 2:
            for k in rows:
                self._pending[int(k)] = sampled_estimate(envs[k])
        else:
            leader = np.zeros((self.K, self.n, 2, 2))
            leader[rows] = self.dictbuf_leader(rows)
            state = {key: np.stack([e._sampled_state[key] for e in envs])
                     for key in envs[rows[0]]._sampled_state}
            h = envs[0].scenario.sim.dt
            for _ in range(envs[0].frame_skip):
                state = integrate(state, estimator.derivative(state, leader), h)
            for k in rows:
                self._pending[int(k)] = {key: value[k] for key, value in state.items()}
        for k in rows:
            self.xhat4[k] = self._pending[int(k)]["xhat"]

    def dictbuf_leader(self, rows) -> np.ndarray:
        """The leader rows (zero where unpinned) of the members' last observations."""
        start, shape = self.dict_layout["fields"]["leader"]
        return self.dictbuf[rows, start:start + int(np.prod(shape))].reshape(
            (len(rows),) + shape)

    def _batch_estimator(self):
        """One ``LeaderEstimator`` over the members' graphs stacked (K, N, N), rebuilt when a
        member's graph changes; None when the members' gains or dt differ or a member's graph
        has a communication-fault schedule."""
        envs = self.envs
        key = tuple(id(e.graph) for e in envs)
        if key == self._estimator_key:
            return self._estimator
        gains, dt = envs[0].scenario.estimator, envs[0].scenario.sim.dt
        same = all(e.scenario.estimator == gains and e.scenario.sim.dt == dt
                   and e.graph.schedule is None for e in envs)
        estimator = None
        if same and self.K > 1:
            graphs = SimpleNamespace(
                adjacency=np.stack([np.asarray(e.graph.adjacency, float) for e in envs]),
                pinning=np.stack([np.asarray(e.graph.pinning, float) for e in envs]),
                n_followers=self.n)
            estimator = LeaderEstimator(graphs, gains, order=2, dim=2)
        self._estimator, self._estimator_key = estimator, key
        return estimator


# -- a member's part of the step (the env's face reads its rows through these) -----------------


def task_vector(env, layout: dict, dlayout: dict) -> np.ndarray:
    """The numbers of ``env``'s task for the compiled step (``ftf_mj.native.envtask``, ``T_*``)."""
    T = np.zeros(envtask.T_SIZE)
    T[envtask.T_LAYOUT] = env.LAYOUT
    T[envtask.T_JOINTS] = float(env.domain.joint_observation)
    T[envtask.T_BOUND] = env.OBS_BOUND
    T[envtask.T_HORIZON] = env.episode_steps * env.control_period
    T[envtask.T_ACTION_BOUND] = env.action_bound
    T[envtask.T_NORMALIZE] = float(env.normalize_actions)
    T[envtask.T_CLIP] = float(env.clip_actions)
    T[envtask.T_HIGH] = 1.0 if env.normalize_actions else env.action_bound
    T[envtask.T_REWARD] = REWARD_CODES[env.reward_mode]
    T[envtask.T_SCALE] = env.tracking_scale
    T[envtask.T_EFFORT] = env.effort_weight
    T[envtask.T_W_TRACKING] = env.weights["tracking"]
    T[envtask.T_W_VELOCITY] = env.weights["velocity"]
    T[envtask.T_W_CONTROL] = env.weights["control"]
    T[envtask.T_PERIOD] = env.control_period
    T[envtask.T_LP:envtask.T_LW + 1] = env._scales()
    T[envtask.T_FEATURES] = env.n_features if env.observation_mode == "flat" else 0
    T[envtask.T_LINKS] = envstep.float_row_width(env.n_agents)
    for i, (name, _) in enumerate(envtask.X_FIELDS):
        T[envtask.T_X + i] = layout[name][0]
    for i, key in enumerate(envtask.DICT_FIELDS):
        T[envtask.T_D + i] = dlayout["fields"][key][0] if key in dlayout["fields"] else -1
    return T



def sampled_estimate(env) -> dict:
    """estimator="sampled": the estimate after the coming control period, explicit Euler
    in ``frame_skip`` sub-steps of dt with the broadcasts (the pinned leader rows) held at
    their step-start values. With communication faults each sub-step uses the graph of its
    own time's interval, and the leader rows are the step-start leader state wherever that
    interval pins a follower."""
    core, k = env._core, env._k
    leader = core.dictbuf_leader([k])[0]
    est, state, h = env._estimator, env._sampled_state, env.scenario.sim.dt
    t0 = None
    if env._schedule is not None:
        t0 = float(core.time[k, 0])
        seen = env.dict_observation()["pinning"] > 0
        held = leader[np.flatnonzero(seen)[0]] if seen.any() else \
            core.leader[k].reshape(2, 2)
        leader = np.broadcast_to(held, np.shape(leader))
    for j in range(env.frame_skip):
        d = est.derivative(state, leader, None if t0 is None else t0 + j * h)
        state = integrate(state, d, h)
    return state



def member_result(env, stepped: bool):
    """(observation, reward, terminated, truncated, info) of this member's step (the
    core's arrays after it; ``stepped``: it did not diverge)."""
    truncated = env._steps >= env.episode_steps
    if not stepped:
        return _diverged(env, truncated)
    core, k, n = env._core, env._k, env.n_agents
    info: dict[str, Any] = {"time": float(core.time[k, 0]),
                            "leader": core.leader[k].reshape(2, 2).copy()}
    info.update(step_terms(env.reward_mode, core.terms[k]))
    gain = core.gain[k].reshape(n, 2).copy()
    info.update({"tracking_error": core.e[k].copy(), "velocity_error": core.ev[k].copy(),
                 "u": core.u[k].reshape(n, 2).copy(), "fault_gain": gain,
                 "fault_bias": core.bias[k].reshape(n, 2).copy(),
                 "fault_sign": np.sign(gain)})
    if env.reward_mode == "ratio":  # follower i's term of the team's mean
        info["agent_rewards"] = core.agent_r[k].copy()
    if truncated:
        env._phase = "ended"
        info["metrics"] = env._episode_metrics(None)
    return env._observation(), float(core.terms[k, 3]), False, bool(truncated), info


def _diverged(env, truncated: bool):
    """The step that diverged: named by the simulation's checks, charged, the episode's
    end; the observation is the last finite one."""
    sim, core, k = env.simulation, env._core, env._k
    if core.status[k] == envstep.INPUT:
        exc = input_divergence(core.u[k].reshape(env.n_agents, 2), sim.t)
    else:
        try:
            sim.check()
            exc = Divergence("the step diverged", t=sim.t)  # pragma: no cover
        except Divergence as found:
            exc = found
    divergence = {"cause": exc.cause, "t": exc.t if exc.t is not None else sim.t,
                  "agent": exc.agent, "quantity": exc.quantity}
    env._phase = "ended"
    env._divergence = divergence
    info: dict[str, Any] = {"time": sim.t, "leader": sim.leader_state().copy(),
                            "divergence": divergence}
    reward, terms = divergence_reward(env)
    info.update(terms)
    if env.reward_mode == "ratio":  # 0 for every follower
        info["agent_rewards"] = np.zeros(env.n_agents)
    core.ret[k] += reward
    info["metrics"] = env._episode_metrics(divergence)
    return env._observation(), float(reward), True, bool(truncated), info



def logged(env) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The member's episode log so far: times (K,), errors (K, N), leader positions (K, 2) of
    the logged steps (the reset's included: a diverging step logs nothing), and their
    efforts (K - 1,) (copies)."""
    core, k, n = env._core, env._k, env.n_agents
    rows = 0 if env._phase == "new" else env._steps + (env._divergence is None)
    return (core.log_t[k, :rows].copy(), core.log_e[k, :rows * n].reshape(rows, n).copy(),
            core.log_leader[k, :2 * rows].reshape(rows, 2).copy(),
            core.log_effort[k, :max(rows - 1, 0)].copy())


def metrics(env, divergence: dict | None) -> dict:
    """The member's episode metrics (``ftf_mj.envs.reward.episode_metrics``)."""
    t, e, _, effort = logged(env)
    core, k = env._core, env._k
    return episode_metrics(t, e, effort, float(core.umax[k, 0]), float(core.ret[k]),
                           env._steps, divergence, env._metric_window(float(t[-1])),
                           env.success_tolerance)


def log_dict(env) -> dict:
    """The member's episode log (t, e, leader, effort as lists; umax, return)."""
    t, e, leader, effort = logged(env)
    core, k = env._core, env._k
    return {"t": list(t), "e": list(e), "leader": list(leader), "effort": list(effort),
            "umax": float(core.umax[k, 0]), "return": float(core.ret[k])}


def estimate_state(env) -> dict | None:
    """The member's estimate (xhat, eta, xi, rho) at the current time: the numpy one
    (estimator="sampled") or the one the physics integrates, from ``act``."""
    if env.estimator == "sampled":
        return env._sampled_state
    sim = env.simulation
    rows = np.stack([sim.data.act[a:a + ESTIMATE_SIZE] for a in sim.native.estimate_adr])
    return _ESTIMATE.unpack(rows)


def member_state(env) -> dict:
    """What rebuilds the env exactly: the constructor's arguments, the episode's scenario,
    the random generator, MuJoCo's full integration state (the integrated estimate inside
    it), the member's rows (readouts, log), the numpy estimate (estimator="sampled"); the
    compiled model, its engine plugin instance and the renderer are rebuilt."""
    sim, core, k = env.simulation, env._core, env._k
    spec = int(mujoco.mjtState.mjSTATE_INTEGRATION)
    physics = np.empty(mujoco.mj_stateSize(sim.model, spec))
    mujoco.mj_getState(sim.model, sim.data, physics, spec)
    state = {"scenario": env.scenario, "physics": physics, "phase": env._phase,
             "steps": env._steps, "ret": float(core.ret[k]), "x": core.X[k].copy(),
             "flat": core.flat[k].copy(), "dict": core.dictbuf[k].copy(),
             "sampled": env._sampled_state, "divergence": env._divergence,
             "np_random": env._np_random, "np_random_seed": env._np_random_seed,
             "spec": env.spec, "render_mode": env.render_mode, "init": env._init_args}
    return copy.deepcopy(state)


def restore_member(env, state: dict) -> None:
    """``member_state`` back into a freshly made ``env``."""
    if state["scenario"] != env.scenario:
        env.scenario = state["scenario"]
        env.simulation = env._make_simulation(env.scenario)
        env._set_graph(env.simulation.graph)
        env._core.attach(env._k)
    sim, core, k = env.simulation, env._core, env._k
    mujoco.mj_setState(sim.model, sim.data, state["physics"],
                       int(mujoco.mjtState.mjSTATE_INTEGRATION))
    mujoco.mj_forward(sim.model, sim.data)
    core.steps[k], core.ret[k] = state["steps"], state["ret"]
    core.X[k], core.flat[k], core.dictbuf[k] = state["x"], state["flat"], state["dict"]
    env._phase = state["phase"]
    env._sampled_state = state["sampled"]
    env._divergence = state["divergence"]
    env._np_random = state["np_random"]
    env._np_random_seed = state["np_random_seed"]
    env.spec = state["spec"]


__all__ = ["EnvCore", "estimate_state", "log_dict", "logged", "member_result", "member_state",
           "metrics", "restore_member", "sampled_estimate", "task_vector"]

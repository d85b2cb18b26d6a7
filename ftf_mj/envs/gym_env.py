"""Gymnasium environments on the one simulation core: ``ftf_mj/Formation-v0`` and
``ftf_mj/Manipulators-v0`` (Sections V-A and V-B of the paper as a control benchmark).

The environment is a thin face on ``ftf_mj.sim.loop.Simulation``: ``step`` calls
``Simulation.step(u)`` ``frame_skip`` times (faults, plant terms, leader / desired trajectory
and divergence checks all run there) and turns ``Simulation.observe()`` into the observation
dictionary below. Nothing here re-implements the step.

Information pattern (Assumption 3 and Problem 1 of the paper): row ``i`` of every per-agent
field of the observation is what follower ``i + 1`` may use in a distributed law: its own
measurements, the leader's state only where it is pinned (a_i0 > 0), its in-neighbours'
broadcast positions and velocities (zero where a_ij = 0), and its own row of the graph.
``agent_view(obs, i)`` cuts that row out; the PettingZoo face gives each agent exactly that.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

if sys.platform.startswith("linux"):  # headless rendering (platform notes section 7)
    os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym 
import mujoco 
import numpy as np 
from gymnasium import spaces 

from ftf_mj.config import Scenario, override 
from ftf_mj.errors import ConfigError, Divergence 
from ftf_mj.faults import FaultSpec 
from ftf_mj.graph import CommGraph 
from ftf_mj.scenarios import get_scenario 
from ftf_mj.sim.loop import Simulation 

#: Bound |u_ij| <= ACTION_BOUND[kind] of the action Box (N for point masses, N m for arms).
#: The paper's Nussbaum law commands thousands of units in its transients because |g_i| can be
#: as small as 0.02 (p_i = 0.1, cos t + 1.2 = 0.2), so the bounds leave it room.
ACTION_BOUND = {"agents": 1000.0, "manipulators": 5000.0}
#: What ``randomize`` may draw (``True`` = all of them).
RANDOMIZE_PARTS = ("initial", "faults", "graph")
#: Ranges of the randomised draws (uniform unless stated).
INITIAL_POSITION_NOISE = 0.5  # agents: +- m added to each initial coordinate
INITIAL_VELOCITY_NOISE = 0.2  # agents: +- m/s
INITIAL_JOINT_NOISE = 0.15  # arms: +- rad added to q(0)
INITIAL_JOINT_RATE_NOISE = 0.1  # arms: +- rad/s
COEFFICIENT_RANGE = (0.1, 0.6)  # |p_i| of g_i, sign drawn fair
FAULT_GAIN_RANGE = (0.2, 1.0)  # extra step fault: phi multiplier on one follower
FAULT_BIAS = 2.0  # extra step fault: psi offset in [-FAULT_BIAS, FAULT_BIAS] (input units)
MAX_EXTRA_EDGES = 3  # random graph: 0..3 extra follower -> follower edges
RESET_OPTIONS = ("randomize", "qpos", "qvel")


def _as_parts(value: Any, name: str) -> tuple[str, ...]:
    if value is True:
        return RANDOMIZE_PARTS
    if value is False or value is None:
        return ()
    if isinstance(value, str):
        value = (value,)
    try:
        parts = tuple(value)
    except TypeError:
        raise ConfigError(f"{name} must be a bool or a list of {', '.join(RANDOMIZE_PARTS)}, "
                          f"got {value!r}") from None
    bad = [p for p in parts if p not in RANDOMIZE_PARTS]
    if bad:
        raise ConfigError(f"{name}: unknown part(s) {', '.join(map(repr, bad))}; valid parts: "
                          f"{', '.join(RANDOMIZE_PARTS)}")
    return tuple(p for p in RANDOMIZE_PARTS if p in parts)


def resolve_env_scenario(scenario: str | Scenario, overrides: Mapping[str, Any] | None,
                         duration: float | None, dt: float | None) -> Scenario:
    """Preset (by name) + dotted-key ``overrides`` + ``duration``/``dt`` -> a validated Scenario."""
    sc = get_scenario(scenario) if isinstance(scenario, str) else scenario
    if not isinstance(sc, Scenario):
        raise ConfigError(f"scenario must be a preset name or a Scenario, got {scenario!r}")
    overrides = {} if overrides is None else overrides
    if not isinstance(overrides, Mapping):
        raise ConfigError(f"overrides must be a dict of dotted keys, e.g. {{'gains.k2': 40}}, "
                          f"got {overrides!r}")
    for kwarg, key, value in (("duration", "sim.duration", duration), ("dt", "sim.dt", dt)):
        if value is not None and key in overrides:
            raise ConfigError(f"give either {kwarg}= or overrides['{key}'], not both")
    pending = list(overrides.items())
    for key, _ in pending:
        if not isinstance(key, str):
            raise ConfigError(f"override keys must be dotted strings, got {key!r}")
    # Fields validated together (graph.preset="custom" needs graph.edges) may be given in any
    # order: a key that fails is retried after the others; the last error is the one raised.
    while pending:
        failed, error = [], None
        for key, value in pending:
            try:
                sc = override(sc, key, value)
            except ConfigError as exc:
                failed.append((key, value))
                error = ConfigError(f"overrides[{key!r}]: {exc}")
        if len(failed) == len(pending):
            raise error from None
        pending = failed
    if dt is not None:
        sc = override(sc, "sim.dt", float(dt))
    if duration is not None:
        sc = override(sc, "sim.duration", float(duration))
    return sc


def agent_view(obs: Mapping[str, np.ndarray], i: int) -> dict[str, np.ndarray]:
    """What follower ``i + 1`` (0-based row ``i``) sees: its rows of the per-agent fields, plus
    the shared clock. The result matches ``FtfParallelEnv.observation_space(agent)``."""
    out = {}
    for key, value in obs.items():
        if key == "time":
            out[key] = value.copy()
        elif key in ("pinning", "leader_mask"):
            out[key] = value[i:i + 1].copy()
        else:
            out[key] = value[i].copy()
    return out


def graph_from_observation(obs: Mapping[str, np.ndarray]) -> CommGraph:
    """The communication graph written in the static fields ``adjacency`` and ``pinning``."""
    adjacency = np.asarray(obs["adjacency"], dtype=float)
    pinning = np.asarray(obs["pinning"], dtype=float)
    n = pinning.shape[-1]
    edges = [(0, i + 1, float(pinning[i])) for i in range(n) if pinning[i] > 0]
    edges += [(j + 1, i + 1, float(adjacency[i, j])) for i in range(n) for j in range(n)
              if adjacency[i, j] > 0]
    return CommGraph.from_edges(edges, n)


class FormationTrackingEnv(gym.Env):
    """Fault-tolerant distributed formation tracking (Feng & Hu) as a Gymnasium environment.

    Registered as ``ftf_mj/Formation-v0`` (``FormationEnv``, point masses) and
    ``ftf_mj/Manipulators-v0`` (``ManipulatorsEnv``, two-link arms); this base class accepts a
    scenario of either kind.

    ## Description

    N followers (N = 6 in the presets) must track a leader: the point masses of Example A keep
    a hexagon (offsets Delta_i) around a nonlinear leader, the arms of Example B track the circle
    x_d(t) with their tips in task space. Every follower's actuators are faulty with an unknown,
    possibly negative control coefficient g_i (applied force g phi u + g psi, Section V), and
    the plant has unknown drift, friction and disturbances. Only some followers hear the leader
    (the pinned ones, a_i0 > 0); the others hear in-neighbours of the digraph. The scenario
    (``ftf_mj.scenarios``) fixes all of it; the environment steps ``Simulation``.

    ## Action Space

    ``Box(-b, b, (N, 2), float32)``: the designed inputs u_i of all followers *before* faults
    (forces (N) on the x/y slides of a point mass, joint torques (N m) tau_1, tau_2 of an arm),
    row i = follower i + 1. b = ``action_bound``. With ``normalize_actions=True`` the Box is
    ``[-1, 1]`` and u = b * action. Actions outside the Box are clipped to it unless
    ``clip_actions=False`` (then any finite action is applied as given; needed to run the
    paper's unbounded Nussbaum law exactly). One env step applies u for ``frame_skip`` physics
    steps (zero-order hold); one env step is one control period ``frame_skip * dt``.

    ## Observation Space

    ``Dict`` of ``Box(-inf, inf)`` arrays of dtype ``observation_dtype`` (float32 by default).
    Per-agent fields have a leading axis N; row i is follower i + 1's own information:

    ======================  =========  ==========================================================
    time                    (1,)       simulated time t (s), the shared clock
    position                (N, 2)     own output y_i: point-mass position (m), or the arm's
                                       task-space tip position x_i in its base frame (m)
    velocity                (N, 2)     own velocity (m/s): y_i' or the tip's x_i'
    q                       (N, 2)     arms only: own joint angles (rad)
    qdot                    (N, 2)     arms only: own joint velocities (rad/s)
    leader                  (N, 2, 2)  leader state (x_{0,1}, x_{0,2}) (position, velocity) as
                                       seen by follower i: exactly zero unless a_i0 > 0
    leader_mask             (N,)       1 where follower i hears the leader (a_i0 > 0), else 0
    neighbour_position      (N, N, 2)  [i, j] = position of follower j + 1 if a_ij > 0
                                       (i hears j's broadcast), else 0
    neighbour_velocity      (N, N, 2)  [i, j] = velocity of follower j + 1 if a_ij > 0, else 0
    adjacency               (N, N)     a_ij, static (row i: whom follower i hears)
    pinning                 (N,)       a_i0, static
    offset                  (N, 2)     agents only: own formation offset Delta_i (m), static
    ======================  =========  ==========================================================

    The true fault state, the true leader and the other agents' private data are never in the
    observation (see ``info``).

    ## Reward

    With e_i the tracking error (||y_i - y_0 - Delta_i|| for agents, ||x_i - x_d|| for arms),
    ev_i the velocity error (||y_i' - y_0'||, ||x_i' - x_d'||) and u the designed input::

        reward = -(tracking_weight * mean_i e_i^2 + velocity_weight * mean_i ev_i^2
                   + control_weight * mean_i ||u_i / action_bound||^2) * control_period

    evaluated after the step, so the return approximates minus the time integral of the cost
    and does not depend on the control period. A divergence ends the episode with reward
    ``-divergence_penalty``. ``info`` holds ``reward_tracking``, ``reward_velocity``,
    ``reward_control`` (the three signed terms), ``tracking_error`` and ``velocity_error``
    (N,), the true fault state per actuator ``fault_gain`` = g phi, ``fault_bias`` = g psi,
    ``fault_sign`` = sign(g phi) (each (N, 2), from ``StepFrame``), the true ``leader``
    (2, 2) and ``time``.

    ## Starting State

    The scenario's initial state (``initial.*``) at t = 0 with the nominal model. Reset options
    (``env.reset(seed=..., options={...})``): ``qpos``/``qvel`` (N, 2) start from the given joint
    state; ``randomize`` (as the constructor argument) draws, from ``self.np_random``:
    ``initial`` = uniform noise on the initial state (agents +-0.5 m, +-0.2 m/s; arms +-0.15 rad,
    +-0.1 rad/s, non-singular), ``faults`` = random coefficients |p_i| in [0.1, 0.6] with random
    sign plus a step fault on one random follower (onset uniform in the episode, phi multiplier
    in [0.2, 1], psi offset in [-2, 2]), ``graph`` = a random spanning tree rooted at the leader
    plus 0..3 extra edges. The same seed gives the same episode exactly.

    ## Episode End

    ``terminated`` when the simulation diverges (``ftf_mj.errors.Divergence`` from
    ``Simulation.step``: non-finite state, |u| beyond MuJoCo's limit, a MuJoCo bad-state
    warning); ``info["divergence"]`` then names cause, t, agent and quantity, and the
    observation is the last finite one. ``truncated`` after ``duration`` simulated seconds.

    ## Arguments

    ``gym.make("ftf_mj/Formation-v0", **kwargs)``; all but ``scenario`` are keyword-only:

    ======================  ===================  ================================================
    scenario                "agents" /           scenario preset name (``ftf_mj.scenarios``),
                            "manipulators"       e.g. "agents-paper"; must match the env's kind
    overrides               None                 dict of dotted scenario keys, validated, e.g.
                                                 {"gains.k2": 40, "faults.enabled": False}
    duration                None                 episode length in simulated s (None: the
                                                 scenario's sim.duration)
    dt                      None                 physics step in s (None: the scenario's sim.dt)
    frame_skip              1                    physics steps per env step; 1 = the paper's
                                                 setting (control period = physics step)
    tracking_weight         1.0                  weight of mean e_i^2
    velocity_weight         0.1                  weight of mean ev_i^2
    control_weight          0.01                 weight of mean ||u_i / action_bound||^2
    divergence_penalty      100.0                reward of a step that diverges is minus this
    action_bound            None                 b of the action Box (None: 1000.0 for agents,
                                                 5000.0 for arms, ``ACTION_BOUND``)
    normalize_actions       False                action in [-1, 1], u = action_bound * action
    clip_actions            True                 clip actions to the Box before applying them
    observation_dtype       "float32"            "float32" or "float64" (exact reproduction of
                                                 ``rollout`` by a policy needs float64)
    randomize               False                True, False or a list of "initial", "faults",
                                                 "graph" drawn at every reset
    render_mode             None                 None or "rgb_array" (mujoco.Renderer, headless)
    camera                  "overview"           camera name ("overview"; agents also "follow")
    width                   320                  rendered image width in pixels (<= 640)
    height                  240                  rendered image height in pixels (<= 480)
    ======================  ===================  ================================================

    A coarser, faster setting for learning: ``dt=1e-3, frame_skip=10`` (100 Hz control).

    ## Version History

    * v0: initial version (issue #5).
    """

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 30}
    KIND: str | None = None
    DEFAULT_SCENARIO: str | None = None

    def __init__(self, scenario: str | Scenario | None = None, *,
                 overrides: Mapping[str, Any] | None = None, duration: float | None = None,
                 dt: float | None = None, frame_skip: int = 1, tracking_weight: float = 1.0,
                 velocity_weight: float = 0.1, control_weight: float = 0.01,
                 divergence_penalty: float = 100.0, action_bound: float | None = None,
                 normalize_actions: bool = False, clip_actions: bool = True,
                 observation_dtype: str = "float32", randomize: bool | Sequence[str] = False,
                 render_mode: str | None = None, camera: str = "overview", width: int = 320,
                 height: int = 240):
        scenario = self.DEFAULT_SCENARIO if scenario is None else scenario
        if scenario is None:
            raise ConfigError("scenario is required (a preset name such as 'agents')")
        sc = resolve_env_scenario(scenario, overrides, duration, dt)
        if self.KIND is not None and sc.kind != self.KIND:
            raise ConfigError(f"scenario {sc.name!r} is of kind {sc.kind!r}, but "
                              f"{type(self).__name__} needs kind {self.KIND!r}")
        if not isinstance(frame_skip, (int, np.integer)) or isinstance(frame_skip, bool) \
                or frame_skip < 1:
            raise ConfigError(f"frame_skip must be an integer >= 1, got {frame_skip!r}")
        for name, value in (("tracking_weight", tracking_weight),
                            ("velocity_weight", velocity_weight),
                            ("control_weight", control_weight),
                            ("divergence_penalty", divergence_penalty)):
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ConfigError(f"{name} must be a finite number >= 0, got {value!r}")
        bound = ACTION_BOUND[sc.kind] if action_bound is None else action_bound
        if not isinstance(bound, (int, float)) or not (math.isfinite(bound) and bound > 0):
            raise ConfigError(f"action_bound must be a finite positive number, got "
                              f"{action_bound!r}")
        if observation_dtype not in ("float32", "float64"):
            raise ConfigError(f"observation_dtype must be 'float32' or 'float64', got "
                              f"{observation_dtype!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"render_mode must be None or one of "
                              f"{self.metadata['render_modes']}, got {render_mode!r}")
        cameras = ("overview", "follow") if sc.kind == "agents" else ("overview",)
        if camera not in cameras:
            raise ConfigError(f"camera must be one of {', '.join(cameras)} for {sc.kind}, got "
                              f"{camera!r}")
        for name, value, limit in (("width", width, 640), ("height", height, 480)):
            if not isinstance(value, (int, np.integer)) or not 1 <= value <= limit:
                raise ConfigError(f"{name} must be an integer in 1..{limit}, got {value!r}")
        self.randomize = _as_parts(randomize, "randomize")
        self.scenario = sc  # the resolved scenario of the current episode
        self.base_scenario = sc  # before any per-episode randomisation
        self.kind = sc.kind
        self.n_agents = sc.n_followers
        self.frame_skip = int(frame_skip)
        self.control_period = sc.sim.dt * self.frame_skip
        self.episode_steps = max(1, round(sc.sim.duration / self.control_period))
        self.weights = {"tracking": float(tracking_weight), "velocity": float(velocity_weight),
                        "control": float(control_weight)}
        self.divergence_penalty = float(divergence_penalty)
        self.action_bound = float(bound)
        self.normalize_actions = bool(normalize_actions)
        self.clip_actions = bool(clip_actions)
        self.dtype = np.dtype(observation_dtype)
        self.render_mode = render_mode
        self.camera = camera
        self.width, self.height = int(width), int(height)
        self.metadata = {**type(self).metadata,
                         "render_fps": round(min(1.0 / self.control_period, 1000.0))}
        self.possible_agent_names = [f"{'arm' if self.kind == 'manipulators' else 'agent'}_{i}"
                                     for i in range(1, self.n_agents + 1)]
        self._renderer = None
        self.simulation = Simulation(sc)
        self._set_graph(self.simulation.graph)
        n, f32 = self.n_agents, np.float32
        high = 1.0 if self.normalize_actions else self.action_bound
        self.action_space = spaces.Box(-high, high, (n, 2), f32)
        self.observation_space = spaces.Dict(
            {k: spaces.Box(-np.inf, np.inf, shape, self.dtype)
             for k, shape in self.observation_shapes().items()})
        self._steps = 0
        self._last_obs: dict | None = None

    # -- spaces -----------------------------------------------------------------------------
    def observation_shapes(self) -> dict[str, tuple[int, ...]]:
        n = self.n_agents
        shapes = {"time": (1,), "position": (n, 2), "velocity": (n, 2)}
        if self.kind == "manipulators":
            shapes.update({"q": (n, 2), "qdot": (n, 2)})
        shapes.update({"leader": (n, 2, 2), "leader_mask": (n,), "neighbour_position": (n, n, 2),
                       "neighbour_velocity": (n, n, 2), "adjacency": (n, n), "pinning": (n,)})
        if self.kind == "agents":
            shapes["offset"] = (n, 2)
        return shapes

    def _set_graph(self, graph: CommGraph) -> None:
        self.graph = graph
        self._neighbours = (np.asarray(graph.adjacency) > 0)[:, :, None]  # (N, N, 1)
        self._static = {"leader_mask": (np.asarray(graph.pinning) > 0).astype(self.dtype),
                        "adjacency": np.asarray(graph.adjacency, dtype=self.dtype),
                        "pinning": np.asarray(graph.pinning, dtype=self.dtype)}
        if self.kind == "agents":
            self._static["offset"] = np.asarray(self.scenario.plant.offsets, dtype=self.dtype)
        sim = self.simulation
        self._act_ids = sim.index.actuator_ids  # (N, 2): (agent, input) -> actuator id

    # -- observation ------------------------------------------------------------------------
    def _observation(self, o=None) -> dict[str, np.ndarray]:
        o = self.simulation.observe() if o is None else o
        dt = self.dtype
        pos, vel = np.asarray(o.position), np.asarray(o.velocity)
        obs = {"time": np.array([o.t], dtype=dt), "position": pos.astype(dt),
               "velocity": vel.astype(dt)}
        if self.kind == "manipulators":
            obs["q"] = np.asarray(o.q).astype(dt)
            obs["qdot"] = np.asarray(o.qdot).astype(dt)
        obs["leader"] = np.asarray(o.leader).astype(dt)
        obs["neighbour_position"] = np.where(self._neighbours, pos[None], 0.0).astype(dt)
        obs["neighbour_velocity"] = np.where(self._neighbours, vel[None], 0.0).astype(dt)
        for key, value in self._static.items():
            obs[key] = value.copy()
        return obs

    def _errors(self, o) -> tuple[np.ndarray, np.ndarray]:
        """(N,) true tracking and velocity errors against the leader / x_d (privileged)."""
        leader = self.simulation.leader_state()
        pos = np.asarray(o.position) - leader[0]
        if self.kind == "agents":
            pos = pos - np.asarray(self.scenario.plant.offsets)
        vel = np.asarray(o.velocity) - leader[1]
        return np.linalg.norm(pos, axis=-1), np.linalg.norm(vel, axis=-1)

    # -- Gymnasium API ----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = {} if options is None else dict(options)
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise ConfigError(f"unknown reset option(s) {', '.join(map(repr, unknown))}; valid "
                              f"options: {', '.join(RESET_OPTIONS)}")
        parts = _as_parts(options.get("randomize", self.randomize), "options['randomize']")
        sc = self._draw_scenario(parts)
        if sc != self.scenario or self.simulation.scenario != sc:
            self._close_renderer()
            self.scenario = sc
            self.simulation = Simulation(sc)
            self._set_graph(self.simulation.graph)
        qpos, qvel = self._initial_state(parts, options)
        self.simulation.reset(qpos, qvel)
        self._steps = 0
        o = self.simulation.observe()
        obs = self._observation(o)
        self._last_obs = obs
        e, ev = self._errors(o)
        info = {"time": self.simulation.t, "tracking_error": e, "velocity_error": ev,
                "leader": self.simulation.leader_state().copy(),
                "graph_edges": np.array(self.graph.edges, dtype=float)}
        return obs, info

    def _draw_scenario(self, parts: tuple[str, ...]) -> Scenario:
        sc = self.base_scenario
        rng = self.np_random
        n = self.n_agents
        if "faults" in parts:
            p = rng.uniform(*COEFFICIENT_RANGE, n) * rng.choice([-1.0, 1.0], n)
            who = int(rng.integers(1, n + 1))
            prefix = f"{'arm' if self.kind == 'manipulators' else 'agent'}{who}"
            step = FaultSpec(kind="step", actuators=(prefix,),
                             start=float(rng.uniform(0.0, sc.sim.duration)),
                             gain=float(rng.uniform(*FAULT_GAIN_RANGE)),
                             bias=float(rng.uniform(-FAULT_BIAS, FAULT_BIAS)))
            coefficient = dataclasses.replace(sc.faults.coefficient, p=tuple(p.tolist()))
            sc = dataclasses.replace(sc, faults=dataclasses.replace(
                sc.faults, coefficient=coefficient, faults=tuple(sc.faults.faults) + (step,)))
        if "graph" in parts:
            extra = int(rng.integers(0, MAX_EXTRA_EDGES + 1))
            graph = dataclasses.replace(sc.graph, preset="random", extra_edges=extra)
            sim = dataclasses.replace(sc.sim, seed=int(rng.integers(0, 2 ** 31 - 1)))
            sc = dataclasses.replace(sc, graph=graph, sim=sim)
        return sc

    def _initial_state(self, parts: tuple[str, ...], options: dict
                       ) -> tuple[np.ndarray, np.ndarray]:
        n = self.n_agents
        q0, v0 = self.simulation.initial_state()
        q0, v0 = np.array(q0, dtype=float), np.array(v0, dtype=float)
        if "initial" in parts:
            rng = self.np_random
            if self.kind == "agents":
                q0 = q0 + rng.uniform(-INITIAL_POSITION_NOISE, INITIAL_POSITION_NOISE, (n, 2))
                v0 = v0 + rng.uniform(-INITIAL_VELOCITY_NOISE, INITIAL_VELOCITY_NOISE, (n, 2))
            else:
                base = q0
                for _ in range(100):  # keep away from the singular stretched/folded arm
                    q0 = base + rng.uniform(-INITIAL_JOINT_NOISE, INITIAL_JOINT_NOISE, (n, 2))
                    if np.all(np.abs(np.sin(q0[:, 1])) > 0.05):
                        break
                v0 = v0 + rng.uniform(-INITIAL_JOINT_RATE_NOISE, INITIAL_JOINT_RATE_NOISE,
                                      (n, 2))
        for key, default in (("qpos", q0), ("qvel", v0)):
            if key in options:
                value = np.asarray(options[key], dtype=float)
                if value.shape != (n, 2) or not np.all(np.isfinite(value)):
                    raise ConfigError(f"options['{key}'] must be a finite ({n}, 2) array, got "
                                      f"shape {value.shape}")
                if key == "qpos":
                    q0 = value
                else:
                    v0 = value
        return q0, v0

    def input_from_action(self, action: np.ndarray) -> np.ndarray:
        """The designed input u (N, 2), float64, that ``step(action)`` applies."""
        u = np.asarray(action, dtype=float)
        if u.size != self.n_agents * 2:
            raise ConfigError(f"action must have {self.n_agents * 2} entries (shape "
                              f"({self.n_agents}, 2)), got shape {u.shape}")
        u = u.reshape(self.n_agents, 2)
        if self.clip_actions:
            high = 1.0 if self.normalize_actions else self.action_bound
            u = np.clip(u, -high, high)
        if self.normalize_actions:
            u = u * self.action_bound
        return u

    def step(self, action):
        u = self.input_from_action(action)
        sim = self.simulation
        divergence = None
        frame = None
        try:
            frame = sim.step(u, nstep=self.frame_skip)
        except Divergence as exc:
            divergence = {"cause": exc.cause, "t": exc.t if exc.t is not None else sim.t,
                          "agent": exc.agent, "quantity": exc.quantity}
        self._steps += 1
        truncated = self._steps >= self.episode_steps
        info: dict[str, Any] = {"time": sim.t, "leader": sim.leader_state().copy()}
        if divergence is not None:
            obs = self._observation()
            if not all(np.all(np.isfinite(v)) for v in obs.values()):
                obs = {k: v.copy() for k, v in self._last_obs.items()}
            info["divergence"] = divergence
            info.update({"reward_tracking": 0.0, "reward_velocity": 0.0, "reward_control": 0.0,
                         "reward_divergence": -self.divergence_penalty})
            self._last_obs = obs
            return obs, -self.divergence_penalty, True, bool(truncated), info
        o = sim.observe()
        obs = self._observation(o)
        self._last_obs = obs
        e, ev = self._errors(o)
        w, h = self.weights, self.control_period
        terms = {"reward_tracking": -w["tracking"] * float(np.mean(e ** 2)) * h,
                 "reward_velocity": -w["velocity"] * float(np.mean(ev ** 2)) * h,
                 "reward_control": -w["control"] * float(
                     np.mean(np.sum((u / self.action_bound) ** 2, axis=-1))) * h}
        reward = float(sum(terms.values()))
        ids = self._act_ids
        gain = np.asarray(frame.gain)[ids]
        info.update(terms)
        info.update({"tracking_error": e, "velocity_error": ev, "fault_gain": gain,
                     "fault_bias": np.asarray(frame.bias)[ids], "fault_sign": np.sign(gain)})
        return obs, reward, False, bool(truncated), info

    # -- rendering --------------------------------------------------------------------------
    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            try:
                self._renderer = mujoco.Renderer(self.simulation.model, self.height, self.width)
            except Exception as exc:  # no GL platform: say how to get one
                raise RuntimeError(
                    f"could not create a MuJoCo renderer ({exc}); for headless rendering set "
                    f"MUJOCO_GL=egl (or osmesa) before mujoco is first imported") from exc
        r = self._renderer
        r.update_scene(self.simulation.data, camera=self.camera)
        r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False  # 4x faster in software GL
        return r.render()

    def _close_renderer(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def close(self):
        self._close_renderer()
        super().close()


class FormationEnv(FormationTrackingEnv):
    """``ftf_mj/Formation-v0``: six point masses in a hexagon around the nonlinear leader
    (Example A, scenario ``agents`` or ``agents-paper``). Documentation: ``FormationTrackingEnv``
    (observation ``offset`` = Delta_i; no ``q``/``qdot``; cameras "overview", "follow")."""

    KIND = "agents"
    DEFAULT_SCENARIO = "agents"


class ManipulatorsEnv(FormationTrackingEnv):
    """``ftf_mj/Manipulators-v0``: six Table I two-link arms track the circle in task space
    (Example B, scenario ``manipulators`` or ``manipulators-paper``). Documentation:
    ``FormationTrackingEnv`` (observation adds ``q``/``qdot``; actions are joint torques)."""

    KIND = "manipulators"
    DEFAULT_SCENARIO = "manipulators"


ENV_CLASSES = {"agents": FormationEnv, "manipulators": ManipulatorsEnv}


def make_env(scenario: str = "agents", **kwargs) -> FormationTrackingEnv:
    """The Gymnasium env for a scenario of either kind (without ``gym.make``'s wrappers)."""
    kind = (get_scenario(scenario) if isinstance(scenario, str) else scenario).kind
    return ENV_CLASSES[kind](scenario, **kwargs)


__all__ = ["ACTION_BOUND", "RANDOMIZE_PARTS", "FormationEnv", "FormationTrackingEnv",
           "ManipulatorsEnv", "agent_view", "graph_from_observation", "make_env",
           "resolve_env_scenario"]

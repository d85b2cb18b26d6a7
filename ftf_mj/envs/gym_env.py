"""Gymnasium tasks on the one simulation core (Sections V-A and V-B of the paper as a benchmark).

**Legacy:** the v1 ids below stay registered, unchanged; the benchmark's tasks are the ladder's
``ftf_mj/Formation-L<k>-v2`` / ``ftf_mj/Manipulators-L<k>-v2`` (``ftf_mj.envs.ladder_env``,
``docs/ladder.md``), built on ``FtfEnvBase``.

The environment is a face on ``ftf_mj.sim.loop.Simulation``: ``step`` is the step the vector
env runs too (``ftf_mj.envs.core.EnvCore``, here with one member), one native call: the
designed input held for ``frame_skip`` physics steps (faults, plant terms, leader and the
divergence checks are the simulation's), or, with ``controller="paper"``, the paper's law
compiled inside MuJoCo, then the observation, errors, reward terms and log (compiled too,
``ftf_mj.native.envtask``). Nothing here re-implements the dynamics.

Registered ids (``import ftf_mj``; ``ftf_mj.ENV_IDS``), all at dt = 1e-3 s and a 10 ms control
period (``frame_skip = 10``):

==================================  =============================================================
ftf_mj/Formation-v1                 point masses, the paper's faults, 500 steps (5 s)
ftf_mj/FormationNoFaults-v1         ... no faults, g_i = 1 (the nominal plant)
ftf_mj/FormationRandomFaults-v1     ... coefficients and a step fault drawn from the seed
ftf_mj/FormationRandomGraph-v1      ... a random leader-rooted digraph drawn from the seed
ftf_mj/Manipulators-v1              two-link arms, the paper's faults, 300 steps (3 s)
ftf_mj/ManipulatorsNoFaults-v1      ... no faults
ftf_mj/ManipulatorsRandomFaults-v1  ... random faults
ftf_mj/ManipulatorsRandomGraph-v1   ... random graph
ftf_mj/Formation-v0                 legacy (see Version History of ``FtfEnvBase``)
ftf_mj/Manipulators-v0              legacy
==================================  =============================================================

``gym.make_vec(id, num_envs=K, vectorization_mode="vector_entry_point")`` steps K of them
natively together (``ftf_mj.envs.vector_env.FtfVectorEnv``; ``import ftf_mj.envs`` gives the
ids their vector entry points). ``FtfEnvBase`` is the shared base; ``FormationEnv`` and
``ManipulatorsEnv`` are the two tasks (each bound to its domain, ``ftf_mj.domains``).

Information pattern (Assumption 3 and Problem 1 of the paper): what follower ``i + 1`` may use
in a distributed law is its own measurements, the leader's state only where it is pinned
(a_i0 > 0), its in-neighbours' broadcasts (zero where a_ij = 0) and its own row of the graph.
Row ``i`` of the flat observation (``obs.reshape(N, F)[i]``) and of every per-agent field of
the dictionary observation is exactly that; the PettingZoo face gives each agent its row.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ftf_mj.config import Scenario
from ftf_mj.controllers import make_controller
from ftf_mj.controllers.estimator import LeaderEstimator
from ftf_mj.domains import Domain, domain_of
from ftf_mj.domains.agents import AGENTS
from ftf_mj.domains.manipulators import MANIPULATORS
from ftf_mj.envs.arguments import check_arguments
from ftf_mj.envs.core import (
    EnvCore,
    estimate_state,
    log_dict,
    logged,
    member_result,
    member_state,
    metrics,
    restore_member,
)
from ftf_mj.envs.episodes import (
    RANDOMIZE_PARTS,
    as_parts,
    begin_episode,
    draw_initial_state,
    draw_scenario,
    first_result,
    real_array,
)
from ftf_mj.envs.observation import (
    OBS_BOUND,
    agent_view,
    feature_names,
    graph_from_observation,
    observation_shapes,
)
from ftf_mj.envs.render import SceneRenderer, style_model
from ftf_mj.envs.reward import REWARDS
from ftf_mj.envs.tasks import ACTION_BOUND, TASK_DEFAULTS, agent_names
from ftf_mj.errors import ConfigError
from ftf_mj.graph import CommGraph, build_graph
from ftf_mj.native import envtask
from ftf_mj.native.layout import ESTIMATOR_STATE, Fields
from ftf_mj.scenarios import get_scenario
from ftf_mj.sim.loop import Simulation, native_law

PHYSICS_DT = 1e-3  # s, the v1 physics step
FRAME_SKIP = 10  # physics steps per env step: a 10 ms control period
_ESTIMATE = Fields(*ESTIMATOR_STATE)


class FtfEnvBase(gym.Env):
    """Fault-tolerant distributed formation tracking (Feng & Hu) as a Gymnasium task: the
    shared base of the v1 tasks (legacy) and of the ladder's v2 tasks (``LadderEnv``).

    Registered as ``ftf_mj/Formation-v1`` (``FormationEnv``, the point-mass formation task)
    and ``ftf_mj/Manipulators-v1`` (``ManipulatorsEnv``, the two-link arm task) with the
    variants ``*NoFaults-v1``, ``*RandomFaults-v1``, ``*RandomGraph-v1`` (``ftf_mj.ENV_IDS``);
    this base class accepts a scenario of any domain (``ftf_mj.domains``).
    ``FormationTrackingEnv`` is its former name, kept as an alias.

    ## Description

    N followers (N = 6 in the presets) must track a leader: the point masses of Example A keep
    a hexagon (offsets Delta_i) around a nonlinear leader, the arms of Example B track the circle
    x_d(t) with their tips in task space. Every follower's actuators are faulty with an unknown,
    possibly negative control coefficient g_i (applied force g phi u + g psi, Section V), and
    the plant has unknown drift, friction and disturbances. Only some followers hear the leader
    (the pinned ones, a_i0 > 0); the others hear in-neighbours of the digraph. The scenario
    (``ftf_mj.scenarios``) fixes all of it; the environment steps ``Simulation``.

    ## Action Space

    ``Box(-1, 1, (N, 2), float32)``: the designed inputs u_i = b * action_i of all followers
    *before* faults (forces (N) on the x/y slides of a point mass, joint torques (N m) of an
    arm), row i = follower i + 1, b = ``action_bound``. With ``normalize_actions=False`` the
    Box is ``[-b, b]`` and the action is u itself. Actions outside the Box are clipped to it
    unless ``clip_actions=False``. One env step holds u for ``frame_skip`` physics steps
    (zero-order hold): one control period ``frame_skip * dt`` = 10 ms by default.

    With ``controller="paper"`` the paper's law (estimator + Nussbaum fault-tolerant controller)
    runs compiled inside the physics at every integrator stage, the continuous-time closed loop
    of the paper, and the action is **ignored**: the env is then the model-based reference,
    not a 100 Hz policy (``PaperPolicy`` selects it). Any compiled law runs so by its registry
    name (``controller="oracle"``, a user's ``register_native_law``; ``NativePolicy``).

    ## Observation Space

    ``observation="flat"`` (default): ``Box(-100, 100, (N * F,), float32)``, N rows of F
    features (``obs.reshape(N, F)``, names in ``env.feature_names``), each row only what
    follower i may use, clipped to +-100. Formation coordinates z_i = y_i - Delta_i (agents)
    or the tip x_i (arms); v_i its velocity; (zhat_i, vhat_i) the follower's own estimate of
    the leader from the paper's distributed estimator (E0)-(Fb), run by the env on the
    broadcasts (a communication layer, the same for every policy; ``estimator``: "sampled",
    the v1 default, advances it between env steps by ``frame_skip`` explicit-Euler sub-steps
    of dt with the broadcasts held at their step-start values; "integrated" integrates it inside
    the physics with the plant, on the broadcasts of every integrator stage, as the ladder's v2
    tasks do):

    ======================  =====  ==============================================================
    est_err                 4      (z_i - zhat_i, v_i - vhat_i): own error against own estimate
    leader_err              4      (z_i - y_0, v_i - y_0') where pinned (a_i0 > 0), else 0
    pinning                 1      a_i0
    nb_rel                  4(N-1) per other follower j (in index order, j != i):
                                   a_ij > 0 ? (z_i - z_j, v_i - v_j) : 0
    nb_weight               N-1    a_ij of those slots
    own                     4      (v_i, vhat_i)
    joints                  6      arms only: sin q_i, cos q_i, q_i' (rad, rad/s)
    phase                   1      t / episode length
    ======================  =====  ==============================================================

    F = 39 (agents) or 45 (arms) for N = 6. ``observation="dict"``: the full graph-shaped
    ``Dict`` of ``Box(-inf, inf)`` arrays of dtype ``observation_dtype`` (row i = follower
    i + 1's information):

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

    With communication faults (``graph.faults``, ``ftf_mj.comm``) the links follow the
    schedule: the fields above (``adjacency``, ``pinning``, ``leader_mask``, the neighbour and
    leader rows, ``nb_weight``, ``nb_rel``, ``leader_err``) are those of the interval
    containing the observation's time, and the env's estimator uses each sub-step's (or
    stage's) interval;
    a ``stale`` broadcast is refused with a ``ConfigError`` (the compiled estimator of
    ``python -m ftf_mj.run`` holds it).

    The true fault state, the true leader and the other agents' private data are never in the
    observation (see ``info``). ``env.dict_observation()`` returns the dictionary in either mode
    (the baselines' controllers read it; it carries the same distributed information).

    ## Reward

    ``reward="bounded"`` (default), the same formula for every controller, with e_i the
    tracking error (||y_i - y_0 - Delta_i|| for agents, ||x_i - x_d|| for arms) after the step,
    s = ``tracking_scale``, u_i the designed input at the step's start (the held action, or the
    native law's ctrl) and b = ``action_bound``::

        reward_tracking = -mean_i tanh(e_i^2 / s^2)                      in [-1, 0]
        reward_effort   = -effort_weight * mean_i min(||u_i / b||^2 / 2, 1) in [-w, 0]
        reward          = reward_tracking + reward_effort               in [-(1 + w), 0]

    A divergence ends the episode and that step is charged the worst per-step reward
    -(1 + effort_weight) for itself and every remaining step of the episode, so diverging never
    pays better than tracking badly. ``reward="cost"`` is the v0 reward (see Version History).
    ``info`` holds ``reward_tracking``, ``reward_effort``, ``tracking_error`` and
    ``velocity_error`` (N,), ``u`` (N, 2), the true fault state per actuator ``fault_gain`` = g
    phi, ``fault_bias`` = g psi, ``fault_sign`` (each (N, 2)), the true ``leader`` (2, 2) and
    ``time``; the reset's ``info`` also the episode's graph, ``graph_adjacency`` (N, N) a_ij and
    ``graph_pinning`` (N,) a_i0. At the episode's end ``info["metrics"]`` holds ``return``,
    ``steps``, ``diverged``, ``rms_tracking_error`` (max over followers of the RMS error over
    the final window, the last min(5 s | 10 s, T/2) as ``ftf_mj.sim.metrics``),
    ``mean_rms_tracking_error``, ``settling_time`` (first time after which every error stays
    below the success tolerance, ``ftf_mj.sim.metrics.settling_time``; None if never),
    ``effort`` (mean ||u_i / b||^2), ``max_abs_input`` and ``success`` (no divergence and
    rms_tracking_error < ``success_tolerance``).

    ## Starting State

    The scenario's initial state (``initial.*``) at t = 0 with the nominal model, plus
    (``randomize`` containing "initial", the v1 default) uniform noise drawn from the reset
    seed: agents +-0.5 m, +-0.2 m/s; arms +-0.15 rad, +-0.1 rad/s (non-singular). "faults" draws
    coefficients |p_i| in [0.1, 0.6] with random sign plus a step fault on one random follower
    (onset uniform in the episode, phi multiplier in [0.2, 1], psi offset in [-2, 2]); "graph" a
    random spanning tree rooted at the leader plus 0..3 extra edges. The same seed gives the
    same episode exactly; different seeds different ones. Reset options: ``qpos``/``qvel``
    (N, 2) start from the given joint state; ``randomize`` overrides the constructor's.

    ## Episode End

    ``terminated`` when the simulation diverges (``ftf_mj.errors.Divergence``: non-finite
    state, |u| beyond MuJoCo's limit, a MuJoCo bad-state warning, the native law's status);
    ``info["divergence"]`` names cause, t, agent and quantity, and the observation is the last
    finite one. ``truncated`` after ``duration`` s (``episode_steps`` env steps; the registered
    ``max_episode_steps`` is the same number). ``step`` after the end, before the first
    ``reset`` or after ``close`` raises ``RuntimeError``.

    ## Arguments

    ``gym.make("ftf_mj/Formation-v1", **kwargs)``; all but ``scenario`` are keyword-only:

    ======================  ===================  ================================================
    scenario                the task's preset    scenario preset name (``ftf_mj.scenarios``),
                                                 e.g. "agents-paper"; must match the env's domain
    overrides               None                 dict of dotted scenario keys, validated, e.g.
                                                 {"gains.k2": 40}
    duration                None                 episode length in s (None: 5.0 for agents,
                                                 3.0 for arms, ``TASK_DEFAULTS``)
    dt                      0.001                physics step in s (None: the scenario's)
    frame_skip              10                   physics steps per env step
    faults                  "paper"              "paper": the scenario's faults; "off": g = 1
    randomize               ("initial",)         parts drawn from the reset seed
                                                 (``RANDOMIZE_PARTS``), True = all, False none
    controller              None                 "paper" (or a compiled law, "oracle"): it runs
                                                 natively inside the physics, actions ignored
    estimator               "sampled"            the env's estimator: "sampled" (numpy, explicit
                                                 Euler between steps) or "integrated" (inside
                                                 the physics, with the plant)
    observation             "flat"               "flat" (Box) or "dict" (graph-shaped Dict)
    reward                  "bounded"            "bounded" (above) or "cost" (v0's)
    tracking_scale          None                 s of the tracking term (None: 1.0 for agents,
                                                 0.1 for arms)
    effort_weight           0.1                  w of the effort term
    success_tolerance       None                 RMS error for success (None: 0.25 agents,
                                                 0.05 arms)
    tracking_weight         1.0                  reward="cost": weight of mean e_i^2
    velocity_weight         0.1                  reward="cost": weight of mean ev_i^2
    control_weight          0.01                 reward="cost": weight of mean ||u_i / b||^2
    divergence_penalty      100.0                reward="cost": reward of a diverging step
    action_bound            None                 b (None: 1000.0 for agents, 5000.0 for arms,
                                                 ``ACTION_BOUND``)
    normalize_actions       True                 action Box [-1, 1] (u = b * action)
    clip_actions            True                 clip actions to the Box
    observation_dtype       "float32"            dtype of the dict observation ("float64")
    render_mode             None                 None or "rgb_array" ("human" would abort
                                                 headless runs)
    camera                  None                 None: a camera that frames the team; or a
                                                 scene camera: "overview", "follow" (agents)
    width                   320                  rgb_array width, 1..1920 (1280 for 720p)
    height                  240                  rgb_array height, 1..1080 (720 for 720p)
    ======================  ===================  ================================================

    ## Version History

    * v1: dt = 1e-3 s, 10 ms control period (frame_skip 10), episodes of 500 (agents) / 300
      (arms) steps with ``max_episode_steps`` in the spec, actions normalised to [-1, 1],
      initial conditions drawn from the reset seed, the bounded reward with the divergence
      charge and the episode metrics, flat per-agent Box observations with the env-side
      distributed estimator, variants NoFaults / RandomFaults / RandomGraph, the native
      ``controller="paper"`` option, pickling, a framing camera and per-agent colours.
      Since then, with every number unchanged: the step is one compiled call (input, physics,
      checks, observation, reward, log; ``ftf_mj.envs.core``), and the ``estimator`` argument
      (default "sampled", v1's) can move the estimator inside the physics ("integrated").
    * v0: kept as registered (``FormationEnvV0`` / ``ManipulatorsEnvV0``): the scenario's dt,
      frame_skip 1, the scenario's 30 s duration, no max_episode_steps, unnormalised actions,
      no randomisation, the dictionary observation and the "cost" reward
      -(tracking_weight mean e_i^2 + velocity_weight mean ev_i^2 + control_weight mean
      ||u_i/b||^2) * control_period with -divergence_penalty on a diverging step. Changed in
      v0 too: ``step`` after the end raises.
    """

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 100}
    DOMAIN: Domain | None = None  # the domain a subclass's scenarios must belong to
    DEFAULT_SCENARIO: str | None = None
    RANDOMIZE_PARTS: ClassVar[tuple[str, ...]] = RANDOMIZE_PARTS  # what ``randomize`` may draw
    OBS_BOUND: ClassVar[float] = OBS_BOUND  # the flat observation's Box and clipping bound
    REWARDS: ClassVar[tuple[str, ...]] = REWARDS  # the reward modes a task offers
    LAYOUT: ClassVar[int] = envtask.LEGACY  # the flat observation's layout (ftf_mj.native.envtask)

    def __init__(self, scenario: str | Scenario | None = None, *,
                 overrides: Mapping[str, Any] | None = None, duration: float | None = None,
                 dt: float | None = 0.001, frame_skip: int = 10, faults: str = "paper",
                 randomize: bool | Sequence[str] = ("initial",), controller: str | None = None,
                 estimator: str = "sampled", observation: str = "flat", reward: str = "bounded",
                 tracking_scale: float | None = None, effort_weight: float = 0.1,
                 success_tolerance: float | None = None, tracking_weight: float = 1.0,
                 velocity_weight: float = 0.1, control_weight: float = 0.01,
                 divergence_penalty: float = 100.0, action_bound: float | None = None,
                 normalize_actions: bool = True, clip_actions: bool = True,
                 observation_dtype: str = "float32", render_mode: str | None = None,
                 camera: str | None = None, width: int = 320, height: int = 240):
        self._init_args = (scenario, {k: v for k, v in locals().items()
                                      if k not in ("self", "scenario", "__class__")})
        sc, domain, task, bound = check_arguments(
            type(self), scenario, overrides, duration, dt, frame_skip, faults, controller,
            observation, reward, estimator, tracking_scale, success_tolerance, tracking_weight,
            velocity_weight, control_weight, divergence_penalty, effort_weight, action_bound,
            observation_dtype, render_mode, camera, width, height)
        self.randomize = as_parts(randomize, "randomize", self.RANDOMIZE_PARTS)
        self.scenario = sc  # the resolved scenario of the current episode
        self.base_scenario = sc  # before any per-episode randomisation
        self.kind = sc.kind
        self.domain = domain
        self.task = task
        self.n_agents = n = sc.n_followers
        self.frame_skip = int(frame_skip)
        self.control_period = sc.sim.dt * self.frame_skip
        self.episode_steps = max(1, round(sc.sim.duration / self.control_period))
        self.faults = faults
        self.controller = controller
        self.estimator = estimator
        self.observation_mode = observation
        self.reward_mode = reward
        self.tracking_scale = float(tracking_scale or task.tracking_scale)
        self.success_tolerance = float(success_tolerance or task.success_tolerance)
        self.effort_weight = float(effort_weight)
        # the worst per-step reward, the divergence's charge (``ftf_mj.envs.reward``)
        self.worst_reward = 0.0 if reward == "ratio" else -(1.0 + self.effort_weight)
        self.weights = {"tracking": float(tracking_weight), "velocity": float(velocity_weight),
                        "control": float(control_weight)}
        self.divergence_penalty = float(divergence_penalty)
        self.action_bound = bound
        self.normalize_actions = bool(normalize_actions)
        self.clip_actions = bool(clip_actions)
        self.dtype = np.dtype(observation_dtype)
        self.render_mode = render_mode
        self.camera = camera
        self.width, self.height = int(width), int(height)
        self.metadata = {**type(self).metadata,
                         "render_fps": round(min(1.0 / self.control_period, 1000.0))}
        self.possible_agent_names = agent_names(domain, n)
        self.feature_names = self._feature_names()
        self.n_features = len(self.feature_names)
        self._renderer = None
        self._sampled_state: dict | None = None  # estimator="sampled": the numpy estimate
        self.simulation = self._make_simulation(sc)
        self._set_graph(self.simulation.graph)
        model = self.simulation.model
        cameras = [model.camera(i).name for i in range(model.ncam)]
        if camera is not None and camera not in cameras:
            raise ConfigError(f"camera must be None (frames the team) or one of the scene's "
                              f"cameras {', '.join(cameras)}, got {camera!r}")
        high = 1.0 if self.normalize_actions else self.action_bound
        self.action_space = spaces.Box(-high, high, (n, 2), np.float32)
        self.dict_space = spaces.Dict(
            {k: spaces.Box(-np.inf, np.inf, shape, self.dtype)
             for k, shape in self.observation_shapes().items()})
        if observation == "flat":
            self.observation_space = spaces.Box(-self.OBS_BOUND, self.OBS_BOUND,
                                                (n * self.n_features,), np.float32)
        else:
            self.observation_space = self.dict_space
        self._phase = "new"  # new | running | ended | closed
        self._divergence: dict | None = None  # what ended the episode, if it diverged
        self._core: EnvCore
        self._k = 0
        EnvCore([self])  # this env's arrays and step (a vector env re-homes it in its own)

    @classmethod
    def _legacy_duration(cls) -> bool:
        """v0: ``duration=None`` means the scenario's own sim.duration."""
        return False

    # -- construction -----------------------------------------------------------------------
    def _make_simulation(self, sc: Scenario) -> Simulation:
        graph = build_graph(sc.graph, sc.n_followers, sc.sim.seed)
        law = None
        if self.controller is not None:
            law = make_controller(sc, graph, self.controller)
            if not native_law(sc, law):
                raise ConfigError(f"controller {self.controller!r} has no compiled kernel for "
                                  f"{sc.name!r} with sim.law = {sc.sim.law!r}")
        sim = Simulation(sc, graph, law=law, estimate=self.estimator == "integrated")
        style_model(sim.model, sc)
        self._estimator = LeaderEstimator(sim.graph, sc.estimator, order=2, dim=2)
        return sim

    def _feature_names(self) -> list[str]:
        """Names of the F columns of one agent's row of the flat observation."""
        return feature_names(self.domain, self.n_agents)

    def observation_shapes(self) -> dict[str, tuple[int, ...]]:
        """Shapes of the dictionary observation's fields."""
        return observation_shapes(self.domain, self.n_agents, self.task.offset_field)

    def _scales(self) -> tuple[float, float, float]:
        """The flat observation's position, velocity and joint-velocity scales (v1: none)."""
        return 1.0, 1.0, 1.0

    def _set_graph(self, graph: CommGraph) -> None:
        self.graph = graph
        schedule = getattr(graph, "schedule", None)
        if schedule is not None and schedule.stale:
            raise ConfigError("the env's estimator does not model stale broadcasts "
                              "(graph.faults kind 'stale'); run such a scenario with "
                              "python -m ftf_mj.run, where the compiled estimator holds them")
        self._schedule = schedule
        self._offset_arr = np.asarray(self.domain.offsets(self.scenario), dtype=float)

    # -- observation ------------------------------------------------------------------------
    def _observation(self):
        """The observation of the current time (a fresh array or dictionary)."""
        if self.observation_mode == "dict":
            return self.dict_observation()
        return self._core.flat[self._k].copy()

    @property
    def _last_obs(self):
        return self._observation()

    def dict_observation(self) -> dict[str, np.ndarray]:
        """The dictionary observation of the current time (whatever ``observation`` is)."""
        if self._phase == "new":
            raise RuntimeError("call reset() first")
        return self._core.dict_row(self._k, self.dtype)

    def agent_rows(self, obs: np.ndarray) -> np.ndarray:
        """A flat observation as its (N, F) per-agent rows."""
        return np.asarray(obs).reshape(self.n_agents, self.n_features)

    @property
    def _est_state(self) -> dict | None:
        """The env's estimate (xhat, eta, xi, rho) of the current time."""
        return estimate_state(self)

    # -- Gymnasium API ----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        begin_episode(self, seed, options)
        self._core.observe(self._k)
        return first_result(self)

    def _draw_scenario(self, parts: tuple[str, ...]) -> Scenario:
        return draw_scenario(self.base_scenario, parts, self.np_random, self.domain,
                             self.n_agents)

    def _initial_state(self, parts: tuple[str, ...], options: dict
                       ) -> tuple[np.ndarray, np.ndarray]:
        q0, v0 = self.simulation.initial_state()
        return draw_initial_state(q0, v0, parts, options, self.np_random, self.task,
                                  self.n_agents)

    def input_from_action(self, action: np.ndarray) -> np.ndarray:
        """The designed input u (N, 2), float64, that ``step(action)`` applies."""
        u = real_array(action, (self.n_agents, 2), "action")
        if self.clip_actions:
            high = 1.0 if self.normalize_actions else self.action_bound
            u = np.clip(u, -high, high)
        if self.normalize_actions:
            u = u * self.action_bound
        return u

    def _check_can_step(self) -> None:
        if self._phase == "running":
            return
        name = type(self).__name__
        if self._phase == "closed":
            raise RuntimeError(f"{name}.step() after close(); make a new env")
        if self._phase == "ended":
            raise RuntimeError(f"{name}.step() after the episode ended (terminated or "
                               f"truncated); call reset() first")
        raise RuntimeError(f"{name}.step() before reset(); call reset() first")

    def step(self, action):
        self._check_can_step()
        core, k = self._core, self._k
        if self.simulation.law is None:  # a compiled law ignores the action
            core.action3[k] = real_array(action, (self.n_agents, 2), "action")
        return member_result(self, core.step_one(k, self.frame_skip))

    @property
    def _steps(self) -> int:
        return int(self._core.steps[self._k])

    def _metric_window(self, t_end: float) -> float:
        """Seconds at the episode's end over which the RMS errors of the metrics are taken."""
        return min(self.domain.metric_window, t_end / 2) if t_end > 0 else 0.0

    @property
    def _log(self) -> dict:
        """The episode's log (t, e, leader, effort, umax, return) as lists and numbers."""
        return log_dict(self)

    def tracking_log(self) -> tuple[np.ndarray, np.ndarray]:
        """The episode so far: times (K,) and true tracking errors e_i (K, N), one row per env
        step (the reset's included), as ``info["tracking_error"]`` gave them."""
        t, e, _, _ = logged(self)
        return t, e

    def episode_metrics(self, divergence: dict | None = None) -> dict:
        """The metrics ``info["metrics"]`` holds at the episode's end, of the episode so far
        (``divergence``: the ``info["divergence"]`` that ended it, if any)."""
        return self._episode_metrics(divergence)

    def _episode_metrics(self, divergence: dict | None) -> dict:
        return metrics(self, divergence)

    # -- pickling ---------------------------------------------------------------------------
    def __getstate__(self) -> dict:
        """What rebuilds the env exactly (``ftf_mj.envs.core.member_state``)."""
        return member_state(self)

    def __setstate__(self, state: dict) -> None:
        scenario, kwargs = state["init"]
        type(self).__init__(self, scenario, **kwargs)
        restore_member(self, state)

    # -- rendering --------------------------------------------------------------------------
    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._phase == "closed":
            raise RuntimeError(f"{type(self).__name__}.render() after close()")
        if self._renderer is None:
            self._renderer = SceneRenderer(self.simulation, self.width, self.height,
                                           camera=self.camera,
                                           trail=lambda: list(logged(self)[2]))
        return self._renderer.render()

    def _close_renderer(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def close(self):
        self._close_renderer()
        self._phase = "closed"
        super().close()


#: The former name of ``FtfEnvBase`` (tests, docs and users' code import it).
FormationTrackingEnv = FtfEnvBase


class FormationEnv(FtfEnvBase):
    """``ftf_mj/Formation-v1``: six point masses in a hexagon around the nonlinear leader
    (Example A, scenario ``agents`` or ``agents-paper``). Documentation: ``FtfEnvBase``
    (dict observation ``offset`` = Delta_i; no ``q``/``qdot``; cameras "overview", "follow")."""

    DOMAIN = AGENTS
    DEFAULT_SCENARIO = "agents-v1"  # the preset as it was when v1 was made (legacy)


class ManipulatorsEnv(FtfEnvBase):
    """``ftf_mj/Manipulators-v1``: six Table I two-link arms track the circle in task space
    (Example B, scenario ``manipulators`` or ``manipulators-paper``). Documentation:
    ``FtfEnvBase`` (adds joint features; actions are joint torques)."""

    DOMAIN = MANIPULATORS
    DEFAULT_SCENARIO = "manipulators-v1"  # the preset as it was when v1 was made (legacy)


#: The v1 task class of each domain (by ``Domain.name``).
ENV_CLASSES = {cls.DOMAIN.name: cls for cls in (FormationEnv, ManipulatorsEnv)}


def make_env(scenario: str | Scenario = AGENTS.name, **kwargs) -> FtfEnvBase:
    """The v1 Gymnasium env for a scenario of any domain (without ``gym.make``'s wrappers)."""
    domain = domain_of(get_scenario(scenario) if isinstance(scenario, str) else scenario)
    try:
        cls = ENV_CLASSES[domain.name]
    except KeyError:
        raise ConfigError(f"no v1 task for domain {domain.name!r}; tasks: "
                          f"{', '.join(ENV_CLASSES)}") from None
    return cls(scenario, **kwargs)


__all__ = ["ACTION_BOUND", "OBS_BOUND", "RANDOMIZE_PARTS", "TASK_DEFAULTS", "FormationEnv",
           "FormationTrackingEnv", "FtfEnvBase", "ManipulatorsEnv", "agent_view",
           "feature_names", "graph_from_observation", "make_env", "real_array"]

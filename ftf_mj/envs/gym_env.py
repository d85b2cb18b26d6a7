"""Gymnasium tasks on the one simulation core (Sections V-A and V-B of the paper as a benchmark).

**Legacy:** the v1 ids below stay registered, unchanged; the benchmark's tasks are the ladder's
``ftf_mj/Formation-L<k>-v2`` / ``ftf_mj/Manipulators-L<k>-v2`` (``ftf_mj.envs.ladder_env``,
``docs/ladder.md``), built on ``FtfEnvBase``.

The environment is a thin face on ``ftf_mj.sim.loop.Simulation``: ``step`` holds the designed
input for ``frame_skip`` physics steps (``Simulation.step``; faults, plant terms, leader and the
divergence checks all run there), or, with ``controller="paper"``, lets the paper's law run
compiled inside MuJoCo for those steps (``Simulation.advance``). Nothing here re-implements
the dynamics.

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

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from ftf_mj.config import Scenario, override, set_fields
from ftf_mj.controllers.compiled import native_law_names
from ftf_mj.controllers.registry import PAPER
from ftf_mj.domains import Domain, domain_of
from ftf_mj.domains.agents import AGENTS
from ftf_mj.domains.manipulators import MANIPULATORS
from ftf_mj.envs.tasks import ACTION_BOUND, TASK_DEFAULTS, agent_names, task_defaults
from ftf_mj.errors import ConfigError, Divergence
from ftf_mj.faults import FaultSpec
from ftf_mj.graph import CommGraph, build_graph
from ftf_mj.scenarios import get_scenario
from ftf_mj.sim.loop import Simulation

PHYSICS_DT = 1e-3  # s, the v1 physics step
FRAME_SKIP = 10  # physics steps per env step: a 10 ms control period
OBS_BOUND = 100.0  # flat observations are clipped to [-OBS_BOUND, OBS_BOUND]
#: Final window of the episode metrics: the last min(domain.metric_window, T / 2) seconds
#: (``ftf_mj.sim.metrics`` takes 5 s / 10 s of a 30 s run; a short episode its second half).
#: What ``randomize`` may draw (``True`` = all of them).
RANDOMIZE_PARTS = ("initial", "faults", "graph")
#: Ranges of the randomised draws (uniform unless stated); the initial-state noise is the
#: domain's (``ftf_mj.envs.tasks.TaskDefaults``).
COEFFICIENT_RANGE = (0.1, 0.6)  # |p_i| of g_i, sign drawn fair
FAULT_GAIN_RANGE = (0.2, 1.0)  # extra step fault: phi multiplier on one follower
FAULT_BIAS = 2.0  # extra step fault: psi offset in [-FAULT_BIAS, FAULT_BIAS] (input units)
MAX_EXTRA_EDGES = 3  # random graph: 0..3 extra follower -> follower edges
RESET_OPTIONS = ("randomize", "qpos", "qvel")
OBSERVATIONS = ("flat", "dict")
REWARDS = ("bounded", "cost")
FAULT_MODES = ("paper", "off")


def _as_parts(value: Any, name: str, valid: tuple[str, ...] = RANDOMIZE_PARTS
              ) -> tuple[str, ...]:
    if value is True:
        return valid
    if value is False or value is None:
        return ()
    if isinstance(value, str):
        value = (value,)
    try:
        parts = tuple(value)
    except TypeError:
        raise ConfigError(f"{name} must be a bool or a list of {', '.join(valid)}, "
                          f"got {value!r}") from None
    bad = [p for p in parts if p not in valid]
    if bad:
        raise ConfigError(f"{name}: unknown part(s) {', '.join(map(repr, bad))}; valid parts: "
                          f"{', '.join(valid)}")
    return tuple(p for p in valid if p in parts)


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
    # One call of the config's override engine: the dotted keys grouped by their first
    # component, so fields validated together (graph.preset = "custom" with graph.edges) are
    # set together (``set_fields``), in any order.
    tables: dict[str, Any] = {}
    for key, value in overrides.items():
        if not isinstance(key, str):
            raise ConfigError(f"override keys must be dotted strings, got {key!r}")
        head, dot, rest = key.partition(".")
        if not dot:  # a whole field (e.g. "controller", or "gains" as a table)
            if head in tables:
                raise ConfigError(f"give either overrides[{head!r}] or its dotted keys, not both")
            tables[head] = value
        elif not isinstance(tables.setdefault(head, {}), dict) or head in overrides:
            raise ConfigError(f"give either overrides[{head!r}] or its dotted keys, not both")
        else:
            tables[head][rest] = value
    # dt first: the duration check (dt <= duration) then holds for short episodes
    if dt is not None:
        sc = override(sc, "sim.dt", float(dt))
    for head, table in tables.items():  # a string is read as the field's type, as --set
        if isinstance(table, dict) and dataclasses.is_dataclass(getattr(sc, head, None)):
            sc = override(sc, head, set_fields(getattr(sc, head), table, f"{head}.", text=True),
                          text=False)
        else:
            sc = set_fields(sc, {head: table}, text=True)
    if duration is not None:
        sc = override(sc, "sim.duration", float(duration))
    return sc


def faults_off(sc: Scenario) -> Scenario:
    """The scenario with healthy actuators: g_i = 1, phi = 1, psi = 0 (the nominal plant)."""
    coefficient = dataclasses.replace(sc.faults.coefficient, kind="none")
    return dataclasses.replace(sc, faults=dataclasses.replace(
        sc.faults, enabled=False, coefficient=coefficient))


def agent_view(obs: Mapping[str, np.ndarray], i: int) -> dict[str, np.ndarray]:
    """What follower ``i + 1`` (0-based row ``i``) sees in a dictionary observation: its rows
    of the per-agent fields, plus the shared clock (``FtfParallelEnv.observation_space``)."""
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


def feature_names(domain: Domain | str, n: int) -> list[str]:
    """Names of the F columns of one agent's row of the flat observation (``domain``: a Domain,
    a Scenario or a kind name)."""
    domain = domain if isinstance(domain, Domain) else domain_of(domain)
    names = ["est_err_x", "est_err_y", "est_err_vx", "est_err_vy",
             "leader_err_x", "leader_err_y", "leader_err_vx", "leader_err_vy", "pinning"]
    for s in range(n - 1):
        names += [f"nb{s}_rel_x", f"nb{s}_rel_y", f"nb{s}_rel_vx", f"nb{s}_rel_vy"]
    names += [f"nb{s}_weight" for s in range(n - 1)]
    names += ["vel_x", "vel_y", "est_vx", "est_vy"]
    if domain.joint_observation:  # the output is a tip: the joints are extra features
        names += ["sin_q1", "sin_q2", "cos_q1", "cos_q2", "qdot1", "qdot2"]
    names += ["phase"]
    return names


@dataclasses.dataclass
class PendingStep:
    """One env step between its phases (``FtfEnvBase.begin_step`` .. ``finish_step``)."""

    u: np.ndarray | None  # (N, 2) designed input (or the native law's ctrl)
    frame: Any  # ``StepFrame`` at the step's start (None if the input diverged)
    leader: np.ndarray  # (N, 2, 2) the pinned leader rows at the step's start (broadcasts)
    divergence: dict | None = None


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
    broadcasts (a communication layer, the same for every policy):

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
    containing the observation's time, and the env's estimator uses each sub-step's interval;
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

    def __init__(self, scenario: str | Scenario | None = None, *,
                 overrides: Mapping[str, Any] | None = None, duration: float | None = None,
                 dt: float | None = 0.001, frame_skip: int = 10, faults: str = "paper",
                 randomize: bool | Sequence[str] = ("initial",), controller: str | None = None,
                 observation: str = "flat", reward: str = "bounded",
                 tracking_scale: float | None = None, effort_weight: float = 0.1,
                 success_tolerance: float | None = None, tracking_weight: float = 1.0,
                 velocity_weight: float = 0.1, control_weight: float = 0.01,
                 divergence_penalty: float = 100.0, action_bound: float | None = None,
                 normalize_actions: bool = True, clip_actions: bool = True,
                 observation_dtype: str = "float32", render_mode: str | None = None,
                 camera: str | None = None, width: int = 320, height: int = 240):
        self._init_args = (scenario, {k: v for k, v in locals().items()
                                      if k not in ("self", "scenario", "__class__")})
        scenario = self.DEFAULT_SCENARIO if scenario is None else scenario
        if scenario is None:
            raise ConfigError("scenario is required (a preset name such as 'agents')")
        sc = resolve_env_scenario(scenario, overrides, duration, dt)
        domain = domain_of(sc)
        task = task_defaults(domain)
        if duration is None and not self._legacy_duration() \
                and "sim.duration" not in (overrides or {}):
            sc = override(sc, "sim.duration", task.duration)
        if self.DOMAIN is not None and domain != self.DOMAIN:
            raise ConfigError(f"scenario {sc.name!r} is of kind {sc.kind!r}, but "
                              f"{type(self).__name__} needs kind {self.DOMAIN.name!r}")
        if not isinstance(frame_skip, (int, np.integer)) or isinstance(frame_skip, bool) \
                or frame_skip < 1:
            raise ConfigError(f"frame_skip must be an integer >= 1, got {frame_skip!r}")
        if frame_skip > sc.sim.n_steps:  # one env step would be longer than the episode
            raise ConfigError(f"frame_skip = {frame_skip} physics steps of dt = {sc.sim.dt:g} s "
                              f"is longer than the episode ({sc.sim.duration:g} s, "
                              f"{sc.sim.n_steps} steps)")
        if faults not in FAULT_MODES:
            raise ConfigError(f"faults must be one of {', '.join(FAULT_MODES)} (random faults: "
                              f"randomize=['initial', 'faults']), got {faults!r}")
        if controller not in (names := [None, PAPER] + native_law_names(domain)):
            raise ConfigError(f"controller must be one of {', '.join(map(repr, names))} (the "
                              f"laws compiled into the physics; PD and consensus act through "
                              f"ftf_mj.controllers.policies at the control period), got "
                              f"{controller!r}")
        if observation not in OBSERVATIONS:
            raise ConfigError(f"observation must be 'flat' or 'dict', got {observation!r}")
        if reward not in REWARDS:
            raise ConfigError(f"reward must be 'bounded' or 'cost', got {reward!r}")
        for name, value in (("tracking_weight", tracking_weight),
                            ("velocity_weight", velocity_weight),
                            ("control_weight", control_weight),
                            ("divergence_penalty", divergence_penalty),
                            ("effort_weight", effort_weight)):
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ConfigError(f"{name} must be a finite number >= 0, got {value!r}")
        for name, value in (("tracking_scale", tracking_scale),
                            ("success_tolerance", success_tolerance)):
            if value is not None and not (isinstance(value, (int, float))
                                          and math.isfinite(value) and value > 0):
                raise ConfigError(f"{name} must be a finite positive number or None, got "
                                  f"{value!r}")
        bound = task.action_bound if action_bound is None else action_bound
        if not isinstance(bound, (int, float)) or not (math.isfinite(bound) and bound > 0):
            raise ConfigError(f"action_bound must be a finite positive number, got "
                              f"{action_bound!r}")
        if observation_dtype not in ("float32", "float64"):
            raise ConfigError(f"observation_dtype must be 'float32' or 'float64', got "
                              f"{observation_dtype!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"render_mode must be None or one of "
                              f"{self.metadata['render_modes']}, got {render_mode!r}")
        if camera is not None and not isinstance(camera, str):
            raise ConfigError(f"camera must be None or a camera name, got {camera!r}")
        for name, value, limit in (("width", width, 1920), ("height", height, 1080)):
            if not isinstance(value, (int, np.integer)) or not 1 <= value <= limit:
                raise ConfigError(f"{name} must be an integer in 1..{limit}, got {value!r}")
        if faults == "off":
            sc = faults_off(sc)
        self.randomize = _as_parts(randomize, "randomize", self.RANDOMIZE_PARTS)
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
        self.observation_mode = observation
        self.reward_mode = reward
        self.tracking_scale = float(tracking_scale or task.tracking_scale)
        self.success_tolerance = float(success_tolerance or task.success_tolerance)
        self.effort_weight = float(effort_weight)
        self.worst_reward = -(1.0 + self.effort_weight)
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
        self.possible_agent_names = agent_names(domain, n)
        self.feature_names = self._feature_names()
        self.n_features = len(self.feature_names)
        self._renderer = None
        self._others = np.array([[j for j in range(n) if j != i] for i in range(n)], dtype=int)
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
        self._steps = 0
        self._phase = "new"  # new | running | ended | closed
        self._last_obs = None
        self._last_dict: dict | None = None
        self._last_o = None  # the Observation behind the last observation
        self._est_state: dict | None = None
        self._log: dict = {}

    @classmethod
    def _legacy_duration(cls) -> bool:
        """v0: ``duration=None`` means the scenario's own sim.duration."""
        return False

    # -- construction -----------------------------------------------------------------------
    def _make_simulation(self, sc: Scenario) -> Simulation:
        graph = build_graph(sc.graph, sc.n_followers, sc.sim.seed)
        law = None
        if self.controller is not None:
            from ftf_mj.controllers import make_controller
            from ftf_mj.sim.loop import native_law

            law = make_controller(sc, graph, self.controller)
            if not native_law(sc, law):
                raise ConfigError(f"controller {self.controller!r} has no compiled kernel for "
                                  f"{sc.name!r} with sim.law = {sc.sim.law!r}")
        sim = Simulation(sc, graph, law=law)
        from ftf_mj.envs.render import style_model

        style_model(sim.model, sc)
        self._estimator = self._make_estimator(sc, sim.graph)
        return sim

    def _feature_names(self) -> list[str]:
        """Names of the F columns of one agent's row of the flat observation."""
        return feature_names(self.domain, self.n_agents)

    def _make_estimator(self, sc: Scenario, graph: CommGraph):
        from ftf_mj.controllers.estimator import LeaderEstimator

        return LeaderEstimator(graph, sc.estimator, order=2, dim=2)

    def observation_shapes(self) -> dict[str, tuple[int, ...]]:
        """Shapes of the dictionary observation's fields."""
        n = self.n_agents
        shapes = {"time": (1,), "position": (n, 2), "velocity": (n, 2)}
        if self.domain.joint_observation:
            shapes.update({"q": (n, 2), "qdot": (n, 2)})
        shapes.update({"leader": (n, 2, 2), "leader_mask": (n,), "neighbour_position": (n, n, 2),
                       "neighbour_velocity": (n, n, 2), "adjacency": (n, n), "pinning": (n,)})
        if self.task.offset_field:
            shapes["offset"] = (n, 2)
        return shapes

    def _offsets(self, sc: Scenario) -> np.ndarray:
        """(N, 2) formation offsets Delta_i (zeros where the domain has none)."""
        return np.asarray(self.domain.offsets(sc), dtype=float)

    def _set_graph(self, graph: CommGraph) -> None:
        self.graph = graph
        schedule = getattr(graph, "schedule", None)
        if schedule is not None and schedule.stale:
            raise ConfigError("the env's estimator does not model stale broadcasts "
                              "(graph.faults kind 'stale'); run such a scenario with "
                              "python -m ftf_mj.run, where the compiled estimator holds them")
        self._schedule = schedule
        self._link_interval = 0
        self._offset_arr = self._offsets(self.scenario)
        self._set_links(np.asarray(graph.adjacency, dtype=float),
                        np.asarray(graph.pinning, dtype=float))
        self._act_ids = self.simulation.index.actuator_ids  # (N, 2): actuator ids

    def _set_links(self, adjacency: np.ndarray, pinning: np.ndarray) -> None:
        """The links the observation follows: a_ij and a_i0 (of the schedule's interval with
        communication faults, ``ftf_mj.comm``)."""
        self._adjacency = adjacency
        self._pinning = pinning
        self._pinned = pinning > 0
        self._neighbours = (adjacency > 0)[:, :, None]  # (N, N, 1)
        rows = np.arange(self.n_agents)[:, None]
        self._slot_weight = adjacency[rows, self._others]  # (N, N-1)
        self._slot_mask = (self._slot_weight > 0)[:, :, None]
        self._static = {"leader_mask": self._pinned.astype(self.dtype),
                        "adjacency": adjacency.astype(self.dtype),
                        "pinning": pinning.astype(self.dtype)}
        if self.task.offset_field:
            self._static["offset"] = self._offset_arr.astype(self.dtype)

    def _follow_schedule(self, t: float) -> None:
        """Communication faults: the neighbour and leader fields of the interval containing t
        (a dropped link hides that neighbour's relative state, as it stops its broadcast)."""
        k = self._schedule.index(t)
        if k != self._link_interval:
            self._link_interval = k
            self._set_links(np.asarray(self._schedule.adjacency[k], dtype=float),
                            np.asarray(self._schedule.pinning[k], dtype=float))

    # -- observation ------------------------------------------------------------------------
    def _dict_observation(self, o) -> dict[str, np.ndarray]:
        dt = self.dtype
        pos, vel = np.asarray(o.position), np.asarray(o.velocity)
        obs = {"time": np.array([o.t], dtype=dt), "position": pos.astype(dt),
               "velocity": vel.astype(dt)}
        if self.domain.joint_observation:
            obs["q"] = np.asarray(o.q).astype(dt)
            obs["qdot"] = np.asarray(o.qdot).astype(dt)
        obs["leader"] = np.asarray(o.leader).astype(dt)
        obs["neighbour_position"] = np.where(self._neighbours, pos[None], 0.0).astype(dt)
        obs["neighbour_velocity"] = np.where(self._neighbours, vel[None], 0.0).astype(dt)
        for key, value in self._static.items():
            obs[key] = value.copy()
        return obs

    def _flat_rows(self, o) -> np.ndarray:
        """(N, F) float64 feature rows (before clipping)."""
        z = np.asarray(o.position) - self._offset_arr
        v = np.asarray(o.velocity)
        xhat = self._est_state["xhat"]
        lead = np.asarray(o.leader)
        est_err = np.concatenate([z - xhat[:, 0], v - xhat[:, 1]], axis=1)
        lead_err = np.where(self._pinned[:, None],
                            np.concatenate([z - lead[:, 0], v - lead[:, 1]], axis=1), 0.0)
        zv = np.concatenate([z, v], axis=1)  # (N, 4)
        rel = zv[:, None, :] - zv[self._others]  # (N, N-1, 4): i minus slot j
        rel = np.where(self._slot_mask, rel, 0.0)
        parts = [est_err, lead_err, self._pinning[:, None], rel.reshape(self.n_agents, -1),
                 self._slot_weight, v, xhat[:, 1]]
        if self.domain.joint_observation:
            q, qdot = np.asarray(o.q), np.asarray(o.qdot)
            parts += [np.sin(q), np.cos(q), qdot]
        parts.append(np.full((self.n_agents, 1), o.t / (self.episode_steps
                                                        * self.control_period)))
        return np.concatenate(parts, axis=1)

    def _observe(self, o):
        # the dictionary of the flat mode is built when asked for (``dict_observation``)
        if self._schedule is not None:
            self._follow_schedule(o.t)
        self._last_o = o
        self._last_dict = self._dict_observation(o) if self.observation_mode == "dict" else None
        if self.observation_mode == "dict":
            return self._last_dict
        rows = self._flat_rows(o)
        return np.clip(rows, -self.OBS_BOUND, self.OBS_BOUND).astype(np.float32).ravel()

    def dict_observation(self) -> dict[str, np.ndarray]:
        """The dictionary observation of the current time (whatever ``observation`` is)."""
        if self._last_dict is None:
            if getattr(self, "_last_o", None) is None:
                raise RuntimeError("call reset() first")
            self._last_dict = self._dict_observation(self._last_o)
        return {k: v.copy() for k, v in self._last_dict.items()}

    def agent_rows(self, obs: np.ndarray) -> np.ndarray:
        """A flat observation as its (N, F) per-agent rows."""
        return np.asarray(obs).reshape(self.n_agents, self.n_features)

    def _errors(self, o) -> tuple[np.ndarray, np.ndarray]:
        """(N,) true tracking and velocity errors against the leader / x_d (privileged)."""
        leader = self.simulation.leader_state()
        pos = np.asarray(o.position) - leader[0] - self._offset_arr
        vel = np.asarray(o.velocity) - leader[1]
        return np.linalg.norm(pos, axis=-1), np.linalg.norm(vel, axis=-1)

    def _advance_estimator(self, leader: np.ndarray) -> None:
        """Explicit Euler over the control period in ``frame_skip`` sub-steps of dt, the
        broadcasts (the pinned leader rows) held at their step-start values. With
        communication faults each sub-step uses the graph of its own time's interval, and the
        leader rows are the step-start leader state wherever that interval pins a follower."""
        est, state, h = self._estimator, self._est_state, self.scenario.sim.dt
        t0 = None
        if self._schedule is not None:
            t0 = self._last_o.t
            seen = np.asarray(self._last_o.pinning) > 0
            held = np.asarray(leader)[np.flatnonzero(seen)[0]] if seen.any() else \
                self.simulation.leader_state()
            leader = np.broadcast_to(held, np.shape(leader))
        for j in range(self.frame_skip):
            d = est.derivative(state, leader, None if t0 is None else t0 + j * h)
            state = {k: state[k] + h * d[k] for k in state}
        self._est_state = state

    # -- Gymnasium API ----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if self._phase == "closed":
            raise RuntimeError(f"{type(self).__name__} is closed; make a new env")
        super().reset(seed=seed)
        if options is not None and not isinstance(options, Mapping):
            raise ConfigError(f"reset options must be a dict, got {type(options).__name__}")
        options = {} if options is None else dict(options)
        unknown = sorted(set(options) - set(RESET_OPTIONS), key=repr)
        if unknown:
            raise ConfigError(f"unknown reset option(s) {', '.join(map(repr, unknown))}; valid "
                              f"options: {', '.join(RESET_OPTIONS)}")
        parts = _as_parts(options.get("randomize", self.randomize), "options['randomize']",
                          self.RANDOMIZE_PARTS)
        sc = self._draw_scenario(parts)
        if sc != self.scenario or self.simulation.scenario != sc:
            self._close_renderer()
            self.scenario = sc
            self.simulation = self._make_simulation(sc)
            self._set_graph(self.simulation.graph)
        qpos, qvel = self._initial_state(parts, options)
        sim = self.simulation
        sim.reset(qpos, qvel)
        if sim.law is not None:
            self._reset_law_state()
        self._steps = 0
        self._phase = "running"
        o = sim.observe()
        z = np.asarray(o.position) - self._offset_arr
        xhat0 = np.stack([z, np.asarray(o.velocity)], axis=-2)
        self._est_state = self._estimator.initial_state(xhat0)
        obs = self._observe(o)
        self._last_obs = obs
        e, ev = self._errors(o)
        self._log = {"t": [sim.t], "e": [e], "effort": [], "umax": 0.0, "return": 0.0,
                     "leader": [sim.leader_state()[0]]}
        info = {"time": sim.t, "tracking_error": e, "velocity_error": ev,
                "leader": sim.leader_state().copy(),
                # the episode's graph in fixed shapes (a random graph's edge count varies, and
                # Gymnasium's vector envs batch infos by shape)
                "graph_adjacency": self._adjacency.copy(), "graph_pinning": self._pinning.copy()}
        return obs, info

    def _reset_law_state(self) -> None:
        """The native law's state computed from the (possibly randomised) t = 0 observation,
        as ``Simulation`` does for its keyframe."""
        sim = self.simulation
        state = sim.law.initial_state(sim.observe())
        block = sim.native.pack_state(state)
        size = sim.native.state_size
        for i, adr in enumerate(sim.native.act_adr):
            sim.data.act[adr:adr + size] = block[i]
        mujoco.mj_forward(sim.model, sim.data)

    def _draw_scenario(self, parts: tuple[str, ...]) -> Scenario:
        sc = self.base_scenario
        rng = self.np_random
        n = self.n_agents
        if "faults" in parts:
            p = rng.uniform(*COEFFICIENT_RANGE, n) * rng.choice([-1.0, 1.0], n)
            who = int(rng.integers(1, n + 1))
            prefix = f"{self.domain.prefix}{who}"
            step = FaultSpec(kind="step", actuators=(prefix,),
                             start=float(rng.uniform(0.0, sc.sim.duration)),
                             gain=float(rng.uniform(*FAULT_GAIN_RANGE)),
                             bias=float(rng.uniform(-FAULT_BIAS, FAULT_BIAS)))
            coefficient = sc.faults.coefficient
            if coefficient.kind in ("none",):  # faults="off": random constant coefficients
                coefficient = dataclasses.replace(coefficient, kind="constant")
            coefficient = dataclasses.replace(coefficient, p=tuple(p.tolist()))
            sc = dataclasses.replace(sc, faults=dataclasses.replace(
                sc.faults, enabled=True, coefficient=coefficient,
                faults=tuple(sc.faults.faults) + (step,)))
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
            rng, task = self.np_random, self.task
            dq, dv = task.position_noise, task.velocity_noise
            base = q0
            for _ in range(100):  # keep away from the singular stretched/folded arm
                q0 = base + rng.uniform(-dq, dq, (n, 2))
                if not task.avoid_singular or np.all(np.abs(np.sin(q0[:, 1])) > 0.05):
                    break
            v0 = v0 + rng.uniform(-dv, dv, (n, 2))
        for key, default in (("qpos", q0), ("qvel", v0)):
            if key in options:
                value = real_array(options[key], (n, 2), f"options['{key}']")
                if not np.all(np.isfinite(value)):
                    raise ConfigError(f"options['{key}'] must be a finite ({n}, 2) array")
                if key == "qpos":
                    q0 = value
                else:
                    v0 = value
        return q0, v0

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
        step = self.begin_step(action)
        if step.divergence is None:
            mujoco.mj_step(self.simulation.model, self.simulation.data, nstep=self.frame_skip)
            self.end_physics(step)
        if step.divergence is None:
            self._advance_estimator(step.leader)
        return self.finish_step(step)

    # The step in phases, so that a vector env (``ftf_mj.envs.vector_env``) can run the physics
    # of K members in one call and their estimators in one batch, with the same arithmetic:
    # ``begin_step`` (the input, checked, and the frame at the step's start), the physics
    # (``mj_step(nstep=frame_skip)``), ``end_physics`` (the checks and ``mj_forward``), the
    # estimator over the period, ``finish_step`` (observation, reward, info). ``step`` is
    # ``Simulation.step`` / ``Simulation.advance`` taken apart (less one redundant mj_forward,
    # see ``begin_step``): the same trajectory bit for bit (tests/test_envs.py).
    def begin_step(self, action) -> PendingStep:
        """Phase 1 of ``step``: the designed input u (or the native law's ctrl) and the frame
        applied at the step's start; a Divergence of the input is recorded, not raised."""
        self._check_can_step()
        sim = self.simulation
        native = sim.law is not None
        u = None if native else self.input_from_action(action)
        # the broadcasts at the step's start: the last observation's (the same data, read at
        # the end of the previous step or at the reset), else measured now
        o = self._last_o if self._last_o is not None else sim.observe()
        step = PendingStep(u=u, frame=None, leader=np.asarray(o.leader))
        try:
            if native:
                step.frame = sim.frame()  # the law's ctrl at the step's start (after mj_forward)
                step.u = np.asarray(step.frame.ctrl)[self._act_ids]
            else:
                sim.set_input(u)
                # the frame of the step's start: the plugin's gain, bias and plant force of
                # the last mj_forward (the end of the previous step, or the reset), at this
                # very state and time; none of them reads ctrl, so no mj_forward is needed
                # (``Simulation.step`` runs one; it changes no value)
                step.frame = sim.frame()
        except Divergence as exc:
            step.divergence = self._divergence_info(exc)
        return step

    def end_physics(self, step: PendingStep) -> None:
        """Phase 3 of ``step``, after ``frame_skip`` physics steps: the divergence checks and
        ``mj_forward`` (kinematics, sensors and the plugin at the new time)."""
        sim = self.simulation
        try:
            sim.check()
            mujoco.mj_forward(sim.model, sim.data)
        except Divergence as exc:
            step.divergence = self._divergence_info(exc)

    def _divergence_info(self, exc: Divergence) -> dict:
        return {"cause": exc.cause, "t": exc.t if exc.t is not None else self.simulation.t,
                "agent": exc.agent, "quantity": exc.quantity}

    def finish_step(self, step: PendingStep):
        """Phase 5 of ``step`` (after the estimator): observation, reward, termination, info."""
        sim = self.simulation
        u, frame, divergence = step.u, step.frame, step.divergence
        self._steps += 1
        truncated = self._steps >= self.episode_steps
        info: dict[str, Any] = {"time": sim.t, "leader": sim.leader_state().copy()}
        effort = np.minimum(np.sum((np.asarray(u) / self.action_bound) ** 2, axis=-1) / 2, 1.0)
        if divergence is not None:
            self._phase = "ended"
            obs = self._last_obs
            if self.observation_mode == "dict":
                obs = {k: v.copy() for k, v in obs.items()}
            else:
                obs = obs.copy()
            info["divergence"] = divergence
            reward, terms = self._divergence_reward()
            info.update(terms)
            self._log["return"] += reward
            info["metrics"] = self._episode_metrics(divergence)
            return obs, float(reward), True, bool(truncated), info
        o = sim.observe()
        obs = self._observe(o)
        self._last_obs = obs
        e, ev = self._errors(o)
        terms = self._reward_terms(e, ev, u, effort)
        reward = float(sum(terms.values()))
        log = self._log
        log["t"].append(sim.t)
        log["e"].append(e)
        log["leader"].append(info["leader"][0])
        log["effort"].append(float(np.mean(np.sum((u / self.action_bound) ** 2, axis=-1))))
        log["umax"] = max(log["umax"], float(np.abs(u).max()))
        log["return"] += reward
        gain = np.asarray(frame.gain)[self._act_ids]
        info.update(terms)
        info.update({"tracking_error": e, "velocity_error": ev, "u": np.array(u, dtype=float),
                     "fault_gain": gain, "fault_bias": np.asarray(frame.bias)[self._act_ids],
                     "fault_sign": np.sign(gain)})
        if truncated:
            self._phase = "ended"
            info["metrics"] = self._episode_metrics(None)
        return obs, reward, False, bool(truncated), info

    def _reward_terms(self, e: np.ndarray, ev: np.ndarray, u: np.ndarray, effort: np.ndarray
                      ) -> dict[str, float]:
        """The reward's terms of a step (they sum to the reward): tracking errors ``e`` and
        velocity errors ``ev`` (N,) after it, the designed input ``u`` (N, 2) and ``effort``
        (N,) = min(||u_i / b||^2 / 2, 1) at its start."""
        if self.reward_mode == "bounded":
            return {"reward_tracking": -float(np.mean(np.tanh((e / self.tracking_scale) ** 2))),
                    "reward_effort": -self.effort_weight * float(np.mean(effort))}
        w, h = self.weights, self.control_period
        return {"reward_tracking": -w["tracking"] * float(np.mean(e ** 2)) * h,
                "reward_velocity": -w["velocity"] * float(np.mean(ev ** 2)) * h,
                "reward_control": -w["control"] * float(
                    np.mean(np.sum((u / self.action_bound) ** 2, axis=-1))) * h}

    def _divergence_reward(self) -> tuple[float, dict[str, float]]:
        """The reward of the step that diverged, and its terms for ``info``."""
        if self.reward_mode == "bounded":
            remaining = self.episode_steps - self._steps + 1
            reward = self.worst_reward * max(remaining, 1)
            return reward, {"reward_tracking": -1.0, "reward_effort": -self.effort_weight,
                            "reward_divergence": reward - self.worst_reward}
        reward = -self.divergence_penalty
        return reward, {"reward_tracking": 0.0, "reward_velocity": 0.0, "reward_control": 0.0,
                        "reward_divergence": reward}

    def _metric_window(self, t_end: float) -> float:
        """Seconds at the episode's end over which the RMS errors of the metrics are taken."""
        return min(self.domain.metric_window, t_end / 2) if t_end > 0 else 0.0

    def tracking_log(self) -> tuple[np.ndarray, np.ndarray]:
        """The episode so far: times (K,) and true tracking errors e_i (K, N), one row per env
        step (the reset's included), as ``info["tracking_error"]`` gave them."""
        return (np.asarray(self._log["t"], dtype=float),
                np.asarray(self._log["e"], dtype=float).reshape(-1, self.n_agents))

    def episode_metrics(self, divergence: dict | None = None) -> dict:
        """The metrics ``info["metrics"]`` holds at the episode's end, of the episode so far
        (``divergence``: the ``info["divergence"]`` that ended it, if any)."""
        return self._episode_metrics(divergence)

    def _episode_metrics(self, divergence: dict | None) -> dict:
        """The episode's metrics, as ``ftf_mj.sim.metrics`` computes them for a run."""
        from ftf_mj.sim.metrics import settling_time

        log = self._log
        t = np.asarray(log["t"], dtype=float)
        e = np.asarray(log["e"], dtype=float)  # (K, N)
        t_end = float(t[-1])
        window = self._metric_window(t_end)
        last = t >= t_end - window
        rms = np.sqrt(np.mean(e[last] ** 2, axis=0))
        worst = float(rms.max())
        settle = settling_time(t, e.max(axis=1), self.success_tolerance)
        effort = float(np.mean(log["effort"])) if log["effort"] else 0.0
        return {"return": float(log["return"]), "steps": self._steps,
                "diverged": divergence is not None,
                "diverged_at": None if divergence is None else float(divergence["t"]),
                "rms_tracking_error": worst, "mean_rms_tracking_error": float(rms.mean()),
                "settling_time": None if divergence is not None else settle,
                "effort": effort, "max_abs_input": float(log["umax"]),
                "window": [t_end - window, t_end],
                "success": bool(divergence is None and worst < self.success_tolerance)}

    # -- pickling ---------------------------------------------------------------------------
    def __getstate__(self) -> dict:
        """What rebuilds the env exactly: the constructor's arguments, the episode's scenario,
        the random generator, MuJoCo's full integration state, the estimator and the logs
        (the compiled model, its engine plugin instance and the renderer are rebuilt)."""
        sim = self.simulation
        spec = int(mujoco.mjtState.mjSTATE_INTEGRATION)
        physics = np.empty(mujoco.mj_stateSize(sim.model, spec))
        mujoco.mj_getState(sim.model, sim.data, physics, spec)
        copy = {"scenario": self.scenario, "physics": physics, "steps": self._steps,
                "phase": self._phase, "last_obs": self._last_obs,
                "last_dict": (self._last_dict if self._last_o is None
                              else self.dict_observation()),
                "est_state": self._est_state, "log": self._log,
                "np_random": self._np_random, "np_random_seed": self._np_random_seed,
                "spec": self.spec, "render_mode": self.render_mode, "init": self._init_args}
        return _deep(copy)

    def __setstate__(self, state: dict) -> None:
        scenario, kwargs = state["init"]
        type(self).__init__(self, scenario, **kwargs)
        if state["scenario"] != self.scenario:
            self.scenario = state["scenario"]
            self.simulation = self._make_simulation(self.scenario)
            self._set_graph(self.simulation.graph)
        sim = self.simulation
        mujoco.mj_setState(sim.model, sim.data, state["physics"],
                           int(mujoco.mjtState.mjSTATE_INTEGRATION))
        mujoco.mj_forward(sim.model, sim.data)
        self._steps = state["steps"]
        self._phase = state["phase"]
        self._last_obs = state["last_obs"]
        self._last_dict = state["last_dict"]
        self._last_o = None
        self._est_state = state["est_state"]
        self._log = state["log"]
        self._np_random = state["np_random"]
        self._np_random_seed = state["np_random_seed"]
        self.spec = state["spec"]

    # -- rendering --------------------------------------------------------------------------
    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._phase == "closed":
            raise RuntimeError(f"{type(self).__name__}.render() after close()")
        if self._renderer is None:
            from ftf_mj.envs.render import SceneRenderer

            self._renderer = SceneRenderer(self.simulation, self.width, self.height,
                                           camera=self.camera,
                                           trail=lambda: self._log.get("leader", ()))
        return self._renderer.render()

    def _close_renderer(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def close(self):
        self._close_renderer()
        self._phase = "closed"
        super().close()


def _deep(value):
    import copy

    return copy.deepcopy(value)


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


#: The v0 defaults (``FtfEnvBase`` Version History).
V0_DEFAULTS = {"dt": None, "frame_skip": 1, "randomize": False, "observation": "dict",
               "reward": "cost", "normalize_actions": False, "camera": "overview"}


class _V0:
    """Mixin: the v0 defaults; ``duration=None`` is the scenario's own duration."""

    def __init__(self, scenario=None, **kwargs):
        merged = {**V0_DEFAULTS, **kwargs}
        super().__init__(scenario, **merged)
        self._init_args = (scenario, kwargs)

    @classmethod
    def _legacy_duration(cls) -> bool:
        return True


class FormationEnvV0(_V0, FormationEnv):
    """``ftf_mj/Formation-v0`` (legacy defaults, see Version History)."""


class ManipulatorsEnvV0(_V0, ManipulatorsEnv):
    """``ftf_mj/Manipulators-v0`` (legacy defaults, see Version History)."""


#: The v1 task class of each domain (by ``Domain.name``).
ENV_CLASSES = {cls.DOMAIN.name: cls for cls in (FormationEnv, ManipulatorsEnv)}


def real_array(value, shape: tuple[int, ...], what: str) -> np.ndarray:
    """``value`` as a float64 array of exactly ``shape``; ConfigError for another shape (never
    reshaped: (2, 6) is not (6, 2)) or a dtype that is not a real number (bool, complex,
    object, text)."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:  # ragged lists, objects numpy cannot stack
        raise ConfigError(f"{what} must be an array of shape {shape}: {exc}") from None
    if arr.dtype.kind not in "fiu":
        raise ConfigError(f"{what} must hold real numbers, got dtype {arr.dtype}")
    if arr.shape != shape:
        raise ConfigError(f"{what} must have shape {shape}, got {arr.shape}")
    return arr.astype(float)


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
           "FormationEnvV0", "FormationTrackingEnv", "FtfEnvBase", "ManipulatorsEnv",
           "ManipulatorsEnvV0",
           "agent_view", "faults_off", "feature_names", "graph_from_observation", "make_env",
           "resolve_env_scenario"]

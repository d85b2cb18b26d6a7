"""A heterogeneous team (docs/mixed.md): three Table I arms and point masses in one scene.

Followers 1..3 are Example B's arms (``arm1/``..``arm3/``), bases along world x from
``ARM_X0``, moving in the world x-z plane; followers 4..N are Example A's point masses
(``agent1/``.., their own numbering), sliding in the world x-y plane through the origin (so a
point mass's position is its qpos, as in Example A). One leader, Example B's x_d(t): each arm
tracks it in its own base frame, each point mass holds its offset Delta_i around it in the
point masses' plane (where the mocap ``leader`` draws it). One distributed estimator over the
whole graph (``ftf_mj.controllers.mixed``), each follower its own kind's law.

The team is a composition of two domains, ``parts = (MANIPULATORS, AGENTS)``: each part's
scene element, its block (``ftf_mj.native.block``) and its kernels (``ftf_mj.native.team``)
are that domain's own, on its rows (``team_rows``) and from its scenario (``team_scenarios``).
Each part of the scenario that differs between the two examples is a pair of
the examples' own dataclasses, so every value keeps the meaning it has there:

=============  ===============================  ===============================
part           arms (Example B)                 point masses (Example A)
=============  ===============================  ===============================
``plant``      ``ArmsPlant`` (friction, d_i)    ``AgentsPlant`` (f^T theta, d_i, Delta_i)
``gains``      ``TaskSpaceGains``               ``FormationGains``
``initial``    ``ArmsInitial``                  ``AgentsInitial``
coefficient    ``faults.coefficient``           ``plant.agents_coefficient``
=============  ===============================  ===============================

The leader (``reference``, a ``CircleConfig``), the estimator gains, the graph and the fault
profiles (``faults.faults``) are shared by the whole team. ``faults.coefficient.p`` (empty:
the paper's p_i = (-1)^i 0.1 i over the whole team, i = 1..N) is per follower of the team.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from ftf_mj.config import CircleConfig, CoefficientSpec, FaultConfig, Scenario, override
from ftf_mj.domains import agents as agents_domain
from ftf_mj.domains import manipulators as arms_domain
from ftf_mj.domains.agents import AGENTS, AgentsInitial, FormationGains
from ftf_mj.domains.base import Domain, Outputs, register_domain
from ftf_mj.domains.manipulators import MANIPULATORS, ArmsInitial, TaskSpaceGains
from ftf_mj.dynamics import link_lengths
from ftf_mj.errors import ConfigError
from ftf_mj.faults import paper_p
from ftf_mj.native import team
from ftf_mj.native.common import template
from ftf_mj.plant import AgentsPlant, ArmsPlant
from ftf_mj.sim.scene import arm_spec, parent_spec, point_mass_spec

#: The arms of a mixed team (followers 1..N_ARMS; the point masses follow). Fixed because the
#: domain names its elements (``arm1/``..``arm3/``, ``agent1/``..) without the scenario.
N_ARMS = 3


@dataclass(frozen=True)
class MixedPlant:
    """The arms' plant terms (``arms``), the point masses' (``agents``, with their formation
    offsets Delta_i) and the point masses' control coefficient g_i (the arms' is
    ``faults.coefficient``)."""

    arms: ArmsPlant = field(default_factory=ArmsPlant)
    agents: AgentsPlant = field(default_factory=AgentsPlant)
    agents_coefficient: CoefficientSpec = field(
        default_factory=lambda: CoefficientSpec(kind="shifted_agents", offset=1.2))

    def __post_init__(self) -> None:
        for value, cls in ((self.arms, ArmsPlant), (self.agents, AgentsPlant),
                           (self.agents_coefficient, CoefficientSpec)):
            if not isinstance(value, cls):
                raise ConfigError(f"MixedPlant needs a table of {cls.__name__} fields, got "
                                  f"{value!r}")
        if self.agents_coefficient.kind == "paper_arms":
            raise ConfigError("MixedPlant.agents_coefficient: paper_arms is the arms' "
                              "coefficient (faults.coefficient); the point masses take none, "
                              "constant, paper_agents or shifted_agents")
        if self.agents_coefficient.p:
            raise ConfigError("MixedPlant.agents_coefficient.p must be empty: p_i of the whole "
                              "team is faults.coefficient.p")

    @property
    def n(self) -> int:
        """The point masses (the arms are ``Scenario.arms``)."""
        return self.agents.n


@dataclass(frozen=True)
class MixedGains:
    """Each kind's own law: Example B's task-space gains, Example A's formation gains."""

    taskspace: TaskSpaceGains
    formation: FormationGains

    def __post_init__(self) -> None:
        if not isinstance(self.taskspace, TaskSpaceGains) or not isinstance(
                self.formation, FormationGains):
            raise ConfigError("MixedGains needs taskspace (TaskSpaceGains) and formation "
                              "(FormationGains) tables")


@dataclass(frozen=True)
class MixedInitial:
    """Each kind's initial conditions (``agents.positions`` are the point masses' own)."""

    arms: ArmsInitial = field(default_factory=ArmsInitial)
    agents: AgentsInitial = field(default_factory=AgentsInitial)

    def __post_init__(self) -> None:
        if not isinstance(self.arms, ArmsInitial) or not isinstance(self.agents, AgentsInitial):
            raise ConfigError("MixedInitial needs arms (ArmsInitial) and agents "
                              "(AgentsInitial) tables")


def team_rows(scenario) -> tuple[range, range]:
    """(rows of the arms, rows of the point masses), 0-based follower indices."""
    n_arms = len(scenario.arms)
    return range(0, n_arms), range(n_arms, n_arms + scenario.plant.agents.n)


ARM_X0 = 6.0  # m, world x of arm 1's base (clear of the point masses around x_d)
ARM_SPACING = 5.0  # m between the arms' bases
#: generic joint / input names of the domain -> each kind's own element names
_NAMES = {"arm": {"q1": "shoulder", "q2": "elbow", "u1": "tau1", "u2": "tau2"},
          "agent": {"q1": "x", "q2": "y", "u1": "fx", "u2": "fy"}}


@dataclass(frozen=True)
class MixedDomain(Domain):
    """A Domain of two parts: rows 0..N_ARMS-1 arms, then point masses (each named as in
    its own domain)."""

    def part_of(self, i: int) -> Domain:
        """The domain of follower i's part (0-based row)."""
        return self.parts[0] if i < N_ARMS else self.parts[1]

    def element(self, i: int, name: str) -> str:
        return f"{self.follower(i)}/{_NAMES[self.part_of(i).prefix].get(name, name)}"

    def follower(self, i: int) -> str:
        return f"arm{i + 1}" if i < N_ARMS else f"agent{i - N_ARMS + 1}"

    def task_sensors(self, model: mujoco.MjModel, scenario):
        """Sensor addresses of every follower's output: (N, 2) position and velocity components
        (an arm's tip x, z; a point mass's x, y), (N, 2) frame origins and (N, 2) scales."""
        n = scenario.n_followers
        pos, vel, base, scale = [], [], [], []
        for i in range(n):
            arm = i < N_ARMS
            comps = np.array([0, 2]) if arm else np.array([0, 1])
            name = f"arm{i + 1}" if arm else f"agent{i - N_ARMS + 1}"
            pos.append(model.sensor(f"{name}/tip_pos").adr[0] + comps)
            vel.append(model.sensor(f"{name}/tip_vel").adr[0] + comps)
            base.append(arm_base(i)[[0, 2]] if arm else np.zeros(2))
            scale.append(np.asarray(scenario.plant.arms.scale, float) if arm else np.ones(2))
        return np.array(pos), np.array(vel), np.array(base), np.array(scale)


def outputs(model: mujoco.MjModel, scenario, index) -> Outputs:
    """Every follower's output from its tip sensor (``MixedDomain.task_sensors``)."""
    pos, vel, base, scale = MIXED.task_sensors(model, scenario)
    return Outputs("sensordata", pos, "sensordata", vel, base, scale)


def check_team(scenario) -> None:
    """ConfigError unless ``scenario`` is a mixed team this domain can build."""
    for name, cls in (("plant", MixedPlant), ("gains", MixedGains), ("initial", MixedInitial),
                      ("reference", CircleConfig)):
        if not isinstance(getattr(scenario, name), cls):
            raise ConfigError(f"a mixed scenario needs {name} = {cls.__name__}, got "
                              f"{type(getattr(scenario, name)).__name__}")
    if len(scenario.arms) != N_ARMS:
        raise ConfigError(f"a mixed team has {N_ARMS} arms (Scenario.arms), got "
                          f"{len(scenario.arms)}")
    if scenario.plant.agents.n < 1:
        raise ConfigError("a mixed team needs at least one point mass (plant.agents.theta)")


def _split_specs(specs, prefix: str, other: str) -> tuple:
    """The fault specs restricted to the followers named ``prefix``k (``all`` stays)."""
    out = []
    for spec in specs:
        chosen = []
        for sel in spec.actuators:
            head = sel.split("/")[0]
            if sel == "all" or (head.startswith(prefix) and head[len(prefix):].isdigit()):
                chosen.append(sel)
            elif not (head.startswith(other) and head[len(other):].isdigit()):
                raise ConfigError(f"fault on actuator {sel!r}: a mixed team's followers are "
                                  f"{prefix}1.. and {other}1.. (or all)")
        if chosen:
            out.append(dataclasses.replace(spec, actuators=tuple(chosen)))
    return tuple(out)


def team_scenarios(scenario):
    """The two homogeneous scenarios of the team's kinds: (arms, point masses).

    Each carries its kind's plant, gains, initial conditions, coefficient g_i (with its
    slice of p_i) and the fault specs that select its followers; the shared leader, estimator
    gains and time stepping are the team's. They build each kind's law and compiled
    parameter block (``ftf_mj.native.block``); the team's graph is not theirs.
    """
    check_team(scenario)
    arm_rows, agent_rows = team_rows(scenario)
    n = len(arm_rows) + len(agent_rows)
    coef = scenario.faults.coefficient
    p = coef.p or paper_p(n)
    if len(p) != n:
        raise ConfigError(f"faults.coefficient.p has {len(p)} entries but the team has {n} "
                          f"followers")
    if coef.kind not in ("none", "constant", "paper_arms"):
        raise ConfigError(f"faults.coefficient is the arms' g_i in a mixed team: none, constant "
                          f"or paper_arms, got {coef.kind!r} (the point masses': "
                          f"plant.agents_coefficient)")
    faults = scenario.faults
    arms = Scenario(
        name=f"{scenario.name}/arms", kind=MANIPULATORS.name,
        description=scenario.description,
        sim=scenario.sim, graph=scenario.graph,
        faults=FaultConfig(enabled=faults.enabled, coefficient=dataclasses.replace(
            coef, p=tuple(p[i] for i in arm_rows)),
            faults=_split_specs(faults.faults, "arm", "agent")),
        plant=scenario.plant.arms, reference=scenario.reference, estimator=scenario.estimator,
        gains=scenario.gains.taskspace, initial=scenario.initial.arms, arms=scenario.arms)
    agents = Scenario(
        name=f"{scenario.name}/agents", kind=AGENTS.name,
        description=scenario.description,
        sim=scenario.sim, graph=scenario.graph,
        faults=FaultConfig(enabled=faults.enabled, coefficient=dataclasses.replace(
            scenario.plant.agents_coefficient, p=tuple(p[i] for i in agent_rows),
            offset=scenario.plant.agents_coefficient.offset),
            faults=_split_specs(faults.faults, "agent", "arm")),
        plant=scenario.plant.agents, reference=scenario.reference,
        estimator=scenario.estimator, gains=scenario.gains.formation,
        initial=scenario.initial.agents)
    return arms, agents


def arm_base(i: int) -> np.ndarray:
    """World position of arm i's base (0-based)."""
    return np.array([ARM_X0 + ARM_SPACING * i, 0.0, 0.0])


def build_spec(scenario) -> mujoco.MjSpec:
    """The arms first (their inputs are actuators 0..5), then the point masses; a desired
    point ``target{i}`` per arm, the leader ``leader`` in the point masses' plane, the circle
    drawn in both (visual only). Point masses carry ``tip_pos``/``tip_vel`` sensors on their
    body, so that every follower's output is read the same way."""
    check_team(scenario)
    sim = scenario.sim
    ref = scenario.reference
    scale = scenario.plant.arms.scale
    spec = parent_spec("mixed", sim.dt, sim.integrator)
    far = ARM_X0 + ARM_SPACING * (N_ARMS - 1) + 4.0
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE,
                            pos=[far / 2 - 2.0, 0, -4.5], size=[far / 2 + 4, 8, 0.1],
                            material="grid", contype=0, conaffinity=0)
    spec.worldbody.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_PLANE,
                            pos=[ref.center[0], ref.center[1], -0.2], size=[2.8, 2.8, 0.1],
                            material="grid", contype=0, conaffinity=0)
    for i, params in enumerate(scenario.arms):
        base = arm_base(i)
        frame = spec.worldbody.add_frame(name=f"arm{i + 1}_base", pos=base)
        spec.attach(arm_spec(params), frame=frame, prefix=f"arm{i + 1}/")
    for j in range(1, scenario.plant.agents.n + 1):
        frame = spec.worldbody.add_frame(name=f"agent{j}_origin", pos=[0, 0, 0])
        spec.attach(point_mass_spec(), frame=frame, prefix=f"agent{j}/")
    for j in range(1, scenario.plant.agents.n + 1):
        for name, kind in (("tip_pos", mujoco.mjtSensor.mjSENS_FRAMEPOS),
                           ("tip_vel", mujoco.mjtSensor.mjSENS_FRAMELINVEL)):
            spec.add_sensor(name=f"agent{j}/{name}", type=kind,
                            objtype=mujoco.mjtObj.mjOBJ_XBODY, objname=f"agent{j}/body")
    for i in range(N_ARMS):
        base = arm_base(i)
        target = spec.worldbody.add_body(name=f"target{i + 1}", mocap=True, pos=base)
        target.add_geom(name=f"target{i + 1}_geom", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                        size=[0.1, 0, 0], rgba=[0.1, 0.75, 0.25, 0.8], contype=0,
                        conaffinity=0)
    leader = spec.worldbody.add_body(name="leader", mocap=True)
    leader.add_geom(name="leader_geom", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.1, 0, 0],
                    rgba=[0.85, 0.15, 0.15, 1], contype=0, conaffinity=0)
    for k in range(36):  # x_d in each arm's frame (x-z) and in the point masses' plane (x-y)
        a = 2 * math.pi * k / 36
        c = (ref.center[0] + ref.radius * math.sin(a), ref.center[1] + ref.radius * math.cos(a))
        for i in range(N_ARMS):
            p = arm_base(i) + [c[0] / scale[0], 0.0, c[1] / scale[1]]
            spec.worldbody.add_site(name=f"circle{i + 1}_{k}", pos=p, size=[0.025, 0, 0],
                                    rgba=[0.1, 0.6, 0.2, 0.5], group=2)
        spec.worldbody.add_site(name=f"circle0_{k}", pos=[c[0], c[1], 0.0],
                                size=[0.025, 0, 0], rgba=[0.85, 0.3, 0.3, 0.5], group=2)
    spec.worldbody.add_camera(name="overview", pos=[far / 2 - 1.0, -22.0, 9.0],
                              xyaxes=[1, 0, 0, 0, 0.45, 0.89], fovy=45)
    return spec


def locate(model: mujoco.MjModel, n: int):
    """Tip sites (-1 for a point mass), bases (a point mass's frame: the origin), and the
    markers: the arms' desired points, then the leader."""
    tip = np.array([model.site(f"arm{i + 1}/tip").id if i < N_ARMS else -1 for i in range(n)])
    base = np.array([arm_base(i) if i < N_ARMS else np.zeros(3) for i in range(n)])
    mocap = np.array([model.body(f"target{i + 1}").mocapid[0] for i in range(N_ARMS)]
                     + [model.body("leader").mocapid[0]])
    return tip, base, mocap


def offsets(scenario) -> np.ndarray:
    """Zero for an arm (it tracks x_d itself), Delta_i for a point mass."""
    return np.concatenate([np.zeros((len(scenario.arms), 2)),
                           np.asarray(scenario.plant.agents.offsets, dtype=float)])


def initial_state(scenario) -> tuple[np.ndarray, np.ndarray]:
    """Each kind's own initial state (Example B's inverse kinematics, Example A's rows)."""
    arms, agents = team_scenarios(scenario)
    qa, va = arms_domain.initial_state(arms)
    qm, vm = agents_domain.initial_state(agents)
    return np.concatenate([qa, qm]), np.concatenate([va, vm])


def shift_initial(scenario, dx: float, dy: float):
    """Both kinds' start moved by (dx, dy): the arms' tip start, the point masses."""
    init = scenario.initial
    x0 = init.arms.start_offset
    sc = override(scenario, "initial.arms.start_offset", (x0[0] + dx, x0[1] + dy), text=False)
    pos = tuple((x + dx, y + dy) for x, y in init.agents.positions)
    return override(sc, "initial.agents.positions", pos, text=False)


def task_scale(scenario) -> np.ndarray:
    return np.asarray(scenario.plant.arms.scale, dtype=float)


def frames(scenario) -> np.ndarray:
    """The leader's frame (the point masses' plane, world origin), the arms' bases, then the
    point masses' frame (the origin) for each point mass."""
    n = scenario.n_followers
    return np.concatenate([[np.zeros(3)], [arm_base(i) if i < N_ARMS else np.zeros(3)
                                           for i in range(n)]])


def link_points(scenario, q: np.ndarray) -> np.ndarray:
    """(..., N, 3, 3) world (base, elbow, tip) of each arm; a point mass's position thrice."""
    q = np.asarray(q, dtype=float)
    arm_rows, agent_rows = team_rows(scenario)
    out = np.zeros(q.shape[:-1] + (3, 3))
    lengths = link_lengths(scenario.arms)
    qa = q[..., arm_rows, :]
    base = np.array([arm_base(i) for i in arm_rows])
    q1, q12 = qa[..., 0], qa[..., 0] + qa[..., 1]
    zero = np.zeros_like(q1)
    elbow = base + lengths[:, 0, None] * np.stack([np.cos(q1), zero, np.sin(q1)], -1)
    tip = elbow + lengths[:, 1, None] * np.stack([np.cos(q12), zero, np.sin(q12)], -1)
    out[..., arm_rows, :, :] = np.stack([np.broadcast_to(base, tip.shape), elbow, tip], -2)
    qm = q[..., agent_rows, :]
    mass = np.stack([qm[..., 0], qm[..., 1], np.zeros_like(qm[..., 0])], -1)
    out[..., agent_rows, :, :] = mass[..., None, :]
    return out


def viewpoint(n: int):
    cx = (ARM_X0 + ARM_SPACING * (N_ARMS - 1)) / 2
    return (cx, -24.0, 9.0), (cx, 0.0, 0.5), False


def part_mocap(model: mujoco.MjModel, k: int) -> np.ndarray:
    """Part k's markers: the arms' desired points (one per arm), the point masses' leader."""
    if k == 0:
        return np.array([model.body(f"target{i + 1}").mocapid[0] for i in range(N_ARMS)])
    return np.array([model.body("leader").mocapid[0]])


# -- the compiled world: each part's kernels on its rows (ftf_mj.native.team) -----------------

#: the stage's slots a team of parts fills with its parts' (ftf_mj.native.plugin): each part's
#: faults and law kernel on its block and rows, the arms' x_d(t) as the team's leader
faults, laws, leader = team.faults, team.laws, arms_domain.leader


@template
def plant_force(P, t, qpos, qvel, qfrc, ud):
    """The arms' friction and d_i(t), the point masses' f^T theta and d_i(x, t)."""
    team.plant_force(P, t, qpos, qvel, qfrc, ud, arms_domain.plant_force,
                     agents_domain.plant_force)


@template
def markers(P, lead, mocap_pos):
    """The arms' desired-point markers, the point masses' leader marker."""
    team.markers(P, lead, mocap_pos, arms_domain.markers, agents_domain.markers)


@template
def measure(P, qpos, qvel, site_xpos, cvel, subtree_com, position, velocity, q, qd):
    """The arms' task-space tips, the point masses' positions."""
    team.measure(P, qpos, qvel, site_xpos, cvel, subtree_com, position, velocity, q, qd,
                 arms_domain.measure, agents_domain.measure)


MIXED = register_domain(MixedDomain(
    name="mixed", prefix="", joints=("q1", "q2"), inputs=("u1", "u2"),
    input_labels=("u1", "u2"), input_unit="N m | N", error_unit=" m", law="paper-mixed",
    native_kernels=__name__, leader_in_act=False, native_row=None, native_plant=None,
    native_reference=arms_domain.native_reference,
    metric_window=10.0, tracking_tol=0.02, joint_observation=True,
    scene_fields=("arms", "plant", "reference"),
    config_types=(("plant", MixedPlant), ("reference", CircleConfig), ("gains", MixedGains),
                  ("initial", MixedInitial)),
    build_spec=build_spec, locate=locate, outputs=outputs,
    offsets=offsets, initial_state=initial_state,
    initial_shift=(("easy", 0.02), ("medium", 0.05), ("hard", 0.1)), shift_initial=shift_initial,
    figure_set="mixed", task_plane=(0, 2), task_scale=task_scale, frames=frames,
    links=link_points, marker_radius=0.1, graph_arcs=True, viewpoint=viewpoint,
    error_labels=("‖e_i‖: ‖x_i − x_d‖ (arms), ‖y_i − x_d − Δ_i‖ (point masses) (m)",
                  "velocity error (m/s)", "‖x̂_{i,1} − x_d‖ (m)", "‖x̂_{i,2} − ẋ_d‖ (m/s)"),
    adaptive_labels=(("eps_hat", "ε̂_i"), ("theta_hat", "θ̂_i"), ("a_hat", "â_i (m)")),
    parts=(MANIPULATORS, AGENTS), part_rows=team_rows, part_scenarios=team_scenarios,
    part_mocap=part_mocap))

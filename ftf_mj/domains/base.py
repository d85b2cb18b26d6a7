"""What a domain is: the one place where the point-mass team and the arm team differ.

A domain owns its scene builder and element names, its actuator layout, its readouts (the
followers' output: positions, or task-space tip positions), its error against the leader, the
metric window and tolerance, the registry name of its law (``law``; the controller alias
``"paper"`` resolves to it), the figure set and the drawing of its followers (frames, links,
marker size, camera), and its compiled world (a domain code of ``ftf_mj.native.layout`` and
the module of world kernels the engine plugin composes with a law). The runner,
the metrics, the envs, the suite, the campaigns and the viz ask the scenario's domain
(``domain_of``) and never test a kind string.

Adding a domain is one file in this package that builds a ``Domain`` and passes it to
``register_domain`` (the package imports every module it holds), plus a preset in
``ftf_mj/scenarios.py``. What the file must provide is the list of fields below; the
callables' signatures are in the comments.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ftf_mj.config import register_team
from ftf_mj.errors import ConfigError

Point3 = tuple[float, float, float]


@dataclass(frozen=True)
class Outputs:
    """Where a compiled scene keeps its followers' outputs (``Domain.output_map``). Follower i's
    output y_i (a position, or an arm's task-space tip) and its velocity are::

        y_i  = (data.<position>[position_adr[i]] - origin[i]) * scale[i]
        y_i' = data.<velocity>[velocity_adr[i]] * scale[i]

    ``position`` / ``velocity`` name an ``mjData`` array ("qpos", "qvel" or "sensordata"),
    the addresses are (N, 2) indices into it, ``origin`` and ``scale`` (N, 2). The runner,
    the envs and the env's compiled step read the outputs this way, whatever the domain."""

    position: str
    position_adr: np.ndarray
    velocity: str
    velocity_adr: np.ndarray
    origin: np.ndarray
    scale: np.ndarray


@dataclass(frozen=True)
class Domain:
    """One kind of follower team (see the module docstring)."""

    # -- identity and element names
    name: str  # the scenario kind, e.g. "agents"
    prefix: str  # element prefix of follower i: f"{prefix}{i}/..."
    joints: tuple[str, str]  # the follower's joints, in input order
    inputs: tuple[str, str]  # the follower's actuators (its inputs u_i), in order
    input_labels: tuple[str, str]  # for plots and recordings
    input_unit: str  # "N" / "N m"
    error_unit: str  # unit of the tracking error ("" for the formation's dimensionless units)
    # -- the law and the metrics
    law: str  # registry name of the domain's law (what controller "paper" resolves to)
    # -- the compiled world (ftf_mj.native): the domain's kernels and its part of the block
    native_kernels: str  # the module of its kernels (usually the domain's own file, numba
    #                      templates): plant_force(P, t, qpos, qvel, qfrc, ud), leader(P, t,
    #                      act, lead, ud), markers(P, lead, mocap_pos), measure(P, qpos, qvel,
    #                      site_xpos, cvel, subtree_com, position, velocity, q, qd); a team of
    #                      parts adds faults and laws (ftf_mj.native.team). ftf_mj.native.plugin
    #                      compiles them with a law's into the stage of the scene's engine
    #                      plugin (ftf_mj.native.kernels.stage)
    leader_in_act: bool  # the leader is a state integrated with the plant (an act block of
    #                      LEADER_SIZE: Example A's o_0 depends on it), else x_d(t) is analytic
    native_row: Callable  # (scenario, model, index, i, row) -> None: follower i's own fields of
    #                      its block row (ftf_mj.native.layout A_*), beyond joints, inputs, act,
    #                      pinning, p_i, which the block writes for every domain
    native_plant: Callable  # (scenario) -> the block's plant section (what plant_force reads)
    native_reference: Callable  # (scenario, index or None) -> the reference section (what
    #                             leader and markers read; index None: only its size counts)
    metric_window: float  # seconds at the end of a run over which RMS errors are taken
    tracking_tol: float  # RMS error below which a run counts as converged
    joint_observation: bool  # whether the output differs from the joints (record q, qdot)
    scene_fields: tuple[str, ...]  # scenario fields compiled into the scene beyond the common
    config_types: tuple[tuple[str, type], ...]  # (Scenario field, its dataclass) for this team:
    #                                             plant, reference, gains, initial (config.json)
    # -- scene and initial state
    build_spec: Callable  # (scenario) -> mujoco.MjSpec
    locate: Callable  # (model, n) -> (tip_site (N,), base (N, 3), mocap (K,))
    offsets: Callable  # (scenario) -> (N, 2) formation offsets Delta_i (zeros: none)
    initial_state: Callable  # (scenario) -> (N, 2) joint positions, (N, 2) velocities at t = 0
    # -- the benchmark suite: a seeded shift of the initial condition
    initial_shift: tuple[tuple[str, float], ...]  # (level, half-width of U(-s, s)) per level
    shift_initial: Callable  # (scenario, dx, dy) -> the scenario with its start shifted
    # -- drawing (ftf_mj.sim.trajectory, ftf_mj.viz)
    figure_set: str  # name of the figure set in ftf_mj.viz.figures.FIGURE_SETS
    task_plane: tuple[int, int]  # world axes of the task-space components (x-y or x-z)
    task_scale: Callable  # (scenario) -> (2,) task coordinate per metre (v1, v2; ones: none)
    frames: Callable  # (scenario) -> (N + 1, 3) world origin of the leader's, then each
    #                   follower's task frame (where task-space points are drawn)
    links: Callable | None  # (scenario, q (..., N, 2)) -> (..., N, P, 3) world points along
    #                         each follower's links (base .. tip), or None: a point, no links
    marker_radius: float  # m, the followers' markers in a recording
    graph_arcs: bool  # draw graph edges as arcs (followers on one line: straight edges overlap)
    viewpoint: Callable  # (n) -> (eye position, look target, follow the leader?) of the 3D view
    error_labels: tuple[str, str, str, str]  # ||e_1||, ||e_2||, ||x_hat_1 - x_0,1||, ... order 2
    adaptive_labels: tuple[tuple[str, str], ...]  # (state key, label) of the adaptive plots
    # -- a team of parts (two domains' followers in one scene, ftf_mj.native.team); empty for
    #    a team of one kind
    parts: tuple[Domain, ...] = ()  # the parts' domains, in row order
    part_rows: Callable | None = None  # (scenario) -> one range of follower rows per part
    part_scenarios: Callable | None = None  # (scenario) -> one scenario per part: the part's
    #                                         plant, gains, initial state, faults, coefficient
    part_mocap: Callable | None = None  # (model, k) -> mocap ids of part k's markers
    # -- where the outputs are read (``output_map``)
    outputs: Callable | None = None  # (model, scenario, index: ftf_mj.sim.scene.SceneIndex)
    #                                  -> Outputs: where the followers' y_i, y_i' are read in
    #                                  mjData; None: the joints (a domain whose output is
    #                                  its joints, joint_observation False)

    def element(self, i: int, name: str) -> str:
        """Name of element ``name`` of follower i (0-based), e.g. "arm3/tau1"."""
        return f"{self.prefix}{i + 1}/{name}"

    def output_map(self, model, scenario, index) -> Outputs:
        """Where the followers' outputs are read in ``model``'s mjData (``outputs``; by
        default the joints: y_i = qpos, y_i' = qvel at the followers' joint addresses)."""
        if self.outputs is not None:
            return self.outputs(model, scenario, index)
        if self.joint_observation:
            raise ConfigError(f"domain {self.name!r} observes more than its joints "
                              f"(joint_observation) and declares no outputs")
        n = scenario.n_followers
        return Outputs("qpos", index.qpos_adr, "qvel", index.dof_adr, np.zeros((n, 2)),
                       np.ones((n, 2)))

    def follower(self, i: int) -> str:
        """The selector of follower i (0-based) in fault specs, e.g. "arm3"."""
        return f"{self.prefix}{i + 1}"

    def actuator_names(self, n: int) -> list[str]:
        """The 2N actuator names in ctrl order (follower-major), as the scene names them."""
        return [self.element(i, a) for i in range(n) for a in self.inputs]

    def position_error(self, scenario, position: np.ndarray, leader_position: np.ndarray
                       ) -> np.ndarray:
        """y_i - y_0 - Delta_i (agents) or x_i - x_d (arms), (..., N, 2)."""
        return position - leader_position[..., None, :] - self.offsets(scenario)

    def shift_scale(self, level: str) -> float:
        """Half-width of the suite's initial shift at ``level``."""
        scales = dict(self.initial_shift)
        if level not in scales:
            raise ConfigError(f"unknown level {level!r}; levels: {', '.join(scales)}")
        return scales[level]

    def to_world(self, scenario, x: np.ndarray, origin: np.ndarray) -> np.ndarray:
        """Task-space points x (..., 2) -> world points (..., 3) about ``origin`` (..., 3)."""
        p = np.asarray(x, dtype=float) / np.asarray(self.task_scale(scenario), dtype=float)
        out = np.zeros(p.shape[:-1] + (3,))
        out[..., self.task_plane[0]] = p[..., 0]
        out[..., self.task_plane[1]] = p[..., 1]
        return origin + out


# -- the registry ------------------------------------------------------------------------------

#: Every registered domain by name (the scenario kinds), in registration order.
DOMAINS: dict[str, Domain] = {}


def register_domain(domain: Domain) -> Domain:
    """Add ``domain`` to ``DOMAINS`` (a domain module calls it once, at import)."""
    if domain.name in DOMAINS and DOMAINS[domain.name] is not domain:
        raise ConfigError(f"domain {domain.name!r} is registered twice")
    DOMAINS[domain.name] = domain
    register_team(domain.name, domain.config_types)  # what a Scenario of this kind holds
    return domain


def domain_names() -> list[str]:
    """The registered domains' names (the valid scenario kinds)."""
    return list(DOMAINS)


def domain_of(scenario_or_kind) -> Domain:
    """The domain of a Scenario (or of a kind name; a Domain is itself)."""
    if isinstance(scenario_or_kind, Domain):
        return scenario_or_kind
    kind = scenario_or_kind if isinstance(scenario_or_kind, str) else scenario_or_kind.kind
    try:
        return DOMAINS[kind]
    except KeyError:
        raise ConfigError(f"unknown scenario kind {kind!r}; domains: "
                          f"{', '.join(DOMAINS)}") from None

"""The paper's scenarios as presets (one registry), and every value the paper leaves out.

This module is the single place where defaults are chosen. ``docs/scenarios.md`` explains each
choice; ``tests/test_docs.py`` checks that the documented tables match these values.

=====================  ======================================================================
agents                 Example A (Section V-A) with the documented deviations that make it
                       satisfy the paper's own Assumption 1 and converge
agents-paper           Example A exactly as printed (diverges, see docs/results.md)
manipulators           Example B (Section V-B), all printed values, omitted ones chosen
manipulators-no-prior  Example B from no model knowledge (theta_hat(0) = 0, a_hat(0) perturbed)
manipulators-paper     Example B as close to print as it runs (paper's N(kappa))
mixed                  three arms and three point masses, one leader x_d(t), one estimator
agents-v1,             the legacy v1 tasks' presets (as this module had them before the
manipulators-v1        ladder's round)
agents-ladder,         the ladder's tasks (ftf_mj.ladder): |g_i| in [0.5, 3], 10 s
manipulators-ladder
=====================  ======================================================================
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np

from ftf_mj.config import (
    AgentsPlant,
    ArmsPlant,
    CircleConfig,
    CoefficientSpec,
    EstimatorGains,
    FaultConfig,
    FaultSpec,
    GraphConfig,
    LeaderConfig,
    Scenario,
    SimConfig,
    from_dict,
)
from ftf_mj.domains import domain_names, domain_of
from ftf_mj.domains.agents import AgentsInitial, FormationGains
from ftf_mj.domains.manipulators import ArmsInitial, TaskSpaceGains
from ftf_mj.domains.mixed import MixedGains, MixedInitial, MixedPlant
from ftf_mj.dynamics import TABLE_I, ArmParams
from ftf_mj.errors import ConfigError

SCENARIOS: dict[str, Callable[[], Scenario]] = {}


def register(name: str):
    """Decorator: add a preset function to the registry under ``name``."""

    def deco(fn: Callable[[], Scenario]) -> Callable[[], Scenario]:
        SCENARIOS[name] = fn
        return fn

    return deco


def get_scenario(name: str) -> Scenario:
    if name not in SCENARIOS:
        raise ConfigError(f"unknown scenario {name!r}; available: {', '.join(SCENARIOS)}")
    return SCENARIOS[name]()


def list_scenarios() -> list[tuple[str, str]]:
    return [(name, fn().description) for name, fn in SCENARIOS.items()]


# -- Example A ---------------------------------------------------------------------------------

#: Estimator exponents and gains for Example A. kappa_1..kappa_rho are the paper's; the paper
#: does not give alpha, beta, gamma in (0.5, 1): 0.7 (mid-interval) settles every follower's
#: position and velocity estimate below 1e-3 in 0.98 s on the default graph (0.55 gives 0.70 s
#: at the price of a stiffer sig^a near zero).
AGENTS_ESTIMATOR = EstimatorGains(kappa=(15.0, 5.0), kappa_eta=8.0, kappa_xi=6.0, kappa_rho=4.0,
                                  alpha=0.7, beta=0.7, gamma=0.7)


@register("agents")
def agents() -> Scenario:
    return Scenario(
        name="agents",
        kind="agents",
        description="Example A: six point masses, hexagon around the nonlinear leader, faults "
                    "with unknown but fixed signs (documented deviations)",
        # dt = 5e-4: the law runs inside MuJoCo and its states are integrated by RK4 with the
        # plant; 1e-3 was at RK4's edge (46 % of 500 suite `nominal` runs failed, a 120 s run
        # diverged at 64 s), 5e-4 holds (docs/scenarios.md); record_every = 20 keeps one sample
        # every 10 ms.
        sim=SimConfig(duration=30.0, dt=5e-4, integrator="RK4", record_every=20),
        graph=GraphConfig(preset="default"),
        faults=FaultConfig(coefficient=CoefficientSpec(kind="shifted_agents", offset=1.2),
                           faults=(FaultSpec(kind="paper"),)),
        plant=AgentsPlant(),
        reference=LeaderConfig(),
        estimator=AGENTS_ESTIMATOR,
        # Deviations from Section V-A (docs/scenarios.md): k_kappa 1 -> 0.007 (with k2 = 80 the
        # printed k_kappa sweeps kappa across several lobes of N in milliseconds), gamma_eps
        # 1 -> 12, delta(t) = 0.05 exp(-0.02 t) (integrable, as the theory requires, and slow
        # enough that delta(60 s) = 0.015 keeps the robust term's slope within the 1 ms step)
        # and the local estimate's acceleration fed forward; eps_hat(0) = 1 (not given).
        # k1 0.8 -> 1.2: at dt = 5e-4 the printed 0.8 left 2 of 64 suite `loss` runs above the
        # tolerance (follower 1, |g phi| down to 0.004, still settling at 30 s); 1.2 converges
        # all 64, and the 64 of `nominal` and `paper` as 0.8 did.
        gains=FormationGains(k1=1.2, k2=80.0, k_kappa=0.007, gamma_eps=12.0, gamma_theta=10.0,
                             delta0=0.05, delta_decay=0.02, nussbaum="paper", feedforward=True),
        initial=AgentsInitial(kappa=0.0, theta_hat=0.0, eps_hat=1.0, estimate="zero"),
    )


@register("agents-paper")
def agents_paper() -> Scenario:
    base = agents()
    return dataclasses.replace(
        base, name="agents-paper",
        description="Example A exactly as printed: g_i = p_i cos(|x|^2) crosses zero "
                    "(violates Assumption 1), constant delta = 0.05",
        faults=FaultConfig(coefficient=CoefficientSpec(kind="paper_agents"),
                           faults=(FaultSpec(kind="paper"),)),
        gains=FormationGains(k1=0.8, k2=80.0, k_kappa=1.0, gamma_eps=1.0, gamma_theta=10.0,
                             delta0=0.05, delta_decay=0.0, nussbaum="paper"),
        # eps_hat(0) = 0 as before; only dt comes from `agents`
        initial=AgentsInitial(kappa=0.0, theta_hat=0.0, eps_hat=0.0, estimate="zero"),
    )


# -- Example B ---------------------------------------------------------------------------------

MANIPULATORS_ESTIMATOR = EstimatorGains(kappa=(15.0, 5.0), kappa_eta=8.0, kappa_xi=6.0,
                                        kappa_rho=4.0, alpha=0.6, beta=0.6, gamma=0.6)


#: Example B's first gains (the preset until the gain study's set 4): the arms of the ladder and
#: of the mixed team keep them (the ladder's sign reversals and the mixed team's measurements
#: are made with them, docs/ladder.md, docs/mixed.md).
FIRST_ARMS_GAINS = TaskSpaceGains(alpha_x=2.0, alpha_r=1.0, k_s=20.0, gamma_theta=50.0,
                                  lambda_a=10.0, gamma_eps=1.0, k_kappa=2.0, delta0=0.05,
                                  delta_decay=0.1, nussbaum="kappa2_cos", nussbaum_scale=1.0,
                                  singular_tol=1e-3)


@register("manipulators")
def manipulators() -> Scenario:
    return Scenario(
        name="manipulators",
        kind="manipulators",
        description="Example B: six Table I arms track the circle in task space under the "
                    "paper's faults, friction, disturbances and signed coefficients",
        # dt = 2e-4 although the whole closed loop is integrated by MuJoCo's RK4: the Nussbaum
        # search lands kappa where |N(kappa)| is 40..400, and that gain times the time-varying
        # coefficient makes the loop too stiff for RK4 at dt = 1e-3 (every configuration tried
        # diverged there, docs/scenarios.md); record_every = 50 keeps one sample every 10 ms.
        sim=SimConfig(duration=30.0, dt=2e-4, integrator="RK4", record_every=50),
        graph=GraphConfig(preset="default"),
        faults=FaultConfig(coefficient=CoefficientSpec(kind="paper_arms", offset=1.2),
                           faults=(FaultSpec(kind="paper"),)),
        plant=ArmsPlant(),
        reference=CircleConfig(),
        estimator=MANIPULATORS_ESTIMATOR,
        # the gain study's set 4 (benchmarks/gain_study.py, docs/benchmark.md): k_s, alpha_x,
        # k_kappa, gamma_eps; it halves the error of the earlier FIRST_ARMS_GAINS (0.0050 m
        # against 0.0104 over the last 10 s of 30 s) at the price of sign reversals
        # (docs/scenarios.md)
        gains=TaskSpaceGains(alpha_x=3.98, alpha_r=1.0, k_s=39.36, gamma_theta=50.0,
                             lambda_a=10.0, gamma_eps=0.5673, k_kappa=1.063, delta0=0.05,
                             delta_decay=0.1, nussbaum="kappa2_cos", nussbaum_scale=1.0,
                             singular_tol=1e-3),
        # theta_hat(0) = 0.8 theta, a_hat(0) = 0.9 a: a wrong but scaled prior. The harder prior
        # of the tuning targets (theta_hat(0) = 0, a_hat_factors = (1.15, 0.88, 0.9, 1.12)) is
        # one override away and documented in docs/scenarios.md; the preset keeps this one
        # because the v1 envs run this preset at dt = 1e-3, where the hard prior dies at 0.16 s.
        initial=ArmsInitial(start_offset=(0.05, -0.05), elbow=-1.0, theta_hat_scale=0.8,
                            a_hat_scale=0.9, kappa=0.0, eps_hat=0.0, chi="tip"),
        arms=TABLE_I,
    )


@register("manipulators-no-prior")
def manipulators_no_prior() -> Scenario:
    """Example B with nothing known: theta_hat(0) = 0 and a_hat(0) off by 10-15 % entry by
    entry, not proportional to the truth (so J_hat(0) is not a scalar multiple of J)."""
    base = manipulators()
    return dataclasses.replace(
        base, name="manipulators-no-prior",
        description="Example B from no model knowledge: theta_hat(0) = 0, a_hat(0) perturbed "
                    "entry by entry",
        initial=dataclasses.replace(base.initial, theta_hat_scale=0.0,
                                    a_hat_factors=(1.15, 0.88, 0.9, 1.12)))


@register("manipulators-paper")
def manipulators_paper() -> Scenario:
    base = manipulators()
    return dataclasses.replace(
        base, name="manipulators-paper",
        description="Example B with the paper's N(kappa) = exp(kappa^2) cos(pi kappa/2) + 1 "
                    "and constant delta",
        gains=dataclasses.replace(base.gains, nussbaum="paper", delta_decay=0.0),
    )


# -- the legacy v1 tasks' presets (ftf_mj.envs.gym_env: FormationEnv, ManipulatorsEnv) ----------


@register("agents-v1")
def agents_v1() -> Scenario:
    """``agents`` as the v1 tasks were made on it: k1 = 0.8 (the env sets dt = 1e-3)."""
    base = agents()
    return dataclasses.replace(
        base, name="agents-v1", sim=dataclasses.replace(base.sim, dt=1e-3, record_every=10),
        description="the legacy v1 Formation tasks' preset: `agents` with k1 = 0.8 at dt 1e-3",
        gains=dataclasses.replace(base.gains, k1=0.8))


@register("manipulators-v1")
def manipulators_v1() -> Scenario:
    """``manipulators`` as the v1 tasks were made on it: the first Example B gains."""
    return dataclasses.replace(
        manipulators(), name="manipulators-v1", gains=FIRST_ARMS_GAINS,
        description="the legacy v1 Manipulators tasks' preset: `manipulators` with its first "
                    "gains (the env sets dt = 1e-3)")


# -- the ladder's tasks (ftf_mj.ladder, docs/ladder.md) ---------------------------------------

#: |p_i| of the ladder presets (each rung redraws them per episode, |p_i| U(0.5, 1))
LADDER_P = (0.5, 0.6, 0.7, 0.8, 0.9, 1.0)


@register("agents-ladder")
def agents_ladder() -> Scenario:
    """Example A's team and leader as the ladder's task: a coefficient g_i = p_i (cos t + 2)
    (|g_i| in [0.5, 3], the ``paper_arms`` form), no unknown drift, 10 s episodes; the law's
    gains retuned for that plant (docs/ladder.md)."""
    base = agents()
    return dataclasses.replace(
        base, name="agents-ladder",
        description="the ladder's point-mass task: Example A's team and leader, g_i = p_i "
                    "(cos t + 2) with |p_i| in [0.5, 1], disturbances, no drift, 10 s",
        sim=SimConfig(duration=10.0, dt=1e-3, integrator="RK4", record_every=10),
        faults=FaultConfig(coefficient=CoefficientSpec(kind="paper_arms", offset=2.0,
                                                       p=LADDER_P), faults=()),
        plant=dataclasses.replace(base.plant, drift=False),
        gains=dataclasses.replace(base.gains, k1=1.0, k2=10.0, k_kappa=0.2, gamma_eps=2.0))


@register("manipulators-ladder")
def manipulators_ladder() -> Scenario:
    """Example B's arms as the ladder's task: g_i = p_i (cos t + 2), |g_i| in [0.5, 3], 10 s
    episodes at Example B's dt; the gains of the first Example B preset, which survive the
    ladder's sign reversals at this dt where stiffer sets do not (docs/ladder.md)."""
    base = manipulators()
    return dataclasses.replace(
        base, name="manipulators-ladder",
        description="the ladder's arm task: Example B's arms and circle, |p_i| in [0.5, 1] "
                    "with g_i = p_i (cos t + 2), 10 s",
        sim=SimConfig(duration=10.0, dt=2e-4, integrator="RK4", record_every=50),
        faults=FaultConfig(coefficient=CoefficientSpec(kind="paper_arms", offset=2.0,
                                                       p=LADDER_P), faults=()),
        gains=FIRST_ARMS_GAINS)


# -- a heterogeneous team (docs/mixed.md) -----------------------------------------------------

#: Three of Example A's hexagon offsets (every other vertex, radius 1): the point masses'
#: triangle around x_d(t).
MIXED_OFFSETS = AgentsPlant().offsets[0::2]


@register("mixed")
def mixed() -> Scenario:
    """Three Table I arms and three point masses, one leader (x_d(t)), one estimator."""
    arms, agents_ = manipulators(), agents()
    return Scenario(
        name="mixed",
        kind="mixed",
        description="A heterogeneous team: three Table I arms (task-space law) and three point "
                    "masses (formation law) track Example B's x_d(t) with one distributed "
                    "estimator, under the paper's faults",
        # the arms set the step: Example B's dt = 2e-4 (the point masses' 1e-3 is not enough
        # for the arms' Nussbaum loop, docs/scenarios.md); one sample every 10 ms
        sim=arms.sim,
        # a spanning tree whose every edge joins an arm and a point mass: the arms' estimates
        # reach them through point masses and the other way round; arm 1 alone is pinned
        graph=GraphConfig(preset="custom", edges=((0, 1), (1, 4), (4, 2), (1, 5), (5, 3),
                                                  (3, 6))),
        # the arms' g_i = p_i (cos t + 1.2) (Example B); the paper's phi, psi on every input
        faults=arms.faults,
        # followers 4..6 keep Example A's theta_i of followers 4..6 (and p_i, d_i of their
        # index); the point masses' g_i = p_i (cos(|x|^2) + 1.2) (Example A's preset)
        plant=MixedPlant(arms=arms.plant,
                         agents=AgentsPlant(theta=AgentsPlant().theta[3:], offsets=MIXED_OFFSETS),
                         agents_coefficient=agents_.faults.coefficient),
        reference=arms.reference,
        # one estimator for both: Example B's exponents 0.6 (the arms' chi, vartheta settle
        # in < 0.5 s; Example A found 0.6 and 0.7 equal); the kappa's are the same in both
        estimator=MANIPULATORS_ESTIMATOR,
        # the arms: Example B's first gains (FIRST_ARMS_GAINS). The point masses: Example A's
        # with k1 -> 4 and k2 80 -> 240: at this dt (5x Example A's former one) RK4 admits a
        # 5x stiffer loop, and the follower with p_i < 0 (agent2, p_5 = -0.5) sits on the
        # flat first lobe of the paper's N (|N| <= 2), where Example A's gains leave 0.053
        # (docs/mixed.md)
        gains=MixedGains(taskspace=FIRST_ARMS_GAINS,
                         formation=dataclasses.replace(agents_.gains, k1=4.0, k2=240.0)),
        # the arms as in Example B (tips 7 cm from x_d(0)); the point masses start 0.3-0.4 m
        # from x_d(0) + Delta_i at rest, their estimate at their own (position - Delta_i,
        # velocity): the arms' chi(0) = own tip needs neighbours whose estimates start near
        # x_d(0) too, not at 0 (docs/mixed.md)
        initial=MixedInitial(arms=arms.initial, agents=dataclasses.replace(
            agents_.initial, positions=((-0.1, 1.2), (2.0, 2.6), (1.4, 0.3)),
            velocities=((0.0, 0.0),) * 3, estimate="own")),
        arms=TABLE_I[:3],
    )


# -- initial state -----------------------------------------------------------------------------


def initial_joint_state(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) qpos and qvel of the followers at t = 0 (the scenario's domain computes them)."""
    return domain_of(scenario).initial_state(scenario)


def scenario_from_dict(data: dict) -> Scenario:
    """Rebuild a Scenario from ``config.json`` (``to_dict`` output); the scenario's domain
    says which dataclass each team-specific part is (``Domain.config_types``)."""
    data = dict(data)
    data.pop("resolved_graph", None)  # written by save_run for readers; rebuilt from `graph`
    kind = data.get("kind")
    if kind not in domain_names():
        raise ConfigError(f"config has unknown kind {kind!r}")
    parts = {"sim": SimConfig, "graph": GraphConfig, "faults": FaultConfig,
             "estimator": EstimatorGains, **dict(domain_of(kind).config_types)}
    for key, cls in parts.items():
        if key in data:
            data[key] = from_dict(cls, data[key])
    data["arms"] = tuple(ArmParams(**a) for a in data.get("arms", ()))
    return Scenario(**data)

"""The ladder's Gymnasium tasks: ``ftf_mj/Formation-L<k>-v2`` and ``ftf_mj/Manipulators-L<k>-v2``.

One class per domain (``FormationLadderEnv``, ``ManipulatorsLadderEnv``), the rung an
argument; the rungs, their draws and the task numbers are ``ftf_mj.ladder``'s. Everything else
(the simulation, the env's estimator, the one compiled step the vector env shares, the dict
observation, rendering, pickling) is ``FtfEnvBase``'s, with the ladder's observation layout
and reward (``ftf_mj.native.envtask``: ``LADDER``, ``RATIO``); the class docstring below is
the v2 documentation page.
"""

from __future__ import annotations

from typing import Any, ClassVar

from ftf_mj.config import Scenario
from ftf_mj.domains.agents import AGENTS
from ftf_mj.domains.manipulators import MANIPULATORS
from ftf_mj.envs.episodes import faults_off, resolve_env_scenario
from ftf_mj.envs.gym_env import FtfEnvBase
from ftf_mj.envs.observation import ladder_feature_names
from ftf_mj.families import draw_scenario
from ftf_mj.ladder import DURATION, FAMILIES, RUNGS, rung_index, task_of
from ftf_mj.native.envtask import LADDER
from ftf_mj.scenarios import get_scenario
from ftf_mj.sim.io import config_hash, scenario_config

OBS_CLIP = 10.0  # scaled flat observations are clipped to [-10, 10] (the clipped share is counted)
EFFORT_WEIGHT = 0.1  # w of the reward's effort factor


class LadderEnv(FtfEnvBase):
    """The ladder of the fault-tolerant formation benchmark (``ftf_mj.ladder``, docs/ladder.md):
    rung L0 .. L4 of one domain as a Gymnasium task.

    ## Description

    N = 6 followers track a leader over a directed graph, as in ``FtfEnvBase``: point masses
    keep a hexagon around Example A's leader (``ftf_mj/Formation-L<k>-v2``), two-link arms
    track Example B's circle with their tips (``ftf_mj/Manipulators-L<k>-v2``). Every reset
    draws a new episode of the rung from the reset seed (``ftf_mj.ladder``'s table): the
    control coefficients g_i = p_i (c_i + 2) with |p_i| in [0.5, 1], the initial shift, and
    the rung's faults: L0 none; L1 loss of effectiveness and float faults (g_i > 0); L2 L1 with
    the sign of each g_i drawn; L3 L2 with sign reversals mid-episode; L4 L2 on switching
    topologies with link losses.

    ## Action Space

    ``Box(-1, 1, (N, 2), float32)``: follower i's designed input u_i = b * action_i (forces in
    N for point masses, joint torques in N m for arms) before the faults, b =
    ``action_bound`` (20 N | 200 N m), held for the control period (10 ms). With
    ``controller="paper"`` or ``"oracle"`` a compiled law runs inside the physics instead and
    the action is ignored (the references of the leaderboard).

    ## Observation Space

    ``Box(-10, 10, (N * F,), float32)``, row i (``obs.reshape(N, F)``) what follower i may
    use, scaled by the task's position scale L (1 m | 0.1 m), velocity scale V (1 m/s | 0.3
    m/s) and joint-velocity scale W (2 rad/s, arms), then clipped to +-10 (the clipped share
    of the episode's entries is ``info["metrics"]["obs_clipped"]``). z_i is the formation
    coordinate (position - Delta_i, or the arm's tip), v_i its velocity, (zhat_i, vhat_i)
    follower i's own estimate of the leader from the paper's distributed estimator, run by the
    env on the broadcasts inside the physics: its states are MuJoCo ``act`` entries integrated
    with the plant (RK4, the leader of every integrator stage; ``estimator="integrated"``):

    ===========  ==  ==========================================================================
    est_err      4   (z_i - zhat_i) / L, (v_i - vhat_i) / V
    nb_err       4   the mean disagreement with what i hears: sum_j a_ij (z_i - z_j) + a_i0
                     (z_i - y_0), over sum_j a_ij + a_i0, / L; the same for velocities, / V
    own          4   v_i / V, vhat_i / V
    last_u       2   the designed input of the previous step / b (0 after a reset)
    joints       6   arms only: sin q_i, cos q_i, qdot_i / W
    phase        1   t / T
    ===========  ==  ==========================================================================

    F = 15 (point masses) or 21 (arms). ``observation="dict"``: ``FtfEnvBase``'s graph-shaped
    dictionary (unscaled).

    ## Reward

    Per step, with e_i the tracking error after the step, s = ``tracking_scale`` (0.5 m |
    0.05 m), effort_i = min(||u_i / b||^2 / 2, 1) at the step's start, w = 0.1::

        reward = mean_i s / (s + e_i) * (1 - w effort_i)            in [0, 1]

    The slope is non-zero at every error (a start 2 m away still earns more by coming
    closer). A divergence ends the episode (terminated) with reward 0, the worst per-step
    reward, for that step and, implicitly, every step it no longer plays: diverging never pays.
    ``info`` holds the terms (``reward_tracking`` = mean s / (s + e_i), ``reward_effort`` the
    rest), ``agent_rewards`` (N,) = s / (s + e_i) (1 - w effort_i), follower i's term of the
    mean (0 on a divergence; the PettingZoo face's ``agent_rewards=True`` gives each agent its
    own), the true fault state and the rest of ``FtfEnvBase``'s info.

    ## Starting State

    The rung's draw: the preset's initial state shifted by (ic_dx, ic_dy), at rest, the
    controller states (native laws) at their initial values.

    ## Episode End

    ``terminated`` on a divergence (``FtfEnvBase``); ``truncated`` after T = 10 s (1000
    steps). ``info["metrics"]`` at the end: as ``FtfEnvBase``'s, with the RMS errors over the
    last 2 s and ``success`` = no divergence and every follower's RMS error there below the
    tolerance (0.1 m | 0.02 m), plus ``obs_clipped``.

    ## Arguments

    ``rung`` (0..4 or "L0".."L4"; the registered ids fix it) and every argument of
    ``FtfEnvBase``, whose defaults become the task's: ``scenario`` the ladder preset
    (``agents-ladder`` | ``manipulators-ladder``), ``dt`` the preset's (1e-3 | 5e-4 s),
    ``frame_skip`` = 10 ms / dt, ``duration`` 10 s, ``randomize`` ("rung",) (the rung's draw;
    also "initial", "faults", "graph" of v1), ``reward`` "ratio" (above; "bounded", "cost"
    are v1's), ``estimator`` "integrated" ("sampled": v1's numpy estimator between steps),
    ``tracking_scale``, ``success_tolerance``, ``action_bound``, ``effort_weight`` 0.1.
    ``overrides`` apply to every drawn episode.

    ## Version History

    * v2: the ladder (rungs L0..L4 drawn per episode, cumulative), the task's own dt and
      presets, the scaled 15/21-feature observation without always-zero entries, the ratio
      reward in [0, 1] with termination as the divergence charge, the metrics over the last
      2 s. The v1 tasks (``FtfEnvBase``) stay registered as legacy.
    * v2, with the compiled env step (the same ids): the env's estimator is integrated inside
      the physics with the plant by MuJoCo's RK4 (``ftf_mj.native.estimate``,
      ``estimator="integrated"``; equal to a numpy RK4 of ``LeaderEstimator`` to 1e-12),
      where the first v2 advanced it between env steps by v1's explicit-Euler sub-steps in
      numpy (``estimator="sampled"`` still does, bit for bit). Only the flat observation's
      estimator columns ``est_*`` change, by the two integrations' difference: at most 0.02
      (L0) to 0.08 (L4) in their scaled units over the episodes measured, whose entries
      reach the clip at 10. Rewards, terminations, ``info``, the metrics and the dictionary
      observation are the first v2's bit for bit (``tests/test_env_step.py`` plays episodes
      recorded from it), so every built-in policy's leaderboard numbers are unchanged; a policy
      learned on the first v2's flat observation sees its ``est_*`` inputs move by that much.
      The version is not bumped: the ids are what the leaderboard's stores, the ladder's
      calibration and the stored learned models name. Those models were trained on the first
      v2's observation: on the new one ``ppo-history`` tracks Formation-L0 with an RMS error
      of 0.030 instead of 0.020 (return 924 against 933, score 0.960 against 0.970, success
      unchanged; 5 seeds) and L1 with 0.018 against 0.011; ``ippo`` and ``mappo`` move by
      less than 0.1 %. ``gym.make(..., estimator="sampled")`` gives the first v2's
      observation bit for bit.
    """

    RANDOMIZE_PARTS: ClassVar[tuple[str, ...]] = ("rung", "initial", "faults", "graph")
    OBS_BOUND: ClassVar[float] = OBS_CLIP
    REWARDS: ClassVar[tuple[str, ...]] = ("ratio", "bounded", "cost")
    LAYOUT: ClassVar[int] = LADDER

    def __init__(self, scenario: str | Scenario | None = None, *, rung: int | str = 0,
                 **kwargs: Any):
        self.rung = rung_index(rung)
        self.family = FAMILIES[RUNGS[self.rung]]
        self.ladder = task_of(self.DOMAIN)
        scenario = self.ladder.preset if scenario is None else scenario
        user = dict(kwargs)
        defaults = {"dt": None, "duration": DURATION, "randomize": ("rung",), "reward": "ratio",
                    "estimator": "integrated", "tracking_scale": self.ladder.tracking_scale,
                    "success_tolerance": self.ladder.tolerance,
                    "action_bound": self.ladder.action_bound, "effort_weight": EFFORT_WEIGHT}
        merged = {**defaults, **user}
        if "frame_skip" not in merged:
            sc = resolve_env_scenario(scenario, merged.get("overrides"), None, merged["dt"])
            merged["frame_skip"] = max(1, round(self.ladder.control_period / sc.sim.dt))
        self._draw_args = (merged.get("overrides"), merged["duration"], merged["dt"])
        super().__init__(scenario, **merged)
        self._init_args = (scenario, {"rung": self.rung, **user})

    @classmethod
    def fingerprint(cls, rung: int | str = 0) -> str:
        """What an episode of this task depends on beyond its seed: the rung's distributions,
        the task numbers and the preset's resolved configuration (a leaderboard row made
        under another one is played again)."""
        task = task_of(cls.DOMAIN)
        family = FAMILIES[RUNGS[rung_index(rung)]]
        preset = config_hash(scenario_config(get_scenario(task.preset)))
        return f"{family.describe()}|{task!r}|{preset}|{OBS_CLIP}|{EFFORT_WEIGHT}"

    # -- the rung's draw --------------------------------------------------------------------
    def _draw_scenario(self, parts: tuple[str, ...]) -> Scenario:
        base = self.base_scenario
        if "rung" in parts:
            _, drawn = draw_scenario(self.family, self.domain.name, "medium", self.np_random)
            overrides, duration, dt = self._draw_args
            drawn = resolve_env_scenario(drawn, overrides, duration, dt)
            if self.faults == "off":
                drawn = faults_off(drawn)
            self.base_scenario = drawn
        try:
            return super()._draw_scenario(parts)
        finally:
            self.base_scenario = base

    # -- observation and metrics ------------------------------------------------------------
    def _feature_names(self) -> list[str]:
        return ladder_feature_names(self.domain.joint_observation)

    def _scales(self) -> tuple[float, float, float]:
        task = self.ladder
        return task.position_scale, task.velocity_scale, task.joint_velocity_scale

    def _metric_window(self, t_end: float) -> float:
        return min(self.ladder.success_window, t_end)

    def _episode_metrics(self, divergence: dict | None) -> dict:
        metrics = super()._episode_metrics(divergence)
        clipped, total = self._core.clipped[self._k]  # clipped entries, all entries
        metrics["obs_clipped"] = float(clipped / total) if total else 0.0
        return metrics


class FormationLadderEnv(LadderEnv):
    """``ftf_mj/Formation-L<k>-v2``: the point-mass team of Example A on rung k
    (documentation: ``LadderEnv``)."""

    DOMAIN = AGENTS
    DEFAULT_SCENARIO = "agents-ladder"


class ManipulatorsLadderEnv(LadderEnv):
    """``ftf_mj/Manipulators-L<k>-v2``: the six arms of Example B on rung k (documentation:
    ``LadderEnv``)."""

    DOMAIN = MANIPULATORS
    DEFAULT_SCENARIO = "manipulators-ladder"


#: The ladder class of each domain (by ``Domain.name``).
LADDER_CLASSES = {cls.DOMAIN.name: cls for cls in (FormationLadderEnv, ManipulatorsLadderEnv)}

__all__ = ["LADDER_CLASSES", "OBS_CLIP", "FormationLadderEnv", "LadderEnv",
           "ManipulatorsLadderEnv", "ladder_feature_names"]

"""The suite's runs of the env-facing policies: the leaderboard's learned policy (and the
zero-action floor) on the very scenarios the controllers see.

A controller of the registry (``paper``, ``pd``, ``consensus``, ``nussbaum-consensus``, ...)
runs inside ``rollout`` (``ftf_mj.suite.runner.chunk_rows``). A policy of the leaderboard
(``ftf_mj.leaderboard.POLICIES``) that is not a controller acts through the env's
observation, so each generated run is one episode of its domain's base task::

    gym.make(task, scenario=run.scenario, duration=T, dt=None, frame_skip=round(0.01 / dt),
             randomize=False, max_episode_steps=T / 0.01)

* the scenario exactly as drawn: its faults, graph and communication faults (the env's
  estimator and neighbour fields follow the schedule), initial state (``randomize=False``),
  duration (30 s, 60 s for the flip families) and dt (the preset's);
* the v1 control period of 10 ms at which the policy was trained (``frame_skip = 10 ms / dt``);
* the suite's own success test (``ftf_mj.suite.rows.window_metrics``: every follower's RMS
  error over the family's final window below its tolerance) on the env's per-step tracking errors,
  sampled every 10 ms as the suite's records are.

Columns a policy has no value for stay empty: ``peak_applied`` (the env logs the designed
input, not the applied force) and ``kappa_max`` (no Nussbaum gain). A policy that raises
``ftf_mj.errors.Divergence`` (its own law overflowing) is a diverged run, as in the
leaderboard. Runs go one after the other in this process (the policy holds a torch model).

The leaderboard's registry and the envs are imported when a policy is asked for: they bring the
envs' optional faces and the policies' models, which a suite of controllers never needs.
"""

from __future__ import annotations

import time

import gymnasium as gym

import ftf_mj
from ftf_mj.controllers import controller_names
from ftf_mj.errors import ConfigError, Divergence
from ftf_mj.suite.rows import cause_class, success_test, window_metrics

#: the v1 tasks' control period (s): the learned policy's step
CONTROL_PERIOD = 0.01


def is_env_policy(name: str) -> bool:
    """True for a leaderboard policy that is not a registry controller (those run inside
    ``rollout``): ``ppo``, ``zero``, ``random`` or a user's registered policy."""
    if name in controller_names():
        return False
    from ftf_mj.leaderboard import registered_policies  # the envs and the policies' models

    return name in registered_policies()


def base_task(domain: str) -> str:
    """The base env id of a suite domain (the policy's training task): the leaderboard's base
    task whose registered class is the domain's v1 class (``ENV_CLASSES``)."""
    from ftf_mj.envs.gym_env import ENV_CLASSES  # the envs (their optional faces too)
    from ftf_mj.leaderboard import BASE_TASKS  # the envs and the policies' models

    cls = ENV_CLASSES.get(domain)
    for task in BASE_TASKS:
        entry = ftf_mj.ENV_SPECS[task][0]
        if cls is not None and entry.rsplit(":", 1)[-1] == cls.__name__:
            return task
    raise ConfigError(f"the policies act through an env, and domain {domain!r} has no base "
                      f"task (tasks: {', '.join(BASE_TASKS)})")


def make_env(run, task: str):
    """The episode's env: ``run.scenario`` as drawn, at the 10 ms control period."""
    sc = run.scenario
    frame_skip = max(1, round(CONTROL_PERIOD / sc.sim.dt))
    steps = max(1, round(sc.sim.duration / (frame_skip * sc.sim.dt)))
    return gym.make(task, scenario=sc, duration=sc.sim.duration, dt=None,
                    frame_skip=frame_skip, randomize=False, max_episode_steps=steps)


def policy_row(run, task: str) -> dict:
    """The metric columns of one episode of the leaderboard policy ``run.controller``."""
    from ftf_mj.leaderboard import registered_policies  # the envs and the policies' models

    entry = registered_policies()[run.controller]
    row: dict = {}
    start = time.perf_counter()
    env = make_env(run, task)
    try:
        try:
            policy = entry.factory(env)
        except LookupError as exc:  # no trained model, or stable-baselines3 missing
            raise ConfigError(f"policy {run.controller!r} cannot run: {exc}") from None
        obs, _ = env.reset(seed=run.seed)
        if hasattr(policy, "rng"):  # the random policy: its own stream per run
            policy.reset((run.seed << 32) + run.index)
        else:
            policy.reset()
        info: dict = {}
        divergence = None
        while True:
            try:
                action = policy.act(obs)
            except Divergence as exc:
                divergence = {"t": env.unwrapped.simulation.t, "agent": exc.agent,
                              "quantity": exc.quantity}
                break
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                divergence = info.get("divergence")
                break
        base = env.unwrapped
        t, err = base.tracking_log()
        metrics = base.episode_metrics(divergence)
    finally:
        env.close()
    tol, window = success_test(run)
    status = "diverged"
    if divergence is None:  # the rows' status vocabulary (ftf_mj.sim.metrics.compute_metrics):
        # a completed run converged when every follower's RMS over the metric window is within
        # the tolerance; the window is the env's (the episode's second half)
        status = ("converged" if metrics["rms_tracking_error"] < tol else "not_converged")
    settle = last10 = None
    success = False
    if divergence is None and t.size:
        settle, last10, success = window_metrics(t, err, tol, window)
    quantity = None if divergence is None else divergence.get("quantity")
    row.update(status=status, success=int(success),
               cause_class=cause_class(status, quantity, success),
               diverged_at=None if divergence is None else float(divergence["t"]),
               diverged_quantity=quantity,
               diverged_agent=None if divergence is None else divergence.get("agent"),
               max_rms_error=None if divergence is not None else metrics["rms_tracking_error"],
               mean_rms_error=None if divergence is not None
               else metrics["mean_rms_tracking_error"],
               rms_error_last10=last10, settling_time=settle,
               peak_effort=metrics["max_abs_input"], peak_applied=None, kappa_max=None,
               simulated_time=float(t[-1]) if t.size else 0.0,
               wall_time=time.perf_counter() - start)
    return row


def check_controller(name: str, domain: str) -> None:
    """A one-line ``ConfigError`` unless ``name`` runs on ``domain``: a registry controller
    declaring it (or an alias), or an env-facing policy on a domain with a base task."""
    if name in controller_names(domain):
        return
    if is_env_policy(name):
        base_task(domain)
        return
    from ftf_mj.leaderboard import registered_policies  # the envs and the policies' models

    policies = [p for p in registered_policies() if is_env_policy(p)]
    raise ConfigError(f"unknown controller {name!r} for domain {domain!r}; controllers: "
                      f"{', '.join(controller_names(domain))}; env-facing policies: "
                      f"{', '.join(policies)}")


def policy_rows(part) -> list[dict]:
    """The metric columns of every run of ``part`` (one policy, one domain), in order."""
    task = base_task(part[0].domain)
    return [policy_row(run, task) for run in part]


__all__ = ["CONTROL_PERIOD", "base_task", "check_controller", "is_env_policy", "make_env",
           "policy_rows"]

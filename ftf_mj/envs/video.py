"""Headless videos and stills of a run (imageio writes the file; EGL unless MUJOCO_GL says
otherwise, ``ftf_mj.envs.render.headless_gl``).

``write_video(scenario, path)`` runs the v1 env of ``scenario`` (a preset name or a
``Scenario``) with a policy (default: the paper's law, natively inside the physics) and writes
``path``: ``.mp4`` (imageio's ffmpeg plugin, ``pip install imageio-ffmpeg``) or ``.gif``.
``write_frames`` saves PNG stills of chosen times. The integrator's ``python -m ftf_mj.run
SCENARIO --video run.mp4`` calls ``write_video``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ftf_mj.domains.manipulators import MANIPULATORS
from ftf_mj.errors import ConfigError
from ftf_mj.outputs import atomic_path

#: The default scene of the videos: Example B's preset (named after its domain).
DEFAULT_SCENARIO = MANIPULATORS.name


def check_policy(policy: str, flag: str = "policy") -> str:
    """``policy`` if it is a registered leaderboard policy (the CLI's controllers ``paper``,
    ``pd``, ``consensus``, ``nussbaum-consensus`` are); ConfigError listing them otherwise."""
    from ftf_mj.leaderboard import registered_policies

    names = registered_policies()
    if policy not in names:
        raise ConfigError(f"{flag}: {policy!r} cannot drive a video; policies: "
                          f"{', '.join(names)}")
    return policy


def _policy_env(scenario, policy: str, width: int, height: int, camera, seed,
                env_kwargs: Mapping | None):
    from ftf_mj.envs.gym_env import make_env
    from ftf_mj.leaderboard import registered_policies

    entry = registered_policies()[check_policy(policy)]
    # the scenario's own step (a v1 env's default dt = 1e-3 is too coarse for Example B's law)
    kwargs = {"dt": None, **entry.env_kwargs, **dict(env_kwargs or {}),
              "render_mode": "rgb_array", "width": int(width), "height": int(height),
              "camera": camera}
    env = make_env(scenario, **kwargs)
    pol = entry.factory(env)
    obs, _ = env.reset(seed=seed)
    pol.reset()
    return env, pol, obs


def iter_frames(scenario=DEFAULT_SCENARIO, *, policy: str = "paper", fps: int = 25,
                width: int = 1280, height: int = 720, camera: str | None = None,
                seed: int | None = 0, env_kwargs: Mapping | None = None,
                times: Sequence[float] | None = None):
    """Yield (t, frame) of one episode, sampled at ``fps`` frames per simulated second (or
    only at the first steps at or after ``times``)."""
    env, pol, obs = _policy_env(scenario, policy, width, height, camera, seed, env_kwargs)
    wanted = None if times is None else sorted(float(t) for t in times)

    def due(k, t, last):
        if wanted is None:
            return k % every == 0 or last
        hit = False
        while wanted and t >= wanted[0] - 1e-9:
            wanted.pop(0)
            hit = True
        return hit

    try:
        every = max(1, round(1.0 / (fps * env.control_period)))
        if due(0, env.simulation.t, False):
            yield env.simulation.t, env.render()
        k = 0
        while True:
            obs, _, terminated, truncated, _ = env.step(pol.act(obs))
            k += 1
            if due(k, env.simulation.t, terminated or truncated):
                yield env.simulation.t, env.render()
            if wanted is not None and not wanted:
                break
            if terminated or truncated:
                break
    finally:
        env.close()


def write_video(scenario=DEFAULT_SCENARIO, path: str | os.PathLike = "run.mp4", *,
                policy: str = "paper", duration: float | None = None, fps: int = 25,
                width: int = 1280, height: int = 720, camera: str | None = None,
                seed: int | None = 0, env_kwargs: Mapping | None = None) -> Path:
    """Render one episode of ``scenario`` headlessly to ``path`` (.mp4 or .gif) and return it.

    ``policy``: a leaderboard policy name ("paper" = the law inside the physics, "pd",
    "consensus", "zero", ...); ``duration``: episode length in s (None: the task's, 5 s
    agents / 3 s arms); ``fps`` frames per simulated second (real-time playback);
    ``width`` x ``height``: 1280 x 720 by default; ``camera``: None frames the team;
    ``env_kwargs``: more env arguments (e.g. ``{"faults": "off"}``).
    """
    import imageio.v2 as imageio

    path = Path(path)
    kwargs = dict(env_kwargs or {})
    if duration is not None:
        kwargs["duration"] = float(duration)
    check_policy(policy)
    frames = (f for _, f in iter_frames(scenario, policy=policy, fps=fps, width=width,
                                         height=height, camera=camera, seed=seed,
                                         env_kwargs=kwargs))
    with atomic_path(path, "--video") as tmp:  # keeps the extension, which picks the format
        if path.suffix.lower() == ".gif":
            writer = imageio.get_writer(tmp, mode="I", duration=1.0 / fps, loop=0)
        else:
            writer = imageio.get_writer(tmp, fps=fps, codec="libx264", quality=7,
                                        macro_block_size=8)
        with writer:
            for frame in frames:
                writer.append_data(frame)
    return path


def write_frames(scenario=DEFAULT_SCENARIO, times: Sequence[float] = (0.0,), prefix="frame", *,
                 policy: str = "paper", width: int = 1280, height: int = 720,
                 camera: str | None = None, seed: int | None = 0,
                 env_kwargs: Mapping | None = None) -> list[Path]:
    """PNG stills ``{prefix}_{t:.2f}s.png`` at the first frames at or after ``times``."""
    import imageio.v2 as imageio

    wanted = sorted(float(t) for t in times)
    out = []
    kwargs = dict(env_kwargs or {})
    kwargs.setdefault("duration", max(wanted) + 0.05)
    for (_, frame), t in zip(iter_frames(scenario, policy=policy, width=width, height=height,
                                         camera=camera, seed=seed, env_kwargs=kwargs,
                                         times=wanted), wanted):
        p = Path(f"{prefix}_{t:.2f}s.png")
        with atomic_path(p, "frame") as tmp:
            imageio.imwrite(tmp, np.asarray(frame), format="png")
        out.append(p)
    return out


__all__ = ["check_policy", "iter_frames", "write_frames", "write_video"]

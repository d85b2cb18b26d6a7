"""What an env's followers observe: the flat rows' features, the dictionary's fields, and the
views of them (one agent's, the graph written in them).

Two flat layouts (``ftf_mj.native.envtask`` computes them, tests/test_env_step.py holds their
numpy reference): the v1 rows (``feature_names``: 39 | 45 features for N = 6) and the
ladder's scaled rows (``ladder_feature_names``: 15 | 21). The dictionary observation is the
graph-shaped ``Dict`` of ``observation_shapes``, the same for every task; ``dict_layout`` is
where each of its fields sits in a member's float64 row.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ftf_mj.domains import Domain, domain_of
from ftf_mj.graph import CommGraph
from ftf_mj.native.envtask import DICT_FIELDS

OBS_BOUND = 100.0  # v1 flat observations are clipped to [-OBS_BOUND, OBS_BOUND]
OBSERVATIONS = ("flat", "dict")


def feature_names(domain: Domain | str, n: int) -> list[str]:
    """Names of the F columns of one agent's row of the v1 flat observation (``domain``: a
    Domain, a Scenario or a kind name)."""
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


def ladder_feature_names(joints: bool) -> list[str]:
    """Names of the F columns of one agent's row of the v2 (ladder) flat observation."""
    names = ["est_err_x", "est_err_y", "est_err_vx", "est_err_vy",
             "nb_err_x", "nb_err_y", "nb_err_vx", "nb_err_vy",
             "vel_x", "vel_y", "est_vx", "est_vy", "last_u1", "last_u2"]
    if joints:
        names += ["sin_q1", "sin_q2", "cos_q1", "cos_q2", "qdot1", "qdot2"]
    return names + ["phase"]


def observation_shapes(domain: Domain, n: int, offset_field: bool) -> dict[str, tuple[int, ...]]:
    """Shapes of the dictionary observation's fields, in order."""
    shapes = {"time": (1,), "position": (n, 2), "velocity": (n, 2)}
    if domain.joint_observation:
        shapes.update({"q": (n, 2), "qdot": (n, 2)})
    shapes.update({"leader": (n, 2, 2), "leader_mask": (n,), "neighbour_position": (n, n, 2),
                   "neighbour_velocity": (n, n, 2), "adjacency": (n, n), "pinning": (n,)})
    if offset_field:
        shapes["offset"] = (n, 2)
    return shapes


def dict_layout(shapes: Mapping[str, tuple[int, ...]]) -> dict:
    """Where each field of the dictionary observation sits in a member's float64 row:
    ``{"fields": {key: (start, shape)}, "size": (size, 0)}``."""
    fields, start = {}, 0
    for key, shape in shapes.items():
        if key not in DICT_FIELDS:
            raise KeyError(key)
        fields[key] = (start, tuple(shape))
        start += int(np.prod(shape))
    return {"fields": fields, "size": (start, 0)}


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


__all__ = ["OBSERVATIONS", "OBS_BOUND", "agent_view", "dict_layout", "feature_names",
           "graph_from_observation", "ladder_feature_names", "observation_shapes"]

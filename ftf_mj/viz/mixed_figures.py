"""The mixed team's figure set (``Domain.figure_set = "mixed"``): both kinds on one page.

(a) tracking error per follower (arms: ‖x_i − x_d‖, point masses: ‖y_i − x_d − Δ_i‖), (b) the
arms' tips in their own base frames and the point masses in theirs, against x_d and x_d + Δ_i,
(c) the one estimator's error ‖x̂_{i,1} − x_d‖ (arms relaying through point masses and back),
(d) the Nussbaum arguments κ_i. Arms are solid lines, point masses dashed.
"""

from __future__ import annotations

from pathlib import Path

from ftf_mj.domains import domain_of
from ftf_mj.domains.mixed import MIXED
from ftf_mj.mixed import team_rows
from ftf_mj.sim import trajectory
from ftf_mj.viz.figures import (
    LEADER_COLOR,
    _finite,
    _new_figure,
    _positive,
    _save,
    _style,
    _title,
    agent_color,
    figure_set,
)


def _label(scenario, i: int) -> str:
    return domain_of(scenario).follower(i)


@figure_set(MIXED.figure_set)
def mixed_figures(scenario, tr: dict, out: Path) -> list[Path]:
    t = tr["t"]
    arm_rows, agent_rows = team_rows(scenario)
    style = {i: "-" for i in arm_rows} | {i: "--" for i in agent_rows}
    fig, ax = _new_figure(2, 2, (11.0, 7.5))
    err, _ = trajectory.tracking_errors(scenario, tr)
    a = ax[0, 0]
    for i in range(err.shape[1]):
        a.plot(t, _positive(err[:, i]), color=agent_color(i), ls=style[i], lw=1.0,
               label=f"{i + 1}: {_label(scenario, i)}")
    _title(a, 0, "tracking error (arms: task space, point masses: formation)")
    _style(a, "error (m)", log=True)
    a.legend(fontsize=7, ncol=2)
    a = ax[0, 1]
    circle, _ = trajectory.reference_path(scenario, tr)
    offsets = domain_of(scenario).offsets(scenario)
    a.plot(circle[:, 0], circle[:, 1], color=LEADER_COLOR, lw=1.2, label="$x_d$")
    pos = _finite(tr["position"])
    for i in range(pos.shape[1]):
        if i in agent_rows:
            a.plot(circle[:, 0] + offsets[i, 0], circle[:, 1] + offsets[i, 1], color="0.6",
                   lw=0.8, ls=":")
        a.plot(pos[:, i, 0], pos[:, i, 1], color=agent_color(i), ls=style[i], lw=0.9)
        a.plot(pos[-1:, i, 0], pos[-1:, i, 1], "o", color=agent_color(i), ms=4)
    a.set_aspect("equal", adjustable="datalim")
    _title(a, 1, "paths in each follower's own frame; dotted: $x_d + \\Delta_i$")
    _style(a, "task $y$ (m)", xlabel="task $x$ (m)")
    a.legend(fontsize=7)
    a = ax[1, 0]
    est = trajectory.estimation_error_norms(tr)
    if est is not None:
        for i in range(est.shape[1]):
            a.plot(t, _positive(est[:, i, 0]), color=agent_color(i), ls=style[i], lw=1.0)
    _title(a, 2, "one estimator: $\\|\\hat x_{i,1} - x_d\\|$")
    _style(a, "estimation error (m)", log=True)
    a = ax[1, 1]
    kappa = tr.get("state/kappa")
    if kappa is not None:
        for i in range(kappa.shape[1]):
            a.plot(t, _finite(kappa[:, i]), color=agent_color(i), ls=style[i], lw=1.0)
    _title(a, 3, "Nussbaum arguments $\\kappa_i$")
    _style(a, "$\\kappa_i$")
    fig.suptitle(f"{scenario.name}: {len(arm_rows)} arms (solid) and {len(agent_rows)} point "
                 f"masses (dashed), one leader, one estimator", fontsize=11)
    return [_save(fig, Path(out) / "mixed_tracking.png")]


__all__ = ["mixed_figures"]

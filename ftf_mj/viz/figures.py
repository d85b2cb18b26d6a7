"""The paper's Section V figures as PNGs, from a Trajectory (matplotlib, Agg).

``write_figures(scenario, trajectory, out_dir)`` writes one PNG per figure of the paper
(Fig. 1 is missing from the paper; ours draws the graph actually used), then the figure set
the scenario's domain names (``Domain.figure_set``, a key of ``FIGURE_SETS``):

==========================  ====================================================================
``formation`` (agents, Section V-A)
``fig1_topology.png``       the communication digraph (leader 0, followers 1..N)
``fig2_leader_estimates``   x̂_{i,1}, x̂_{i,2} against x_{0,1}, x_{0,2}, and ‖x̃_{i,k}‖ (log)
``fig3_formation``          paths y_i with start circles, final hexagon and the leader's path
``fig4_tracking_errors``    e_{i,1} = y_i − y_0 − Δ_i, e_{i,2}, and their norms (log)
``fig5_adaptive``           ε̂_i, κ_i, N(κ_i) (symlog) and θ̂_i
``taskspace`` (manipulators, Section V-B)
``fig1_topology.png``       as above
``fig6_task_estimates``     χ_i against x_d, χ̃_i = χ_i − x_d, ‖χ̃_i‖ and ‖χ̂̇_i − ẋ_d‖ (log)
``fig7_end_effectors``      x_i against x_d, x̃_i = x_i − x_d, ‖x̃_i‖ and ‖ẋ_i − ẋ_d‖ (log)
``fig8_paths``              end-effector paths against the circle x_d
``fig9_parameters``         â_i, θ̂_i, ε̂_i, κ_i
==========================  ====================================================================

The errors plotted are ``ftf_mj.sim.trajectory``'s (the metrics' own). Colours identify
agents (legend i = 1..N, shared with the Rerun recording through ``AGENT_COLORS``), line
styles identify vector components. Non-finite samples are gaps, so a diverged or one-row
trajectory still plots. matplotlib is imported inside the functions that draw (the recorder
imports only the palette), and figures are built on ``matplotlib.figure.Figure``
directly: no pyplot, no global backend switch, PNG output through Agg. PNG metadata carries no
version, so the same trajectory gives the same bytes.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import networkx as nx
import numpy as np

from ftf_mj.domains import domain_of
from ftf_mj.domains.mixed import MIXED
from ftf_mj.graph import build_graph
from ftf_mj.outputs import atomic_path
from ftf_mj.sim import trajectory as trj

#: One colour per follower (matplotlib's tab10 without its red, which marks faults / the leader).
AGENT_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf",
                "#bcbd22", "#7f7f7f")
LEADER_COLOR = "#202020"
COMPONENT_STYLES = ("-", "--", ":", "-.", (0, (5, 1, 1, 1, 1, 1)))
DPI = 150
LOG_FLOOR = 1e-12  # exact zeros (a pinned agent's estimate after finite-time convergence)
_PANEL = "abcdefgh"


def agent_color(i: int) -> str:
    """Colour of follower i (0-based)."""
    return AGENT_COLORS[i % len(AGENT_COLORS)]


def _finite(a) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    return np.where(np.isfinite(a), a, np.nan)


def _positive(a) -> np.ndarray:
    a = _finite(a)
    with np.errstate(invalid="ignore"):
        return np.where(np.isnan(a), np.nan, np.maximum(a, LOG_FLOOR))


def _new_figure(nrows: int, ncols: int, size: tuple[float, float]):
    from matplotlib.figure import Figure  # heavy: only when a figure is drawn

    fig = Figure(figsize=size, dpi=DPI, layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def _legends(fig, n: int, components: list[str] | None = None, reference: str | None = None,
             extra: list | None = None) -> None:
    """One figure legend: agents i = 1..N by colour, then component line styles."""
    from matplotlib.lines import Line2D  # heavy: only when a figure is drawn

    handles = [Line2D([], [], color=agent_color(i), lw=2, label=f"$i={i + 1}$")
               for i in range(n)]
    if reference:
        handles.append(Line2D([], [], color=LEADER_COLOR, lw=1.2, label=reference))
    if components and len(components) > 1:
        for c, name in enumerate(components):
            handles.append(Line2D([], [], color="0.35", lw=1.2,
                                  ls=COMPONENT_STYLES[c % len(COMPONENT_STYLES)], label=name))
    handles.extend(extra or [])
    fig.legend(handles=handles, loc="outside right upper", fontsize=8, frameon=False)


def _title(ax, k: int, text: str) -> None:
    ax.set_title(f"({_PANEL[k]}) {text}", fontsize=10, loc="left")


def _style(ax, ylabel: str, log: bool = False, xlabel: str = "$t$ (s)") -> None:
    from matplotlib.ticker import MaxNLocator  # heavy: only when a figure is drawn

    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.xaxis.set_major_locator(MaxNLocator(nbins=6))
    if ax.get_xscale() == "linear":  # short runs: "x 1e-3" at the corner, never 0.00025 labels
        ax.ticklabel_format(axis="x", style="sci", scilimits=(-2, 4))
    if log:
        ax.set_yscale("log")
        _decade_limits(ax)
    elif ax.get_yscale() == "linear":
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 4))
    ax.grid(True, lw=0.4, alpha=0.5)
    ax.tick_params(labelsize=8)


def _decade_limits(ax) -> None:
    """A narrow log axis gets decade-aligned limits, so only decades are labelled (the minor
    labels matplotlib adds to a narrow log axis overlap)."""
    values = [np.asarray(line.get_ydata(), dtype=float) for line in ax.get_lines()]
    values = [v[np.isfinite(v) & (v > 0)] for v in values]
    values = np.concatenate(values) if values else np.zeros(0)
    if values.size == 0:
        return
    lo, hi = float(values.min()), float(values.max())
    if hi / lo < 100.0:  # decade-aligned limits: at least two labelled decades
        a, b = math.floor(math.log10(lo)), math.ceil(math.log10(hi))
        ax.set_ylim(10.0 ** a, 10.0 ** max(b, a + 1))


def _missing(ax, what: str) -> None:
    ax.text(0.5, 0.5, f"{what}\nnot recorded", ha="center", va="center", transform=ax.transAxes,
            color="0.4")


def _components(ax, t: np.ndarray, values: np.ndarray, reference: np.ndarray | None = None
                ) -> None:
    """values (K, N, d): colour per agent, style per component; reference (K, d) in black."""
    values = _finite(values)
    if values.ndim == 2:
        values = values[..., None]
    for i in range(values.shape[1]):
        for c in range(values.shape[2]):
            ax.plot(t, values[:, i, c], color=agent_color(i), lw=1.0,
                    ls=COMPONENT_STYLES[c % len(COMPONENT_STYLES)],
                    marker="o" if t.size == 1 else None, ms=3)
    if reference is not None:
        reference = _finite(reference)
        for c in range(reference.shape[-1]):
            ax.plot(t, reference[:, c], color=LEADER_COLOR, lw=1.2,
                    ls=COMPONENT_STYLES[c % len(COMPONENT_STYLES)])


def _norms(ax, t: np.ndarray, values: np.ndarray) -> None:
    """(K, N, d) -> ‖·‖ per agent on a log axis."""
    norm = _positive(np.linalg.norm(_finite(values), axis=-1))
    for i in range(norm.shape[1]):
        ax.plot(t, norm[:, i], color=agent_color(i), lw=1.0,
                marker="o" if t.size == 1 else None, ms=3)


def _save(fig, path: Path) -> Path:
    """``fig`` as a PNG at ``path``, through ``ftf_mj.outputs`` (temp then rename: a link or a
    second hard link at ``path`` keeps its target's content)."""
    with atomic_path(path, "figure") as tmp:
        fig.savefig(tmp, format="png", dpi=DPI, metadata={"Software": None})
    return path


def _focus_view(ax, focus: np.ndarray, data: np.ndarray, factor: float = 20.0) -> None:
    """Keep a diverged path from hiding the picture: if the data span exceeds ``factor`` times
    the span of ``focus`` (reference path and start points), zoom on the focus and say so."""
    focus = focus[np.isfinite(focus).all(-1)]
    data = data[np.isfinite(data).all(-1)]
    if focus.size == 0 or data.size == 0:
        return
    lo, hi = focus.min(0), focus.max(0)
    span = max(float((hi - lo).max()), 1.0)
    if float((data.max(0) - data.min(0)).max()) <= factor * span:
        return
    centre = (lo + hi) / 2
    half = 0.75 * span
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.text(0.02, 0.02, "paths leave this view (diverged)", transform=ax.transAxes,
            fontsize=8, color="#c0203c")


# -- Fig. 1 ------------------------------------------------------------------------------------


def figure_topology(scenario, out: Path) -> Path:
    """Fig. 1: the digraph, leader on the left, followers placed by hop depth."""
    graph = build_graph(scenario.graph, scenario.n_followers, scenario.sim.seed)
    depth = nx.single_source_shortest_path_length(graph.digraph, 0)
    layers: dict[int, list[int]] = {}
    for node in sorted(depth):
        layers.setdefault(depth[node], []).append(node)
    pos = {node: (d, (len(nodes) - 1) / 2 - r) for d, nodes in layers.items()
           for r, node in enumerate(nodes)}
    width = max(3.0, 1.3 * len(layers) + 1.0)
    height = max(2.0, 0.9 * max(len(v) for v in layers.values()) + 1.0)
    fig, axes = _new_figure(1, 1, (width, height))
    ax = axes[0, 0]
    for j, i, w in graph.edges:
        ax.annotate("", xy=pos[i], xytext=pos[j],
                    arrowprops={"arrowstyle": "-|>", "color": "0.3", "lw": 1.2, "shrinkA": 13,
                                    "shrinkB": 13, "connectionstyle": "arc3,rad=0.12"})
        if w != 1.0:
            mid = np.add(pos[i], pos[j]) / 2
            ax.text(*mid, f"{w:g}", fontsize=7, color="0.3")
    for node, (x, y) in pos.items():
        color = LEADER_COLOR if node == 0 else agent_color(node - 1)
        ax.plot(x, y, "o", ms=20, color=color, mec="white")
        ax.text(x, y, str(node), ha="center", va="center", color="white", fontsize=10,
                fontweight="bold")
    ax.set_xlim(-0.5, len(layers) - 0.5)
    ys = [p[1] for p in pos.values()]
    ax.set_ylim(min(ys) - 0.6, max(ys) + 0.6)
    ax.set_axis_off()
    ax.set_title(f"Communication graph ({scenario.graph.preset}): 0 = leader", fontsize=9)
    return _save(fig, out / "fig1_topology.png")


# -- Section V-A -------------------------------------------------------------------------------


def _formation_order(offsets: np.ndarray) -> np.ndarray:
    return np.argsort(np.arctan2(offsets[:, 1], offsets[:, 0]))


def _last_finite(a: np.ndarray) -> np.ndarray:
    """(K, N, 2) -> (N, 2): each agent's last finite row (NaN if none)."""
    out = np.full(a.shape[1:], np.nan)
    ok = np.isfinite(a).all(-1)
    for i in range(a.shape[1]):
        rows = np.flatnonzero(ok[:, i])
        if rows.size:
            out[i] = a[rows[-1], i]
    return out


def formation_figures(scenario, tr: dict, out: Path) -> list[Path]:
    """Figs. 2-5 (Example A): leader estimates, formation paths, tracking errors, adaptation."""
    t = _finite(tr["t"])
    n = scenario.n_followers
    lead = tr["leader"]
    paths = []

    # Fig. 2: leader estimates and their errors
    fig, ax = _new_figure(2, 2, (10.0, 6.2))
    xhat = tr.get("state/xhat")
    xtilde = trj.estimation_error(tr)
    for k in range(2):
        sub = f"_{{i,{k + 1}}}"
        unit = "m" if k == 0 else "m/s"
        a, b = ax[k, 0], ax[k, 1]
        if xhat is None:
            _missing(a, "x̂")
            _missing(b, "x̂")
        else:
            _components(a, t, xhat[:, :, k], lead[:, k])
            _norms(b, t, xtilde[:, :, k])
        _title(a, 2 * k, f"Agents' estimates $\\hat{{x}}{sub}$")
        _style(a, f"$\\hat{{x}}{sub}$ ({unit})")
        _title(b, 2 * k + 1, f"Estimation errors $\\|\\tilde{{x}}{sub}\\|$")
        _style(b, f"$\\|\\hat{{x}}{sub} - x_{{0,{k + 1}}}\\|$ ({unit})", log=True)
    _legends(fig, n, ["component 1", "component 2"], "leader $x_0$")
    fig.suptitle("Fig. 2: estimates of the leader's states", fontsize=11)
    paths.append(_save(fig, out / "fig2_leader_estimates.png"))

    # Fig. 3: formation paths
    from matplotlib.lines import Line2D  # heavy: only when a figure is drawn

    fig, axes = _new_figure(1, 1, (8.0, 6.0))
    a = axes[0, 0]
    pos = _finite(tr["position"])
    offsets = np.asarray(domain_of(scenario).offsets(scenario), dtype=float)
    for i in range(n):
        a.plot(pos[:, i, 0], pos[:, i, 1], color=agent_color(i), lw=1.0)
        a.plot(pos[0, i, 0], pos[0, i, 1], "o", mfc="none", mec=agent_color(i), ms=8, mew=1.5)
    lp = _finite(lead[:, 0])
    a.plot(lp[:, 0], lp[:, 1], color=LEADER_COLOR, lw=1.2, ls="--")
    a.plot(lp[0, 0], lp[0, 1], "^", color=LEADER_COLOR, ms=7)
    order = _formation_order(offsets)
    final = _last_finite(pos)
    ring = np.concatenate([order, order[:1]])
    a.plot(final[ring, 0], final[ring, 1], color="black", lw=1.6)
    for i in range(n):
        a.plot(final[i, 0], final[i, 1], "o", color=agent_color(i), ms=7)
    lead_end = _last_finite(lp[:, None])[0]
    desired = lead_end + offsets
    a.plot(desired[ring, 0], desired[ring, 1], color="0.5", lw=1.0, ls=":")
    a.plot(lead_end[0], lead_end[1], "*", color=LEADER_COLOR, ms=10)
    a.set_aspect("equal", adjustable="datalim")
    _focus_view(a, np.concatenate([lp, pos[0], desired]), pos.reshape(-1, 2))
    _style(a, "$y_i^2$ (m)", xlabel="$y_i^1$ (m)")
    a.set_title(f"Fig. 3: formation trajectory, t = {np.nanmin(t):.3g}..{np.nanmax(t):.3g} s"
                if t.size else "Fig. 3: formation trajectory", fontsize=10)
    extra = [Line2D([], [], color=LEADER_COLOR, ls="--", label="leader $y_0$"),
             Line2D([], [], ls="none", marker="o", mfc="none", mec="0.3", label="start"),
             Line2D([], [], color="black", lw=1.6, label="final formation"),
             Line2D([], [], color="0.5", ls=":", label="$y_0 + \\Delta_i$ (final)")]
    _legends(fig, n, extra=extra)
    paths.append(_save(fig, out / "fig3_formation.png"))

    # Fig. 4: formation tracking and velocity errors
    fig, ax = _new_figure(2, 2, (10.0, 6.2))
    e1, e2 = trj.position_error(scenario, tr), trj.velocity_error(tr)
    for k, (e, unit) in enumerate(((e1, "m"), (e2, "m/s"))):
        sym = f"e_{{i,{k + 1}}}"
        _components(ax[0, k], t, e)
        name = "Formation tracking error" if k == 0 else "Velocity tracking error"
        _title(ax[0, k], k, f"{name} ${sym}$")
        _style(ax[0, k], f"${sym}$ ({unit})")
        _norms(ax[1, k], t, e)
        _title(ax[1, k], 2 + k, f"$\\|{sym}\\|$")
        _style(ax[1, k], f"$\\|{sym}\\|$ ({unit})", log=True)
    _legends(fig, n, ["component 1", "component 2"])
    fig.suptitle("Fig. 4: position and velocity tracking errors", fontsize=11)
    paths.append(_save(fig, out / "fig4_tracking_errors.png"))

    # Fig. 5: adaptive parameters
    fig, ax = _new_figure(2, 2, (10.0, 6.2))
    _adaptive_panel(ax[0, 0], 0, t, tr, "state/eps_hat", "\\hat{\\varepsilon}_i")
    _adaptive_panel(ax[0, 1], 1, t, tr, "state/kappa", "\\kappa_i")
    _nussbaum_panel(ax[1, 0], 2, t, tr)
    _adaptive_panel(ax[1, 1], 3, t, tr, "state/theta_hat", "\\hat{\\theta}_i")
    _legends(fig, n, ["component 1", "component 2"])
    fig.suptitle("Fig. 5: adaptive parameters", fontsize=11)
    paths.append(_save(fig, out / "fig5_adaptive.png"))
    return paths


def _adaptive_panel(a, k: int, t, tr: dict, key: str, sym: str, unit: str = "") -> None:
    v = tr.get(key)
    if v is None:
        _missing(a, key)
    else:
        _components(a, t, v.reshape(v.shape[0], v.shape[1], -1))
    _title(a, k, f"${sym}$")
    _style(a, f"${sym}$" + (f" ({unit})" if unit else ""))


def _nussbaum_panel(a, k: int, t, tr: dict) -> None:
    v = tr.get("signal/nussbaum")
    if v is None:
        _missing(a, "N(κ)")
    else:
        _components(a, t, v)
        a.set_yscale("symlog", linthresh=1.0)
    _title(a, k, "Nussbaum gain $N(\\kappa_i)$")
    _style(a, "$N(\\kappa_i)$")


# -- Section V-B -------------------------------------------------------------------------------


def taskspace_figures(scenario, tr: dict, out: Path) -> list[Path]:
    """Figs. 6-9 (Example B): task-space estimates, end effectors, paths, parameters."""
    t = _finite(tr["t"])
    n = scenario.n_followers
    xd = tr["leader"]  # (K, 2, 2): x_d, x_d'
    paths = []

    # Fig. 6: task-space estimates chi_i
    fig, ax = _new_figure(2, 2, (10.0, 6.6))
    xhat = tr.get("state/xhat")
    if xhat is None:
        for a in ax.ravel():
            _missing(a, "χ")
    else:
        chi_tilde = trj.estimation_error(tr)  # (K, N, 2, 2): chi - x_d, its rate - x_d'
        _components(ax[0, 0], t, xhat[:, :, 0], xd[:, 0])
        _components(ax[0, 1], t, chi_tilde[:, :, 0])
        _norms(ax[1, 0], t, chi_tilde[:, :, 0])
        _norms(ax[1, 1], t, chi_tilde[:, :, 1])
    _title(ax[0, 0], 0, "Estimated position $\\chi_i$")
    _style(ax[0, 0], "$\\chi_i$ (m)")
    _title(ax[0, 1], 1, "Estimated position error $\\tilde{\\chi}_i$")
    _style(ax[0, 1], "$\\tilde{\\chi}_i = \\chi_i - x_d$ (m)")
    _title(ax[1, 0], 2, "$\\|\\tilde{\\chi}_i\\|$")
    _style(ax[1, 0], "$\\|\\tilde{\\chi}_i\\|$ (m)", log=True)
    _title(ax[1, 1], 3, "velocity estimate error")
    _style(ax[1, 1], "$\\|\\hat{\\dot{\\chi}}_i - \\dot{x}_d\\|$ (m/s)", log=True)
    _legends(fig, n, ["$x^1$", "$x^2$"], "$x_d$")
    fig.suptitle("Fig. 6: distributed estimates of the task reference", fontsize=11)
    paths.append(_save(fig, out / "fig6_task_estimates.png"))

    # Fig. 7: end-effector positions and errors
    fig, ax = _new_figure(2, 2, (10.0, 6.6))
    x = tr["position"]
    x_tilde, xdot_tilde = trj.position_error(scenario, tr), trj.velocity_error(tr)
    _components(ax[0, 0], t, x, xd[:, 0])
    _components(ax[0, 1], t, x_tilde)
    _norms(ax[1, 0], t, x_tilde)
    _norms(ax[1, 1], t, xdot_tilde)
    _title(ax[0, 0], 0, "Position $x_i$")
    _style(ax[0, 0], "$x_i$ (m)")
    _title(ax[0, 1], 1, "Position tracking error $\\tilde{x}_i$")
    _style(ax[0, 1], "$\\tilde{x}_i = x_i - x_d$ (m)")
    _title(ax[1, 0], 2, "$\\|\\tilde{x}_i\\|$")
    _style(ax[1, 0], "$\\|\\tilde{x}_i\\|$ (m)", log=True)
    _title(ax[1, 1], 3, "velocity error")
    _style(ax[1, 1], "$\\|\\dot{x}_i - \\dot{x}_d\\|$ (m/s)", log=True)
    _legends(fig, n, ["$x^1$", "$x^2$"], "$x_d$")
    fig.suptitle("Fig. 7: end-effector positions and tracking errors", fontsize=11)
    paths.append(_save(fig, out / "fig7_end_effectors.png"))

    # Fig. 8: paths against the circle
    from matplotlib.lines import Line2D  # heavy: only when a figure is drawn

    fig, axes = _new_figure(1, 1, (7.5, 6.0))
    a = axes[0, 0]
    ref = scenario.reference
    s = np.linspace(0.0, 2 * math.pi, 361)
    a.plot(ref.center[0] + ref.radius * np.sin(s), ref.center[1] + ref.radius * np.cos(s),
           color=LEADER_COLOR, lw=1.4, ls="--")
    xf = _finite(x)
    for i in range(n):
        a.plot(xf[:, i, 0], xf[:, i, 1], color=agent_color(i), lw=1.0)
        a.plot(xf[0, i, 0], xf[0, i, 1], "o", mfc="none", mec=agent_color(i), ms=8, mew=1.5)
    final = _last_finite(xf)
    for i in range(n):
        a.plot(final[i, 0], final[i, 1], "o", color=agent_color(i), ms=6)
    a.set_aspect("equal", adjustable="datalim")
    circle = np.stack([ref.center[0] + ref.radius * np.sin(s),
                       ref.center[1] + ref.radius * np.cos(s)], -1)
    _focus_view(a, np.concatenate([circle, xf[0]]), xf.reshape(-1, 2))
    _style(a, "$x_i^2$ (m)", xlabel="$x_i^1$ (m)")
    a.set_title("Fig. 8: end-effector paths $x_i$", fontsize=10)
    extra = [Line2D([], [], color=LEADER_COLOR, ls="--", label="$x_d$ (circle)"),
             Line2D([], [], ls="none", marker="o", mfc="none", mec="0.3", label="start"),
             Line2D([], [], ls="none", marker="o", color="0.3", label="final")]
    _legends(fig, n, extra=extra)
    paths.append(_save(fig, out / "fig8_paths.png"))

    # Fig. 9: adaptive parameters
    fig, ax = _new_figure(2, 2, (10.0, 6.6))
    _adaptive_panel(ax[0, 0], 0, t, tr, "state/a_hat", "\\hat{a}_i", "m")
    _adaptive_panel(ax[0, 1], 1, t, tr, "state/theta_hat", "\\hat{\\theta}_i")
    _adaptive_panel(ax[1, 0], 2, t, tr, "state/eps_hat", "\\hat{\\varepsilon}_i")
    _adaptive_panel(ax[1, 1], 3, t, tr, "state/kappa", "\\hat{\\kappa}_i")
    _legends(fig, n, [f"component {c}" for c in range(1, 6)])
    fig.suptitle("Fig. 9: adaptive parameters", fontsize=11)
    paths.append(_save(fig, out / "fig9_parameters.png"))
    return paths


#: The figure sets a domain may name (``Domain.figure_set``): (scenario, trajectory, out) ->
#: the PNG paths. A new domain names one of these, or adds its own with ``figure_set``.
FIGURE_SETS: dict[str, Callable[[object, dict, Path], list[Path]]] = {
    "formation": formation_figures, "taskspace": taskspace_figures}


def figure_set(name: str):
    """Decorator: register ``fn(scenario, trajectory, out) -> [paths]`` as figure set
    ``name``."""
    def deco(fn):
        FIGURE_SETS[name] = fn
        return fn

    return deco


def _label(scenario, i: int) -> str:
    return domain_of(scenario).follower(i)


@figure_set(MIXED.figure_set)
def mixed_figures(scenario, tr: dict, out: Path) -> list[Path]:
    """The mixed team's figure set: both parts on one page.

    (a) tracking error per follower (arms: ‖x_i − x_d‖, point masses: ‖y_i − x_d − Δ_i‖), (b)
    the arms' tips in their own base frames and the point masses in theirs, against x_d and
    x_d + Δ_i,
    (c) the one estimator's error ‖x̂_{i,1} − x_d‖ (arms relaying through point masses and back),
    (d) the Nussbaum arguments κ_i. Arms are solid lines, point masses dashed."""
    t = tr["t"]
    arm_rows, agent_rows = domain_of(scenario).part_rows(scenario)
    style = {i: "-" for i in arm_rows} | {i: "--" for i in agent_rows}
    fig, ax = _new_figure(2, 2, (11.0, 7.5))
    err, _ = trj.tracking_errors(scenario, tr)
    a = ax[0, 0]
    for i in range(err.shape[1]):
        a.plot(t, _positive(err[:, i]), color=agent_color(i), ls=style[i], lw=1.0,
               label=f"{i + 1}: {_label(scenario, i)}")
    _title(a, 0, "tracking error (arms: task space, point masses: formation)")
    _style(a, "error (m)", log=True)
    a.legend(fontsize=7, ncol=2)
    a = ax[0, 1]
    circle, _ = trj.reference_path(scenario, tr)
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
    est = trj.estimation_error_norms(tr)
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



def write_figures(scenario, trajectory: dict[str, np.ndarray], out_dir: str | Path
                  ) -> list[Path]:
    """Write Fig. 1 and the scenario domain's figure set into ``out_dir``; returns the PNG
    paths."""
    draw = FIGURE_SETS[domain_of(scenario).figure_set]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tr = {k: np.asarray(v) for k, v in trajectory.items()}
    paths = [figure_topology(scenario, out)]
    if "t" not in tr or tr["t"].size == 0:
        return paths  # nothing was recorded (a run that stopped before its first step)
    with np.errstate(invalid="ignore", over="ignore"):
        paths += draw(scenario, tr, out)
    return paths


__all__ = ["AGENT_COLORS", "FIGURE_SETS", "LEADER_COLOR", "agent_color", "figure_set",
           "formation_figures", "mixed_figures", "taskspace_figures", "write_figures"]


"""The robustness atlas: summaries of a family's rows (success rate and its Wilson interval,
causes, percentiles), success-rate maps over two drawn parameters, and ``report`` (the markdown
tables, the maps and the JSON from every ``suite_*.csv`` of a folder)."""

from __future__ import annotations

import json
import zlib
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ftf_mj.distributions import Uniform
from ftf_mj.domains import domain_names
from ftf_mj.errors import ConfigError
from ftf_mj.families import CONTROLLERS, FAMILIES, LEVELS, PAPER, get_family, make_run
from ftf_mj.outputs import atomic_path, atomic_write_bytes, check_output_dir, check_output_file
from ftf_mj.scores import wilson_interval
from ftf_mj.sim.metrics import finite_number, finite_percentiles
from ftf_mj.suite.rows import CAUSE_CLASSES, read_rows

_num = finite_number  # a CSV cell as a number (None: empty or not finite)


def percentiles(values, q=(10, 50, 90)) -> list[float | None]:
    """p10 / p50 / p90 of the finite values among ``values`` (CSV cells or numbers)."""
    return finite_percentiles(values, q)


def summarize(rows: list[dict]) -> dict:
    """Success rate with its 95 % Wilson interval, cause classes and p10/p50/p90 of settling
    time (successful runs), RMS error over the last 10 s and peak effort (completed runs),
    kappa max (all)."""
    n = len(rows)
    succ = [r for r in rows if int(float(r["success"] or 0))]
    done = [r for r in rows if r["status"] in ("converged", "not_converged")]
    causes = {c: sum(1 for r in rows if r["cause_class"] == c) for c in CAUSE_CLASSES}
    ci = wilson_interval(len(succ), n)
    return {"runs": n, "success_rate": len(succ) / n if n else None,
            "success_ci95": list(ci) if ci else None, "causes": causes,
            "settling_time": percentiles([r["settling_time"] for r in succ]),
            "rms_error_last10": percentiles([r["rms_error_last10"] for r in done]),
            "peak_effort": percentiles([r["peak_effort"] for r in done]),
            "kappa_max": percentiles([r["kappa_max"] for r in rows])}


def _p(v: list) -> str:
    return " / ".join("-" if x is None else f"{x:.3g}" for x in v)


def _ci(s: dict) -> str:
    ci = s.get("success_ci95")
    return "-" if not ci else f"{ci[0]:.0%}–{ci[1]:.0%}"


def format_summary(title: str, s: dict) -> str:
    causes = ", ".join(f"{k} {v}" for k, v in s["causes"].items() if v)
    return (f"{title}: {s['runs']} runs, success {s['success_rate']:.1%} "
            f"(95 % CI {_ci(s)})\n"
            f"  causes: {causes}\n"
            f"  settling time p10/p50/p90 (s, successful runs): {_p(s['settling_time'])}\n"
            f"  RMS error last 10 s p10/p50/p90 (completed runs): {_p(s['rms_error_last10'])}\n"
            f"  peak effort max|u| p10/p50/p90 (completed runs): {_p(s['peak_effort'])}\n"
            f"  kappa max p10/p50/p90: {_p(s['kappa_max'])}")


#: The two parameters of each family's success-rate map (x, y) and their bin counts.
MAPS = {"loss": ("onset", "phi"), "float": ("onset", "psi"), "stuck": ("duration", "bias"),
        "intermittent": ("period", "duty"), "sign-flip": ("t_flip", "depth"),
        "time-varying-direction": ("frequency", "ratio"),
        "random-graph": ("extra_edges", "depth"), "paper+random-graph": ("extra_edges", "depth"),
        "loss+random-graph": ("phi", "depth"), "sign-flip+random-graph": ("t_flip", "depth"),
        "loss+float": ("phi", "psi"), "nominal": ("ic_dx", "ic_dy"),
        "paper": ("ic_dx", "ic_dy"), "link-loss": ("duration", "n_edges"),
        "switching": ("ic_dx", "ic_dy")}


def _axis(values: np.ndarray, bins: int, span: tuple[float, float] | None = None):
    """(labels, bin index per value, discrete?): integer parameters with <= 8 values keep their
    values, others get ``bins`` equal bins over ``span`` (default: their observed range)."""
    u = np.unique(values[np.isfinite(values)])
    if u.size <= 8 and np.all(u == np.round(u)):
        return [f"{v:g}" for v in u], np.searchsorted(u, values), True
    lo, hi = span or (float(np.nanmin(values)), float(np.nanmax(values)))
    edges = np.linspace(lo, hi if hi > lo else lo + 1.0, bins + 1)
    idx = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, bins - 1)
    return [f"{0.5 * (a + b):.3g}" for a, b in zip(edges[:-1], edges[1:])], idx, False


def param_span(family: str, name: str, levels: Sequence[str]) -> tuple[float, float] | None:
    """The documented range of a parameter over some levels (None unless uniform)."""
    try:
        dists = [get_family(family).levels[lv].get(name) for lv in levels]
    except ConfigError:
        return None
    if not dists or not all(isinstance(d, Uniform) for d in dists):
        return None
    return min(d.lo for d in dists), max(d.hi for d in dists)


def success_map(rows: list[dict], x: str, y: str, bins: int = 6, spans: dict | None = None):
    """(x labels, y labels, success-rate grid (ny, nx), count grid) over parameters x, y."""
    spans = spans or {}
    xs = np.array([np.nan if _num(r.get(x)) is None else _num(r.get(x)) for r in rows], float)
    ys = np.array([np.nan if _num(r.get(y)) is None else _num(r.get(y)) for r in rows], float)
    ok = np.array([int(float(r["success"] or 0)) for r in rows], float)
    xl, xi, _ = _axis(xs, bins, spans.get(x))
    yl, yi, _ = _axis(ys, bins, spans.get(y))
    count = np.zeros((len(yl), len(xl)))
    good = np.zeros_like(count)
    for a, b, s in zip(xi, yi, ok):
        count[b, a] += 1
        good[b, a] += s
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.where(count > 0, good / count, np.nan)
    return xl, yl, rate, count


def plot_map(rows: list[dict], family: str, title: str, path: Path) -> Path | None:
    """Success-rate map of a family over its two parameters ``MAPS[family]`` (PNG)."""
    import matplotlib  # heavy: only when a map is drawn

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # heavy, as above

    x, y = MAPS.get(family, ("ic_dx", "ic_dy"))
    if not rows or any(all(_num(r.get(k)) is None for r in rows) for k in (x, y)):
        return None
    levels = sorted({r["level"] for r in rows})
    xl, yl, rate, count = success_map(rows, x, y, spans={k: param_span(family, k, levels)
                                                         for k in (x, y)})
    fig, ax = plt.subplots(figsize=(5.6, 4.2))
    im = ax.imshow(rate, origin="lower", vmin=0, vmax=1, cmap="RdYlGn", aspect="auto")
    for j in range(rate.shape[0]):
        for i in range(rate.shape[1]):
            if count[j, i]:
                ax.text(i, j, f"{rate[j, i]:.0%}\nn={int(count[j, i])}", ha="center",
                        va="center", fontsize=7)
    ax.set_xticks(range(len(xl)), xl, fontsize=7)
    ax.set_yticks(range(len(yl)), yl, fontsize=7)
    ax.set_xlabel(f"{x} (bin centre)" if len(xl) and "." in "".join(xl) else x)
    ax.set_ylabel(y)
    ax.set_title(title, fontsize=8)
    fig.colorbar(im, ax=ax, label="success rate")
    fig.tight_layout()
    with atomic_path(path, "--figures") as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return path


def report(results: str | Path, figures: str | Path | None = None, json_out: str | Path | None
           = None) -> str:
    """The atlas from every ``suite_*.csv`` under ``results``: a markdown table per domain
    (family x controller: runs, success, causes, percentiles), success-rate maps per family
    (paper's law) into ``figures``, and the numbers as JSON."""
    results = Path(results)
    if figures is not None:  # the outputs, before reading anything
        check_output_dir(figures, "--figures")
    if json_out is not None:
        check_output_file(json_out, "--json")
    paths = sorted(results.glob("suite_*.csv"))
    if not paths:
        raise ConfigError(f"no suite_*.csv under {results} (run a family with --out first)")
    groups: dict[tuple, list[dict]] = {}
    stale: dict[str, int] = {}
    for path in paths:
        rows, old = current_rows(read_rows(path))
        if old:
            stale[path.name] = old
        for r in rows:
            groups.setdefault((r["domain"], r["family"], r["level"], r["controller"],
                               r.get("overrides") or ""), []).append(r)
    def name(k):
        return "/".join(k[:4]) + (f" [{k[4]}]" if k[4] else "")

    atlas = {name(k): summarize(v) for k, v in groups.items()}
    lines = []
    for domain in domain_names():
        keys = sorted(k for k in groups if k[0] == domain)
        if not keys:
            continue
        lines += [f"### {domain}", "",
                  "| family | level | controller | runs | success | 95 % CI | causes (conv / "
                  "notconv / kappa / J_hat / blow-up / error) | settle p10/p50/p90 (s) | "
                  "RMS last 10 s "
                  "p10/p50/p90 | peak effort p10/p50/p90 | kappa max p50 |",
                  "|---|---|---|---:|---:|---:|---|---|---|---|---:|"]
        order = {f: i for i, f in enumerate(FAMILIES)}
        ctrl = {c: i for i, c in enumerate(CONTROLLERS)}
        keys.sort(key=lambda k: (order.get(k[1], 99), k[1], LEVELS.index(k[2]),
                                 ctrl.get(k[3], 9)))
        for k in keys:
            s = atlas[name(k)]
            label = k[1] if not k[4] else f"{k[1]} (`{k[4]}`)"
            c = s["causes"]
            cs = (f"{c['converged']} / {c['not_converged']} / {c['kappa_overflow']} / "
                  f"{c['singular_J_hat']} / {c['state_blowup'] + c['diverged_other']} / "
                  f"{c['error']}")
            km = s["kappa_max"][1]
            lines.append(f"| {label} | {k[2]} | {k[3]} | {s['runs']} | "
                         f"{s['success_rate']:.0%} | {_ci(s)} | {cs} | {_p(s['settling_time'])} | "
                         f"{_p(s['rms_error_last10'])} | {_p(s['peak_effort'])} | "
                         f"{'-' if km is None else f'{km:.3g}'} |")
        lines.append("")
    if figures is not None:
        merged: dict[tuple, list[dict]] = {}
        for (domain, family, level, controller, tag), rows in groups.items():
            if controller != PAPER or family in ("nominal", "paper"):
                continue
            merged.setdefault((domain, family, "all", tag), []).extend(rows)
            merged[(domain, family, level, tag)] = rows
        for (domain, family, level, tag), rows in merged.items():
            levels = sorted({r["level"] for r in rows})
            if level == "all" and len(levels) < 2:
                continue
            name = f"benchmark_{domain}_{family}_{level}.png".replace("+", "_")
            if tag:
                name = name.replace(".png", f"_{zlib.crc32(tag.encode()):08x}.png")
            what = "levels " + "+".join(levels) if level == "all" else level
            plot_map(rows, family, f"{family} ({what}), {domain}\npaper's law: success rate "
                     f"(n={len(rows)})", Path(figures) / name)
    if stale:
        lines += ["Rows of an earlier configuration (another preset or gain set than today's, "
                  "`config` column), left out of the tables: "
                  + ", ".join(f"{n} in `{f}`" for f, n in sorted(stale.items())) + ".", ""]
    if json_out is not None:
        atomic_write_bytes(json_out, (json.dumps(atlas, indent=1, sort_keys=True) + "\n")
                           .encode(), "--json")
    return "\n".join(lines)


def current_rows(rows: list[dict]) -> tuple[list[dict], int]:
    """(the rows made under today's configuration, the number of the others): a row counts
    when its ``config`` equals the hash of its run regenerated now (``make_run`` with its
    family, domain, level, seed, index, controller and overrides)."""
    keep, old = [], 0
    for r in rows:
        try:
            tag = r.get("overrides") or ""
            run = make_run(r["family"], r["domain"], r["level"], int(r["seed"]), int(r["index"]),
                           r["controller"], [t for t in tag.split(";") if t])
        except (ConfigError, KeyError, ValueError):
            old += 1
            continue
        if run.config == r.get("config"):
            keep.append(r)
        else:
            old += 1
    return keep, old


__all__ = ["MAPS", "current_rows", "format_summary", "param_span", "percentiles", "plot_map",
           "report", "success_map", "summarize"]

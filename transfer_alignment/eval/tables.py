"""Plain-text tables of the experiment, side by side with the paper's published numbers.

Every function takes the list of :class:`~transfer_alignment.eval.experiment.RunResult` of an
experiment and returns a string; methods appear in the order of their first run.
"""
from __future__ import annotations

import math

from . import metrics, published


def format_table(header: list[str], rows: list[list], title: str = "") -> str:
    """A right-aligned text table (first column left-aligned); floats with 2 decimals, None as
    '-'."""
    def cell(v) -> str:
        if v is None:
            return "-"
        if isinstance(v, float):
            return "nan" if math.isnan(v) else f"{v:.2f}"
        return str(v)

    cells = [[cell(v) for v in r] for r in [header, *rows]]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    lines = [title] if title else []
    for k, r in enumerate(cells):
        lines.append("  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                               for i, (c, w) in enumerate(zip(r, widths))))
        if k == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _methods(results) -> list[str]:
    out: list[str] = []
    for r in results:
        if r.method not in out:
            out.append(r.method)
    return out


def _groups(results) -> list[int]:
    return sorted({r.group for r in results})


def _run(results, group: int, method: str):
    for r in results:
        if r.group == group and r.method == method:
            return r
    return None


def _paper(table: dict, method: str, key: str):
    return table.get(method, {}).get(key)


def free_inertial_table(results, quantity: str, group: int = 1) -> str:
    """Table 1 (``quantity='velocity'``, m/s) or Table 2 (``'position'``, m): east, north and
    total error after the free-inertial flight of ``group``, simulation beside the paper."""
    paper = (published.TABLE1_VELOCITY_M_S if quantity == "velocity"
             else published.TABLE2_POSITION_M)
    unit = "m/s" if quantity == "velocity" else "m"
    number = 1 if quantity == "velocity" else 2
    rows = []
    for m in _methods(results):
        r = _run(results, group, m)
        if r is None:
            continue
        e = getattr(r, f"{quantity}_error")
        rows.append([m, e["east"], e["north"], e["total"], _paper(paper, m, "east"),
                     _paper(paper, m, "north"), _paper(paper, m, "total")])
    title = (f"Table {number}: {quantity} error ({unit}) after {_free_minutes(results)} of "
             f"free-inertial navigation, group {group} (simulation | paper)")
    return format_table(["method", "east", "north", "total", "paper east", "paper north",
                         "paper total"], rows, title)


def _free_minutes(results) -> str:
    d = results[0].free_duration_s if results else 600.0
    return f"{d / 60.0:g} min"


def groups_table(results) -> str:
    """Table 3: total position error (m) per group and method, with the paper's row below each
    method."""
    groups = _groups(results)
    rows = []
    for m in _methods(results):
        runs = [_run(results, g, m) for g in groups]
        rows.append([m, *[r.position_error["total"] if r else None for r in runs]])
        paper = published.TABLE3_POSITION_M.get(m)
        if paper is not None:
            rows.append(["  paper", *[paper[g - 1] if g <= len(paper) else None
                                      for g in groups]])
    return format_table(["method", *[f"group {g}" for g in groups]], rows,
                        f"Table 3: position error (m) after {_free_minutes(results)} of "
                        "free-inertial navigation per group (simulation, paper below)")


def _mean_range(stats: dict, digits: int = 2) -> str:
    if math.isnan(stats["mean"]):
        return "-"
    return f"{stats['mean']:.{digits}f} [{stats['min']:.{digits}f}, {stats['max']:.{digits}f}]"


def summary_table(results) -> str:
    """Per method over all groups (metrics.summarise_runs): mean [min, max] of the
    free-inertial position and velocity errors, the end-of-alignment level and up attitude
    errors (arcmin), the gyro bias error norm (deg/h), the mean time to ALIGNED (s, with the
    number of runs that got there) and the xi range; the paper's position range beside."""
    summary = metrics.summarise_runs(results)
    rows = []
    for m, s in summary.items():
        xi = [r.xi for r in results if r.method == m and r.xi and r.xi["max"] is not None
              and math.isfinite(r.xi["max"])]
        xi_text = (f"{min(x['min'] for x in xi):.3g}..{max(x['max'] for x in xi):.3g}"
                   if xi else "-")
        paper = published.TABLE3_POSITION_M.get(m)
        paper_text = f"{min(paper):.0f}..{max(paper):.0f}" if paper else "-"
        filtered = any(r.xi is not None for r in results if r.method == m)
        aligned = ("-" if not filtered else
                   f"{s['time_to_aligned_s']['mean']:.1f} ({s['aligned_runs']}/{s['runs']})"
                   if s["aligned_runs"] else f"never (0/{s['runs']})")
        rows.append([m, _mean_range(s["position_m"], 1), paper_text,
                     _mean_range(s["velocity_m_s"]), _mean_range(s["level_attitude_arcmin"]),
                     _mean_range(s["up_attitude_arcmin"]), _mean_range(s["gyro_bias_deg_h"],
                                                                       3),
                     aligned, xi_text])
    return format_table(
        ["method", "position err m", "paper m", "velocity err m/s", "level att arcmin",
         "up att arcmin", "gyro bias err deg/h", "ALIGNED after s", "xi range"], rows,
        f"Summary over {len(_groups(results))} groups, mean [min, max]: attitude and bias "
        "errors at the end of alignment, navigation errors after the free-inertial flight")


def end_of_alignment_table(results, group: int = 1) -> str:
    """Per method in ``group``: attitude error (arcmin, ENU), gyro bias error (deg/h, FLU) and
    accelerometer bias error (mg, FLU x/y) at the end of alignment, the truth below."""
    rows = []
    truth = None
    for m in _methods(results):
        r = _run(results, group, m)
        if r is None:
            continue
        truth = r
        rows.append([m, *r.attitude_error_arcmin, *r.gyro_bias_error_deg_h,
                     *r.accel_bias_error_mg])
    if truth is not None:
        rows.append(["  true bias", None, None, None, *truth.true_gyro_bias_deg_h,
                     *truth.true_accel_bias_mg])
    return format_table(
        ["method", "att E '", "att N '", "att U '", "gyro x deg/h", "gyro y", "gyro z",
         "accel x mg", "accel y"], rows,
        f"End of alignment, group {group}: estimate errors (attitude arcmin ENU; biases FLU)")


def extra_states_table(results) -> str:
    """Per method with a model option's extra states: mean [min, max] over the groups of the
    worst axis of each extra estimate's error at the end of alignment (metrics.extra_errors);
    '' when no run has any."""
    quantities = list(dict.fromkeys(q for r in results for q in r.extra_error))
    if not quantities:
        return ""
    rows = []
    for m in _methods(results):
        runs = [r for r in results if r.method == m and r.extra_error]
        if not runs:
            continue
        row = [m]
        for q in quantities:
            worst = [max(abs(v) for v in r.extra_error[q]) for r in runs if q in r.extra_error]
            row.append(_mean_range({"mean": sum(worst) / len(worst), "min": min(worst),
                                    "max": max(worst)}, 3) if worst else None)
        rows.append(row)
    return format_table(["method", *[f"{q} err {metrics.EXTRA_UNITS[q]}" for q in quantities]],
                        rows, "Model options: extra estimate errors at the end of alignment "
                        "(worst axis), mean [min, max] over the groups")


def notes(results) -> str:
    """The runs with a note (restart, failure), one per line; '' if none."""
    lines = [f"group {r.group} {r.method}: {r.note}" for r in results if r.note]
    return "Notes:\n" + "\n".join(lines) if lines else ""


def all_tables(results) -> str:
    """Every table, separated by blank lines, and the notes."""
    parts = [free_inertial_table(results, "velocity"), free_inertial_table(results, "position"),
             groups_table(results), end_of_alignment_table(results), summary_table(results),
             extra_states_table(results), notes(results)]
    return "\n\n".join(p for p in parts if p)

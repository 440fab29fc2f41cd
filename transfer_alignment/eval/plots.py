"""Figures of the experiment like the paper's Figs. 7-19 (PNG, matplotlib Agg backend).

Every function takes the list of :class:`~transfer_alignment.eval.experiment.RunResult` (the
figure functions read the runs of one group that carry a ``series``), a directory and returns
the path of the PNG it wrote. Times are seconds from the start of alignment.
"""
from __future__ import annotations

import math
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from transfer_alignment.align import params as P  # noqa: E402

from . import published  # noqa: E402

DEG = math.pi / 180.0
DEG_H = DEG / 3600.0
MG = 9.80665e-3

#: Line colours of the paper (Kalman blue, H-inf cyan, AC-H-inf red) and the oracle's.
COLOURS = {"Kalman-CP": "tab:blue", "H-inf-CP": "tab:cyan", "AC-H-inf-CP": "tab:red",
           "Oracle": "black"}
#: Line widths: the later methods drawn thinner on top, so identical curves stay visible.
WIDTHS = {"Kalman-CP": 2.4, "H-inf-CP": 1.6, "AC-H-inf-CP": 0.9, "Oracle": 1.2}
_DPI = 110


def _colour(method: str) -> str:
    return COLOURS.get(method, "tab:gray")


def _width(method: str) -> float:
    return WIDTHS.get(method, 1.0)


def _runs(results, group: int, with_oracle: bool = False):
    return [r for r in results if r.group == group and r.series is not None
            and (with_oracle or r.method != "Oracle")]


def _save(fig, out_dir: str, name: str) -> str:
    path = os.path.join(out_dir, name)
    fig.tight_layout()
    fig.savefig(path, dpi=_DPI)
    plt.close(fig)
    return path


def _alignment_part(r):
    """Series indices up to and including the end of alignment."""
    return r.series.t <= r.free_start_s + 1e-6


def _free_part(r):
    """Series indices of the free-inertial flight up to ``free_duration_s`` and their times
    from its start."""
    t = r.series.t - r.free_start_s
    k = (t >= -1e-6) & (t <= r.free_duration_s + 1e-6)
    return k, t[k]


def plot_xi(results, out_dir: str, group: int = 1, label: str = "") -> str:
    """Fig. 7: the robustness factor xi of the adaptive filter during alignment (the fixed xi of
    H-inf-CP dashed), log scale, with the paper's range shaded."""
    fig, ax = plt.subplots(figsize=(8, 4))
    for r in _runs(results, group):
        k = _alignment_part(r)
        xi = r.series.xi[k]
        if not np.any(np.isfinite(xi)):
            continue
        style = "-" if r.method == "AC-H-inf-CP" else "--"
        ax.plot(r.series.t[k], xi, style, color=_colour(r.method), lw=_width(r.method),
                label=r.method)
    for r in _runs(results, group):
        if r.method == "AC-H-inf-CP":
            bounds = {**P.defaults(), **r.params}
            for name in ("xi_min", "xi_max"):
                ax.axhline(bounds[name], color="tab:gray", ls="-.", lw=0.8)
            ax.plot([], [], color="tab:gray", ls="-.", lw=0.8,
                    label=f"AC-H-inf bounds [{bounds['xi_min']:g}, {bounds['xi_max']:g}]")
    lo, hi = published.FIG7_XI_RANGE
    ax.axhline(hi, color="tab:orange", ls=":", lw=1.2,
               label=f"paper Fig. 7: xi between about {lo:g} and {hi:g}")
    ax.set_yscale("log")
    ax.set_xlabel("time since start of alignment (s)")
    ax.set_ylabel("robustness factor xi (-)")
    ax.set_title(f"Robustness factor during alignment, group {group}{label}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return _save(fig, out_dir, f"xi_group{group}.png")


def plot_misalignment(results, out_dir: str, group: int = 1, label: str = "") -> str:
    """Figs. 8-10: east, north and up misalignment estimates (deg) per method during alignment,
    with the true misalignment of each method's uncorrected slave frame dashed."""
    runs = _runs(results, group)
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for i, (ax, name) in enumerate(zip(axes, ("east", "north", "up"))):
        for r in runs:
            k = _alignment_part(r)
            t = r.series.t[k]
            ax.plot(t, r.series.phi_enu[k, i] / DEG, color=_colour(r.method),
                    lw=_width(r.method), label=r.method)
            ax.plot(t, r.series.phi_true_enu[k, i] / DEG, "--", color=_colour(r.method),
                    lw=0.8, alpha=0.8)
        ax.set_ylabel(f"phi {name} (deg)")
        ax.grid(True, alpha=0.3)
    axes[0].set_title(f"Misalignment estimates (solid) and truth (dashed), group {group}{label}")
    axes[0].plot([], [], "k--", lw=0.8, label="truth (dashed, per method)")
    axes[0].legend(loc="best", fontsize=7, ncol=2)
    axes[-1].set_xlabel("time since start of alignment (s)")
    return _save(fig, out_dir, f"misalignment_estimates_group{group}.png")


def _bias_figure(results, out_dir, group, label, kind: str) -> str:
    runs = _runs(results, group)
    if kind == "gyro":
        n_axes, scale, unit, name = 3, DEG_H, "deg/h", "gyro drift"
    else:
        n_axes, scale, unit, name = 2, MG, "mg", "accelerometer bias"
    fig, axes = plt.subplots(n_axes, 1, figsize=(8, 2.6 * n_axes + 0.4), sharex=True)
    for i, ax in enumerate(axes):
        for r in runs:
            k = _alignment_part(r)
            est = (r.series.gyro_bias_flu if kind == "gyro" else r.series.accel_bias_flu)
            ax.plot(r.series.t[k], est[k, i] / scale, color=_colour(r.method),
                    lw=_width(r.method), label=r.method)
        if runs:
            true = runs[0].true_gyro_bias_deg_h if kind == "gyro" else runs[0].true_accel_bias_mg
            ax.axhline(true[i], color="k", ls="--", lw=1.0, label="truth (constant part)")
        ax.set_ylabel(f"{'xyz'[i]} ({'forward' if i == 0 else 'left' if i == 1 else 'up'}) "
                      f"({unit})")
        ax.grid(True, alpha=0.3)
    axes[0].set_title(f"Slave {name} estimates, body FLU axes, group {group}{label}")
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time since start of alignment (s)")
    fname = "gyro_bias_estimates" if kind == "gyro" else "accel_bias_estimates"
    return _save(fig, out_dir, f"{fname}_group{group}.png")


def plot_gyro_bias(results, out_dir: str, group: int = 1, label: str = "") -> str:
    """Fig. 11: gyro constant drift estimates (deg/h, FLU x/y/z) per method, truth dashed."""
    return _bias_figure(results, out_dir, group, label, "gyro")


def plot_accel_bias(results, out_dir: str, group: int = 1, label: str = "") -> str:
    """Fig. 12: accelerometer constant bias estimates (mg, FLU x/y) per method, truth dashed."""
    return _bias_figure(results, out_dir, group, label, "accel")


def _free_figure(results, out_dir, group, label, kind: str) -> str:
    runs = _runs(results, group, with_oracle=True)
    unit = "m/s" if kind == "velocity" else "m"
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for r in runs:
        k, t = _free_part(r)
        e = (r.series.velocity_error_enu if kind == "velocity"
             else r.series.position_error_enu)[k]
        curves = (e[:, 0], e[:, 1], np.hypot(e[:, 0], e[:, 1]))
        for ax, c in zip(axes, curves):
            ax.plot(t, c, color=_colour(r.method), lw=_width(r.method),
                    ls=":" if r.method == "Oracle" else "-", label=r.method)
    for ax, name in zip(axes, ("east", "north", "horizontal total")):
        ax.set_ylabel(f"{name} ({unit})")
        ax.grid(True, alpha=0.3)
    axes[0].set_title(f"Free-inertial {kind} error, group {group}{label}")
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time since end of alignment (s)")
    return _save(fig, out_dir, f"free_inertial_{kind}_error_group{group}.png")


def plot_free_velocity(results, out_dir: str, group: int = 1, label: str = "") -> str:
    """Figs. 13-15: east, north and total velocity error (m/s) in free-inertial navigation per
    method, the oracle dotted."""
    return _free_figure(results, out_dir, group, label, "velocity")


def plot_free_position(results, out_dir: str, group: int = 1, label: str = "") -> str:
    """Figs. 16-18: east, north and total position error (m) in free-inertial navigation per
    method, the oracle dotted."""
    return _free_figure(results, out_dir, group, label, "position")


def plot_group_histogram(results, out_dir: str, label: str = "") -> str:
    """Fig. 19: grouped bars of the position error after the free-inertial flight per group and
    method (simulation), beside the paper's Table 3."""
    groups = sorted({r.group for r in results})
    methods: list[str] = []
    for r in results:
        if r.method not in methods:
            methods.append(r.method)
    value = {(r.group, r.method): r.position_error["total"] for r in results}
    fig, (ax_sim, ax_pap) = plt.subplots(1, 2, figsize=(12, 4.5))
    width = 0.8 / max(len(methods), 1)
    x = np.arange(len(groups))
    for j, m in enumerate(methods):
        ax_sim.bar(x + (j - (len(methods) - 1) / 2) * width,
                   [value.get((g, m), np.nan) for g in groups], width, color=_colour(m),
                   label=m, edgecolor="k", lw=0.4)
    ax_sim.set_title(f"Simulation{label}")
    paper_methods = [m for m in methods if m in published.TABLE3_POSITION_M]
    pw = 0.8 / max(len(paper_methods), 1)
    for j, m in enumerate(paper_methods):
        vals = published.TABLE3_POSITION_M[m]
        ax_pap.bar(np.arange(len(vals)) + (j - (len(paper_methods) - 1) / 2) * pw, vals, pw,
                   color=_colour(m), label=m, edgecolor="k", lw=0.4)
    ax_pap.set_title("Paper, real flights (Table 3, Fig. 19)")
    minutes = results[0].free_duration_s / 60.0 if results else 10.0
    paper_minutes = published.SETTINGS["free_inertial_duration_s"] / 60.0
    for ax, labels, mins in ((ax_sim, groups, minutes), (ax_pap, range(1, 8), paper_minutes)):
        ax.set_xticks(np.arange(len(labels)))
        ax.set_xticklabels([str(g) for g in labels])
        ax.set_xlabel("group")
        ax.set_ylabel(f"position error after {mins:g} min (m)")
        ax.grid(True, axis="y", alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    return _save(fig, out_dir, "position_error_by_group.png")


def all_figures(results, out_dir: str, group: int = 1, label: str = "") -> list[str]:
    """Every figure for ``group`` plus the histogram over all groups; their paths."""
    return [plot_xi(results, out_dir, group, label),
            plot_misalignment(results, out_dir, group, label),
            plot_gyro_bias(results, out_dir, group, label),
            plot_accel_bias(results, out_dir, group, label),
            plot_free_velocity(results, out_dir, group, label),
            plot_free_position(results, out_dir, group, label),
            plot_group_histogram(results, out_dir, label)]

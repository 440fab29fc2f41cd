"""The paper's experiment (Section 5) in simulation: Kalman-CP, H-inf-CP (xi = 1.89) and
AC-H-inf-CP over groups of random flights, each ``align_s`` s of transfer alignment (234 s)
followed by ``free_s`` s (600 s) of free-inertial navigation of the slave, plus an oracle floor.

Oracle: at the end of alignment the slave strapdown starts from the true state (attitude,
horizontal velocity, position) and runs on the slave IMU with the true constant biases removed,
vertical channel held like the aligner's (true height, zero vertical velocity). What is left
is the error that no alignment can remove: sensor noise, time-varying sensor errors, the
environment's disturbances and the held vertical channel.

Set-up of the filter methods (experiment_params): the aligner knows what a calibrated
installation knows (lever arm, nominal mounting, master latency; the paper's units are rigidly
fixed), not the Markov drift, scale factors, flexure or vibration of the complex environment
(the unmodelled effects); the slave starts with the initial misalignment the paper's filter
estimated (Figs. 8-10).

Every run is a pure function of (scenario, group, method, durations, parameter overrides), so
the results do not depend on the number of worker processes.
"""
from __future__ import annotations

import csv
import functools
import json
import math
import os
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field

import numpy as np

from transfer_alignment.align import params as P
from transfer_alignment.align.types import AlignmentState
from transfer_alignment.nav import attitude as att
from transfer_alignment.overrides import parse_overrides
from transfer_alignment.nav.strapdown import Strapdown
from transfer_alignment.nav.track import NavTrack
from transfer_alignment.sim import load_scenario, simulate

from . import metrics, published, run, tables

DEG = math.pi / 180.0
ARCMIN = DEG / 60.0
DEG_H = DEG / 3600.0
MG = 9.80665e-3

#: The compared methods and their aligner parameters (the paper's names, ASCII).
METHODS: dict[str, dict] = {
    "Kalman-CP": {"filter": "kf"},
    "H-inf-CP": {"filter": "hinf", "xi": published.SETTINGS["hinf_xi"]},
    "AC-H-inf-CP": {"filter": "achinf"},
}
#: The floor: true state at the end of alignment, true constant biases removed.
ORACLE = "Oracle"
ALL_METHODS = (*METHODS, ORACLE)

#: The slave's initial attitude error (misalignment, ENU, deg): the AC-H-inf-CP estimate at the
#: end of the paper's alignment (Figs. 8-10).
INITIAL_MISALIGNMENT_DEG = published.FIG8_10_MISALIGNMENT_DEG["AC-H-inf-CP"]

#: Time step of the figure series (s) and the oracle's output epochs.
SERIES_STEP_S = 0.1


@dataclass
class Series:
    """Time series of one run for the figures, every ``SERIES_STEP_S``; ``t`` (K,) s from the
    start of alignment. Estimates: ``phi_enu`` (K, 3) rad total estimated misalignment,
    ``phi_true_enu`` the true misalignment of the frame it corrects (estimate + residual error),
    ``gyro_bias_flu`` (K, 3) rad/s, ``accel_bias_flu`` (K, 3) m/s^2, ``xi`` (K,). Errors of the
    published solution against the truth: ``attitude_error_enu`` rad, ``velocity_error_enu``
    m/s, ``position_error_enu`` m (K, 3). The oracle has NaN estimates and xi."""

    t: np.ndarray
    phi_enu: np.ndarray
    phi_true_enu: np.ndarray
    gyro_bias_flu: np.ndarray
    accel_bias_flu: np.ndarray
    xi: np.ndarray
    attitude_error_enu: np.ndarray
    velocity_error_enu: np.ndarray
    position_error_enu: np.ndarray


@dataclass
class RunResult:
    """The metrics of one method on one group (1-based).

    ``free_start_s``: end of alignment, s from its start; ``free_duration_s``: free-inertial
    time at which the navigation errors are taken; ``velocity_error`` (m/s) and
    ``position_error`` (m): dicts with 'east', 'north', 'total' (horizontal) at that time;
    ``attitude_error_arcmin`` (ENU), ``gyro_bias_error_deg_h`` (FLU x, y, z) and
    ``accel_bias_error_mg`` (FLU x, y) at the end of alignment (estimate minus truth);
    ``time_to_aligned_s``: first ALIGNED output from the start of alignment (None: never);
    ``xi``: :class:`metrics.XiStatistics` as a dict (None for the oracle); ``extra_error``:
    the model options' extra estimate errors at the end of alignment (metrics.extra_errors:
    {name with unit: values}, empty for the paper's model); ``counters``: the
    aligner's counters at the end; ``true_*``: the slave's constant biases; ``params``: the
    aligner parameters that differ from the defaults; ``note``: what went wrong ('' if
    nothing: a restart of the alignment, or why the metrics are NaN); ``series``: figure data
    or None."""

    group: int
    method: str
    free_start_s: float
    free_duration_s: float
    velocity_error: dict
    position_error: dict
    attitude_error_arcmin: list
    gyro_bias_error_deg_h: list
    accel_bias_error_mg: list
    time_to_aligned_s: float | None
    xi: dict | None
    counters: dict
    true_gyro_bias_deg_h: list
    true_accel_bias_mg: list
    params: dict = field(default_factory=dict)
    note: str = ""
    series: Series | None = None
    extra_error: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """Everything but the series, JSON-ready."""
        d = asdict(self)
        d.pop("series")
        return d


def oracle_navigation(slave, truth, t_start: float, t_end: float) -> NavTrack:
    """Free-inertial navigation of the slave from the true state at the slave stamp at or after
    ``t_start`` (s) to the last stamp at or before ``t_end``, on the slave IMU (``slave.t``,
    ``slave.gyro_flu``, ``slave.accel_flu``) minus the true constant biases
    (``truth.gyro_bias_flu``, ``truth.accel_bias_flu``). Vertical channel held at the true
    height with zero vertical velocity, as the aligner does in free-inertial navigation."""
    t = np.asarray(slave.t, dtype=float)
    i0 = int(np.searchsorted(t, t_start - 1e-9))
    i1 = int(np.searchsorted(t, t_end + 1e-9))
    j0 = int(np.searchsorted(np.asarray(truth.t), t[i0] - 1e-9))
    C_rfu = att.dcm_rfu_from_flu(att.dcm_from_quat(truth.q_flu_enu[j0]))
    v0 = np.asarray(truth.v_enu[j0], dtype=float).copy()
    v0[2] = 0.0
    sins = Strapdown(t[i0], C_rfu, v0, truth.lat[j0], truth.lon[j0], truth.h[j0],
                     vertical="hold")
    bg = att.flu_to_rfu(truth.gyro_bias_flu)
    ba = att.flu_to_rfu(truth.accel_bias_flu)
    gyro = (att.flu_to_rfu(np.asarray(slave.gyro_flu[i0 + 1:i1])) - bg).tolist()
    accel = (att.flu_to_rfu(np.asarray(slave.accel_flu[i0 + 1:i1])) - ba).tolist()
    stamps = t[i0 + 1:i1].tolist()
    rec_t, rec_q, rec_v, rec_p = [t[i0]], [sins.q], [sins.v_enu], [(sins.lat, sins.lon, sins.h)]
    t_rec = t[i0]
    step = sins.step
    for tk, wk, fk in zip(stamps, gyro, accel):
        step(tk, wk, fk)
        if tk - t_rec >= SERIES_STEP_S - 1e-6:
            t_rec = tk
            rec_t.append(tk)
            rec_q.append(sins.q)
            rec_v.append(sins.v_enu)
            rec_p.append((sins.lat, sins.lon, sins.h))
    if rec_t[-1] != sins.t:
        rec_t.append(sins.t)
        rec_q.append(sins.q)
        rec_v.append(sins.v_enu)
        rec_p.append((sins.lat, sins.lon, sins.h))
    q_flu = np.array([att.quat_from_dcm(att.dcm_flu_from_rfu(att.dcm_from_quat(q)))
                      for q in rec_q])
    p = np.array(rec_p)
    return NavTrack(np.array(rec_t), q_flu, np.array(rec_v), p[:, 0], p[:, 1], p[:, 2])


# --- one run -----------------------------------------------------------------------------------
def experiment_params(truth, method: str, align_s: float,
                      overrides: dict | None = None) -> dict:
    """Validated aligner parameters of ``method`` on a flight with ``truth``: what a calibrated
    installation knows (eval.run.installation_params: lever arm, nominal mounting, master
    latency), the initial attitude error of the slave set to the misalignment the paper's
    filter estimated (Figs. 8-10), ``align_s`` of alignment, the paper's 12-state model
    (``model: paper12``; the project's default bank is one override away), the method's
    filter, then ``overrides`` (which may not choose the filter: that is the method's)."""
    values = {**run.installation_params(truth), "align_duration_s": float(align_s),
              "init_attitude_error_deg": list(INITIAL_MISALIGNMENT_DEG), "model": "paper12"}
    return P.validate({**values, **method_params(method, overrides)})


def method_params(method: str, overrides: dict | None = None) -> dict:
    """The method's filter parameters with ``overrides`` on top (validated); ParameterError
    if ``overrides`` choose the filter."""
    overrides = dict(overrides or {})
    if "filter" in overrides:
        raise P.ParameterError("filter", "is set by the method; choose methods instead")
    values = {**METHODS[method], **overrides}
    P.validate(values)
    return values


def _non_default(params: dict) -> dict:
    """The method's own parameters and those that differ from the defaults."""
    defaults = P.defaults()
    own = next((set(v) for v in METHODS.values() if v["filter"] == params["filter"]), set())
    return {k: v for k, v in params.items() if k in own or defaults.get(k) != v}


def alignment_start(flight) -> float:
    """When the aligner can start: the first slave stamp covered by master data, s."""
    t_master = float(flight.master.stamp[0])
    t = np.asarray(flight.slave.t)
    return float(t[min(int(np.searchsorted(t, t_master - 1e-9)), len(t) - 1)])


def _truth_biases(truth) -> tuple[list, list]:
    return ((np.asarray(truth.gyro_bias_flu) / DEG_H).tolist(),
            (np.asarray(truth.accel_bias_flu)[:2] / MG).tolist())


def _check_covers(t_last: float, t_needed: float, what: str) -> None:
    if t_last < t_needed - 2.0 * SERIES_STEP_S:
        raise ValueError(f"{what} ends at {t_last:.1f} s, before the {t_needed:.1f} s the "
                         "experiment needs (flight too short for align_s + free_s)")


def _free_dict(fe: metrics.FreeInertialErrors, kind: str) -> dict:
    return {"east": getattr(fe, f"{kind}_e"), "north": getattr(fe, f"{kind}_n"),
            "total": getattr(fe, kind)}


def run_aligner(flight, method: str, align_s: float, free_s: float,
                overrides: dict | None = None, keep_series: bool = False) -> RunResult:
    """One filter method on one flight: ``align_s`` of alignment, then ``free_s`` of
    free-inertial navigation; the metrics of :class:`RunResult`."""
    params = experiment_params(flight.truth, method, align_s, overrides)
    outputs = run.align_flight(flight, params)
    t0 = alignment_start(flight)
    k_end = metrics.end_of_alignment(outputs)
    restarts = outputs[-1].diagnostics.get("initialisations", 1) - 1 if outputs else 0
    note = f"alignment restarted {restarts} time(s)" if restarts > 0 else ""
    if k_end is None:
        last = outputs[-1].state.value if outputs else "no output"
        return _failed(flight, method, align_s, free_s, params,
                       f"never reached FREE_INERTIAL (last state {last}); {note}".rstrip("; "))
    errors = metrics.run_errors(outputs, flight.truth)
    t_free = outputs[k_end].t
    if errors.t[-1] < t_free + free_s - 2.0 * SERIES_STEP_S:
        return _failed(flight, method, align_s, free_s, params,
                       f"free-inertial flight ends {t_free + free_s - errors.t[-1]:.1f} s early; "
                       + note)
    fe = metrics.free_inertial_errors(errors, t_free, free_s)
    t_aligned = metrics.first_time_in_state(outputs, AlignmentState.ALIGNED)
    xi = (metrics.xi_statistics(outputs, params["xi_min"], params["xi_max"])
          if params["filter"] == "achinf" else metrics.xi_statistics(outputs))
    gyro_true, accel_true = _truth_biases(flight.truth)
    series = None
    if keep_series:
        phi = np.array([o.phi_enu for o in outputs])
        series = Series(errors.t - t0, phi, phi + errors.attitude_enu,
                        np.array([o.gyro_bias_flu for o in outputs]),
                        np.array([o.accel_bias_flu for o in outputs]),
                        np.array([o.xi for o in outputs], dtype=float), errors.attitude_enu,
                        errors.velocity_enu, errors.position_enu)
    return RunResult(
        group=flight.group, method=method, free_start_s=round(t_free - t0, 6),
        free_duration_s=free_s,
        velocity_error=_free_dict(fe, "velocity"), position_error=_free_dict(fe, "position"),
        attitude_error_arcmin=(errors.attitude_enu[k_end] / ARCMIN).tolist(),
        gyro_bias_error_deg_h=(errors.gyro_bias_flu[k_end] / DEG_H).tolist(),
        accel_bias_error_mg=(errors.accel_bias_flu[k_end, :2] / MG).tolist(),
        time_to_aligned_s=None if t_aligned is None else round(t_aligned - t0, 6),
        xi=asdict(xi), counters=dict(outputs[-1].diagnostics),
        true_gyro_bias_deg_h=gyro_true, true_accel_bias_mg=accel_true,
        params=_non_default(params), note=note, series=series,
        extra_error=metrics.extra_errors(outputs[k_end], flight.truth,
                                         params["mounting_rpy_deg"]))


def _failed(flight, method: str, align_s: float, free_s: float, params: dict,
            note: str) -> RunResult:
    """A run whose metrics could not be taken: NaN everywhere, the reason in ``note``."""
    nan3 = [math.nan] * 3
    nan_dict = {"east": math.nan, "north": math.nan, "total": math.nan}
    gyro_true, accel_true = _truth_biases(flight.truth)
    return RunResult(group=flight.group, method=method, free_start_s=align_s,
                     free_duration_s=free_s, velocity_error=dict(nan_dict),
                     position_error=dict(nan_dict), attitude_error_arcmin=nan3,
                     gyro_bias_error_deg_h=nan3, accel_bias_error_mg=nan3[:2],
                     time_to_aligned_s=None, xi=None, counters={},
                     true_gyro_bias_deg_h=gyro_true, true_accel_bias_mg=accel_true,
                     params=_non_default(params), note=note)


def run_oracle(flight, align_s: float, free_s: float, keep_series: bool = False) -> RunResult:
    """The oracle floor on one flight (module docstring): true state at the end of alignment,
    true constant biases removed, ``free_s`` of free-inertial navigation."""
    truth = flight.truth
    t0 = alignment_start(flight)
    t_free = t0 + align_s
    nav = oracle_navigation(flight.slave, truth, t_free, t_free + free_s + SERIES_STEP_S)
    _check_covers(nav.t[-1], t_free + free_s, f"the flight of group {flight.group}")
    attitude, velocity, position = metrics.navigation_errors(nav.t, nav.q_flu_enu, nav.v_enu,
                                                             nav.lat, nav.lon, nav.h, truth)
    K = len(nav.t)
    zeros = np.zeros((K, 3))
    errors = metrics.RunErrors(nav.t, attitude, velocity, position, zeros, zeros,
                               np.full(K, AlignmentState.FREE_INERTIAL.value))
    fe = metrics.free_inertial_errors(errors, nav.t[0], free_s)
    gyro_true, accel_true = _truth_biases(truth)
    series = None
    if keep_series:
        nan = np.full((K, 3), np.nan)
        series = Series(nav.t - t0, nan, nan, nan, nan, np.full(K, np.nan), attitude, velocity,
                        position)
    return RunResult(
        group=flight.group, method=ORACLE, free_start_s=round(nav.t[0] - t0, 6),
        free_duration_s=free_s,
        velocity_error=_free_dict(fe, "velocity"), position_error=_free_dict(fe, "position"),
        attitude_error_arcmin=(attitude[0] / ARCMIN).tolist(),
        gyro_bias_error_deg_h=[0.0, 0.0, 0.0], accel_bias_error_mg=[0.0, 0.0],
        time_to_aligned_s=None, xi=None, counters={}, true_gyro_bias_deg_h=gyro_true,
        true_accel_bias_mg=accel_true, series=series)


# --- the experiment ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Config:
    """One experiment: ``scenario`` name or path, ``groups`` (1..groups), ``methods`` (names of
    :data:`ALL_METHODS`), ``align_s`` and ``free_s`` (None: the scenario's alignment duration
    and the rest of its flight), aligner parameter ``overrides`` for every filter method,
    ``jobs`` worker processes, the group whose time series are kept for the figures."""

    scenario: str = "paper"
    groups: int = 7
    methods: tuple = ALL_METHODS
    align_s: float | None = None
    free_s: float | None = None
    overrides: dict = field(default_factory=dict)
    jobs: int = 2
    plot_group: int = 1


def flight_scenario(config: Config) -> tuple[dict, float, float]:
    """The scenario of the experiment's flights, its alignment and free-inertial durations:
    the flight lasts ``align_s + free_s`` plus a margin of one second."""
    sc = load_scenario(config.scenario)
    align_s = sc["align_duration_s"] if config.align_s is None else float(config.align_s)
    free_s = (sc["duration_s"] - align_s) if config.free_s is None else float(config.free_s)
    if align_s <= 0.0 or free_s <= 0.0:
        raise ValueError(f"align_s ({align_s}) and free_s ({free_s}) must be positive")
    sc = dict(sc, duration_s=align_s + free_s + 1.0,
              align_duration_s=align_s)
    return load_scenario(sc), align_s, free_s


@functools.lru_cache(maxsize=1)
def _cached_flight(scenario_json: str, group: int):
    return simulate(json.loads(scenario_json), group=group)


def _run_task(task) -> RunResult:
    """One (group, method) run in a worker: the flight is simulated once per process and
    group (tasks come group by group)."""
    scenario_json, group, method, align_s, free_s, overrides, keep = task
    flight = _cached_flight(scenario_json, group)
    if method == ORACLE:
        return run_oracle(flight, align_s, free_s, keep)
    return run_aligner(flight, method, align_s, free_s, overrides, keep)


def run_experiment(config: Config, progress: bool = True) -> tuple[list[RunResult], dict]:
    """All runs of ``config``, sorted by group then method order; and a dict describing the
    experiment (scenario name, durations, parameters per method)."""
    for m in config.methods:
        if m not in ALL_METHODS:
            raise ValueError(f"unknown method {m!r} (choose from {', '.join(ALL_METHODS)})")
    sc, align_s, free_s = flight_scenario(config)
    for m in config.methods:  # bad overrides fail here, before any run
        if m != ORACLE:
            method_params(m, config.overrides)
    scenario_json = json.dumps(sc, sort_keys=True)
    tasks = [(scenario_json, g, m, align_s, free_s, config.overrides, g == config.plot_group)
             for g in range(1, config.groups + 1) for m in config.methods]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks), unit="run", desc=f"{sc['name']} experiment",
                   file=sys.stderr)
    results: list[RunResult] = []
    if config.jobs <= 1:
        for task in tasks:
            results.append(_run_task(task))
            if bar is not None:
                bar.update()
    else:
        with ProcessPoolExecutor(max_workers=config.jobs) as pool:
            futures = [pool.submit(_run_task, task) for task in tasks]
            for _ in as_completed(futures):
                if bar is not None:
                    bar.update()
            results = [fut.result() for fut in futures]
    if bar is not None:
        bar.close()
    order = {m: i for i, m in enumerate(config.methods)}
    results.sort(key=lambda r: (r.group, order[r.method]))
    info = {"scenario": sc["name"], "scenario_source": config.scenario, "groups": config.groups,
            "align_s": align_s, "free_s": free_s, "seed": sc["seed"],
            "complex_environment": sc["complex"]["enabled"],
            "methods": {m: next(r.params for r in results if r.method == m)
                        if m != ORACLE else "true state at the end of alignment, true "
                        "constant biases removed" for m in config.methods}}
    return results, info


# --- outputs -----------------------------------------------------------------------------------
def _jsonable(x):
    """Non-finite floats to None (strict JSON), numpy scalars and arrays to Python."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _csv_row(r: RunResult) -> dict:
    paper = published.TABLE3_POSITION_M.get(r.method)
    xi = r.xi or {}
    counts = xi.get("counts", {}) if xi else {}
    row = {"group": r.group, "method": r.method, "free_start_s": r.free_start_s,
           "free_duration_s": r.free_duration_s}
    for kind, unit in (("velocity", "m_s"), ("position", "m")):
        for k in ("east", "north", "total"):
            row[f"{kind}_error_{k}_{unit}"] = getattr(r, f"{kind}_error")[k]
    row["paper_position_error_m"] = (paper[r.group - 1] if paper and r.group <= len(paper)
                                     else "")
    for i, ax in enumerate("enu"):
        row[f"attitude_error_{ax}_arcmin"] = r.attitude_error_arcmin[i]
    for i, ax in enumerate("xyz"):
        row[f"gyro_bias_error_{ax}_deg_h"] = r.gyro_bias_error_deg_h[i]
    for i, ax in enumerate("xy"):
        row[f"accel_bias_error_{ax}_mg"] = r.accel_bias_error_mg[i]
    row["time_to_aligned_s"] = "" if r.time_to_aligned_s is None else r.time_to_aligned_s
    for k in ("min", "max", "mean", "median", "fraction_at_min", "fraction_at_max"):
        v = xi.get(k, "")
        row[f"xi_{k}"] = "" if v is None or (isinstance(v, float) and not math.isfinite(v)) else v
    for k in ("positivity_failures", "compensations", "fallbacks"):
        row[k] = counts.get(k, "")
    for name, values in r.extra_error.items():
        unit = metrics.EXTRA_UNITS[name]
        for ax, v in zip("xyz" if len(values) == 3 else [""], values):
            row[f"{name}_error_{ax + '_' if ax else ''}{unit}"] = v
    return row


def write_outputs(results: list[RunResult], info: dict, out_dir: str,
                  figures: bool = True) -> dict[str, list[str]]:
    """Write ``results.json`` (experiment, runs, per-method summary, the paper's numbers),
    ``runs.csv`` (one row per group and method), ``tables.txt`` and the PNG figures of the
    plot group into ``out_dir``; the paths written by kind."""
    os.makedirs(out_dir, exist_ok=True)
    text = tables.all_tables(results)
    paths = {"json": [os.path.join(out_dir, "results.json")],
             "csv": [os.path.join(out_dir, "runs.csv")],
             "text": [os.path.join(out_dir, "tables.txt")], "png": []}
    doc = {"experiment": info, "runs": [r.summary() for r in results],
           "summary": metrics.summarise_runs(results),
           "published": {"settings": published.SETTINGS,
                         "table1_velocity_m_s": published.TABLE1_VELOCITY_M_S,
                         "table2_position_m": published.TABLE2_POSITION_M,
                         "table3_position_m": published.TABLE3_POSITION_M,
                         "fig7_xi_range": published.FIG7_XI_RANGE,
                         "fig8_10_misalignment_deg": published.FIG8_10_MISALIGNMENT_DEG,
                         "fig11_gyro_drift_deg_h": published.FIG11_GYRO_DRIFT_DEG_H,
                         "fig12_accel_bias_mg": published.FIG12_ACCEL_BIAS_MG}}
    with open(paths["json"][0], "w", encoding="utf-8") as f:
        json.dump(_jsonable(doc), f, indent=1, allow_nan=False)
    rows = [_csv_row(r) for r in results]
    columns = list(dict.fromkeys(k for row in rows for k in row))  # extras: some methods only
    with open(paths["csv"][0], "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=columns, restval="")
        w.writeheader()
        w.writerows(rows)
    with open(paths["text"][0], "w", encoding="utf-8") as f:
        f.write(text + "\n")
    if figures:
        from . import plots

        label = f" ({info['scenario']})"
        group = min((r.group for r in results if r.series is not None), default=None)
        if group is not None:
            paths["png"] = plots.all_figures(results, out_dir, group, label)
    return paths


def main(args) -> int:
    """The ``transfer-alignment experiment`` command: run, print the tables, write the files.
    ``args``: ``scenario``, ``groups``, ``output``, ``param`` ("name:=value" strings) and
    optionally ``jobs``, ``methods`` (comma-separated), ``align_s``, ``free_s``,
    ``no_figures``."""
    methods = getattr(args, "methods", None)
    config = Config(scenario=args.scenario, groups=int(args.groups),
                    methods=tuple(m.strip() for m in methods.split(",")) if methods
                    else ALL_METHODS,
                    align_s=getattr(args, "align_s", None), free_s=getattr(args, "free_s", None),
                    overrides=parse_overrides(args.param or []),
                    jobs=int(getattr(args, "jobs", 2) or 1))
    try:
        results, info = run_experiment(config, progress=True)
    except (ValueError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    paths = write_outputs(results, info, args.output,
                          figures=not getattr(args, "no_figures", False))
    env = "complex dynamic environment" if info["complex_environment"] else "nominal environment"
    print(f"scenario {info['scenario']} ({env}), {config.groups} groups, "
          f"{info['align_s']:g} s alignment + {info['free_s']:g} s free inertial\n")
    with open(paths["text"][0], encoding="utf-8") as f:
        print(f.read())
    print("wrote " + ", ".join(os.path.basename(p) for ps in paths.values() for p in ps)
          + f" in {args.output}")
    return 0

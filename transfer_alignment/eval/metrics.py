"""Errors of an alignment run against a simulated truth (ENU, SI units unless named)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from transfer_alignment.align.aligner import mounting_dcm_flu
from transfer_alignment.align.types import AlignmentOutput, AlignmentState
from transfer_alignment.filters import COUNT_KEYS
from transfer_alignment.nav import attitude as att
from transfer_alignment.nav import earth


@dataclass
class RunErrors:
    """Time series of the errors of one run, at the output epochs.

    ``t`` (K,) s; ``attitude_enu`` (K, 3) rad, the misalignment of the published slave attitude
    relative to the true slave attitude; ``velocity_enu`` (K, 3) m/s and ``position_enu`` (K, 3) m
    of the published slave solution minus the truth; ``gyro_bias_flu`` (K, 3) rad/s and
    ``accel_bias_flu`` (K, 3) m/s^2 estimate minus the true constant bias; ``state`` (K,) words."""

    t: np.ndarray
    attitude_enu: np.ndarray
    velocity_enu: np.ndarray
    position_enu: np.ndarray
    gyro_bias_flu: np.ndarray
    accel_bias_flu: np.ndarray
    state: np.ndarray

    def at(self, t: float) -> int:
        """Index of the last epoch at or before ``t``."""
        return int(max(np.searchsorted(self.t, t + 1e-9) - 1, 0))


def navigation_errors(t, q_flu_enu, v_enu, lat, lon, h, truth):
    """Attitude (misalignment, rad ENU), velocity (m/s ENU) and position (m ENU) errors of a
    navigation solution sampled at ``t`` (K,) s (``q_flu_enu`` (K, 4) xyzw FLU -> ENU, ``v_enu``
    (K, 3), ``lat``/``lon`` (K,) rad, ``h`` (K,) m) against ``truth`` (arrays ``t``,
    ``q_flu_enu``, ``v_enu``, ``lat``, ``lon``, ``h``). Epochs fall on truth stamps; the first
    truth sample at or after each epoch (within 1 ns) is used. Returns three (K, 3) arrays."""
    t = np.asarray(t, dtype=float)
    K = len(t)
    idx = truth_indices(truth.t, t)
    attitude = np.empty((K, 3))
    position = np.empty((K, 3))
    for k, i in enumerate(idx):
        C_est = att.dcm_from_quat(q_flu_enu[k])
        C_true = att.dcm_from_quat(truth.q_flu_enu[i])
        attitude[k] = att.misalignment(C_est, C_true)
        position[k] = earth.position_error_enu(float(lat[k]), float(lon[k]), float(h[k]),
                                               truth.lat[i], truth.lon[i], truth.h[i])
    velocity = np.asarray(v_enu, dtype=float).reshape(K, 3) - np.asarray(truth.v_enu)[idx]
    return attitude, velocity, position


def truth_indices(t_truth, t) -> np.ndarray:
    """Index into the truth stamps ``t_truth`` (s) of the sample used for each epoch ``t`` (s):
    the first at or after it (within 1 ns), the last one past the end."""
    t_truth = np.asarray(t_truth)
    return np.clip(np.searchsorted(t_truth, np.asarray(t, dtype=float) - 1e-9), 0,
                   len(t_truth) - 1)


def run_errors(outputs: list[AlignmentOutput], truth) -> RunErrors:
    """Errors of ``outputs`` against a simulated truth with arrays ``t``, ``q_flu_enu``,
    ``v_enu``, ``lat``, ``lon``, ``h`` at the slave stamps and constants ``gyro_bias_flu``,
    ``accel_bias_flu``. Output epochs fall on slave stamps; the nearest truth sample is used."""
    t = np.array([o.t for o in outputs])
    attitude, velocity, position = navigation_errors(
        t, [o.nav.q_flu_enu for o in outputs], [o.nav.v_enu for o in outputs],
        [o.nav.lat for o in outputs], [o.nav.lon for o in outputs], [o.nav.h for o in outputs],
        truth)
    gyro = np.array([o.gyro_bias_flu for o in outputs]) - np.asarray(truth.gyro_bias_flu)
    accel = np.array([o.accel_bias_flu for o in outputs]) - np.asarray(truth.accel_bias_flu)
    # The paper's core does not estimate the vertical accelerometer (its std is 0): no error.
    accel[np.array([o.accel_bias_std_flu[2] for o in outputs]) == 0.0, 2] = 0.0
    return RunErrors(t, attitude, velocity, position, gyro, accel,
                     np.array([o.state.value for o in outputs]))


#: Extra estimate of the model options -> (the quantity its error is named by in
#: :func:`extra_errors`, the unit's name, the unit in SI).
EXTRA_ERRORS = {"mounting_rad_flu": ("mounting", "arcmin", math.pi / 180.0 / 60.0),
                "flexure_rad_flu": ("flexure", "arcmin", math.pi / 180.0 / 60.0),
                "master_latency_s": ("master_latency", "ms", 1e-3),
                "lever_arm_m": ("lever_arm", "m", 1.0)}
#: Quantity of :func:`extra_errors` -> the name of its unit.
EXTRA_UNITS = {quantity: unit for quantity, unit, _ in EXTRA_ERRORS.values()}


def extra_errors(out: AlignmentOutput, truth, mounting_rpy_deg) -> dict[str, list[float]]:
    """Errors (estimate minus truth) of the model options' extra estimates in ``out``,
    {quantity: values in :data:`EXTRA_UNITS`}: the mounting (rotation vector, slave body FLU,
    from the true slave-to-master rotation to the estimated one; the estimate is relative to
    the configured ``mounting_rpy_deg``, deg), the flexure angles at the output's stamp (slave
    body FLU), the master latency and the lever arm (master body FLU).  Only the estimates
    ``out`` carries."""
    errors: dict[str, list[float]] = {}
    for key, (name, _, unit) in EXTRA_ERRORS.items():
        if key not in out.extra:
            continue
        value = np.atleast_1d(np.asarray(out.extra[key][0], dtype=float))
        if key == "mounting_rad_flu":
            C_est = mounting_dcm_flu(mounting_rpy_deg) @ att.dcm_from_rotvec(value)
            err = att.rotvec_from_dcm(np.asarray(truth.C_mount_flu).T @ C_est)
        elif key == "flexure_rad_flu":
            flex = getattr(truth, "flexure_flu", None)
            i = min(int(np.searchsorted(truth.t, out.t - 1e-9)), len(truth.t) - 1)
            err = value - (np.zeros(3) if flex is None else np.asarray(flex)[i])
        elif key == "master_latency_s":
            err = value - float(truth.master_latency_s)
        else:
            err = value - np.asarray(truth.lever_arm_m, dtype=float)
        errors[name] = (np.atleast_1d(err) / unit).tolist()
    return errors


@dataclass
class FreeInertialErrors:
    """Errors ``duration_s`` after the start of free-inertial navigation: velocity east, north,
    horizontal total (m/s) and position east, north, horizontal total (m)."""

    velocity_e: float
    velocity_n: float
    velocity: float
    position_e: float
    position_n: float
    position: float


def free_inertial_errors(errors: RunErrors, t_start: float, duration_s: float
                         ) -> FreeInertialErrors:
    """The errors at ``t_start + duration_s`` (the paper's 10 min after 234 s)."""
    k = errors.at(t_start + duration_s)
    v, p = errors.velocity_enu[k], errors.position_enu[k]
    return FreeInertialErrors(float(v[0]), float(v[1]), float(np.hypot(v[0], v[1])),
                              float(p[0]), float(p[1]), float(np.hypot(p[0], p[1])))


def first_time_in_state(outputs: list[AlignmentOutput], state: AlignmentState) -> float | None:
    """Stamp of the first output in ``state`` (s), None if never."""
    for o in outputs:
        if o.state == state:
            return o.t
    return None


def end_of_alignment(outputs: list[AlignmentOutput]) -> int | None:
    """Index of the first FREE_INERTIAL output: the epoch at which the estimates of the whole
    alignment have been applied (None if the run never left the alignment)."""
    for k, o in enumerate(outputs):
        if o.state == AlignmentState.FREE_INERTIAL:
            return k
    return None


@dataclass
class XiStatistics:
    """The robustness factor xi over the measurement epochs of an alignment (inf for the Kalman
    filter): ``min``, ``max``, ``mean``, ``median`` of the finite values, the fraction of epochs
    at ``xi_min`` / ``xi_max`` (within 1e-9 relative), and the filter's cumulative event counters
    at the end (positivity failures, compensations, fallbacks, bound hits)."""

    min: float
    max: float
    mean: float
    median: float
    fraction_at_min: float
    fraction_at_max: float
    counts: dict


def xi_statistics(outputs: list[AlignmentOutput], xi_min: float = math.nan,
                  xi_max: float = math.nan) -> XiStatistics:
    """Statistics of ``AlignmentOutput.xi`` over the epochs before free-inertial navigation."""
    aligning = [o for o in outputs if o.state != AlignmentState.FREE_INERTIAL]
    xi = np.array([o.xi for o in aligning], dtype=float)
    xi = xi[np.isfinite(xi)]
    counts = {}
    if aligning:
        counts = {k: v for k, v in aligning[-1].diagnostics.items()
                  if k in COUNT_KEYS}
    if xi.size == 0:
        return XiStatistics(math.inf, math.inf, math.inf, math.inf, 0.0, 0.0, counts)

    def frac(bound: float) -> float:
        return float(np.mean(np.abs(xi - bound) <= 1e-9 * abs(bound))) if math.isfinite(
            bound) else 0.0

    return XiStatistics(float(xi.min()), float(xi.max()), float(xi.mean()),
                        float(np.median(xi)), frac(xi_min), frac(xi_max), counts)


def summarise_runs(results) -> dict:
    """Per method over its runs (objects with ``method``, ``position_error``,
    ``velocity_error``, ``attitude_error_arcmin``, ``gyro_bias_error_deg_h``,
    ``time_to_aligned_s``): ``{method: {quantity: {"mean", "min", "max"}}}`` for the total
    position error (m), total velocity error (m/s), level and up attitude error magnitudes
    (arcmin), the gyro bias error norm (deg/h) and the time to ALIGNED (s, runs that got
    there), plus ``"runs"`` and ``"aligned_runs"`` counts."""
    out: dict = {}
    for r in results:
        out.setdefault(r.method, []).append(r)
    summary = {}
    for method, rs in out.items():
        quantities = {
            "position_m": [r.position_error["total"] for r in rs],
            "velocity_m_s": [r.velocity_error["total"] for r in rs],
            "level_attitude_arcmin": [math.hypot(*r.attitude_error_arcmin[:2]) for r in rs],
            "up_attitude_arcmin": [abs(r.attitude_error_arcmin[2]) for r in rs],
            "gyro_bias_deg_h": [float(np.linalg.norm(r.gyro_bias_error_deg_h)) for r in rs],
            "time_to_aligned_s": [r.time_to_aligned_s for r in rs
                                  if r.time_to_aligned_s is not None],
        }
        s: dict = {"runs": len(rs), "aligned_runs": len(quantities["time_to_aligned_s"])}
        for name, values in quantities.items():
            v = np.array([x for x in values if x is not None and math.isfinite(x)], float)
            s[name] = ({"mean": float(v.mean()), "min": float(v.min()), "max": float(v.max())}
                       if v.size else {"mean": math.nan, "min": math.nan, "max": math.nan})
        summary[method] = s
    return summary

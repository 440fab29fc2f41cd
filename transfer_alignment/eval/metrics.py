"""Errors of an alignment run against a simulated truth (ENU, SI units unless named)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from transfer_alignment.align.types import AlignmentOutput, AlignmentState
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


def run_errors(outputs: list[AlignmentOutput], truth) -> RunErrors:
    """Errors of ``outputs`` against a simulated truth with arrays ``t``, ``q_flu_enu``,
    ``v_enu``, ``lat``, ``lon``, ``h`` at the slave stamps and constants ``gyro_bias_flu``,
    ``accel_bias_flu``. Output epochs fall on slave stamps; the nearest truth sample is used."""
    t_truth = np.asarray(truth.t)
    K = len(outputs)
    t = np.array([o.t for o in outputs])
    idx = np.clip(np.searchsorted(t_truth, t - 1e-9), 0, len(t_truth) - 1)
    attitude = np.empty((K, 3))
    velocity = np.empty((K, 3))
    position = np.empty((K, 3))
    for k, (o, i) in enumerate(zip(outputs, idx)):
        C_est = att.dcm_from_quat(o.nav.q_flu_enu)
        C_true = att.dcm_from_quat(truth.q_flu_enu[i])
        attitude[k] = att.misalignment(C_est, C_true)
        velocity[k] = np.asarray(o.nav.v_enu) - truth.v_enu[i]
        position[k] = earth.position_error_enu(o.nav.lat, o.nav.lon, o.nav.h, truth.lat[i],
                                               truth.lon[i], truth.h[i])
    gyro = np.array([o.gyro_bias_flu for o in outputs]) - np.asarray(truth.gyro_bias_flu)
    accel = np.array([o.accel_bias_flu for o in outputs]) - np.asarray(truth.accel_bias_flu)
    accel[:, 2] = 0.0  # the model does not estimate the vertical accelerometer
    return RunErrors(t, attitude, velocity, position, gyro, accel,
                     np.array([o.state.value for o in outputs]))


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

"""What goes into the aligner and what comes out of it (FLU body axes, ENU nav, SI units)."""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import NamedTuple

import numpy as np


class AlignmentState(str, Enum):
    """The status word of the interface contract."""

    WAITING = "WAITING"
    ALIGNING = "ALIGNING"
    ALIGNED = "ALIGNED"
    FREE_INERTIAL = "FREE_INERTIAL"
    DEGRADED = "DEGRADED"
    FAILED = "FAILED"


class ImuSample(NamedTuple):
    """One IMU rate sample: the averages over (previous stamp, t] of the angular rate (rad/s)
    and specific force (m/s^2), FLU body axes; ``t`` in s.  (A named tuple: one is made per
    message, and it is the cheapest immutable record.)"""

    t: float
    gyro_flu: np.ndarray
    accel_flu: np.ndarray
    #: per-sample covariances of the rate ((rad/s)^2) and specific force ((m/s^2)^2), FLU,
    #: 3x3 row-major (9 values, REP-145); None when the message gives none (absent, all
    #: zero or marked -1).
    gyro_cov: tuple | None = None
    accel_cov: tuple | None = None


class MasterNavSample(NamedTuple):
    """The master's navigation solution at stamp ``t`` (s): attitude quaternion xyzw FLU body ->
    ENU, velocity in ENU (m/s), geodetic position (rad, rad, m above the WGS-84 ellipsoid)."""

    t: float
    q_flu_enu: np.ndarray
    v_enu: np.ndarray
    lat: float
    lon: float
    h: float
    #: covariance of the attitude error as a small rotation about the ENU axes (rad^2) and of
    #: the ENU velocity ((m/s)^2), 3x3 arrays; None when the message gives none.
    att_cov_enu: np.ndarray | None = None
    vel_cov_enu: np.ndarray | None = None


@dataclass
class NavSolution:
    """The slave's corrected navigation solution (same conventions as MasterNavSample)."""

    t: float
    q_flu_enu: np.ndarray
    v_enu: np.ndarray
    lat: float
    lon: float
    h: float
    #: body rate, FLU, rad/s, bias-compensated (for the odometry twist).
    gyro_flu: np.ndarray


@dataclass
class AlignmentOutput:
    """Everything the aligner reports at one measurement epoch (or free-inertial epoch).

    ``phi_enu``: total estimated misalignment of the slave's computed navigation frame (rad,
    ENU), i.e. the attitude correction applied so far plus the filter's current estimate.
    Biases are the slave's estimated constant errors in FLU body axes (accelerometer z is 0:
    the model does not estimate it).  ``*_std`` are the filter's standard deviations (for the
    H-infinity filters, of its P matrix, which bounds rather than equals the error covariance).
    """

    t: float
    state: AlignmentState
    phi_enu: np.ndarray
    gyro_bias_flu: np.ndarray
    accel_bias_flu: np.ndarray
    phi_std: np.ndarray
    gyro_bias_std_flu: np.ndarray
    accel_bias_std_flu: np.ndarray
    xi: float
    innovation: np.ndarray
    nav: NavSolution
    #: one-line reason for DEGRADED / FAILED / WAITING, '' otherwise.
    reason: str = ""
    #: counters and last values for the diagnostics (str -> number or str).
    diagnostics: dict = field(default_factory=dict)
    #: estimates of the installation states beyond the paper's 12 (``model``,
    #: ``estimate_delay``, ``estimate_lever_arm``): name -> (value, std), SI units, FLU axes;
    #: empty for the paper's model. See ``Aligner`` for the names.
    extra: dict = field(default_factory=dict)
    #: alignment quality index in [0, 1] and what is missing (align/verdict.py).
    quality: float = float("nan")
    advice: str = ""
    #: ``model: auto``: candidate model -> weight (sum 1, align/bank.py); empty otherwise.
    model_weights: dict = field(default_factory=dict)

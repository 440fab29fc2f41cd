"""The filter's noise: the process noise Qc of the slave's IMU and the measurement noise R of
the master match, from the noise parameters or, with ``noise_source`` messages, from the
covariances the messages carry (per block, the parameters where a message gives none)."""
from __future__ import annotations

import numpy as np

from transfer_alignment.model import augmented as aug

from .sync import MasterAt
from .units import DEG


#: FLU -> RFU axes, (x, y, z)_rfu = (-y, x, z)_flu.
_RFU_FLU = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


#: :func:`_flu_cov_rfu` of the covariances given as tuples, by identity (id -> (the tuple,
#: its result): the tuple held, so that its id stays its own; the intake gives the same tuple
#: for the same covariance, ros/convert.py), and the parameters' Qc by (vrw, arw); each
#: emptied when it holds _MEMO_MAX.
_ROTATED: dict[int, tuple] = {}
_QC: dict[tuple, np.ndarray] = {}
#: the parameters' R by (rows, velocity rows, velocity noise, attitude noise), copied out.
_R: dict[tuple, np.ndarray] = {}
_MEMO_MAX = 64


def _flu_cov_rfu(cov9) -> np.ndarray:
    """A 3x3 covariance given row-major in FLU (9 values) in RFU axes (once per tuple: the
    array returned is shared, never change it in place)."""
    if type(cov9) is not tuple:
        return _rotate_flu_cov(cov9)
    known = _ROTATED.get(id(cov9))
    if known is None or known[0] is not cov9:
        if len(_ROTATED) >= _MEMO_MAX:
            _ROTATED.clear()
        rotated = _rotate_flu_cov(cov9)
        rotated.flags.writeable = False
        known = _ROTATED[id(cov9)] = cov9, rotated
    return known[1]


def _memo(table: dict, key: tuple, make) -> np.ndarray:
    """A copy of ``table[key]``, made by ``make()`` when missing (the table emptied when it
    holds _MEMO_MAX)."""
    value = table.get(key)
    if value is None:
        if len(table) >= _MEMO_MAX:
            table.clear()
        value = table[key] = make()
    return value.copy()


def _rotate_flu_cov(cov9) -> np.ndarray:
    """:func:`_flu_cov_rfu` itself."""
    c = np.asarray(cov9, dtype=float).reshape(3, 3)
    return _RFU_FLU @ c @ _RFU_FLU.T


def process_noise(p: dict, accel_cov=None, gyro_cov=None, dt_s: float = 0.0):
    """(Qc, source): Qc of the accelerometer and gyro white noise (m^2/s^3, rad^2/s, RFU body
    axes) and 'messages', 'parameters' or 'mixed'.  With ``noise_source`` messages, a slave
    per-sample covariance (FLU, 9 values; None when not given) times the sample interval
    ``dt_s`` (s) is the noise density squared (sigma^2 dt = N^2); else the parameters."""
    vrw = p["accel_noise_ug_rt_hz"] * 1e-6 * 9.80665      # m/s^2/sqrt(Hz)
    arw = p["gyro_noise_deg_rt_h"] * DEG / 60.0            # rad/sqrt(s)
    Qc = _memo(_QC, (vrw, arw), lambda: np.diag([vrw ** 2] * 3 + [arw ** 2] * 3))
    used = []
    if p["noise_source"] == "messages" and dt_s > 0.0:
        for i, cov in ((0, accel_cov), (3, gyro_cov)):
            if cov is not None:
                Qc[i:i + 3, i:i + 3] = _flu_cov_rfu(cov) * dt_s
            used.append(cov is not None)
    return Qc, _source(used)


def _source(used: list) -> str:
    """'messages' when every block came from them, 'parameters' when none did, else 'mixed'."""
    return "messages" if used and all(used) else "mixed" if any(used) else "parameters"


def measurement_noise(p: dict, layout: aug.Layout, m: MasterAt | None = None,
                      H_att: np.ndarray | None = None, lever_cov_enu: np.ndarray | None = None,
                      n_mean: int = 1):
    """(R, source): R of the ``layout``'s measurement rows (velocity residual ENU, m/s, the
    horizontal or all three components; attitude residual, rad, ``phi`` ENU with
    ``attitude_measurement`` dcm) and 'messages', 'parameters' or 'mixed'.

    With ``noise_source`` messages and the master sample ``m`` carrying them: the master's
    ENU velocity covariance plus ``lever_cov_enu`` (the lever-arm term's from the master rate
    covariance, or None) plus the installation's ``installation_velocity_noise_m_s`` squared;
    the master's attitude covariance (rotation about the ENU axes) mapped by ``H_att``
    (d residual / d phi: identity for dcm, the Euler Jacobian otherwise) plus
    ``installation_attitude_noise_deg`` squared.  Each block the messages do not give:
    ``velocity_noise_m_s`` / ``attitude_noise_deg``.  ``n_mean`` master samples averaged
    (align/averaging.py): the master's and lever-arm covariances over it, not the installation's."""
    v_std, a_std = p["velocity_noise_m_s"], p["attitude_noise_deg"] * DEG
    R = _memo(_R, (layout.n_meas, layout.meas_velocity.stop, v_std, a_std),
              lambda: aug.measurement_noise(layout, v_std, a_std))
    used = []
    if p["noise_source"] == "messages" and m is not None:
        rv, ra = layout.meas_velocity, layout.meas_attitude
        nv = rv.stop - rv.start
        if m.vel_cov_enu is not None:
            iv = p["installation_velocity_noise_m_s"]
            V = np.asarray(m.vel_cov_enu, float)[:nv, :nv]
            if lever_cov_enu is not None:
                V = V + lever_cov_enu[:nv, :nv]
            R[rv, rv] = V / n_mean + iv * iv * np.eye(nv)
        if m.att_cov_enu is not None:
            ia = p["installation_attitude_noise_deg"] * DEG
            H = np.eye(3) if H_att is None else H_att
            R[ra, ra] = H @ np.asarray(m.att_cov_enu, float) @ H.T / n_mean + ia * ia * np.eye(3)
        used = [m.vel_cov_enu is not None, m.att_cov_enu is not None]
    return R, _source(used)

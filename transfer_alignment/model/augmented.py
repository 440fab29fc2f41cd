"""Installation states beyond the paper's 12 (as in PSINS's transfer aligner): mounting
misalignment, wing flexure, master time delay and lever arm; the state layout, scaling, F, G, H
and discretisation of the augmented model in one place.

The 12 paper states (``error_model``) come first, the extra blocks after them in this order
(SI units inside, the filter's units in brackets):

- ``mounting`` (``model`` mount15, flex21): ``mu`` (3,), rad [arcmin], the slave body's
  mounting error as a small rotation in slave body axes (RFU):
  ``C_mount_true = C_mount_nominal exp([mu x])`` (slave body -> master body). Random constant.
- ``flexure`` (flex21): angles ``theta`` (3,), rad [arcmin], and rates ``theta'`` (3,), rad/s
  [arcmin/s], slave body RFU, a time-varying mounting on top of ``mu``:
  ``C_slave = C_master C_mount_nominal exp([mu x]) exp([theta x])``; per axis the second-order
  Gauss-Markov process ``theta'' + 2 beta theta' + beta^2 theta = w`` with
  ``E[w w] = 4 beta^3 sigma^2 delta``, stationary std ``sigma`` (rad) and rate std
  ``beta sigma``.
- ``delay`` (``estimate_delay``): ``tau`` (1,), s [ms], how much older the master data are than
  the (already latency-compensated) time at which they are used; random walk.
- ``lever_arm`` (``estimate_lever_arm``): ``dr`` (3,), m [m], error of the nominal lever arm in
  master body axes (RFU): ``r_true = r_nominal + dr``. Random constant.

Measurement (slave minus master, ``error_model.measurement``), to first order in the extra
states, with ``H1`` the attitude Jacobian at the reference ``C_ref = C_master C_mount_nominal``
(RFU slave body -> ENU):

- attitude rows: ``H1 (phi - C_ref (mu + theta))`` (the true slave is the reference rotated by
  ``mu + theta`` in its own axes), so ``mu`` and ``theta`` get ``-H1 C_ref``;
- delay: the reference is the master ``tau`` earlier, so the velocity rows get ``+dV_ref/dt``
  (the slave point's acceleration, ENU) and the attitude rows ``-H1 omega_ref`` (the
  reference's rotation rate in ENU: ``dC_ref/dt C_ref^T = [omega_ref x]``);
- lever arm: the reference velocity is ``v_m + C_m (w_m x r)``, so the velocity rows get
  ``C_m [w_m x]`` (``C_m`` master RFU body -> ENU, ``w_m`` the master body rate, RFU).

None of the extra states enters the navigation error dynamics, and no navigation error enters
theirs: F and the process noise are block diagonal (12 | extra), so :func:`discretise` treats
the blocks separately, the 12 as ``error_model.discretise`` does and the extra ones exactly.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from transfer_alignment.nav import earth
from transfer_alignment.nav.attitude import skew

from . import error_model as em

MODELS = ("paper12", "mount15", "flex21")
DEG = math.pi / 180.0
ARCMIN = DEG / 60.0

#: Extra blocks in layout order: name, state names, filter unit, filter units per SI unit.
_BLOCKS = {
    "mounting": (("muX", "muY", "muZ"), "arcmin", 1.0 / ARCMIN),
    "flexure_angle": (("thetaX", "thetaY", "thetaZ"), "arcmin", 1.0 / ARCMIN),
    "flexure_rate": (("dthetaX", "dthetaY", "dthetaZ"), "arcmin/s", 1.0 / ARCMIN),
    "delay": (("tau",), "ms", 1e3),
    "lever_arm": (("drX", "drY", "drZ"), "m", 1.0),
}
_PAPER_UNITS = ("m", "m", "m/s", "m/s", "arcmin", "arcmin", "arcmin", "mg", "mg", "deg/h",
                "deg/h", "deg/h")


@dataclass(frozen=True)
class Layout:
    """The state vector of one option set: ``names`` and filter ``units`` of every state (the 12
    paper states first), the slice of each extra block (None if absent) and ``extra_scale``,
    the filter units per SI unit of the extra states (the 12 have theirs from the aligner,
    which depend on the latitude)."""

    model: str
    estimate_delay: bool
    estimate_lever_arm: bool
    names: tuple[str, ...]
    units: tuple[str, ...]
    extra_scale: np.ndarray
    mounting: slice | None = None
    flexure_angle: slice | None = None
    flexure_rate: slice | None = None
    delay: slice | None = None
    lever_arm: slice | None = None

    @property
    def n(self) -> int:
        """State dimension."""
        return len(self.names)

    @property
    def extra(self) -> bool:
        """True when there is any state beyond the 12."""
        return self.n > em.N_STATES

    @property
    def fed_back(self) -> np.ndarray:
        """Mask (n,) of the states zeroed by feedback: all but the flexure (a zero-mean
        process kept in the state)."""
        mask = np.ones(self.n, dtype=bool)
        for s in (self.flexure_angle, self.flexure_rate):
            if s is not None:
                mask[s] = False
        return mask


def layout(model: str = "paper12", estimate_delay: bool = False,
           estimate_lever_arm: bool = False) -> Layout:
    """The state layout of ``model`` ('paper12', 'mount15' = + mounting, 'flex21' = + mounting
    and flexure) with the optional delay (+1) and lever-arm (+3) states."""
    if model not in MODELS:
        raise ValueError(f"model must be one of {', '.join(MODELS)}, got {model!r}")
    blocks = {"paper12": [], "mount15": ["mounting"],
              "flex21": ["mounting", "flexure_angle", "flexure_rate"]}[model]
    if estimate_delay:
        blocks.append("delay")
    if estimate_lever_arm:
        blocks.append("lever_arm")
    names, units, scale, slices = list(em.STATE_NAMES), list(_PAPER_UNITS), [], {}
    for b in blocks:
        states, unit, s = _BLOCKS[b]
        slices[b] = slice(len(names), len(names) + len(states))
        names += states
        units += [unit] * len(states)
        scale += [s] * len(states)
    return Layout(model, bool(estimate_delay), bool(estimate_lever_arm), tuple(names),
                  tuple(units), np.array(scale), **slices)


def scale(lay: Layout, S12) -> np.ndarray:
    """Filter units per SI unit of every state: the 12 paper states' ``S12`` then the extras."""
    return np.concatenate([np.asarray(S12, dtype=float), lay.extra_scale])


def initial_std(lay: Layout, std12, mounting_rad: float, flexure_sigma_rfu, flexure_beta_rfu,
                delay_s: float, lever_arm_m: float) -> np.ndarray:
    """Initial standard deviations (n,), SI: the 12 of ``std12``, ``mounting_rad`` per mounting
    axis, the stationary flexure stds (``sigma``, rad, and ``beta sigma``, rad/s, RFU axes),
    ``delay_s`` and ``lever_arm_m`` per axis."""
    sd = np.zeros(lay.n)
    sd[:em.N_STATES] = std12
    sigma = np.asarray(flexure_sigma_rfu, dtype=float)
    if lay.mounting is not None:
        sd[lay.mounting] = mounting_rad
    if lay.flexure_angle is not None:
        sd[lay.flexure_angle] = sigma
        sd[lay.flexure_rate] = np.asarray(flexure_beta_rfu, dtype=float) * sigma
    if lay.delay is not None:
        sd[lay.delay] = delay_s
    if lay.lever_arm is not None:
        sd[lay.lever_arm] = lever_arm_m
    return sd


def system_matrix(lay: Layout, F12, flexure_beta_rfu=(1.0, 1.0, 1.0)) -> np.ndarray:
    """F (n x n): the paper's ``F12`` and, for the flexure, ``d theta / dt = theta'``,
    ``d theta' / dt = -beta^2 theta - 2 beta theta'`` per axis (``flexure_beta_rfu``, rad/s);
    the other extra states are constants (mounting, lever arm) or a random walk (delay)."""
    F = np.zeros((lay.n, lay.n))
    F[:em.N_STATES, :em.N_STATES] = F12
    if lay.flexure_angle is not None:
        b = np.asarray(flexure_beta_rfu, dtype=float)
        a, r = lay.flexure_angle, lay.flexure_rate
        F[a, r] = np.eye(3)
        F[r, a] = np.diag(-b * b)
        F[r, r] = np.diag(-2.0 * b)
    return F


def noise(lay: Layout, G12, Qc12, flexure_sigma_rfu=(0.0, 0.0, 0.0),
          flexure_beta_rfu=(1.0, 1.0, 1.0), delay_random_walk_s_rt_s: float = 0.0):
    """Noise input G (n x (6 + k)) and its power spectral density Qc ((6 + k) x (6 + k)): the
    paper's 6 sensor noises, then one white noise per flexure rate (PSD ``4 beta^3 sigma^2``,
    rad^2/s^3) and one for the delay's random walk (PSD ``delay_random_walk_s_rt_s^2``, s^2/s)."""
    driven, psd = [], []
    if lay.flexure_rate is not None:
        b = np.asarray(flexure_beta_rfu, dtype=float)
        s = np.asarray(flexure_sigma_rfu, dtype=float)
        driven += list(range(lay.flexure_rate.start, lay.flexure_rate.stop))
        psd += (4.0 * b ** 3 * s * s).tolist()
    if lay.delay is not None:
        driven.append(lay.delay.start)
        psd.append(delay_random_walk_s_rt_s ** 2)
    k = len(driven)
    G = np.zeros((lay.n, em.N_NOISE + k))
    G[:em.N_STATES, :em.N_NOISE] = G12
    for j, i in enumerate(driven):
        G[i, em.N_NOISE + j] = 1.0
    Qc = np.zeros((em.N_NOISE + k, em.N_NOISE + k))
    Qc[:em.N_NOISE, :em.N_NOISE] = Qc12
    Qc[em.N_NOISE:, em.N_NOISE:] = np.diag(psd) if k else np.zeros((0, 0))
    return G, Qc


def discretise(lay: Layout, F, G, Qc, T: float):
    """Phi, Qd (n x n) over a step T (s) of the block-diagonal augmented system (from
    :func:`system_matrix` and :func:`noise`): the 12 paper states as
    ``error_model.discretise`` (Taylor); the flexure exactly (Van Loan); the constants and the
    random walk exactly by Phi = I, Qd = G Qc G^T T. For paper12 this is
    ``error_model.discretise`` itself."""
    n12, k12 = em.N_STATES, em.N_NOISE
    Phi12, Qd12 = em.discretise(F[:n12, :n12], G[:n12, :k12], Qc[:k12, :k12], T)
    if not lay.extra:
        return Phi12, Qd12
    Phi = np.eye(lay.n)
    Gx = G[:, k12:]
    Qd = (Gx @ Qc[k12:, k12:] @ Gx.T) * T
    Phi[:n12, :n12], Qd[:n12, :n12] = Phi12, Qd12
    if lay.flexure_angle is not None:
        f = slice(lay.flexure_angle.start, lay.flexure_rate.stop)
        Phi[f, f], Qd[f, f] = em.discretise(F[f, f], Gx[f], Qc[k12:, k12:], T, "vanloan")
    return Phi, Qd


def measurement_matrix(lay: Layout, H12, C_ref, C_master=None, w_master_rad_s=None,
                       v_dot_ref_enu=None, omega_ref_enu=None) -> np.ndarray:
    """H (5 x n): the paper's ``H12`` (from ``error_model.measurement`` at ``C_ref``, the
    reference attitude of the slave body, RFU -> ENU) and the extra columns of the module
    docstring. Needed only for the blocks present: ``C_master`` (master RFU body -> ENU) and
    ``w_master_rad_s`` (master body rate, RFU) for the lever arm; ``v_dot_ref_enu`` (m/s^2)
    (``nav.strapdown.nav_rates`` of the slave) and ``omega_ref_enu`` (rad/s,
    :func:`nav_rate_of_body` of the master) of the reference for the delay."""
    H = np.zeros((em.N_MEAS, lay.n))
    H[:, :em.N_STATES] = H12
    H1 = np.asarray(H12)[2:5, 4:7]
    if lay.mounting is not None or lay.flexure_angle is not None:
        H_mount = -H1 @ np.asarray(C_ref, dtype=float)
        for s in (lay.mounting, lay.flexure_angle):
            if s is not None:
                H[2:5, s] = H_mount
    if lay.delay is not None:
        i = lay.delay.start
        H[0:2, i] = np.asarray(v_dot_ref_enu, dtype=float)[:2]
        H[2:5, i] = -H1 @ np.asarray(omega_ref_enu, dtype=float)
    if lay.lever_arm is not None:
        H[0:2, lay.lever_arm] = (np.asarray(C_master, dtype=float)
                                 @ skew(np.asarray(w_master_rad_s, dtype=float)))[:2]
    return H


def nav_rate_of_body(C_b_n, gyro_rad_s, lat: float, h: float, v_enu) -> np.ndarray:
    """Rotation rate (ENU, rad/s) of a body with rate ``gyro_rad_s`` (omega_ib^b, body axes of
    ``C_b_n``) relative to the ENU frame: ``C_b_n omega_ib^b - omega_in^n``."""
    return np.asarray(C_b_n, dtype=float) @ np.asarray(gyro_rad_s, dtype=float) - \
        earth.nav_rate_enu(lat, h, v_enu)

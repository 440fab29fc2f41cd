"""Installation states beyond the paper's 12 (as in PSINS's transfer aligner): mounting
misalignment, wing flexure, master time delay and lever arm; the state layout, scaling, F, G, H
and discretisation of the augmented model in one place.

Twelve navigation-error states (the core) come first: the paper's (``error_model``: position,
horizontal velocity, attitude, x/y accelerometer bias, gyro drift; 5 measurements) for
paper12, mount15 and flex21, or the full core (``full_model``: attitude, 3-axis velocity, gyro
drift, 3-axis accelerometer bias, no position; 6 measurements, the vertical velocity matched)
for full15 and full21. :class:`Layout` says where each navigation block sits. The extra blocks
follow in this order (SI units inside, the filter's units in brackets):

- ``mounting`` (``model`` mount15, flex21, full15, full21): ``mu`` (3,), rad [arcmin], the
  slave body's mounting error as a small rotation in slave body axes (RFU):
  ``C_mount_true = C_mount_nominal exp([mu x])`` (slave body -> master body). Random constant.
- ``flexure`` (flex21, full21): angles ``theta`` (3,), rad [arcmin], and rates ``theta'``
  (3,), rad/s [arcmin/s], slave body RFU, a time-varying mounting on top of ``mu``:
  ``C_slave = C_master C_mount_nominal exp([mu x]) exp([theta x])``; per axis the second-order
  Gauss-Markov process ``theta'' + 2 beta theta' + beta^2 theta = w`` with
  ``E[w w] = 4 beta^3 sigma^2 delta``, stationary std ``sigma`` (rad) and rate std
  ``beta sigma``.
- ``delay`` (``estimate_delay``): ``tau`` (1,), s [ms], how much older the master data are than
  the (already latency-compensated) time at which they are used; random walk.
- ``lever_arm`` (``estimate_lever_arm``): ``dr`` (3,), m [m], error of the nominal lever arm in
  master body axes (RFU): ``r_true = r_nominal + dr``. Random constant.

Measurement (slave minus master, :func:`core_measurement`), to first order in the extra
states, with ``H1`` the attitude Jacobian at the reference ``C_ref = C_master C_mount_nominal``
(RFU slave body -> ENU):

- attitude rows: ``H1 (phi - C_ref (mu + theta))`` (the true slave is the reference rotated by
  ``mu + theta`` in its own axes), so ``mu`` and ``theta`` get ``-H1 C_ref``;
- delay: the reference is the master ``tau`` earlier, so the velocity rows (2 or 3) get
  ``+dV_ref/dt``
  (the slave point's acceleration, ENU) and the attitude rows ``-H1 omega_ref`` (the
  reference's rotation rate in ENU: ``dC_ref/dt C_ref^T = [omega_ref x]``);
- lever arm: the reference velocity is ``v_m + C_m (w_m x r)``, so the velocity rows get
  ``C_m [w_m x]`` (``C_m`` master RFU body -> ENU, ``w_m`` the master body rate, RFU).

None of the extra states enters the navigation error dynamics, and no navigation error enters
theirs: F and the process noise are block diagonal (12 | extra), so :func:`discretise` treats
the blocks separately, the 12 as ``error_model.discretise`` does and the extra ones exactly.

Vertical channel (:attr:`Layout.vertical`): the paper's core has no dV_U, so while aligning the
slave's height and vertical velocity follow the master (``"hold"``, set at every update). The
full core estimates dV_U from the matched vertical velocity: the slave integrates its own
vertical velocity (``"free"``), the filter keeps it bounded, and the slave's position (height
included) follows the master at every update instead of the position states the full core does
not have. During free-inertial navigation both hold the height (altitude hold, ``"hold"``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from transfer_alignment.nav import earth
from transfer_alignment.nav.attitude import skew

from . import error_model as em
from . import full_model as fm
from . import kernels

MODELS = ("paper12", "mount15", "flex21", "full15", "full21")
#: The extra blocks of each model.
_MODEL_BLOCKS = {"paper12": (), "mount15": ("mounting",),
                 "flex21": ("mounting", "flexure_angle", "flexure_rate"),
                 "full15": ("mounting",),
                 "full21": ("mounting", "flexure_angle", "flexure_rate")}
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
    core states first), the slice of each extra block (None if absent) and ``extra_scale``,
    the filter units per SI unit of the extra states (the 12 have theirs from the aligner,
    which depend on the latitude).

    Core blocks: ``position`` (dlat, dlon; None in the full core), ``velocity`` (dV_E, dV_N
    and, full core, dV_U), ``attitude`` (phi, ENU), ``accel_bias`` (body x, y and, full core,
    z), ``gyro_drift`` (body x, y, z); measurement rows ``meas_velocity`` and
    ``meas_attitude`` of the ``n_meas`` measurements; ``vertical`` the slave strapdown's
    vertical channel while aligning (module docstring)."""

    model: str
    estimate_delay: bool
    estimate_lever_arm: bool
    names: tuple[str, ...]
    units: tuple[str, ...]
    extra_scale: np.ndarray
    full: bool
    position: slice | None
    velocity: slice
    attitude: slice
    accel_bias: slice
    gyro_drift: slice
    n_meas: int
    meas_velocity: slice
    meas_attitude: slice
    vertical: str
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
    def installation(self) -> slice:
        """The states beyond the 12 core states (mounting, flexure, delay, lever arm)."""
        return slice(em.N_STATES, self.n)

    @property
    def fed_back(self) -> np.ndarray:
        """Mask (n,) of the states zeroed by feedback: all but the flexure (a zero-mean
        process kept in the state)."""
        mask = np.ones(self.n, dtype=bool)
        for s in (self.flexure_angle, self.flexure_rate):
            if s is not None:
                mask[s] = False
        return mask

    def vec3(self, x, block: str) -> np.ndarray:
        """The ``"velocity"`` (ENU) or ``"accel_bias"`` (body RFU) block of ``x`` (n,) as a
        3-vector, its third component 0 when the core does not carry it."""
        s = getattr(self, block)
        out = np.zeros(3)
        out[:s.stop - s.start] = np.asarray(x)[s]
        return out


def layout(model: str = "paper12", estimate_delay: bool = False,
           estimate_lever_arm: bool = False) -> Layout:
    """The state layout of ``model`` ('paper12', 'mount15' = + mounting, 'flex21' = + mounting
    and flexure; 'full15', 'full21' the same on the full core) with the optional delay (+1)
    and lever-arm (+3) states."""
    if model not in MODELS:
        raise ValueError(f"model must be one of {', '.join(MODELS)}, got {model!r}")
    blocks = list(_MODEL_BLOCKS[model])
    if estimate_delay:
        blocks.append("delay")
    if estimate_lever_arm:
        blocks.append("lever_arm")
    full = model.startswith("full")
    core = dict(
        full=True, position=None, velocity=fm.VELOCITY, attitude=fm.ATTITUDE,
        accel_bias=fm.ACCEL, gyro_drift=fm.GYRO, n_meas=fm.N_MEAS, meas_velocity=slice(0, 3),
        meas_attitude=slice(3, 6), vertical="free") if full else dict(
        full=False, position=slice(0, 2), velocity=slice(2, 4), attitude=slice(4, 7),
        accel_bias=slice(7, 9), gyro_drift=slice(9, 12), n_meas=em.N_MEAS,
        meas_velocity=slice(0, 2), meas_attitude=slice(2, 5), vertical="hold")
    names = list(fm.STATE_NAMES if full else em.STATE_NAMES)
    units = list(fm.UNITS if full else _PAPER_UNITS)
    scale, slices = [], {}
    for b in blocks:
        states, unit, s = _BLOCKS[b]
        slices[b] = slice(len(names), len(names) + len(states))
        names += states
        units += [unit] * len(states)
        scale += [s] * len(states)
    return Layout(model, bool(estimate_delay), bool(estimate_lever_arm), tuple(names),
                  tuple(units), np.array(scale), **core, **slices)


def core_from_paper(lay: Layout, values12) -> np.ndarray:
    """Per-state values (12,) of the core from those of the paper's 12 states (scale, initial
    std): the full core drops the position, its dV_U takes dV_N's and its z accelerometer
    bias the y one's."""
    v = np.asarray(values12, dtype=float)
    if not lay.full:
        return v
    return np.concatenate([v[4:7], v[[2, 3, 3]], v[9:12], v[[7, 8, 8]]])


def scale(lay: Layout, S12) -> np.ndarray:
    """Filter units per SI unit of every state: the core's (from the paper states' ``S12``,
    :func:`core_from_paper`) then the extras."""
    return np.concatenate([core_from_paper(lay, S12), lay.extra_scale])


def initial_std(lay: Layout, std12, mounting_rad: float, flexure_sigma_rfu, flexure_beta_rfu,
                delay_s: float, lever_arm_m: float) -> np.ndarray:
    """Initial standard deviations (n,), SI: the core's from the paper states' ``std12``
    (:func:`core_from_paper`), ``mounting_rad`` per mounting
    axis, the stationary flexure stds (``sigma``, rad, and ``beta sigma``, rad/s, RFU axes),
    ``delay_s`` and ``lever_arm_m`` per axis."""
    sd = np.zeros(lay.n)
    sd[:em.N_STATES] = core_from_paper(lay, std12)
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


def core_system_matrix(lay: Layout, lat: float, h: float, v_enu, f_enu, C_b_n) -> np.ndarray:
    """F (12x12) of the core (``error_model`` or ``full_model.system_matrix``, same arguments)."""
    return (fm if lay.full else em).system_matrix(lat, h, v_enu, f_enu, C_b_n)


def core_noise_input(lay: Layout, C_b_n) -> np.ndarray:
    """G (12x6) of the core for the 6 sensor noises (``noise_input_matrix``)."""
    return (fm if lay.full else em).noise_input_matrix(C_b_n)


def core_measurement(lay: Layout, C_slave, v_slave_enu, C_ref, v_ref_enu,
                     attitude: str = "euler"):
    """z (n_meas,) and the core's H (n_meas x 12): slave minus reference velocity (E, N; and U
    for the full core) and attitude (``error_model.measurement``, ``full_model.measurement``)."""
    return (fm if lay.full else em).measurement(C_slave, v_slave_enu, C_ref, v_ref_enu,
                                                attitude)


def core_measurement_matrix(lay: Layout, C_ref, attitude: str = "euler") -> np.ndarray:
    """The core's H (n_meas x 12) of :func:`core_measurement` alone, for a residual formed
    elsewhere (model/residuals.py)."""
    return (fm if lay.full else em).measurement_matrix(C_ref, attitude)


def measurement_noise(lay: Layout, velocity_std: float, attitude_std: float) -> np.ndarray:
    """R (n_meas x n_meas): ``velocity_std`` (m/s) on each velocity row, ``attitude_std`` (rad)
    on each attitude row."""
    nv = lay.meas_velocity.stop
    return np.diag([velocity_std ** 2] * nv + [attitude_std ** 2] * (lay.n_meas - nv))


def system_matrix(lay: Layout, F12, flexure_beta_rfu=(1.0, 1.0, 1.0)) -> np.ndarray:
    """F (n x n): the core's ``F12`` (:func:`core_system_matrix`) and, for the flexure,
    ``d theta / dt = theta'``, ``d theta' / dt = -beta^2 theta - 2 beta theta'`` per axis
    (``flexure_beta_rfu``, rad/s); the other extra states are constants (mounting, lever arm)
    or a random walk (delay)."""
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
    6 sensor noises (``G12`` of :func:`core_noise_input`), then one white noise per flexure
    rate (PSD ``4 beta^3 sigma^2``, rad^2/s^3) and one for the delay's random walk (PSD
    ``delay_random_walk_s_rt_s^2``, s^2/s)."""
    driven, psd = [], []
    if lay.flexure_rate is not None:
        driven += list(range(lay.flexure_rate.start, lay.flexure_rate.stop))
        psd += flexure_psd(flexure_sigma_rfu, flexure_beta_rfu).tolist()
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


def flexure_psd(flexure_sigma_rfu, flexure_beta_rfu) -> np.ndarray:
    """PSD (3,) of the white noise driving each flexure rate, ``4 beta^3 sigma^2``
    (rad^2/s^3; sigma rad, beta rad/s per RFU axis)."""
    b = np.asarray(flexure_beta_rfu, dtype=float)
    s = np.asarray(flexure_sigma_rfu, dtype=float)
    return 4.0 * b ** 3 * s * s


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
        r = lay.flexure_rate.start
        beta = -0.5 * np.diag(F)[r:r + 3]                  # F[r, r] = -2 beta
        Phi[f, f], Qd[f, f] = kernels.flexure(np.ascontiguousarray(beta),
                                              np.ascontiguousarray(np.diag(Qc)[k12:k12 + 3]),
                                              float(T))
    return Phi, Qd


def measurement_matrix(lay: Layout, H12, C_ref, C_master=None, w_master_rad_s=None,
                       v_dot_ref_enu=None, omega_ref_enu=None) -> np.ndarray:
    """H (n_meas x n): the core's ``H12`` (from :func:`core_measurement` at ``C_ref``, the
    reference attitude of the slave body, RFU -> ENU) and the extra columns of the module
    docstring. Needed only for the blocks present: ``C_master`` (master RFU body -> ENU) and
    ``w_master_rad_s`` (master body rate, RFU) for the lever arm; ``v_dot_ref_enu`` (m/s^2)
    (``nav.strapdown.nav_rates`` of the slave) and ``omega_ref_enu`` (rad/s,
    :func:`nav_rate_of_body` of the master) of the reference for the delay."""
    rv, ra = lay.meas_velocity, lay.meas_attitude
    nv = rv.stop - rv.start
    H = np.zeros((lay.n_meas, lay.n))
    H[:, :em.N_STATES] = H12
    H1 = np.asarray(H12)[ra, lay.attitude]
    if lay.mounting is not None or lay.flexure_angle is not None:
        H_mount = -H1 @ np.asarray(C_ref, dtype=float)
        for s in (lay.mounting, lay.flexure_angle):
            if s is not None:
                H[ra, s] = H_mount
    if lay.delay is not None:
        i = lay.delay.start
        H[rv, i] = np.asarray(v_dot_ref_enu, dtype=float)[:nv]
        H[ra, i] = -H1 @ np.asarray(omega_ref_enu, dtype=float)
    if lay.lever_arm is not None:
        H[rv, lay.lever_arm] = (np.asarray(C_master, dtype=float)
                                @ skew(np.asarray(w_master_rad_s, dtype=float)))[:nv]
    return H


_ZERO3, _EYE3 = np.zeros(3), np.eye(3)


def scaled_measurement_matrix(lay: Layout, S, C_ref, attitude: str = "euler", C_master=None,
                              w_master_rad_s=None, v_dot_ref_enu=None, omega_ref_enu=None):
    """(H, H / S): :func:`measurement_matrix` on :func:`core_measurement_matrix` at ``C_ref``
    (same arguments) and in the filter's units (``S``: filter units per SI unit of each
    state), in one compiled call (:func:`.kernels.measurement_matrix`)."""
    em._check_mode(attitude)
    c = np.ascontiguousarray

    def start(s):
        return -1 if s is None else s.start

    lever, delay = lay.lever_arm is not None, lay.delay is not None
    return kernels.measurement_matrix(
        lay.full, attitude == "euler", c(C_ref, dtype=float),
        c(C_master, dtype=float) if lever else _EYE3,
        c(w_master_rad_s, dtype=float) if lever else _ZERO3,
        c(v_dot_ref_enu, dtype=float) if delay else _ZERO3,
        c(omega_ref_enu, dtype=float) if delay else _ZERO3, start(lay.mounting),
        start(lay.flexure_angle), start(lay.delay), start(lay.lever_arm), c(S, dtype=float))


def nav_rate_of_body(C_b_n, gyro_rad_s, lat: float, h: float, v_enu) -> np.ndarray:
    """Rotation rate (ENU, rad/s) of a body with rate ``gyro_rad_s`` (omega_ib^b, body axes of
    ``C_b_n``) relative to the ENU frame: ``C_b_n omega_ib^b - omega_in^n``."""
    return np.asarray(C_b_n, dtype=float) @ np.asarray(gyro_rad_s, dtype=float) - \
        earth.nav_rate_enu(lat, h, v_enu)


class ScaledDiscretisation:
    """Phi and Qd of :func:`discretise` for the model of :func:`core_system_matrix`,
    :func:`system_matrix`, :func:`core_noise_input` and :func:`noise`, in the filter's units
    ``S`` (filter units per SI unit of each state: ``Phi_ij S_i / S_j``, ``Qd_ij S_i S_j``),
    in one compiled call (:func:`.kernels.scaled_discrete_model`) into two arrays it owns and
    overwrites at every call (read them before the next)."""

    def __init__(self, lay: Layout, S):
        S = np.asarray(S, dtype=float)
        self.layout = lay
        self._S_phi = np.ascontiguousarray(S[:, None] / S[None, :])
        self._S_qd = np.ascontiguousarray(S[:, None] * S[None, :])
        self._Phi, self._Qd = np.empty((lay.n, lay.n)), np.empty((lay.n, lay.n))
        self._flex = -1 if lay.flexure_angle is None else lay.flexure_angle.start
        self._delay = -1 if lay.delay is None else lay.delay.start
        #: (sigma, beta, their flexure_psd) of the latest call.
        self._psd_of: tuple = (None, None, np.zeros(3))

    def __call__(self, lat: float, h: float, v_enu, f_enu, C_b_n, Qc12, flexure_sigma_rfu,
                 flexure_beta_rfu, delay_random_walk_s_rt_s: float, T: float):
        """(Phi, Qd) over the step ``T`` (s) at the arguments of :func:`core_system_matrix`,
        the sensor PSD ``Qc12`` (6x6) and the noise parameters of :func:`noise`."""
        sigma, beta, psd = self._psd_of
        if self._flex >= 0 and (sigma is not flexure_sigma_rfu or beta is not flexure_beta_rfu):
            sigma, beta = flexure_sigma_rfu, flexure_beta_rfu
            psd = flexure_psd(sigma, beta)
            self._psd_of = sigma, beta, psd
        c = np.ascontiguousarray
        kernels.scaled_discrete_model(
            self.layout.full, float(lat), float(h), c(v_enu, dtype=float),
            c(f_enu, dtype=float), c(C_b_n, dtype=float), c(Qc12, dtype=float), self._flex,
            c(beta if self._flex >= 0 else psd, dtype=float), psd, self._delay,
            float(delay_random_walk_s_rt_s) ** 2, float(T), self._S_phi, self._S_qd,
            self._Phi, self._Qd)
        return self._Phi, self._Qd

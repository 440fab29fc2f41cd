"""The one parameter table of the aligner: the live node, the offline commands, the YAML file
and the README all read it from here.

Every parameter has a name (fixed ones from the interface contract: ``filter``, ``xi``,
``align_duration_s``, ``lever_arm_m``, ``master_latency_s``), a default, a type, a range or a set
of choices, a one-line description with its unit, and whether it may change while running.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any


class ParameterError(ValueError):
    """A parameter value is refused; ``name`` is the parameter's name."""

    def __init__(self, name: str, message: str):
        super().__init__(f"parameter '{name}': {message}")
        self.name = name


@dataclass(frozen=True)
class Param:
    """One parameter: ``kind`` is 'float', 'int', 'bool', 'str' or 'float[3]'."""

    name: str
    default: Any
    kind: str
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()
    live: bool = False
    #: low/high are exclusive bounds instead of inclusive.
    open_low: bool = False

    def validate(self, value: Any) -> Any:
        """Return ``value`` converted to this parameter's type, or raise ParameterError."""
        if self.kind == "float[3]":
            try:
                seq = [float(v) for v in value]
            except (TypeError, ValueError):
                raise ParameterError(self.name, f"expected 3 numbers, got {value!r}") from None
            if len(seq) != 3:
                raise ParameterError(self.name, f"expected 3 numbers, got {len(seq)}")
            for v in seq:
                self._check_range(v)
            return seq
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise ParameterError(self.name, f"expected true or false, got {value!r}")
            return value
        if self.kind == "str":
            if not isinstance(value, str):
                raise ParameterError(self.name, f"expected a string, got {value!r}")
            if self.choices and value not in self.choices:
                raise ParameterError(self.name, f"{value!r} is not one of {', '.join(self.choices)}")
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(self.name, f"expected a number, got {value!r}")
        if self.kind == "int":
            if float(value) != int(value):
                raise ParameterError(self.name, f"expected an integer, got {value!r}")
            value = int(value)
        else:
            value = float(value)
        self._check_range(value)
        return value

    def _check_range(self, v: float) -> None:
        if not math.isfinite(v):
            raise ParameterError(self.name, f"must be finite, got {v}")
        if self.low is not None and (v <= self.low if self.open_low else v < self.low):
            op = ">" if self.open_low else ">="
            raise ParameterError(self.name, f"must be {op} {self.low}, got {v}")
        if self.high is not None and v > self.high:
            raise ParameterError(self.name, f"must be <= {self.high}, got {v}")

    @property
    def range_text(self) -> str:
        """Human-readable range for tables and descriptors."""
        if self.choices:
            return " | ".join(self.choices)
        if self.low is None and self.high is None:
            return ""
        lo = "-inf" if self.low is None else f"{self.low:g}"
        hi = "inf" if self.high is None else f"{self.high:g}"
        return f"{'(' if self.open_low else '['}{lo}, {hi}]"


PARAMETERS: tuple[Param, ...] = (
    # --- contract names -------------------------------------------------------------------
    Param("filter", "achinf", "str", "error filter: Kalman, fixed-xi H-infinity or adaptive "
          "compensation H-infinity", choices=("kf", "hinf", "achinf")),
    Param("xi", 1.89, "float", "fixed robustness factor xi of the 'hinf' filter", 0.0, 1e12,
          live=True, open_low=True),
    Param("align_duration_s", 0.0, "float", "seconds of alignment after which the estimates are "
          "applied once and the slave navigates free-inertially; 0 aligns continuously", 0.0, 1e7),
    Param("lever_arm_m", [0.0, 0.0, 0.0], "float[3]", "slave IMU position relative to the master "
          "IMU in the master body frame (FLU), m", -1000.0, 1000.0),
    Param("master_latency_s", 0.0, "float", "how much older the master data are than their "
          "stamps say, s", 0.0, 10.0),
    # --- adaptive H-infinity --------------------------------------------------------------
    Param("zeta", 1000.0, "float", "adaptation constant zeta of Eq. 52 (larger: xi larger, "
          "closer to Kalman; at 1000 the H-infinity term takes 1 % or less of the information "
          "of the widest state direction while the innovations are as expected, and acts when "
          "they grow tenfold or more)", 0.0, 1e12, live=True, open_low=True),
    Param("sigma", 1.0, "float", "gain coefficient sigma of the compensation, Eq. 47", 0.0, 1e6,
          live=True, open_low=True),
    Param("xi_min", 1e-6, "float", "lower bound of the adaptive xi (in the units L gives; "
          "a bound above sqrt(lambda_max) of Eq. 51, e.g. 0.5 with L = I on SI states, holds "
          "xi where the H-infinity term is negligible)", 0.0, 1e12, live=True, open_low=True),
    Param("xi_max", 1e3, "float", "upper bound of the adaptive xi", 0.0, 1e12, live=True,
          open_low=True),
    Param("compensation_exponent", 2.0, "float", "p in C_P = xi^-p P_z of Eq. 48 (the OCR lost "
          "the exponent)", 0.0, 10.0, live=True),
    Param("adapt_order", "adapt_first", "str", "adapt xi (Eqs. 51-52) before the positivity "
          "check of Eq. 43 (then the check fails only when a bound clips xi) or check with the "
          "previous xi first", choices=("adapt_first", "check_first")),
    Param("innovation_weight", "innovation", "str", "W of Eq. 52's Delta^T W Delta: "
          "innovation (S^-1, the normalised innovation square, chi^2 with m degrees of "
          "freedom when the filter is consistent), whitened (R^-1) or identity (the literal "
          "Delta^T Delta, SI units)", choices=("innovation", "whitened", "identity")),
    Param("noise_adaptation", "sage_husa", "str", "adaptive filter only: sage_husa "
          "estimates the diagonal of R from the innovations (fading memory, gated, floor at "
          "the nominal R); none uses the nominal R (the paper's filter)",
          choices=("sage_husa", "none")),
    Param("noise_memory_s", 10.0, "float", "fading memory of the noise estimate, s",
          0.0, 1e6, open_low=True),
    Param("noise_gate", 5.0, "float", "innovations beyond this many standard deviations "
          "count as this many in the noise estimate and in Eq. 52 with the innovation weight "
          "(outlier gate)", 0.0, 1e3, open_low=True),
    Param("noise_ceiling", 1e4, "float", "largest noise variance estimate as a multiple of "
          "the nominal one", 1.0, 1e12),
    Param("noise_colour", False, "bool", "inflate the noise estimate by the innovations' "
          "lag-one correlation rho to the white-equivalent variance, (1 + rho) / (1 - rho), "
          "rho <= 0.9"),
    Param("hinf_weighting", "identity", "str", "L of the H-infinity cost: identity on the SI "
          "states (the paper's L = I), navigation (identity on the 12 core states, 0 on the "
          "installation states), engineering (L = I on m, m/s, arcmin, mg, deg/h) or "
          "initial_std (states normalised by their initial standard deviations; position "
          "out of both) or sensor_std (only the sensor and installation states, normalised)",
          choices=("identity", "navigation", "engineering", "initial_std", "sensor_std")),
    # --- filter set-up --------------------------------------------------------------------
    Param("update_rate_hz", 10.0, "float", "measurement update rate, Hz (at most the slave rate)",
          0.01, 1000.0, live=True),
    Param("attitude_measurement", "euler", "str", "attitude residual: Euler angle differences "
          "(the paper's Eq. 18) or small-angle DCM (no Euler singularity)",
          choices=("euler", "dcm")),
    Param("correction", "feedback", "str", "feedback: estimates fed back into the slave "
          "navigation and IMU compensation at every update; open_loop: the slave runs "
          "uncorrected and the estimates are applied once at the end of alignment",
          choices=("feedback", "open_loop")),
    Param("velocity_noise_m_s", 0.05, "float", "standard deviation of the velocity match "
          "noise (master error, lever arm, flexure), m/s", 0.0, 100.0, live=True, open_low=True),
    Param("attitude_noise_deg", 0.01, "float", "standard deviation of the attitude match noise "
          "(master error, flexure, vibration), deg", 0.0, 90.0, live=True, open_low=True),
    Param("gyro_noise_deg_rt_h", 0.005, "float", "slave gyro angle random walk for the process "
          "noise, deg/sqrt(h)", 0.0, 1e3, live=True, open_low=True),
    Param("accel_noise_ug_rt_hz", 10.0, "float", "slave accelerometer velocity random walk for "
          "the process noise, ug/sqrt(Hz)", 0.0, 1e6, live=True, open_low=True),
    Param("noise_source", "messages", "str", "messages: R from the master's odometry (pose "
          "orientation, twist linear) and IMU rate covariances plus the installation noise, Q "
          "from the slave IMU covariances, each where the messages give them (else the "
          "parameters above); parameters: the parameters only", live=True,
          choices=("messages", "parameters")),
    Param("installation_velocity_noise_m_s", 0.0, "float", "standard deviation of the "
          "installation's own velocity match noise, the relative motion of the two IMUs that "
          "no state models (a lever arm that flexes, vibration), added to the master's "
          "velocity covariance from the messages and not reduced by master_averaging, m/s "
          "(0: a rigid lever arm; the mounting and, in full21, the flexure are states)",
          0.0, 100.0, live=True),
    Param("installation_attitude_noise_deg", 0.0, "float", "standard deviation of the "
          "installation's own attitude match noise, the relative rotation that no state "
          "models (vibration; flexure without flexure states), added to the master's attitude "
          "covariance from the messages and not reduced by master_averaging, deg",
          0.0, 90.0, live=True),
    Param("master_averaging", True, "bool", "match the mean of the residuals at every master "
          "sample within a filter epoch (the slave navigation read at each master stamp) with "
          "the master's covariances from the messages divided by their number: assumes the "
          "master's errors white from sample to sample (false for a master whose output "
          "errors are correlated; then one master read per epoch)", live=True),
    Param("init_position_std_m", 5.0, "float", "initial position error standard deviation, m",
          0.0, 1e6, open_low=True),
    Param("init_velocity_std_m_s", 0.1, "float", "initial velocity error standard deviation, "
          "m/s", 0.0, 1e3, open_low=True),
    Param("init_level_std_deg", 0.5, "float", "initial east/north misalignment standard "
          "deviation, deg", 0.0, 90.0, open_low=True),
    Param("init_yaw_std_deg", 1.0, "float", "initial up (yaw) misalignment standard deviation, "
          "deg", 0.0, 180.0, open_low=True),
    Param("init_accel_bias_std_mg", 0.2, "float", "initial accelerometer bias standard "
          "deviation, mg", 0.0, 1e3, open_low=True),
    Param("init_gyro_bias_std_deg_h", 2.0, "float", "initial gyro drift standard deviation, "
          "deg/h", 0.0, 1e5, open_low=True),
    Param("init_attitude_error_deg", [0.0, 0.0, 0.0], "float[3]", "deliberate error of the "
          "slave's initial attitude (misalignment phi, ENU, deg) for convergence tests and the "
          "paper's experiment; 0 in operation", -180.0, 180.0),
    Param("mounting_rpy_deg", [0.0, 0.0, 0.0], "float[3]", "known nominal rotation of the slave "
          "body relative to the master body (roll, pitch, yaw about the master FLU axes, deg)",
          -180.0, 180.0),
    Param("slave_imu_sampling", "instantaneous", "str", "what a slave/imu sample means: "
          "instantaneous (the value at the stamp, REP-145 drivers) or mean (the average over "
          "the interval ending at the stamp, increments / interval)",
          choices=("instantaneous", "mean")),
    Param("master_imu_sampling", "instantaneous", "str", "what a master/imu sample means "
          "(the rate of the lever-arm term): instantaneous or mean, as slave_imu_sampling",
          choices=("instantaneous", "mean")),
    # --- installation states beyond the paper (model/augmented.py) -------------------------
    Param("model", "auto", "str", "error model: the paper's 12 states (paper12); mount15 "
          "adds 3 mounting-misalignment angles (slave body axes); flex21 adds those and a "
          "wing-flexure "
          "angle and rate per axis (second-order Markov); full15: attitude, 3-axis velocity "
          "(vertical velocity matched), gyro drift, 3-axis accelerometer bias and mounting, no "
          "position states (the position follows the master while aligning); full21: full15 "
          "plus the flexure of flex21; auto (the default): a bank of the bank_models candidates "
          "side by side, weighted by their innovation likelihood (align/bank.py); every default "
          "candidate carries the mounting states, because a real mounting is known to about a "
          "degree only",
          choices=("paper12", "mount15", "flex21", "full15", "full21", "auto")),
    Param("bank_models", "full15,full21", "str", "model auto: the candidate models, "
          "comma-separated (at least two of paper12, mount15, flex21, full15, full21)"),
    Param("estimate_delay", False, "bool", "add a state for the master's time delay beyond "
          "master_latency_s, estimated online (1 state)"),
    Param("estimate_lever_arm", False, "bool", "add states for the error of lever_arm_m, for a "
          "roughly known lever arm (3 states)"),
    Param("init_mounting_std_deg", 1.0, "float", "initial mounting-misalignment standard "
          "deviation per axis (mount15, flex21, full15, full21), deg", 0.0, 30.0, open_low=True),
    Param("flexure_sigma_deg", [0.1, 0.05, 0.02], "float[3]", "flexure angle standard deviation "
          "per slave body axis (FLU x, y, z; flex21, full21), deg", 0.0, 10.0, live=True,
          open_low=True),
    Param("flexure_beta_rad_s", [1.0, 1.0, 1.0], "float[3]", "flexure bandwidth beta per slave "
          "body axis (FLU x, y, z; flex21, full21): theta'' + 2 beta theta' + beta^2 theta = w, "
          "rad/s",
          0.0, 100.0, live=True, open_low=True),
    Param("init_delay_std_ms", 50.0, "float", "initial standard deviation of the master delay "
          "beyond master_latency_s (estimate_delay), ms", 0.0, 1e4, open_low=True),
    Param("delay_random_walk_ms_rt_s", 0.1, "float", "random walk of the master delay "
          "(estimate_delay), ms/sqrt(s); 0: a constant", 0.0, 1e3, live=True),
    Param("init_lever_arm_std_m", 1.0, "float", "initial standard deviation of the lever-arm "
          "error per axis (estimate_lever_arm), m", 0.0, 100.0, open_low=True),
    # --- time and input handling ----------------------------------------------------------
    Param("master_timeout_s", 0.5, "float", "master data older than this (slave stamp minus "
          "latest master stamp) make the filter coast: state DEGRADED", 0.0, 60.0,
          live=True, open_low=True),
    Param("max_slave_gap_s", 0.1, "float", "slave IMU gaps up to this are bridged by one longer "
          "step; longer gaps restart the alignment from the master", 0.0, 60.0, live=True,
          open_low=True),
    Param("max_time_jump_back_s", 1.0, "float", "a stamp more than this before its stream's "
          "latest is a backwards time jump (looping bag, restarted /clock): once confirmed the "
          "alignment restarts cleanly; nearer ones are rejected as out of order, s", 0.0, 1e9,
          live=True),
    Param("reset_on_time_jump", False, "bool", "treat any backwards stamp as a time jump, not "
          "only those beyond max_time_jump_back_s (as robot_localization's reset_on_time_jump)",
          live=True),
    Param("time_jump_confirm_s", 0.01, "float", "a time jump (back beyond "
          "max_time_jump_back_s, or ahead beyond the stream's gap limit max_slave_gap_s / "
          "master_timeout_s) is confirmed once consecutive samples beyond it, in order among "
          "themselves, span this; they are rejected until then, so a single bad stamp is only "
          "rejected (0: the first sample confirms), s", 0.0, 60.0, live=True),
    Param("master_clock_offset_s", 0.0, "float", "known fixed offset of the master clock: "
          "master stamp minus slave stamp of the same instant, subtracted from the master "
          "stamps, s", -1e6, 1e6),
    Param("max_clock_offset_s", 1.0, "float", "a master sample stamped further than this from "
          "the latest slave stamp when it arrives means a clock offset (or data that late): "
          "the master is not used (WAITING / DEGRADED with the reason) until they agree, s",
          0.0, 1e6, live=True, open_low=True),
    # --- plausibility of the inputs -------------------------------------------------------
    Param("max_gyro_rate_rad_s", 35.0, "float", "IMU samples (slave and master) with a larger "
          "angular rate magnitude are rejected as implausible, rad/s", 0.0, 1e4, live=True,
          open_low=True),
    Param("max_specific_force_m_s2", 500.0, "float", "IMU samples (slave and master) with a "
          "larger specific force magnitude are rejected as implausible, m/s^2", 0.0, 1e5,
          live=True, open_low=True),
    Param("max_master_speed_m_s", 1000.0, "float", "master samples with a larger speed are "
          "rejected as implausible, m/s", 0.0, 1e5, live=True, open_low=True),
    Param("max_master_height_m", 1e5, "float", "master samples with a larger height magnitude "
          "(above or below the WGS-84 ellipsoid) are rejected as implausible, m", 0.0, 1e7,
          live=True, open_low=True),
    Param("frame_check_window_s", 1.0, "float", "window of the gravity-direction check: a mean "
          "specific force pointing down in ENU (gravity on -z: NED/FRD data labelled ENU/FLU) "
          "refuses the master (from master/imu) or fails the alignment (slave); 0 disables, s",
          0.0, 60.0, live=True),
    # --- filter health --------------------------------------------------------------------
    Param("divergence_nis", 1000.0, "float", "mean normalised innovation squared per "
          "measurement over divergence_window_s above which the filter has diverged: FAILED, "
          "restart from the master (about 1 for a consistent Kalman filter); 0 disables",
          0.0, 1e12, live=True),
    Param("divergence_window_s", 10.0, "float", "window of the divergence test, s", 0.0,
          3600.0, live=True, open_low=True),
    Param("max_positivity_failure_s", 20.0, "float", "condition (33)/(43) failing "
          "(compensation or fallback) on every update for this long means the H-infinity "
          "filter has failed: FAILED, restart from the master; 0 disables, s", 0.0, 1e6,
          live=True),
    Param("max_covariance_asymmetry", 1e-6, "float", "largest asymmetry of P (max abs(P - "
          "P^T)) relative to its largest variance before the filter has failed: FAILED, restart "
          "from the master", 0.0, 1.0, live=True, open_low=True),
    # --- convergence criterion ------------------------------------------------------------
    Param("aligned_level_std_arcmin", 0.5, "float", "ALIGNED needs the east and north "
          "misalignment standard deviations below this, arcmin", 0.0, 1e4, live=True,
          open_low=True),
    Param("aligned_yaw_std_arcmin", 3.0, "float", "ALIGNED needs the up misalignment standard "
          "deviation below this, arcmin", 0.0, 1e4, live=True, open_low=True),
    Param("aligned_gyro_std_deg_h", 0.15, "float", "ALIGNED needs every gyro drift standard "
          "deviation below this, deg/h", 0.0, 1e5, live=True, open_low=True),
    Param("aligned_hold_s", 5.0, "float", "the criteria must hold this long before ALIGNED, s",
          0.0, 1e4, live=True),
)

_BY_NAME = {p.name: p for p in PARAMETERS}


def param(name: str) -> Param:
    """The parameter of that name (KeyError naming it otherwise)."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise ParameterError(name, "unknown parameter") from None


def defaults() -> dict[str, Any]:
    """All parameters at their defaults (fresh copies of lists)."""
    return {p.name: (list(p.default) if isinstance(p.default, list) else p.default)
            for p in PARAMETERS}


def validate(values: dict[str, Any], base: dict[str, Any] | None = None) -> dict[str, Any]:
    """Merge ``values`` over ``base`` (defaults if None), validate each and their consistency.

    Unknown names and bad values raise ParameterError naming the parameter."""
    out = dict(defaults() if base is None else base)
    for name, value in values.items():
        out[name] = param(name).validate(value)
    if out["xi_min"] > out["xi_max"]:
        raise ParameterError("xi_min", f"must not exceed xi_max ({out['xi_min']} > "
                             f"{out['xi_max']})")
    if out["model"] == "auto":
        bank_candidates(out)
        if out["estimate_delay"]:
            raise ParameterError("estimate_delay", "cannot be combined with model auto (the "
                                 "candidates would read the master at different times)")
    return out


def bank_candidates(p: dict[str, Any]) -> list[str]:
    """The candidate models of ``model: auto`` (``bank_models``), checked: at least two,
    distinct, each a single model."""
    names = [n.strip() for n in p["bank_models"].split(",") if n.strip()]
    single = [c for c in param("model").choices if c != "auto"]
    for n in names:
        if n not in single:
            raise ParameterError("bank_models", f"{n!r} is not one of {', '.join(single)}")
    if len(names) < 2 or len(set(names)) != len(names):
        raise ParameterError("bank_models", f"needs at least two distinct models, got "
                             f"{p['bank_models']!r}")
    return names

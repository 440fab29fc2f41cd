"""The numbers the paper publishes for its aerial experiment (Section 5), with their source.

Methods are keyed by the names the experiment uses: ``"Kalman-CP"``, ``"H-inf-CP"`` and
``"AC-H-inf-CP"``. All results are from one real Y-7 flight per group (32 deg N, 119 deg E):
234 s of transfer alignment, then 600 s of pure inertial navigation of the slave.
Values read from figures are approximate (the figure's curve at the end of alignment).
"""
from __future__ import annotations

METHODS = ("Kalman-CP", "H-inf-CP", "AC-H-inf-CP")

#: Section 5.1: sensor errors and timing of the experiment.
SETTINGS = {
    "latitude_deg": 32.0,
    "longitude_deg": 119.0,
    "imu_rate_hz": 200.0,
    "strapdown_period_s": 0.005,
    "master_gyro_drift_deg_h": 0.02,
    "master_accel_bias_mg": 0.05,
    "slave_gyro_drift_deg_h": 1.2,
    "slave_accel_bias_mg": 0.1,
    "align_duration_s": 234.0,
    "free_inertial_duration_s": 600.0,
    "hinf_xi": 1.89,
    "speed_m_s": 50.0,
}

#: Table 1: velocity errors (m/s) after 10 min of pure inertial navigation, group 1
#: (curves in Figs. 13-15): east, north, total. The totals are up to 2 % above the norm of the
#: rounded components (e.g. H-inf: hypot(1.11, 1.93) = 2.23, printed 2.26).
TABLE1_VELOCITY_M_S = {
    "Kalman-CP": {"east": -2.17, "north": 2.58, "total": 3.38},
    "H-inf-CP": {"east": -1.11, "north": 1.93, "total": 2.26},
    "AC-H-inf-CP": {"east": -0.24, "north": 1.46, "total": 1.51},
}

#: Table 2: position errors (m) after 10 min of pure inertial navigation, group 1
#: (curves in Figs. 16-18): east, north, total.
TABLE2_POSITION_M = {
    "Kalman-CP": {"east": 673.12, "north": 531.41, "total": 857.62},
    "H-inf-CP": {"east": 433.85, "north": 362.93, "total": 565.38},
    "AC-H-inf-CP": {"east": 226.07, "north": 231.56, "total": 323.69},
}

#: Table 3 (and the histogram of Fig. 19): position error (m) after 10 min of pure inertial
#: navigation in each of the seven groups (group 1 first).
TABLE3_POSITION_M = {
    "Kalman-CP": (857.62, 798.60, 1084.35, 509.24, 1413.57, 917.93, 716.32),
    "H-inf-CP": (565.38, 419.71, 792.53, 311.57, 1005.36, 549.29, 492.64),
    "AC-H-inf-CP": (323.69, 210.35, 382.31, 143.69, 416.38, 277.64, 217.56),
}

#: Fig. 7: range of the adaptive robustness factor xi during the 234 s alignment (read off the
#: axis: the curve moves between about 0 and 90).
FIG7_XI_RANGE = (0.0, 90.0)

#: Figs. 8-10: misalignment estimates (deg, east, north, up) at the end of alignment, read from
#: the text for the AC-H-inf-CP curve; the text also gives the Kalman and H-inf curves' values
#: where it names them (Kalman: east 0.1, north -0.12 at 234 s; H-inf: east 0.025).
FIG8_10_MISALIGNMENT_DEG = {
    "AC-H-inf-CP": (0.05, -0.1, -0.55),
    "Kalman-CP": (0.1, -0.12, None),
    "H-inf-CP": (0.025, None, None),
}

#: Fig. 11: AC-H-inf-CP gyro constant drift estimates (deg/h, x, y, z) at the end of alignment.
FIG11_GYRO_DRIFT_DEG_H = (1.5, 1.2, -0.1)

#: Fig. 12: AC-H-inf-CP accelerometer constant bias estimates (mg, x, y) at the end of alignment.
FIG12_ACCEL_BIAS_MG = (0.12, 0.06)

#: Section 5.2 text: reductions (%) of the AC-H-inf-CP errors relative to (Kalman-CP, H-inf-CP),
#: group 1 (they follow from Tables 1 and 2).
REDUCTION_PERCENT = {
    "north_velocity": (43.41, 24.35),
    "velocity": (55.33, 33.19),
    "north_position": (56.43, 36.20),
    "position": (62.26, 42.75),
}

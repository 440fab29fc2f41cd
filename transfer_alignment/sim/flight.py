"""The records of a simulated flight (sim/scenario.py ``simulate``): the slave IMU, the master's
navigation solution and IMU as a consumer receives them, and the truth; ``Flight.events``
replays them in stamp order."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np

from transfer_alignment.align.types import ImuSample, MasterNavSample
from transfer_alignment.nav.track import NavTrack
from transfer_alignment.sim import imu


@dataclass
class SlaveImu:
    """The slave IMU as a consumer receives it: stamps ``t`` (N,) s, samples ``gyro_flu``
    (N, 3) rad/s and ``accel_flu`` (N, 3) m/s^2 (FLU; averages over the interval ending at the
    stamp or the values at it, as the scenario's ``imu.slave.output`` says)."""

    t: np.ndarray
    gyro_flu: np.ndarray
    accel_flu: np.ndarray


@dataclass
class MasterData(NavTrack):
    """The master's navigation solution (valid at ``t``) and its IMU at the navigation rate
    (``gyro_flu``, ``accel_flu`` (M, 3), averages over the interval ending at ``t`` or the
    values at ``t``, as ``imu.master.output`` says), published
    ``latency_s`` late: the consumer sees them stamped ``stamp = t + latency_s``."""

    gyro_flu: np.ndarray = None
    accel_flu: np.ndarray = None
    latency_s: float = 0.0

    @property
    def stamp(self) -> np.ndarray:
        """The stamps the consumer receives, s."""
        return self.t + self.latency_s


@dataclass
class Truth(NavTrack):
    """What really happened (FLU body axes, ENU, SI units).

    The slave at its IMU stamps ``t``: ``q_flu_enu``, ``v_enu``, ``lat``, ``lon``, ``h``; the
    master at its navigation stamps: ``master`` (times of validity). The slave's and master's
    ``SensorErrors`` (constants, scale factors, noise densities); the mounting
    (``mounting_rpy_rad``, roll, pitch, yaw about the master FLU axes, applied Z-Y-X as the
    aligner's ``mounting_rpy_deg``; ``C_mount_flu`` slave body -> master body, without
    flexure and vibration); ``lever_arm_m`` (master body FLU); ``master_latency_s``;
    ``align_duration_s``; and at the slave stamps the time-varying parts, None when absent:
    ``gyro_markov_flu`` (rad/s), ``flexure_flu``, ``vibration_flu`` (rotation vectors, rad);
    what the slave's and master's IMU samples are (``slave_imu_output``,
    ``master_imu_output``: sim/imu.py OUTPUTS).
    """

    master: NavTrack
    slave_errors: imu.SensorErrors
    master_errors: imu.SensorErrors
    mounting_rpy_rad: np.ndarray
    C_mount_flu: np.ndarray
    lever_arm_m: np.ndarray
    master_latency_s: float
    align_duration_s: float
    gyro_markov_flu: np.ndarray | None
    flexure_flu: np.ndarray | None
    vibration_flu: np.ndarray | None
    slave_imu_output: str = "mean"
    master_imu_output: str = "mean"

    @property
    def gyro_bias_flu(self) -> np.ndarray:
        """The slave gyro constant drift, rad/s, FLU."""
        return self.slave_errors.gyro_bias

    @property
    def accel_bias_flu(self) -> np.ndarray:
        """The slave accelerometer constant bias, m/s^2, FLU."""
        return self.slave_errors.accel_bias


@dataclass
class Flight:
    """One simulated flight: the validated ``scenario``, its ``seed`` and ``group``, the slave
    IMU, the master data and the truth."""

    scenario: dict
    seed: int
    group: int
    slave: SlaveImu
    master: MasterData
    truth: Truth

    def events(self) -> Iterator[tuple[str, float, object]]:
        """Every sample as a consumer receives it, in stamp order: ``("slave_imu", stamp,
        ImuSample)``, ``("master_nav", stamp, MasterNavSample)``, ``("master_imu", stamp,
        ImuSample)``, master stamps shifted by the latency; at equal stamps master_imu, then
        master_nav, then slave_imu."""
        s, m = self.slave, self.master
        ms = m.stamp
        stamps = np.concatenate([ms, ms, s.t])
        kinds = np.concatenate([np.zeros(len(ms), int), np.ones(len(ms), int),
                                np.full(len(s.t), 2)])
        index = np.concatenate([np.arange(len(ms)), np.arange(len(ms)), np.arange(len(s.t))])
        order = np.lexsort((kinds, stamps))
        for k, i, st in zip(kinds[order].tolist(), index[order].tolist(),
                            stamps[order].tolist()):
            if k == 2:
                yield "slave_imu", st, ImuSample(st, s.gyro_flu[i], s.accel_flu[i])
            elif k == 1:
                yield "master_nav", st, MasterNavSample(st, m.q_flu_enu[i], m.v_enu[i],
                                                        float(m.lat[i]), float(m.lon[i]),
                                                        float(m.h[i]))
            else:
                yield "master_imu", st, ImuSample(st, m.gyro_flu[i], m.accel_flu[i])

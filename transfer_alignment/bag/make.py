"""A simulated flight as a rosbag2 of the contract's input topics, with its truth beside it.

``make_bag`` writes, in the bag directory:

- the bag: ``/slave/imu`` and ``/master/imu`` (sensor_msgs/Imu, FLU, no orientation, the white
  noise of the scenario's sensors as rate and specific-force covariances), ``/master/odometry``
  (nav_msgs/Odometry: ENU pose about the first master position, body-frame twist with the master
  IMU's rate) and ``/master/fix`` (sensor_msgs/NavSatFix, same stamps), built with the
  ros/convert.py builders in the frames the intake expects by default; stamps are the
  simulation's times plus ``start_time_s`` (exact in ns), log time = stamp;
- ``truth.npz`` (:data:`TRUTH_FILE`): the slave's true attitude, velocity and position at its
  IMU stamps (in the bag's time base), its true constant biases, the installation, and the
  scenario (JSON);
- ``params.yaml`` (:data:`PARAMS_FILE`): the aligner's params file with the installation the
  scenario declares (lever arm, nominal mounting, master latency) and its alignment duration,
  for ``align-bag --params-file`` and the live node alike.
"""
from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from transfer_alignment.nav.track import NavTrack

from .io import BagError, BagWriter, prepare_output

#: Truth sidecar and params file inside a bag directory written by make_bag.
TRUTH_FILE = "truth.npz"
PARAMS_FILE = "params.yaml"
#: Default start of the stamps: 2020-07-07 00:00:00 UTC (Unix time, s).
DEFAULT_START_TIME_S = 1_594_080_000
NS_PER_S = 1_000_000_000
_TRUTH_ARRAYS = ("t", "q_flu_enu", "v_enu", "lat", "lon", "h", "gyro_bias_flu",
                 "accel_bias_flu", "lever_arm_m", "mounting_rpy_rad")
#: The truth arrays of one row per slave stamp.
_TRUTH_SAMPLES = ("t", "q_flu_enu", "v_enu", "lat", "lon", "h")

INPUT_TYPES = {
    "slave/imu": "sensor_msgs/msg/Imu",
    "master/odometry": "nav_msgs/msg/Odometry",
    "master/fix": "sensor_msgs/msg/NavSatFix",
    "master/imu": "sensor_msgs/msg/Imu",
}


@dataclass
class BagTruth(NavTrack):
    """The truth sidecar of a simulated bag (FLU body, ENU, SI units), shaped like the
    simulator's Truth for eval.metrics: the slave at its stamps ``t`` (N,) s (bag time
    base; nav/track.py NavTrack); constant ``gyro_bias_flu``
    (rad/s) and ``accel_bias_flu`` (m/s^2); ``lever_arm_m``, ``mounting_rpy_rad``,
    ``master_latency_s``, ``align_duration_s``; the ``scenario`` mapping, ``seed`` and
    ``start_time_ns``; what the IMU samples are (``slave_imu_output``, ``master_imu_output``,
    from the scenario)."""

    gyro_bias_flu: np.ndarray
    accel_bias_flu: np.ndarray
    lever_arm_m: np.ndarray
    mounting_rpy_rad: np.ndarray
    master_latency_s: float
    align_duration_s: float
    scenario: dict
    seed: int
    start_time_ns: int

    @property
    def slave_imu_output(self) -> str:
        """What the slave IMU samples are (sim/imu.py OUTPUTS; mean for scenarios before the
        option)."""
        return self.scenario["imu"]["slave"].get("output", "mean")

    @property
    def master_imu_output(self) -> str:
        """What the master IMU samples are, as :attr:`slave_imu_output`."""
        return self.scenario["imu"]["master"].get("output", "mean")


def bag_seconds(start_ns: int, t_s) -> np.ndarray:
    """Simulation times (s) -> the float seconds of their bag stamps, exactly as the intake reads
    them (``sec + nanosec * 1e-9`` of the integer-ns stamp)."""
    ns = start_ns + np.round(np.asarray(t_s, dtype=float) * NS_PER_S).astype(np.int64)
    sec, nsec = np.divmod(ns, NS_PER_S)
    return sec.astype(float) + nsec.astype(float) * 1e-9


def save_truth(path: Path, flight, start_ns: int) -> BagTruth:
    """Write the truth sidecar of ``flight`` with stamps offset by ``start_ns``."""
    tr = flight.truth
    truth = BagTruth(
        t=bag_seconds(start_ns, tr.t), q_flu_enu=np.asarray(tr.q_flu_enu),
        v_enu=np.asarray(tr.v_enu), lat=np.asarray(tr.lat), lon=np.asarray(tr.lon),
        h=np.asarray(tr.h), gyro_bias_flu=np.asarray(tr.gyro_bias_flu),
        accel_bias_flu=np.asarray(tr.accel_bias_flu), lever_arm_m=np.asarray(tr.lever_arm_m),
        mounting_rpy_rad=np.asarray(tr.mounting_rpy_rad),
        master_latency_s=float(tr.master_latency_s), align_duration_s=float(tr.align_duration_s),
        scenario=flight.scenario, seed=int(flight.seed), start_time_ns=int(start_ns))
    np.savez_compressed(path, **{k: getattr(truth, k) for k in _TRUTH_ARRAYS},
                        master_latency_s=truth.master_latency_s,
                        align_duration_s=truth.align_duration_s,
                        scenario_json=json.dumps(flight.scenario), seed=truth.seed,
                        start_time_ns=truth.start_time_ns)
    return truth


def load_truth(path: str | Path, at_s=None) -> BagTruth:
    """A truth sidecar (``truth.npz``); ValueError for a file that is not one.  With ``at_s``
    (epoch stamps, s, bag time base) only the samples eval.metrics compares those epochs with,
    so that the truth of a long flight is never held whole (one array at a time is read)."""
    from transfer_alignment.eval.metrics import truth_indices

    try:
        with np.load(path, allow_pickle=False) as z:
            keep = None if at_s is None else np.unique(truth_indices(z["t"], at_s))

            def array(k):
                if keep is None or k not in _TRUTH_SAMPLES:
                    return np.asarray(z[k])
                return _rows(z, k, keep)

            return BagTruth(**{k: array(k) for k in _TRUTH_ARRAYS},
                            master_latency_s=float(z["master_latency_s"]),
                            align_duration_s=float(z["align_duration_s"]),
                            scenario=json.loads(str(z["scenario_json"])), seed=int(z["seed"]),
                            start_time_ns=int(z["start_time_ns"]))
    except KeyError as err:
        raise ValueError(f"{path}: not a truth file of make-bag (no {err})") from None
    except OSError:
        raise
    except Exception as err:  # noqa: BLE001 - not an npz archive at all
        raise ValueError(f"{path}: not a truth file of make-bag ({err})") from None


def _rows(npz, key: str, keep: np.ndarray, block: int = 65536) -> np.ndarray:
    """Rows ``keep`` (sorted, unique) of array ``key`` of the open ``npz``, read and
    decompressed ``block`` rows at a time: the whole array is never in memory (a 3600 s,
    200 Hz attitude is 23 MB)."""
    fmt = np.lib.format
    with npz.zip.open(key + ".npy") as f:
        version = fmt.read_magic(f)
        shape, fortran, dtype = (fmt.read_array_header_1_0(f) if version == (1, 0)
                                 else fmt.read_array_header_2_0(f))
        if fortran or dtype.hasobject or not shape:
            return np.asarray(npz[key])[keep]
        row_shape = shape[1:]
        row_bytes = dtype.itemsize * int(np.prod(row_shape, dtype=np.int64))
        out = np.empty((len(keep), *row_shape), dtype)
        done = 0
        for start in range(0, shape[0], block):
            rows = min(block, shape[0] - start)
            stop = int(np.searchsorted(keep, start + rows))
            data = f.read(rows * row_bytes)
            if stop > done:
                chunk = np.frombuffer(data, dtype).reshape(rows, *row_shape)
                out[done:stop] = chunk[keep[done:stop] - start]
                done = stop
        return out


def truth_path(bag: str | Path) -> Path | None:
    """The truth sidecar inside a bag directory, None if there is none."""
    p = Path(bag) / TRUTH_FILE
    return p if p.is_file() else None


def _covariance(density: float, rate_hz: float) -> list[float] | None:
    """Per-sample variance (diagonal 3x3, row-major) of white noise of ``density`` (unit /
    sqrt(Hz)) averaged over one sample interval; None (unknown) for no noise."""
    if density <= 0.0:
        return None
    var = density * density * rate_hz
    return [var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, var]


def make_bag(scenario, seed: int | None, output: str | Path, storage: str = "mcap",
             start_time_s: float = DEFAULT_START_TIME_S, overwrite: bool = False,
             progress: bool = False) -> tuple[Path, BagTruth, int]:
    """Simulate ``scenario`` (name, path or mapping) with ``seed`` (None: the scenario's) and
    write it to the bag ``output`` with its truth and params file (module docstring).
    Returns (the bag path, the truth, the number of messages)."""
    from transfer_alignment.align.types import NavSolution
    from transfer_alignment.ros import convert as C
    from transfer_alignment.ros.node_params import INTAKE_PARAMETERS
    from transfer_alignment.ros.qos import sensor_publisher_qos
    from transfer_alignment.sim import load_scenario, simulate

    out = prepare_output(output, overwrite)
    try:
        sc = load_scenario(scenario)
    except (OSError, ValueError) as err:
        raise BagError(str(err)) from None
    flight = simulate(sc, seed=seed)
    frames = {p.name: p.default for p in INTAKE_PARAMETERS}
    world, master, slave = frames["world_frame"], frames["master_frame"], frames["slave_frame"]
    rates, tr = sc["rates"], flight.truth
    slave_cov = (_covariance(tr.slave_errors.gyro_arw, rates["slave_imu_hz"]),
                 _covariance(tr.slave_errors.accel_vrw, rates["slave_imu_hz"]))
    master_cov = (_covariance(tr.master_errors.gyro_arw, rates["master_nav_hz"]),
                  _covariance(tr.master_errors.accel_vrw, rates["master_nav_hz"]))
    start_ns = int(round(start_time_s * NS_PER_S))
    m = flight.master
    origin = (float(m.lat[0]), float(m.lon[0]), float(m.h[0]))

    events = flight.events()
    if progress:
        from tqdm import tqdm

        events = tqdm(events, total=len(flight.slave.t) + 2 * len(m.t), unit="msg",
                      unit_scale=True, desc="writing", file=sys.stderr, mininterval=0.5)
    qos = sensor_publisher_qos()
    with BagWriter(out, storage) as bag:
        conn = {topic: bag.add_topic("/" + topic, msgtype, qos)
                for topic, msgtype in INPUT_TYPES.items()}
        gyro_master = np.zeros(3)
        for kind, t, sample in events:
            ns = start_ns + round(t * NS_PER_S)
            stamp = C.stamp_from_ns(ns)
            if kind == "slave_imu":
                msgs = [("slave/imu", C.imu_to_msg(sample, slave, gyro_covariance=slave_cov[0],
                                                   accel_covariance=slave_cov[1]))]
            elif kind == "master_imu":
                gyro_master = sample.gyro_flu
                msgs = [("master/imu", C.imu_to_msg(sample, master, gyro_covariance=master_cov[0],
                                                    accel_covariance=master_cov[1]))]
            else:
                nav = NavSolution(t, sample.q_flu_enu, sample.v_enu, sample.lat, sample.lon,
                                  sample.h, gyro_master)
                msgs = [("master/odometry", C.odometry_from_nav(nav, world, master, origin)),
                        ("master/fix", C.fix_from_nav(nav, master))]
            for topic, msg in msgs:
                msg.header.stamp = stamp
                bag.write(conn[topic], ns, msg)
        count = bag.count
        bag.set_custom_data("transfer_alignment.scenario", str(sc["name"]))
        bag.set_custom_data("transfer_alignment.seed", str(flight.seed))
    truth = save_truth(out / TRUTH_FILE, flight, start_ns)
    write_params(out, truth)
    return out, truth, count


def write_params(bag: Path, truth: BagTruth) -> Path:
    """The params file of a simulated bag (module docstring) from its truth: every parameter
    of the table, the installation and alignment duration from the flight."""
    from transfer_alignment.eval.run import installation_params
    from transfer_alignment.ros.parameters import params_file_text

    name = truth.scenario.get("name", "custom")
    header = (f"# The installation of the simulated flight in this bag (scenario '{name}', "
              f"seed {truth.seed}), written by make-bag:\n"
              f"#   transfer-alignment align-bag {bag} --output {bag}_aligned "
              f"--params-file {bag / PARAMS_FILE}\n")
    path = bag / PARAMS_FILE
    path.write_text(header + params_file_text(installation_params(truth)))
    return path

"""Run the aligner on a simulated flight and report its estimates against the truth."""
from __future__ import annotations

import math
import sys
from typing import Iterator

import numpy as np

from transfer_alignment.align import params as P
from transfer_alignment.align.aligner import Aligner
from transfer_alignment.align.types import AlignmentOutput, AlignmentState
from transfer_alignment.overrides import load_yaml

from . import metrics

DEG_H = math.pi / 180.0 / 3600.0
ARCMIN = math.pi / 180.0 / 60.0
MG = 9.80665e-3


def load_params(params_file: str | None, overrides: dict) -> dict:
    """Aligner parameters: defaults, then a ROS params file (``/**: ros__parameters:`` or
    ``<node>: ros__parameters:`` or a flat mapping), then ``overrides``; validated."""
    values: dict = {}
    if params_file:
        with open(params_file, encoding="utf-8") as f:
            doc = load_yaml(f) or {}
        for section in doc.values() if all(isinstance(v, dict) for v in doc.values()) else [doc]:
            values.update(section.get("ros__parameters", section))
        names = {p.name for p in P.PARAMETERS}
        values = {k: v for k, v in values.items() if k in names}
    values.update(overrides)
    return P.validate(values)


def installation_params(truth) -> dict:
    """What a calibrated installation knows of a simulated flight, as aligner parameters:
    lever arm, nominal mounting, master latency and what its IMU samples are."""
    return {"lever_arm_m": np.asarray(truth.lever_arm_m, float).tolist(),
            "slave_imu_sampling": truth.slave_imu_output,
            "master_imu_sampling": truth.master_imu_output,
            "mounting_rpy_deg": np.degrees(truth.mounting_rpy_rad).tolist(),
            "master_latency_s": float(truth.master_latency_s),
            "align_duration_s": float(truth.align_duration_s)}


def flight_events(flight) -> Iterator[tuple[str, object]]:
    """A simulated flight as the aligner's input events, in the order a consumer receives them."""
    for kind, _, sample in flight.events():
        yield kind, sample


def align_flight(flight, params: dict, progress: bool = False) -> list[AlignmentOutput]:
    """All outputs of the aligner over a simulated flight."""
    aligner = Aligner(params)
    events = flight_events(flight)
    if progress:
        from tqdm import tqdm

        n = len(flight.slave.t) + len(flight.master.t) * 2
        events = tqdm(events, total=n, unit="msg", unit_scale=True, desc="aligning",
                      file=sys.stderr, mininterval=0.5)
    return aligner.run(events)


def estimate_table(outputs: list[AlignmentOutput], flight) -> str:
    """Final estimates, their standard deviations and the simulated truth, as a text table."""
    final = outputs[-1]
    truth = flight.truth
    errors = metrics.run_errors(outputs, truth)
    rows = [("quantity", "estimate", "1-sigma", "truth", "error")]
    for i, ax in enumerate("xyz"):
        rows.append((f"gyro bias {ax} (deg/h)", final.gyro_bias_flu[i] / DEG_H,
                     final.gyro_bias_std_flu[i] / DEG_H, truth.gyro_bias_flu[i] / DEG_H,
                     errors.gyro_bias_flu[-1, i] / DEG_H))
    for i, ax in enumerate("xy"):
        rows.append((f"accel bias {ax} (mg)", final.accel_bias_flu[i] / MG,
                     final.accel_bias_std_flu[i] / MG, truth.accel_bias_flu[i] / MG,
                     errors.accel_bias_flu[-1, i] / MG))
    for i, ax in enumerate(("east", "north", "up")):
        rows.append((f"attitude error {ax} (arcmin)", math.nan, final.phi_std[i] / ARCMIN,
                     0.0, errors.attitude_enu[-1, i] / ARCMIN))
    w = max(len(r[0]) for r in rows) + 2
    lines = [f"{rows[0][0]:<{w}}{rows[0][1]:>11}{rows[0][2]:>10}{rows[0][3]:>10}{rows[0][4]:>10}"]
    for name, est, sd, tru, err in rows[1:]:
        e = "" if math.isnan(est) else f"{est:11.4f}"
        lines.append(f"{name:<{w}}{e:>11}{sd:10.4f}{tru:10.4f}{err:10.4f}")
    t_aligned = metrics.first_time_in_state(outputs, AlignmentState.ALIGNED)
    t0 = outputs[0].t
    lines.append(f"state {final.state.value} at t = {final.t - t0:.1f} s; ALIGNED after "
                 + ("never" if t_aligned is None else f"{t_aligned - t0:.1f} s")
                 + f"; xi = {final.xi:.3g}")
    return "\n".join(lines)


def simulate_and_align(scenario: str, seed: int | None, params: dict,
                       overrides: dict | None = None) -> int:
    """Simulate ``scenario``, align it offline with ``params`` (the installation's lever arm,
    mounting and latency taken from the simulation unless in ``overrides``) and print the
    comparison."""
    overrides = overrides or {}
    from transfer_alignment.sim import load_scenario, simulate

    sc = load_scenario(scenario)
    print(f"simulating '{scenario}' ...", file=sys.stderr)
    flight = simulate(sc, seed=seed)
    params = P.validate({**installation_params(flight.truth), **overrides}, base=params)
    outputs = align_flight(flight, params, progress=True)
    if not outputs:
        print("error: the aligner produced no output (no master data?)", file=sys.stderr)
        return 1
    print(f"filter {params['filter']}, {len(outputs)} epochs, "
          f"{flight.slave.t[-1] - flight.slave.t[0]:.0f} s of slave data")
    print(estimate_table(outputs, flight))
    return 0

"""The aligner against a simulated truth on the short paper-like flight (60 s alignment, 40 s
free inertial): accuracy of every filter, the lever-arm and latency compensation, feedback and
open loop, and the paper's 12-state limits made visible."""
import math

import numpy as np
import pytest

from transfer_alignment.align.types import AlignmentState
from transfer_alignment.eval import metrics, run
from transfer_alignment.sim import load_scenario, simulate

DEG_H = math.pi / 180 / 3600
ARCMIN = math.pi / 180 / 60
MG = 9.80665e-3


def _flight(**changes):
    sc = load_scenario("short")
    for key, value in changes.items():
        if isinstance(value, dict):
            sc[key].update(value)
        else:
            sc[key] = value
    return simulate(sc, group=1)


@pytest.fixture(scope="module")
def truth_master_flight():
    """Exact master reference: what the aligner can reach when the master is perfect."""
    return _flight(master_nav="truth")


def _align(flight, **params):
    p = run.installation_params(flight.truth)
    p.update(params)
    outputs = run.align_flight(flight, run.load_params(None, p))
    errors = metrics.run_errors(outputs, flight.truth)
    return outputs, errors, errors.at(flight.slave.t[0] + flight.truth.align_duration_s)


@pytest.mark.parametrize("filter_name", ["kf", "hinf", "achinf"])
def test_every_filter_aligns_a_manoeuvring_flight_to_its_truth(truth_master_flight, filter_name):
    outputs, e, k = _align(truth_master_flight, filter=filter_name)
    # After 60 s: attitude to 0.1 arcmin, gyro drift to 0.2 deg/h (the 1-sigma is ~0.1 deg/h),
    # horizontal accelerometer bias to 0.02 mg, at 3 sigma of the filter's own standard deviation.
    assert np.abs(e.attitude_enu[k]).max() < 0.1 * ARCMIN
    assert np.abs(e.gyro_bias_flu[k]).max() < 0.2 * DEG_H
    assert np.abs(e.gyro_bias_flu[k]).max() < 3 * outputs[k].gyro_bias_std_flu.max()
    assert np.abs(e.accel_bias_flu[k, :2]).max() < 0.02 * MG
    assert metrics.first_time_in_state(outputs, AlignmentState.ALIGNED) is not None
    assert outputs[-1].state == AlignmentState.FREE_INERTIAL


def test_estimates_improve_on_the_initial_errors_by_orders_of_magnitude(truth_master_flight):
    # The paper's model: without mounting states, attitude matching observes the initial error
    # directly and most of it goes at the first update.
    outputs, e, k = _align(truth_master_flight, model="paper12",
                           init_attitude_error_deg=[0.05, -0.1, -0.55])
    assert np.degrees(outputs[0].phi_enu[2]) < -0.3
    assert np.abs(e.attitude_enu[k]).max() < 0.1 * ARCMIN
    np.testing.assert_allclose(np.degrees(outputs[k].phi_enu), [0.05, -0.1, -0.55], atol=0.01)


def test_lever_arm_compensation_is_needed_and_works(truth_master_flight):
    _, with_arm, k = _align(truth_master_flight)
    _, without, _ = _align(truth_master_flight, lever_arm_m=[0.0, 0.0, 0.0])
    # 6 m of lever arm ignored: the omega x r velocity (up to ~1 m/s in roll manoeuvres) is
    # read as accelerometer bias.
    assert np.abs(without.accel_bias_flu[k, :2]).max() > 0.2 * MG
    assert np.abs(with_arm.accel_bias_flu[k, :2]).max() < 0.02 * MG


def test_master_latency_compensation():
    flight = _flight(master_nav="truth", complex={"enabled": True, "master_latency_s": 0.05,
                                                  "vibration": {"rate_per_s": 0.0}})
    # the nominal R (no noise adaptation): an adapted R would partly absorb the ignored delay
    _, comp, k = _align(flight, noise_adaptation="none")
    _, ignored, _ = _align(flight, master_latency_s=0.0, noise_adaptation="none")
    assert flight.truth.master_latency_s == 0.05
    # 50 ms of unmodelled delay in a turn: yaw rate x delay shows up as attitude error.
    assert np.abs(comp.attitude_enu[k]).max() < 0.5 * np.abs(ignored.attitude_enu[k]).max()


def test_open_loop_and_feedback_reach_the_same_corrected_solution(truth_master_flight):
    _, fb, k = _align(truth_master_flight, correction="feedback")
    _, ol, _ = _align(truth_master_flight, correction="open_loop")
    assert np.abs(ol.attitude_enu[k]).max() < 0.1 * ARCMIN
    np.testing.assert_allclose(ol.gyro_bias_flu[k] / DEG_H, fb.gyro_bias_flu[k] / DEG_H, atol=0.05)


def test_free_inertial_error_after_alignment_is_near_the_oracle(truth_master_flight):
    _, e, _ = _align(truth_master_flight)
    t_free = truth_master_flight.slave.t[0] + 60.0
    fi = metrics.free_inertial_errors(e, t_free, 39.0)
    # 39 s free inertial: a 0.1 arcmin tilt and 0.01 mg leave a few decimetres.
    assert fi.position < 2.0 and fi.velocity < 0.1


def test_a_realistic_master_passes_its_own_errors_on(truth_master_flight):
    """The slave inherits the master's tilt (the levelled master is off by bias / g, about
    0.17 arcmin for 0.05 mg): velocity plus attitude matching cannot see the master's errors."""
    flight = _flight()
    _, real, k = _align(flight)
    _, ideal, _ = _align(truth_master_flight)
    assert np.abs(real.attitude_enu[k, :2]).max() > 2 * np.abs(ideal.attitude_enu[k, :2]).max()
    assert np.abs(real.attitude_enu[k, :2]).max() < 0.5 * ARCMIN

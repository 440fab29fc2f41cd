"""IMU sample timing end to end: simulated flights whose IMUs give interval means or instantaneous
values, aligned with each declaration (``slave_imu_sampling``, ``master_imu_sampling``); the
right one aligns equally well either way, the wrong one is measurably worse, and the verdict
names it."""
from __future__ import annotations

import math
import re

import numpy as np
import pytest

from transfer_alignment.align import params as P
from transfer_alignment.align.verdict import VerdictMonitor
from transfer_alignment.eval import metrics, run
from transfer_alignment.sim import load_scenario, simulate
from transfer_alignment.sim.scenario import error_free

ARCMIN = math.pi / 180 / 60
DEG_H = math.pi / 180 / 3600


def _flight(output: str):
    sc = load_scenario("short")
    sc["master_nav"] = "truth"   # an exact master: only the slave's timing is in question
    sc["imu"]["slave"]["output"] = sc["imu"]["master"]["output"] = output
    return simulate(sc, group=1)


@pytest.fixture(scope="module")
def flights():
    return {out: _flight(out) for out in ("mean", "instantaneous")}


def _lead_ms(advice: str) -> float:
    """The slave's lead over the master (ms) the advice reports, 0 without a timing advice."""
    m = re.search(r"slave rates (lead|lag) the master's by ([0-9.]+) ms", advice)
    return 0.0 if m is None else float(m.group(2)) * (1.0 if m.group(1) == "lead" else -1.0)


def _align(flight, slave: str, master: str, **params):
    p = run.installation_params(flight.truth)
    p.update(slave_imu_sampling=slave, master_imu_sampling=master, **params)
    outputs = run.align_flight(flight, run.load_params(None, p))
    e = metrics.run_errors(outputs, flight.truth)
    k = e.at(flight.slave.t[0] + flight.truth.align_duration_s)
    return outputs[k], float(np.abs(e.attitude_enu[k]).max()), float(
        np.abs(e.gyro_bias_flu[k]).max())


def test_the_default_reads_imu_samples_as_instantaneous_and_the_simulator_declares_its_own():
    assert P.defaults()["slave_imu_sampling"] == P.defaults()["master_imu_sampling"] == \
        "instantaneous"
    mean = load_scenario("short")
    assert mean["imu"]["slave"]["output"] == "mean"
    truth = simulate(dict(mean, duration_s=2.0, align_duration_s=1.0), group=1).truth
    assert run.installation_params(truth)["slave_imu_sampling"] == "mean"
    assert run.installation_params(truth)["master_imu_sampling"] == "mean"


def test_the_simulator_makes_instantaneous_samples_the_values_at_the_stamps():
    """The same 10 s both ways: without errors the mean over each interval is the trapezoid of
    the instantaneous samples at its ends (rms, to dt^2 w'' / 12), which the instantaneous
    sample itself is not (half a sample away); with errors both carry the same ones."""
    def slave(output, errors):
        sc = load_scenario("short")
        sc = sc if errors else error_free(sc)
        sc.update(duration_s=10.0, align_duration_s=5.0)
        sc["imu"]["slave"]["output"] = output
        return simulate(sc, group=1).slave

    m, i = slave("mean", False), slave("instantaneous", False)
    np.testing.assert_array_equal(m.t, i.t)
    for a, b in ((m.gyro_flu, i.gyro_flu), (m.accel_flu, i.accel_flu)):
        shift = np.sqrt(np.mean((b[1:] - a[1:]) ** 2))
        assert shift > 1e-5
        assert np.sqrt(np.mean((0.5 * (b[:-1] + b[1:]) - a[1:]) ** 2)) < 0.05 * shift
    mn, iN = slave("mean", True), slave("instantaneous", True)
    np.testing.assert_allclose(iN.gyro_flu - mn.gyro_flu, i.gyro_flu - m.gyro_flu, atol=1e-9)
    np.testing.assert_allclose(iN.accel_flu - mn.accel_flu, i.accel_flu - m.accel_flu,
                               atol=1e-6)


@pytest.mark.parametrize("output", ["mean", "instantaneous"])
def test_each_declared_convention_aligns_its_flight_to_the_same_accuracy(flights, output):
    _, att, gyro = _align(flights[output], output, output)
    _, att_ref, gyro_ref = _align(flights["mean"], "mean", "mean")
    assert att < 0.1 * ARCMIN and gyro < 0.2 * DEG_H
    assert abs(att - att_ref) < 0.01 * ARCMIN and abs(gyro - gyro_ref) < 0.01 * DEG_H


@pytest.mark.parametrize("output,wrong", [("instantaneous", "mean"), ("mean", "instantaneous")])
def test_the_wrong_slave_declaration_costs_the_half_sample_shift_and_the_verdict_names_it(
        flights, output, wrong):
    # The paper's model (no mounting states to absorb part of the shift).
    out_right, att_right, gyro_right = _align(flights[output], output, output, model="paper12")
    out_wrong, att_wrong, gyro_wrong = _align(flights[output], wrong, output, model="paper12")
    # Half a sample (2.5 ms) at turn rates of 0.2 rad/s is 0.5e-3 rad: the filter turns it into
    # attitude and drift errors an order of magnitude beyond the right reading's.
    assert att_wrong > 0.3 * ARCMIN and att_wrong > 10 * att_right
    assert gyro_wrong > 0.3 * DEG_H and gyro_wrong > 3 * gyro_right
    assert "slave_imu_sampling" not in out_right.advice
    looks = "instantaneous" if output == "instantaneous" else "like interval means"
    assert f"slave IMU samples look {looks}: set slave_imu_sampling to {output}" in \
        out_wrong.advice
    assert out_wrong.advice.count("master_imu_sampling") == 0
    assert _lead_ms(out_wrong.advice) == pytest.approx(2.5 if output == "instantaneous"
                                                       else -2.5, abs=0.6)
    assert _lead_ms(out_right.advice) == 0.0


def test_the_verdict_names_a_wrong_master_declaration(flights):
    """Instantaneous master rates read as means are placed half a master sample (10 ms) early:
    the slave seems to lag by that, which is the master's shift, not the slave's."""
    out, _, _ = _align(flights["instantaneous"], "instantaneous", "mean")
    assert ("master IMU samples look instantaneous: set master_imu_sampling to instantaneous"
            in out.advice)
    assert "set slave_imu_sampling" not in out.advice
    assert _lead_ms(out.advice) == pytest.approx(-10.0, abs=2.0)


@pytest.mark.parametrize("slave,master,lead_ms,expected", [
    ("mean", "mean", 2.5, "set slave_imu_sampling to instantaneous"),
    ("instantaneous", "mean", -2.5, "set slave_imu_sampling to mean"),
    ("instantaneous", "mean", -10.0, "set master_imu_sampling to instantaneous"),
    ("instantaneous", "instantaneous", 10.0, "set master_imu_sampling to mean"),
    ("mean", "mean", -7.5, "set slave_imu_sampling to instantaneous; master IMU samples look "
     "instantaneous: set master_imu_sampling to instantaneous"),
    ("instantaneous", "instantaneous", 40.0, "check the IMU stamps"),
    ("instantaneous", "instantaneous", 0.3, None),
])
def test_the_verdict_attributes_a_measured_lead_to_the_declaration_that_explains_it(
        slave, master, lead_ms, expected):
    """Synthetic epochs: the slave's rate minus the master's is lead x the master's rate change,
    plus noise that averages out of the median; 5 ms slave and 20 ms master samples."""
    rng = np.random.default_rng(1)
    monitor = VerdictMonitor()
    params = dict(P.defaults(), slave_imu_sampling=slave, master_imu_sampling=master)
    for k in range(400):
        w_dot = rng.normal(0.0, 0.1, 3)
        monitor.add_rates(lead_ms * 1e-3 * w_dot + rng.normal(0.0, 1e-5, 3), w_dot, 0.005, 0.02)
    advice = monitor.verdict(0.01, 0.01, 0.01, params).advice
    if expected is None:
        assert "slave rates" not in advice
    else:
        assert expected in advice
        assert _lead_ms(advice) == pytest.approx(lead_ms, abs=0.2)

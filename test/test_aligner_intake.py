"""The aligner's intake and state machine on a synthetic stationary vehicle (no simulator):
time order, interleaving, staleness, gaps, bad samples, reset and live parameters."""
import math

import numpy as np
import pytest

from transfer_alignment.align import params as P
from transfer_alignment.align.aligner import Aligner
from transfer_alignment.align.types import AlignmentState, ImuSample, MasterNavSample
from transfer_alignment.nav import attitude as att
from transfer_alignment.nav import earth

LAT, LON, H = math.radians(32.0), math.radians(119.0), 100.0
DEG_H = math.pi / 180 / 3600
C_FLU = att.dcm_flu_from_rfu(att.dcm_from_euler(0.02, -0.01, math.radians(30.0)))
Q_FLU = att.quat_from_dcm(C_FLU)
GYRO_BIAS_FLU = np.array([1.2, -0.8, 0.5]) * DEG_H
ACCEL_BIAS_FLU = np.array([1e-3, -0.5e-3, 0.0])


def stationary_events(duration_s, slave_hz=200.0, master_every=4, t0=100.0):
    """Slave IMU at rest (true rates plus constant biases) and the master's perfect solution."""
    gyro = C_FLU.T @ earth.earth_rate_enu(LAT) + GYRO_BIAS_FLU
    accel = C_FLU.T @ np.array([0.0, 0.0, earth.gravity(LAT, H)]) + ACCEL_BIAS_FLU
    slave, master = [], []
    for k in range(int(duration_s * slave_hz)):
        t = t0 + k / slave_hz
        slave.append(("slave_imu", ImuSample(t, tuple(gyro), tuple(accel))))
        if k % master_every == 0:
            master.append(("master_nav", MasterNavSample(t, Q_FLU, np.zeros(3), LAT, LON, H)))
    return slave, master


def merged(slave, master):
    return sorted(slave + master, key=lambda e: e[1].t)


def test_stationary_alignment_estimates_the_biases_and_reaches_aligned():
    slave, master = stationary_events(60.0)
    outs = Aligner({"filter": "kf", "model": "paper12"}).run(merged(slave, master))
    final = outs[-1]
    assert final.state == AlignmentState.ALIGNED
    # Attitude matching makes every gyro drift observable at rest, velocity matching the
    # horizontal accelerometer biases (attitude known from the master).
    np.testing.assert_allclose(final.gyro_bias_flu / DEG_H, GYRO_BIAS_FLU / DEG_H, atol=0.1)
    np.testing.assert_allclose(final.accel_bias_flu[:2], ACCEL_BIAS_FLU[:2], atol=2e-5)
    assert len(outs) == pytest.approx(60 * 10, abs=2)


def test_the_default_model_never_says_aligned_while_the_mounting_cannot_be_separated():
    """A stationary vehicle: no heading change and no acceleration, so the mounting states of
    the default bank cannot be told apart from the misalignment; the status stays ALIGNING and
    the advice names the missing manoeuvres."""
    slave, master = stationary_events(60.0)
    outs = Aligner().run(merged(slave, master))
    assert outs and all(o.state != AlignmentState.ALIGNED for o in outs)
    assert "heading change" in outs[-1].advice and "horizontal acceleration" in outs[-1].advice


def _delayed(slave, master, delay_s):
    """Arrival order when every master sample reaches the aligner ``delay_s`` late."""
    out, mi = [], 0
    for e in slave:
        while mi < len(master) and master[mi][1].t <= e[1].t - delay_s:
            out.append(master[mi])
            mi += 1
        out.append(e)
    return out + master[mi:]


def test_estimates_do_not_depend_on_how_the_streams_interleave():
    """Within the buffer limits (master later than the slave by less than master_timeout_s)
    the outputs are bit-identical whatever the arrival order."""
    slave, master = stationary_events(20.0)
    by_time = Aligner().run(merged(slave, master))
    for other in (Aligner().run(_delayed(slave, master, 0.03)),
                  Aligner().run(_delayed(slave, master, 0.4)),
                  Aligner().run(_delayed(master, slave, 0.2))):
        assert len(other) == len(by_time)
        for a, b in zip(by_time, other):
            assert a.t == b.t and a.state == b.state
            np.testing.assert_array_equal(a.phi_enu, b.phi_enu)
            np.testing.assert_array_equal(a.gyro_bias_flu, b.gyro_bias_flu)


def test_the_lever_arm_rate_does_not_depend_on_when_the_master_imu_arrives():
    """With a lever arm, the velocity reference takes the master's body rate (w x r): the rate
    sample of the epoch's stamp, so the outputs are bit-identical whether master/imu comes
    before the navigation of the same stamp, after it, or 30 ms late."""
    slave, master = stationary_events(12.0)
    specific_force = tuple(C_FLU.T @ np.array([0.0, 0.0, earth.gravity(LAT, H)]))
    imu = [("master_imu", ImuSample(m.t, (0.02 * math.sin(3.0 * m.t), 0.01, -0.03 *
                                          math.cos(2.0 * m.t)), specific_force))
           for _, m in master]
    params = {"lever_arm_m": [1.5, -6.0, 0.3]}
    nav_first = Aligner(params).run(merged(slave, master + imu))
    imu_first = Aligner(params).run(merged(slave, imu + master))
    imu_late = Aligner(params).run(_delayed(merged(slave, master), imu, 0.03))
    without = Aligner(params).run(merged(slave, master))
    assert len(nav_first) == len(imu_first) == len(imu_late) > 100
    for a, b, c in zip(nav_first, imu_first, imu_late):
        assert a.t == b.t == c.t
        for name in ("phi_enu", "gyro_bias_flu", "innovation"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
            np.testing.assert_array_equal(getattr(a, name), getattr(c, name))
    # ... and the master's rate is used: without it the velocity innovation differs.
    assert not np.array_equal(nav_first[-1].innovation, without[-1].innovation)


def test_stale_master_degrades_then_recovers():
    slave, master = stationary_events(30.0)
    master = [m for m in master if not 110.0 < m[1].t < 115.0]
    outs = Aligner({"master_timeout_s": 0.5}).run(merged(slave, master))
    states = {o.state for o in outs if 111.0 < o.t < 114.5}
    assert states == {AlignmentState.DEGRADED}
    assert "stale" in next(o.reason for o in outs if o.state == AlignmentState.DEGRADED)
    assert outs[-1].state in (AlignmentState.ALIGNING, AlignmentState.ALIGNED)


def test_duplicate_out_of_order_and_nonfinite_samples_are_rejected_and_counted():
    slave, master = stationary_events(5.0)
    al = Aligner()
    for e in merged(slave, master)[:400]:
        (al.add_slave_imu if e[0] == "slave_imu" else al.add_master_nav)(e[1])
    t_last = slave[len([e for e in merged(slave, master)[:400] if e[0] == "slave_imu"]) - 1][1].t
    al.add_slave_imu(ImuSample(t_last, (0.0, 0.0, 0.0), (0.0, 0.0, 9.8)))
    al.add_slave_imu(ImuSample(t_last - 1.0, (0.0, 0.0, 0.0), (0.0, 0.0, 9.8)))
    al.add_slave_imu(ImuSample(t_last + 0.005, (math.nan, 0.0, 0.0), (0.0, 0.0, 9.8)))
    al.add_master_nav(MasterNavSample(t_last + 0.01, Q_FLU, np.array([math.inf, 0, 0]),
                                      LAT, LON, H))
    assert al.counters["slave_imu_rejected"] == 3
    assert al.counters["master_nav_rejected"] == 1
    assert "non-finite" in al.last_rejection


def test_long_slave_gap_restarts_from_the_master_short_gap_is_bridged():
    slave, master = stationary_events(20.0)
    short = [e for e in slave if not 105.0 < e[1].t < 105.05]
    al = Aligner({"max_slave_gap_s": 0.1})
    al.run(merged(short, master))
    assert al.counters.get("slave_gaps_restarted", 0) == 0
    long_gap = [e for e in slave if not 105.0 < e[1].t < 106.0]
    al = Aligner({"max_slave_gap_s": 0.1})
    al.run(merged(long_gap, master))
    assert al.counters["slave_gaps_restarted"] == 1
    assert al.counters["initialisations"] == 2


def test_free_inertial_after_align_duration_and_estimates_frozen():
    slave, master = stationary_events(30.0)
    outs = Aligner({"align_duration_s": 20.0}).run(merged(slave, master))
    free = [o for o in outs if o.state == AlignmentState.FREE_INERTIAL]
    assert free and abs(free[0].t - 120.0) < 0.2
    np.testing.assert_array_equal(free[0].gyro_bias_flu, free[-1].gyro_bias_flu)


def test_open_loop_and_feedback_agree_on_a_stationary_vehicle():
    slave, master = stationary_events(30.0)
    fb = Aligner({"correction": "feedback", "filter": "kf", "model": "paper12"}).run(merged(slave, master))[-1]
    ol = Aligner({"correction": "open_loop", "filter": "kf", "model": "paper12"}).run(merged(slave, master))[-1]
    np.testing.assert_allclose(ol.gyro_bias_flu / DEG_H, fb.gyro_bias_flu / DEG_H, atol=0.05)
    # phi differs by design (open loop: the free-running slave drifts with the uncompensated
    # biases); the corrected solutions both match the truth.
    for out in (fb, ol):
        err = att.misalignment(att.dcm_from_quat(out.nav.q_flu_enu), C_FLU)
        assert np.abs(err).max() < 2e-5
        assert np.abs(out.nav.v_enu[:2]).max() < 0.01


def test_initial_attitude_error_is_estimated_as_the_misalignment():
    slave, master = stationary_events(20.0)
    phi0_deg = [0.05, -0.1, -0.55]
    out = Aligner({"init_attitude_error_deg": phi0_deg, "model": "paper12"}).run(merged(slave, master))[-1]
    # The slave started at expm(-[phi0 x]) C; the filter's total correction must undo it
    # (plus the small drift-induced rotation of the first seconds).
    np.testing.assert_allclose(np.degrees(out.phi_enu), phi0_deg, atol=0.01)


def test_reset_restarts_and_waits_for_the_next_sample():
    slave, master = stationary_events(5.0)
    al = Aligner()
    al.run(merged(slave, master))
    al.reset()
    assert al.state == AlignmentState.WAITING and al.counters["resets"] == 1


def test_live_parameter_change_accepted_and_structural_one_refused():
    al = Aligner()
    al.set_params({"zeta": 10.0, "velocity_noise_m_s": 0.2})
    assert al.params["zeta"] == 10.0
    with pytest.raises(P.ParameterError, match="filter"):
        al.set_params({"filter": "kf"})
    with pytest.raises(P.ParameterError, match="xi_min"):
        al.set_params({"xi_min": 1e6})


def test_bad_parameter_refused_at_construction_naming_it():
    with pytest.raises(P.ParameterError, match="update_rate_hz"):
        Aligner({"update_rate_hz": -1.0})

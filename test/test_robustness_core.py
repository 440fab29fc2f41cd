"""Robustness of the aligner itself (no ROS): every bad input, time fault, clock and frame
mismatch and filter failure has a defined behaviour and a counter with its latest occurrence.

The oracle of the input checks is the run without the bad input: a refused sample leaves no
trace, so the outputs are bit-identical. Time and clock faults are checked against a fresh
aligner on the same data; filter failures against what a healthy filter never does."""
import math

import numpy as np
import pytest

from test_aligner_intake import C_FLU, H, LAT, LON, Q_FLU, merged, stationary_events
from transfer_alignment.align import params as P
from transfer_alignment.align.aligner import Aligner
from transfer_alignment.align.types import AlignmentState, ImuSample, MasterNavSample
from transfer_alignment.eval import run
from transfer_alignment.nav import earth
from transfer_alignment.sim import load_scenario, simulate

NAN, INF = math.nan, math.inf
G = earth.gravity(LAT, H)
MASTER_GYRO_FLU = tuple(C_FLU.T @ earth.earth_rate_enu(LAT))
MASTER_ACCEL_FLU = tuple(C_FLU.T @ np.array([0.0, 0.0, G]))
REST_GYRO, REST_ACCEL = (0.0, 0.0, 1e-5), (0.0, 0.0, 9.8)


def rest(duration_s, t0=100.0, master_imu=True, master_frd=False):
    """The stationary vehicle of test_aligner_intake with the master IMU beside the master
    navigation (its specific force FRD when ``master_frd``: a driver's NED/FRD data)."""
    slave, master = stationary_events(duration_s, t0=t0)
    imu = []
    if master_imu:
        g, a = MASTER_GYRO_FLU, MASTER_ACCEL_FLU
        if master_frd:
            g, a = (g[0], -g[1], -g[2]), (a[0], -a[1], -a[2])
        imu = [("master_imu", ImuSample(m.t, g, a)) for _, m in master]
    return merged(slave, master + imu)


def feed(aligner, events):
    """Events into the aligner without the final flush; the outputs."""
    outs = []
    for kind, sample in events:
        if kind == "slave_imu":
            outs += aligner.add_slave_imu(sample)
        elif kind == "master_nav":
            outs += aligner.add_master_nav(sample)
        else:
            outs += aligner.add_master_imu(sample)
    return outs


def assert_same_outputs(a, b):
    assert len(a) == len(b) and a
    for x, y in zip(a, b):
        assert x.t == y.t and x.state == y.state and x.reason == y.reason
        for name in ("phi_enu", "gyro_bias_flu", "accel_bias_flu", "phi_std", "innovation"):
            np.testing.assert_array_equal(getattr(x, name), getattr(y, name))
        np.testing.assert_array_equal(x.nav.v_enu, y.nav.v_enu)
        assert (x.nav.lat, x.nav.lon, x.nav.h) == (y.nav.lat, y.nav.lon, y.nav.h)


def all_finite(out):
    nav = out.nav
    values = np.concatenate([out.phi_enu, out.gyro_bias_flu, out.accel_bias_flu, out.phi_std,
                             out.gyro_bias_std_flu, out.accel_bias_std_flu, out.innovation,
                             nav.q_flu_enu, nav.v_enu, nav.gyro_flu, [nav.lat, nav.lon, nav.h]])
    return bool(np.isfinite(values).all()) and not math.isnan(out.xi)


@pytest.fixture(scope="module")
def clean():
    """12 s at rest and the outputs of a run without faults."""
    events = rest(12.0)
    return events, Aligner().run(events)


# ------------------------------------------------------------------ bad samples
def _slave(t, g=REST_GYRO, a=REST_ACCEL):
    return "slave_imu", ImuSample(t, g, a)


def _master(t, q=Q_FLU, v=(0.0, 0.0, 0.0), lat=LAT, lon=LON, h=H):
    return "master_nav", MasterNavSample(t, q, v, lat, lon, h)


def _master_imu(t, g=MASTER_GYRO_FLU, a=MASTER_ACCEL_FLU):
    return "master_imu", ImuSample(t, g, a)


#: (category, bad sample as a function of the stamp of its stream's latest sample).
BAD_SLAVE = [
    ("non_finite", lambda t: _slave(t + 1e-3, g=(NAN, 0.0, 0.0))),
    ("non_finite", lambda t: _slave(t + 1e-3, a=(0.0, INF, 9.8))),
    ("non_finite", lambda t: _slave(t + 1e-3, a=(0.0, 0.0, -INF))),
    ("non_finite", lambda t: _slave(NAN)),
    ("non_finite", lambda t: _slave(INF)),
    ("bad_size", lambda t: _slave(t + 1e-3, g=(0.0, 0.0))),
    ("bad_size", lambda t: _slave(t + 1e-3, a=(0.0, 0.0, 9.8, 0.0))),
    ("bad_size", lambda t: _slave(t + 1e-3, g=None)),
    ("bad_size", lambda t: _slave(t + 1e-3, a="abc")),
    ("bad_size", lambda t: _slave("soon")),
    ("implausible", lambda t: _slave(t + 1e-3, g=(40.0, 0.0, 0.0))),
    ("implausible", lambda t: _slave(t + 1e-3, a=(0.0, 0.0, 600.0))),
    ("duplicate", lambda t: _slave(t)),
    ("out_of_order", lambda t: _slave(t - 0.5)),
    ("zero_stamp", lambda t: _slave(0.0)),
    ("time_jump", lambda t: _slave(t + 1e6)),
    ("time_jump", lambda t: _slave(t - 1e4)),
]
BAD_MASTER = [
    ("non_finite", lambda t: _master(t + 1e-3, q=(NAN, 0.0, 0.0, 1.0))),
    ("non_finite", lambda t: _master(t + 1e-3, v=(0.0, INF, 0.0))),
    ("non_finite", lambda t: _master(t + 1e-3, lat=NAN)),
    ("non_finite", lambda t: _master(t + 1e-3, h=-INF)),
    ("non_finite", lambda t: _master(NAN)),
    ("bad_size", lambda t: _master(t + 1e-3, q=(0.0, 0.0, 1.0))),
    ("bad_size", lambda t: _master(t + 1e-3, v=(0.0, 0.0))),
    ("bad_size", lambda t: _master(t + 1e-3, lon=None)),
    ("quaternion", lambda t: _master(t + 1e-3, q=(0.0, 0.0, 0.0, 0.9))),
    ("quaternion", lambda t: _master(t + 1e-3, q=(0.0, 0.0, 0.0, 0.0))),
    ("implausible", lambda t: _master(t + 1e-3, v=(2000.0, 0.0, 0.0))),
    ("implausible", lambda t: _master(t + 1e-3, h=2e5)),
    ("implausible", lambda t: _master(t + 1e-3, lat=2.0)),
    ("implausible", lambda t: _master(t + 1e-3, lon=-4.0)),
    ("duplicate", lambda t: _master(t, v=(5.0, 0.0, 0.0))),
    ("out_of_order", lambda t: _master(t - 0.5)),
    ("zero_stamp", lambda t: _master(0.0)),
    ("time_jump", lambda t: _master(t + 1e6)),
    ("time_jump", lambda t: _master(t - 1e4)),
]
BAD_MASTER_IMU = [
    ("non_finite", lambda t: _master_imu(t + 1e-3, g=(0.0, NAN, 0.0))),
    ("non_finite", lambda t: _master_imu(t + 1e-3, a=(INF, 0.0, 9.8))),
    ("bad_size", lambda t: _master_imu(t + 1e-3, a=(9.8,))),
    ("implausible", lambda t: _master_imu(t + 1e-3, g=(0.0, 0.0, -100.0))),
    ("duplicate", lambda t: _master_imu(t)),
    ("out_of_order", lambda t: _master_imu(t - 0.5)),
    ("zero_stamp", lambda t: _master_imu(0.0)),
    ("time_jump", lambda t: _master_imu(t + 1e6)),
]
BAD = ([("slave_imu", c, f) for c, f in BAD_SLAVE] + [("master_nav", c, f) for c, f in BAD_MASTER]
       + [("master_imu", c, f) for c, f in BAD_MASTER_IMU])


@pytest.mark.parametrize("stream, category, bad", BAD,
                         ids=[f"{s}-{c}-{i}" for i, (s, c, _) in enumerate(BAD)])
def test_a_refused_sample_is_counted_and_leaves_no_trace(clean, stream, category, bad):
    events, reference = clean
    k = len(events) // 2
    latest = next(e[1].t for e in reversed(events[:k]) if e[0] == stream)
    al = Aligner()
    outs = al.run(events[:k] + [bad(latest)] + events[k:])
    assert al.counters[f"{stream}_rejected"] == 1
    assert al.counters[f"{stream}_rejected_{category}"] == 1
    assert al.last[f"{stream}_rejected_last"].startswith(category)
    assert al.last_rejection.startswith(stream)
    assert_same_outputs(outs, reference)


def test_absurd_magnitudes_follow_their_parameters(clean):
    events, _ = clean
    k = len(events) // 2
    latest = next(e[1].t for e in reversed(events[:k]) if e[0] == "slave_imu")
    spin = _slave(latest + 1e-3, g=(40.0, 0.0, 0.0))
    al = Aligner({"max_gyro_rate_rad_s": 50.0})
    feed(al, events[:k] + [spin])
    assert al.counters.get("slave_imu_rejected", 0) == 0
    al.set_params({"max_gyro_rate_rad_s": 30.0})
    feed(al, [_slave(latest + 2e-3, g=(40.0, 0.0, 0.0))])
    assert al.counters["slave_imu_rejected_implausible"] == 1
    assert "40 rad/s" in al.last["slave_imu_rejected_last"]


def _as(kind, sample, convert):
    """``sample`` with its vectors (and, for ``float``, its scalars) converted."""
    if kind == "master_nav":
        q, v = convert(sample.q_flu_enu), convert(sample.v_enu)
        if convert is _floats:
            return sample._replace(t=float(sample.t), q_flu_enu=q, v_enu=v,
                                   lat=float(sample.lat), lon=float(sample.lon),
                                   h=float(sample.h))
        return sample._replace(q_flu_enu=q, v_enu=v)
    g, a = convert(sample.gyro_flu), convert(sample.accel_flu)
    return sample._replace(t=float(sample.t), gyro_flu=g, accel_flu=a)


def _floats(v):
    return tuple(float(x) for x in v)


def test_python_float_tuples_and_arrays_give_the_same_alignment(clean):
    """The guards pass tuples of Python floats (the intake's) through untouched and convert
    anything else: both give the outputs of the samples as the tests build them."""
    events, reference = clean
    for convert in (_floats, np.array):
        assert_same_outputs(Aligner().run([(k, _as(k, s, convert)) for k, s in events]),
                            reference)


# ------------------------------------------------------------------ time jumps
def test_a_looping_recording_restarts_once_and_then_aligns_like_a_fresh_start(clean):
    """The same 12 s played twice (a looping bag): one reset, after which the aligner gives
    exactly what a new one gives on that data (time_jump_confirm_s = 0: nothing is lost)."""
    events, _ = clean
    fresh = Aligner({"time_jump_confirm_s": 0.0}).run(events)
    al = Aligner({"time_jump_confirm_s": 0.0})
    outs = al.run(events + events)
    assert al.counters["time_jumps_back"] == 1
    assert al.counters["initialisations"] == 2
    assert "slave_imu stamp jumped 11.995 s back" in al.last["time_jumps_back_last"]
    assert_same_outputs(outs, fresh + fresh)


@pytest.mark.parametrize("master_first", [False, True])
def test_a_loop_resets_once_whichever_stream_jumps_first(clean, master_first):
    events, _ = clean
    loop = sorted(events, key=lambda e: (e[1].t, (e[0] == "slave_imu") == master_first))
    al = Aligner()
    feed(al, events)
    k = next(i for i, e in enumerate(loop) if e[1].t > 100.01)
    feed(al, loop[:k])
    assert al.state == AlignmentState.WAITING and "time jumped back" in al.reason
    outs = feed(al, loop[k:])
    assert al.counters["time_jumps_back"] == 1 and al.counters["initialisations"] == 2
    # Confirming the jump over time_jump_confirm_s (0.01 s) costs the first samples only.
    assert al.counters["slave_imu_rejected_time_jump"] <= 2
    assert al.counters["master_nav_rejected_time_jump"] <= 1
    assert outs[0].t < events[0][1].t + 0.2 and outs[-1].state == AlignmentState.ALIGNING


def test_slightly_out_of_order_is_rejected_a_persistent_jump_back_resets_with_the_flag():
    """Both streams re-stamped 0.3 s back from 105 s on: by default the samples are out of
    order until the stamps pass 105 s again (0.3 s of data lost, the stamps show no gap);
    with reset_on_time_jump the alignment restarts at once."""
    events = rest(10.0)
    jumped = [(k, _restamp(s, s.t - 0.3)) if s.t >= 105.0 else (k, s) for k, s in events]
    default = Aligner()
    default.run(jumped)
    assert default.counters.get("time_jumps_back", 0) == 0
    assert default.counters["slave_imu_rejected_out_of_order"] == pytest.approx(60, abs=1)
    assert default.counters["initialisations"] == 1
    flagged = Aligner({"reset_on_time_jump": True})
    flagged.run(jumped)
    assert flagged.counters["time_jumps_back"] == 1
    assert flagged.counters["initialisations"] == 2


def test_a_slave_clock_restarted_alone_is_a_reset_then_a_clock_offset():
    events = rest(20.0)
    restarted = [(k, ImuSample(s.t - 100.0, s.gyro_flu, s.accel_flu))
                 if k == "slave_imu" and s.t >= 110.0 else (k, s) for k, s in events]
    al = Aligner()
    outs = al.run(restarted)
    assert al.counters["time_jumps_back"] == 1
    assert al.counters["clock_offset_episodes"] == 1
    assert al.state == AlignmentState.WAITING and "ahead of the slave" in al.reason
    assert al.diagnostics()["clock_offset_s"] == pytest.approx(100.0, abs=0.05)
    assert max(o.t for o in outs) < 110.0


def test_both_clocks_jumping_ahead_restart_the_alignment_once():
    events = rest(20.0)
    ahead = [(k, _restamp(s, s.t + 50.0)) if s.t >= 110.0 else (k, s) for k, s in events]
    al = Aligner()
    outs = al.run(ahead)
    assert al.counters["time_jumps_forward"] >= 1
    assert al.counters["slave_gaps_restarted"] == 1 and al.counters["initialisations"] == 2
    assert outs[-1].t > 165.0 and outs[-1].state == AlignmentState.ALIGNING
    assert AlignmentState.FAILED not in {o.state for o in outs}


def _restamp(sample, t):
    if isinstance(sample, ImuSample):
        return ImuSample(t, sample.gyro_flu, sample.accel_flu)
    return MasterNavSample(t, sample.q_flu_enu, sample.v_enu, sample.lat, sample.lon, sample.h)


# ------------------------------------------------------------------ gaps and staleness
def test_dropped_slave_samples_are_bridged_and_counted():
    events = rest(12.0)
    slave_stamps = [s.t for k, s in events if k == "slave_imu"]
    dropped = set(slave_stamps[400::150])
    al = Aligner()
    outs = al.run([e for e in events if not (e[0] == "slave_imu" and e[1].t in dropped)])
    assert al.counters["slave_gaps_bridged"] == len(dropped)
    assert "0.0100 s (2.0 sample intervals) bridged" in al.last["slave_gaps_bridged_last"]
    assert al.counters.get("slave_gaps_restarted", 0) == 0 and al.counters["initialisations"] == 1
    assert outs[-1].state == AlignmentState.ALIGNING


def test_a_stale_master_is_one_degraded_episode_and_updates_resume():
    events = [e for e in rest(20.0) if not (e[0] != "slave_imu" and 108.0 < e[1].t < 112.0)]
    al = Aligner()
    outs = al.run(events)
    assert al.counters["degraded_episodes"] == 1
    assert "master data stale" in al.last["degraded_episodes_last"]
    assert {o.state for o in outs if 109.0 < o.t < 111.9} == {AlignmentState.DEGRADED}
    assert outs[-1].state == AlignmentState.ALIGNING and outs[-1].reason == ""
    # A master that resumes on the slave's clock is an outage, not a time jump.
    assert al.counters.get("time_jumps_forward", 0) == 0


# ------------------------------------------------------------------ clock offset
@pytest.mark.parametrize("offset_s, word", [(5.0, "ahead of"), (-5.0, "behind")])
def test_a_master_clock_offset_is_reported_and_the_master_not_used(offset_s, word):
    """Master stamps offset by 5 s, arriving on time: without the known offset nothing is
    aligned and the status says why; with master_clock_offset_s the run equals the
    offset-free one."""
    events = rest(12.0)
    offset = [(k, _restamp(s, s.t + offset_s)) if k != "slave_imu" else (k, s)
              for k, s in events]
    al = Aligner()
    outs = al.run(offset)
    assert al.counters["clock_offset_episodes"] == 1
    assert f"master stamps 5 s {word} the slave's" in al.last["clock_offset_episodes_last"]
    assert al.diagnostics()["clock_offset_s"] == pytest.approx(offset_s, abs=0.03)
    assert all(o.state in (AlignmentState.WAITING, AlignmentState.DEGRADED) for o in outs)
    assert al.state in (AlignmentState.WAITING, AlignmentState.DEGRADED)
    assert "clock offset" in al.reason
    known = Aligner({"master_clock_offset_s": offset_s}).run(offset)
    reference = Aligner().run(events)
    assert len(known) == len(reference)
    for a, b in zip(known, reference):
        assert a.state == b.state
        np.testing.assert_allclose(a.phi_enu, b.phi_enu, rtol=1e-6, atol=1e-12)


# ------------------------------------------------------------------ frame conventions
def test_a_master_imu_reading_gravity_on_minus_z_refuses_the_master_until_it_reads_plus_z():
    """NED/FRD master data labelled FLU for the first 6 s: the master is refused with the
    reason (nothing aligned against it), then accepted once the check passes again."""
    bad, good = rest(6.0, master_frd=True), rest(8.0, t0=106.0)
    al = Aligner()
    outs = feed(al, bad)
    assert al.counters["master_frame_faults"] == 1
    assert "master_ned" in al.last["master_frame_faults_last"]
    assert al.counters["master_nav_rejected_frame"] > 200
    assert al.state == AlignmentState.WAITING and "points down" in al.reason
    assert all(o.t < 101.1 for o in outs)
    outs = al.run(good)
    assert outs and outs[-1].state == AlignmentState.ALIGNING and outs[-1].t > 113.0


def test_a_slave_imu_in_frd_labelled_flu_fails_the_alignment_with_the_reason():
    slave, master = stationary_events(5.0)
    frd = [(k, ImuSample(s.t, (s.gyro_flu[0], -s.gyro_flu[1], -s.gyro_flu[2]),
                         (s.accel_flu[0], -s.accel_flu[1], -s.accel_flu[2]))) for k, s in slave]
    al = Aligner()
    outs = al.run(merged(frd, master))
    failed = [o for o in outs if o.state == AlignmentState.FAILED]
    assert failed and "slave_frd" in failed[0].reason and all(map(all_finite, failed))
    assert al.counters["slave_frame_faults"] == len(failed)
    assert al.counters["initialisations"] == len(failed) + 1


# ------------------------------------------------------------------ filter health
@pytest.mark.parametrize("filter_name", ["kf", "achinf"])
def test_a_slave_gyro_failure_is_caught_as_a_divergence(filter_name):
    """A 1 deg/s gyro bias step at 115 s: the filter stays ALIGNING with small standard
    deviations, only its innovations tell; the divergence test fails it within seconds."""
    slave, master = stationary_events(20.0)
    step = math.radians(1.0)
    broken = [(k, ImuSample(s.t, (s.gyro_flu[0], s.gyro_flu[1], s.gyro_flu[2] + step), s.accel_flu)
               if s.t > 115.0 else s) for k, s in slave]
    al = Aligner({"filter": filter_name})
    outs = al.run(merged(broken, master))
    failed = [o for o in outs if o.state == AlignmentState.FAILED]
    assert failed and 115.0 < failed[0].t < 120.0
    assert "innovations" in failed[0].reason and "restarting from the master" in failed[0].reason
    assert al.counters["filter_failures_divergence"] == al.counters["filter_failures"]
    assert all(map(all_finite, outs))
    silent = Aligner({"filter": filter_name, "divergence_nis": 0.0}).run(merged(broken, master))
    assert AlignmentState.FAILED not in {o.state for o in silent}


def _nan_variance(P):
    P[4, 4] = NAN


def _negative_variance(P):
    P[5, 5] = -P[5, 5]


def _asymmetric(P):
    P[2, 3] += 1e-3 * np.abs(P).max()


@pytest.mark.parametrize("corrupt, kind", [(_nan_variance, "non_finite"),
                                           (_negative_variance, "not_positive"),
                                           (_asymmetric, "asymmetric")])
def test_a_corrupted_filter_fails_with_the_previous_estimates_and_restarts(corrupt, kind):
    """One update leaves P corrupted (as a memory fault or a filter bug would): the epoch is
    FAILED, reported with the last healthy estimates, and the alignment starts over."""
    events = rest(8.0)
    k = len(events) // 2
    al = Aligner({"model": "paper12"})   # one filter to corrupt
    before = feed(al, events[:k])
    f = al.loop.filter
    update = f.update

    def corrupting_update(z, H, R):
        diag = update(z, H, R)
        corrupt(f.P)
        f.update = update
        return diag

    f.update = corrupting_update
    after = feed(al, events[k:])
    failed = after[0]
    assert failed.state == AlignmentState.FAILED and all_finite(failed)
    assert al.counters[f"filter_failures_{kind}"] == 1 and al.counters["initialisations"] == 2
    np.testing.assert_array_equal(failed.phi_std, before[-1].phi_std)
    assert after[1].state == AlignmentState.ALIGNING and after[-1].t > 107.5


def test_condition_33_failing_on_every_update_fails_the_hinf_filter():
    """xi = 1e-3 breaks (33) at every update (xi^-2 L^T L outweighs the information)."""
    events = rest(14.0)
    disabled = Aligner({"filter": "hinf", "xi": 1e-3, "max_positivity_failure_s": 0.0})
    disabled.run(events)
    d = disabled.diagnostics()
    assert d["positivity_failures"] == d["updates"] > 100
    al = Aligner({"filter": "hinf", "xi": 1e-3, "max_positivity_failure_s": 5.0})
    outs = al.run(events)
    failed = [o for o in outs if o.state == AlignmentState.FAILED]
    assert [round(o.t - 100.0, 1) for o in failed] == [5.1, 10.2]
    assert "condition (33) failed on every update for 5.0 s" in failed[0].reason
    assert al.counters["filter_failures_positivity"] == 2


# ------------------------------------------------------------------ outputs
@pytest.mark.parametrize("filter_name, xi", [("kf", INF), ("hinf", 1.89), ("achinf", 1.89)])
def test_an_output_before_any_update_carries_no_nan(filter_name, xi):
    """The master stops right after the start: the first outputs coast (DEGRADED) with a
    zero innovation and the filter's own xi."""
    events = [e for e in rest(3.0) if e[0] == "slave_imu" or e[1].t < 100.05]
    outs = Aligner({"filter": filter_name}).run(events)
    assert outs[0].state == AlignmentState.DEGRADED and all(map(all_finite, outs))
    np.testing.assert_array_equal(outs[0].innovation, np.zeros(len(outs[0].innovation)))
    assert outs[0].xi == xi


def test_a_clean_flight_raises_no_alarm():
    """The manoeuvring short flight with the master IMU: no check fires."""
    flight = simulate(load_scenario("short"), group=1)
    al = Aligner(run.load_params(None, run.installation_params(flight.truth)))
    outs = al.run(run.flight_events(flight))
    alarms = {k: v for k, v in al.counters.items()
              if k.endswith(("_rejected", "_faults", "_episodes", "failures"))
              or k.startswith(("time_jumps", "slave_gaps"))}
    assert alarms == {} and all(map(all_finite, outs))


# ------------------------------------------------------------------ parameters
@pytest.mark.parametrize("name, value", [
    ("max_time_jump_back_s", -1.0), ("reset_on_time_jump", 1), ("time_jump_confirm_s", 120.0),
    ("master_clock_offset_s", "5 s"), ("max_clock_offset_s", 0.0), ("max_gyro_rate_rad_s", 0.0),
    ("max_specific_force_m_s2", INF), ("max_master_speed_m_s", -5.0),
    ("max_master_height_m", NAN), ("frame_check_window_s", 61.0), ("divergence_nis", -1.0),
    ("divergence_window_s", 0.0), ("max_positivity_failure_s", [1.0]),
    ("max_covariance_asymmetry", 0.0),
])
def test_robustness_parameters_refused_at_start_and_live_naming_them(name, value):
    with pytest.raises(P.ParameterError) as err:
        Aligner({name: value})
    assert err.value.name == name and name in str(err.value)
    al = Aligner()
    with pytest.raises(P.ParameterError) as err:
        al.set_params({name: value})
    assert err.value.name == name
    assert al.params[name] == P.param(name).default


def test_the_known_clock_offset_is_fixed_after_start_up():
    with pytest.raises(P.ParameterError, match="master_clock_offset_s.*restart"):
        Aligner().set_params({"master_clock_offset_s": 1.0})


def test_the_output_finite_test_agrees_with_the_number_by_number_test():
    """aligner._output_finite (a sum first) against _output_finite_each on outputs with a
    nan, an inf, numbers whose sum overflows (all finite) and an inf xi (the Kalman filter's)."""
    from transfer_alignment.align import aligner as A
    from transfer_alignment.align.types import AlignmentOutput, NavSolution

    rng = np.random.default_rng(5)

    def output():
        v = lambda n=3: rng.normal(size=n)  # noqa: E731
        nav = NavSolution(1.0, v(4), v(), 0.6, 0.2, 300.0, v())
        return AlignmentOutput(1.0, AlignmentState.ALIGNING, v(), v(), v(), v(), v(), v(), 2.0,
                               v(6), nav, extra={"mounting_rad_flu": (v(), v()),
                                                 "master_latency_s": (0.01, 0.002)},
                               quality=0.5)

    def at(out, k):
        """The k-th number array of ``out`` (k < 14) and its index to change."""
        arrays = [out.phi_enu, out.gyro_bias_flu, out.accel_bias_flu, out.phi_std,
                  out.gyro_bias_std_flu, out.accel_bias_std_flu, out.innovation,
                  out.nav.q_flu_enu, out.nav.v_enu, out.nav.gyro_flu,
                  *out.extra["mounting_rad_flu"]]
        return arrays[k % len(arrays)]

    seen = {True: 0, False: 0}
    for k in range(40):
        out = output()
        bad = [math.nan, math.inf, -math.inf, 1e308][k % 4]
        if k % 5 == 4:
            out.nav.h = bad
        elif k % 7 == 6:
            out.extra["master_latency_s"] = (bad, 0.0)
        else:
            a = at(out, k)
            a[k % a.size] = bad
            if bad == 1e308:
                a[(k + 1) % a.size] = 1e308       # finite, their sum is not
        want = A._output_finite_each(out)
        assert A._output_finite(out) is want
        seen[want] += 1
    assert seen[True] and seen[False]
    out = output()
    out.xi = math.inf
    assert A._output_finite(out) and A._output_finite_each(out)
    out.xi = math.nan
    assert not A._output_finite(out) and not A._output_finite_each(out)


@pytest.mark.parametrize("spoil", ["velocity", "longitude", "height", "attitude", "huge"])
def test_the_navigation_finite_test_names_each_non_finite_part(spoil):
    """ErrorStateLoop.nav_finite (a sum) false for a nan or inf in any part of the slave
    navigation, true for a finite one, also with magnitudes far beyond a flight's."""
    slave, master = stationary_events(2.0)
    al = Aligner({"model": "full15"})
    al.run(merged(slave, master))
    sins = al.loop.sins
    assert al.loop.nav_finite()
    lat, lon, h = sins.lat, sins.lon, sins.h
    if spoil == "velocity":
        sins.set_velocity([0.0, math.nan, 0.0])
    elif spoil == "longitude":
        sins.set_position(lat, math.inf, h)
    elif spoil == "height":
        sins.set_vertical(-math.inf, 0.0)
    elif spoil == "attitude":
        sins.correct_attitude([math.nan, 0.0, 0.0])
    else:
        sins.set_velocity([1e150, -1e150, 1e100])
        sins.set_position(lat, lon, 1e300)
    assert al.loop.nav_finite() is (spoil == "huge")

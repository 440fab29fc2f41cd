"""Every topic through a bag and back, compared field by field with what it was made from: the
input topics of make-bag with the simulated flight, the output topics of align-bag with the
aligner's outputs.  Bags are read back with rosbags' own deserialiser (not the fast decoder of
the bag commands), in both storages."""
import math

import numpy as np
import pytest

from transfer_alignment.align.types import AlignmentState
from transfer_alignment.bag import align, io, make
from transfer_alignment.nav import attitude as att
from transfer_alignment.nav import earth
from transfer_alignment.sim import simulate

SCENARIO = {"extends": "short", "duration_s": 6.0, "align_duration_s": 4.0}
SEED = 11
START_S = 1_600_000_000.5
NS = 1_000_000_000


def read_back(path):
    """{topic: [(log ns, rosbags message)]} of a whole bag."""
    ts = io.typestore()
    out = {}
    with io.open_bag(path) as reader:
        types = io.topic_types(reader)
        for topic, log_ns, raw in io.messages(reader):
            out.setdefault(topic, []).append((log_ns, ts.deserialize_cdr(raw, types[topic])))
    return out


def ns_of(stamp):
    return stamp.sec * NS + stamp.nanosec


@pytest.fixture(scope="module", params=["mcap", "sqlite3"])
def made(request, tmp_path_factory):
    bag, truth, count = make.make_bag(SCENARIO, SEED, tmp_path_factory.mktemp(request.param)
                                      / "flight", request.param, START_S)
    return bag, truth, count, request.param


@pytest.fixture(scope="module")
def flight():
    return simulate(SCENARIO, seed=SEED)


def test_make_bag_writes_each_simulated_sample_once_at_its_stamp(made, flight):
    bag, _, count, storage = made
    msgs = read_back(bag)
    start_ns = round(START_S * NS)
    assert sorted(msgs) == ["/master/fix", "/master/imu", "/master/odometry", "/slave/imu"]
    assert count == sum(len(v) for v in msgs.values())
    s, m = flight.slave, flight.master
    expect = {"/slave/imu": s.t, "/master/imu": m.stamp, "/master/odometry": m.stamp,
              "/master/fix": m.stamp}
    for topic, t in expect.items():
        stamps = [ns_of(msg.header.stamp) for _, msg in msgs[topic]]
        assert stamps == [start_ns + round(x * NS) for x in t], topic
        assert [log for log, _ in msgs[topic]] == stamps, f"{topic}: log time is the stamp"
    assert (bag / f"flight.{'mcap' if storage == 'mcap' else 'db3'}").is_file()


def test_imu_topics_carry_the_simulated_rate_samples_in_flu(made, flight):
    msgs = read_back(made[0])
    for topic, frame, gyro, accel in (
            ("/slave/imu", "slave_imu", flight.slave.gyro_flu, flight.slave.accel_flu),
            ("/master/imu", "master_body", flight.master.gyro_flu, flight.master.accel_flu)):
        got = msgs[topic]
        w = np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z]
                      for _, m in got])
        f = np.array([[m.linear_acceleration.x, m.linear_acceleration.y,
                       m.linear_acceleration.z] for _, m in got])
        np.testing.assert_array_equal(w, gyro)
        np.testing.assert_array_equal(f, accel)
        for _, m in got:
            assert m.header.frame_id == frame
            assert m.orientation_covariance[0] == -1.0       # REP-145: no orientation
            cov = np.reshape(m.angular_velocity_covariance, (3, 3))
            assert np.all(np.diag(cov) > 0.0) and not np.any(cov - np.diag(np.diag(cov)))


def test_master_odometry_and_fix_carry_the_simulated_solution(made, flight):
    msgs = read_back(made[0])
    m = flight.master
    origin = (m.lat[0], m.lon[0], m.h[0])
    for i, ((_, odom), (_, fix)) in enumerate(zip(msgs["/master/odometry"],
                                                  msgs["/master/fix"])):
        assert ns_of(odom.header.stamp) == ns_of(fix.header.stamp)
        assert (odom.header.frame_id, odom.child_frame_id, fix.header.frame_id) == (
            "enu", "master_body", "master_body")
        o = odom.pose.pose.orientation
        q = np.array([o.x, o.y, o.z, o.w])
        q_true = m.q_flu_enu[i] / np.linalg.norm(m.q_flu_enu[i])
        assert min(np.abs(q - q_true).max(), np.abs(q + q_true).max()) < 1e-15
        # nav_msgs/Odometry: twist in the body frame, so C(q) v_body is the ENU velocity.
        t = odom.twist.twist
        v_enu = att.dcm_from_quat(q) @ np.array([t.linear.x, t.linear.y, t.linear.z])
        np.testing.assert_allclose(v_enu, m.v_enu[i], rtol=0, atol=1e-12)
        np.testing.assert_array_equal([t.angular.x, t.angular.y, t.angular.z], m.gyro_flu[i])
        p = odom.pose.pose.position
        np.testing.assert_allclose([p.x, p.y, p.z],
                                   earth.local_enu(m.lat[i], m.lon[i], m.h[i], origin),
                                   rtol=0, atol=1e-6)
        assert fix.latitude == pytest.approx(math.degrees(m.lat[i]), abs=1e-13)
        assert fix.longitude == pytest.approx(math.degrees(m.lon[i]), abs=1e-13)
        assert fix.altitude == m.h[i]
        assert fix.status.status >= 0


def test_truth_and_params_files_describe_the_flight(made, flight):
    bag, truth, _, _ = made
    back = make.load_truth(bag / make.TRUTH_FILE)
    np.testing.assert_array_equal(back.q_flu_enu, flight.truth.q_flu_enu)
    np.testing.assert_array_equal(back.gyro_bias_flu, flight.truth.gyro_bias_flu)
    # The truth's times are the slave stamps exactly as the intake reads them.
    stamps = [m.header.stamp for _, m in read_back(bag)["/slave/imu"]]
    assert back.t.tolist() == [s.sec + s.nanosec * 1e-9 for s in stamps]
    params, _, ignored = align.load_parameters(str(bag / make.PARAMS_FILE), {})
    assert ignored == []
    np.testing.assert_allclose(params["lever_arm_m"], flight.truth.lever_arm_m)
    np.testing.assert_allclose(np.radians(params["mounting_rpy_deg"]),
                               flight.truth.mounting_rpy_rad, atol=1e-15)
    assert params["align_duration_s"] == flight.truth.align_duration_s


def test_the_truth_at_some_stamps_is_read_a_block_at_a_time(made, tmp_path):
    """load_truth(at_s=...) reads the sample arrays in blocks (make._rows, never whole): the
    rows it keeps are those of the whole array, at any block size and at the ends."""
    bag = made[0]
    whole = make.load_truth(bag / make.TRUTH_FILE)
    at = [whole.t[0], whole.t[7], 0.5 * (whole.t[40] + whole.t[41]), whole.t[-1]]
    part = make.load_truth(bag / make.TRUTH_FILE, at_s=at)
    keep = np.searchsorted(whole.t, part.t)
    np.testing.assert_array_equal(whole.t[keep], part.t)
    assert part.t[0] == whole.t[0] and part.t[-1] == whole.t[-1] and len(part.t) < len(whole.t)
    with np.load(bag / make.TRUTH_FILE) as z:
        for block in (1, 3, 64, 10**6):
            for key in ("q_flu_enu", "lat", "v_enu"):
                np.testing.assert_array_equal(make._rows(z, key, keep, block),
                                              getattr(whole, key)[keep])
    np.testing.assert_array_equal(part.q_flu_enu, whole.q_flu_enu[keep])
    np.testing.assert_array_equal(part.gyro_bias_flu, whole.gyro_bias_flu)


def test_align_bag_writes_every_output_topic_of_every_epoch(made, tmp_path):
    bag, _, _, storage = made
    params, node, _ = align.load_parameters(str(bag / make.PARAMS_FILE), {})
    result = align.align_bag(bag, tmp_path / "out", params, node, storage=storage)
    outs = result.outputs
    assert len(outs) > 30 and outs[-1].state == AlignmentState.FREE_INERTIAL
    msgs = read_back(tmp_path / "out")
    topics = ["/alignment/misalignment", "/alignment/gyro_bias", "/alignment/accel_bias",
              "/alignment/xi", "/alignment/status", "/slave/odometry", "/slave/fix"]
    # The contract's topics, and beside them what the default bank adds (weights, mounting).
    assert sorted(msgs) == sorted(topics + ["/diagnostics", "/alignment/model_weights",
                                            "/alignment/mounting", "/alignment/mounting_std"])
    for topic in topics:
        assert len(msgs[topic]) == len(outs), topic
    for k, out in enumerate(outs):
        (log_ns, mis), (_, gb), (_, ab), (_, xi), (_, st), (_, odom), (_, fix) = (
            msgs[t][k] for t in topics)
        assert abs(ns_of(mis.header.stamp) * 1e-9 - out.t) < 1e-6
        assert log_ns == ns_of(mis.header.stamp) == ns_of(odom.header.stamp)
        assert (mis.header.frame_id, gb.header.frame_id) == ("enu", "slave_imu")
        for vec, ref in ((mis.vector, out.phi_enu), (gb.vector, out.gyro_bias_flu),
                         (ab.vector, out.accel_bias_flu)):
            assert [vec.x, vec.y, vec.z] == [float(v) for v in ref]
        assert xi.data == out.xi or (math.isnan(xi.data) and math.isnan(out.xi))
        assert st.message == out.state.value
        values = {kv.key: kv.value for kv in st.values}
        assert values["filter"] == params["filter"]
        assert "slave/imu age_s" in values
        assert fix.latitude == pytest.approx(math.degrees(out.nav.lat), abs=1e-13)
        o = odom.pose.pose.orientation
        q = np.array([o.x, o.y, o.z, o.w])
        assert min(np.abs(q - out.nav.q_flu_enu).max(),
                   np.abs(q + out.nav.q_flu_enu).max()) < 1e-12
    # /diagnostics: the status of the first epoch of each second of bag time.
    diag_ns = [log for log, _ in msgs["/diagnostics"]]
    span_s = outs[-1].t - outs[0].t
    assert len(diag_ns) == math.floor(span_s) + 1
    assert np.all(np.diff(diag_ns) >= NS)
    assert msgs["/diagnostics"][0][1].status[0].message == outs[0].state.value

"""Diagnostics (REP-107 levels of the status words, key/values in the table's units, input
counters, the publisher) and the QoS choices of the graph, through a real DDS participant."""
import math
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import Imu

from transfer_alignment.align.types import AlignmentOutput, AlignmentState, NavSolution
from transfer_alignment.ros import convert as C
from transfer_alignment.ros import diagnostics as D
from transfer_alignment.ros import qos as Q

ARCMIN_RAD = math.radians(1.0 / 60.0)
DEG_H_RAD_S = math.radians(1.0) / 3600.0
MG_M_S2 = 9.80665e-3


def _output(state=AlignmentState.ALIGNING, reason=""):
    nav = NavSolution(3.5, np.array([0, 0, 0, 1.0]), np.zeros(3), 0.1, 0.2, 3.0, np.zeros(3))
    return AlignmentOutput(
        t=3.5, state=state, phi_enu=np.array([2.0, -1.0, 30.0]) * ARCMIN_RAD,
        gyro_bias_flu=np.array([1.0, 0.0, -0.5]) * DEG_H_RAD_S,
        accel_bias_flu=np.array([0.2, -0.1, 0.0]) * MG_M_S2,
        phi_std=np.array([0.5, 0.5, 3.0]) * ARCMIN_RAD,
        gyro_bias_std_flu=np.full(3, 0.1) * DEG_H_RAD_S,
        accel_bias_std_flu=np.array([0.05, 0.05, 0.0]) * MG_M_S2,
        xi=1.89, innovation=np.array([0.01, -0.02, 1e-4, 2e-4, -3e-4]), nav=nav, reason=reason,
        diagnostics={"updates": 12, "compensations": 3, "slave_imu_received": 700})


def _values(st):
    return {kv.key: kv.value for kv in st.values}


def _spin_until(executor, condition, timeout_s=3.0):
    end = time.monotonic() + timeout_s
    while not condition() and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.02)
    return condition()


@pytest.mark.parametrize("state, level", [
    (AlignmentState.WAITING, DiagnosticStatus.STALE),
    (AlignmentState.ALIGNING, DiagnosticStatus.OK),
    (AlignmentState.ALIGNED, DiagnosticStatus.OK),
    (AlignmentState.FREE_INERTIAL, DiagnosticStatus.OK),
    (AlignmentState.DEGRADED, DiagnosticStatus.WARN),
    (AlignmentState.FAILED, DiagnosticStatus.ERROR),
])
def test_level_follows_the_status_word_and_message_is_the_word(state, level):
    st = D.status_from_output(_output(state), "alignment: alignment", "imu-7", "achinf")
    assert st.level == level and st.message == state.value
    assert " " not in st.message and st.hardware_id == "imu-7"


def test_status_carries_the_contract_keys_in_the_tables_units():
    counters = D.InputCounters("slave/imu")
    counters.accept(3.49)
    st = D.status_from_output(_output(reason=""), "alignment: alignment", "imu", "achinf",
                              counters.values(now_s=3.5))
    v = _values(st)
    assert list(v)[:5] == ["filter", "reason", "stamp_s", "xi", "innovation"]
    assert v["filter"] == "achinf" and v["xi"] == "1.89" and v["compensations"] == "3"
    assert v["innovation"] == "[0.01, -0.02, 0.0001, 0.0002, -0.0003]"
    assert v["misalignment_enu_arcmin"] == "[2, -1, 30]"
    assert v["misalignment_std_enu_arcmin"] == "[0.5, 0.5, 3]"
    assert v["gyro_bias_flu_deg_h"] == "[1, 0, -0.5]"
    assert v["gyro_bias_std_flu_deg_h"] == "[0.1, 0.1, 0.1]"
    assert v["accel_bias_flu_mg"] == "[0.2, -0.1, 0]"
    assert v["accel_bias_std_flu_mg"] == "[0.05, 0.05, 0]"
    assert v["updates"] == "12" and v["slave_imu_received"] == "700"
    assert float(v["slave/imu age_s"]) == pytest.approx(0.01)


def test_input_counters_count_rejections_by_reason_category():
    c = D.InputCounters("master/odometry")
    assert math.isnan(c.age_s(1.0))
    for reason in ("not finite: twist.twist.linear = (nan, 0, 0)",
                   "not finite: pose.pose.orientation = (nan, 0, 0, 1)",
                   "bad quaternion: pose.pose.orientation has norm 0.5, expected 1"):
        c.reject(reason)
    c.accept(10.0)
    c.accept(10.1)
    assert (c.received, c.rejected_total) == (5, 3)
    assert c.rejected == {"not finite": 2, "bad quaternion": 1}
    assert c.last_rejection.startswith("bad quaternion")
    v = c.values(now_s=10.35)
    assert v["master/odometry rejected: not finite"] == 2
    assert v["master/odometry age_s"] == pytest.approx(0.25)


def test_imu_reasons_from_the_intake_checks_count_under_their_category():
    m = Imu()
    m.angular_velocity.x = math.nan
    c = D.InputCounters("slave/imu")
    c.reject(C.check_imu(m))
    assert c.rejected == {"not finite": 1} and "angular_velocity" in c.last_rejection


def test_publisher_sends_status_at_once_and_the_array_periodically(make_node):
    pub_node = make_node("diag_pub")
    sub_node = make_node("diag_sub")
    name = D.status_name(pub_node)
    assert name == "diag_pub: alignment"
    diag = D.DiagnosticsPublisher(pub_node, name, "imu", period_s=0.1)
    arrays, statuses = [], []
    sub_node.create_subscription(DiagnosticArray, "/diagnostics", arrays.append, Q.output_qos())
    sub_node.create_subscription(DiagnosticStatus, "alignment/status", statuses.append,
                                 Q.output_qos())
    ex = SingleThreadedExecutor(context=pub_node.context)
    ex.add_node(pub_node)
    ex.add_node(sub_node)
    try:
        assert _spin_until(ex, lambda: len(arrays) >= 1)
        assert arrays[-1].status[0].message == "WAITING"
        assert _spin_until(ex, lambda: pub_node.count_subscribers("alignment/status") >= 1)
        diag.update(D.status_from_output(_output(AlignmentState.ALIGNED), name, "imu", "kf"))
        assert _spin_until(ex, lambda: statuses and arrays[-1].status[0].message == "ALIGNED")
        assert statuses[-1].message == "ALIGNED" and statuses[-1].name == name
        n, t0 = len(arrays), time.monotonic()
        assert _spin_until(ex, lambda: len(arrays) >= n + 3)
        assert 0.15 < time.monotonic() - t0 < 2.0        # 3 periods of 0.1 s (loaded machine)
    finally:
        ex.shutdown()
        diag.destroy()


def test_status_not_updated_for_too_long_goes_stale(make_node):
    node = make_node("diag_stale")
    diag = D.DiagnosticsPublisher(node, "x: alignment", "imu", stale_after_s=0.05)
    diag.update(D.status_from_output(_output(AlignmentState.ALIGNED), "x: alignment", "imu",
                                     "kf"))
    assert diag.current().level == DiagnosticStatus.OK
    time.sleep(0.1)
    st = diag.current()
    assert (st.level, st.message) == (DiagnosticStatus.STALE, "WAITING")
    assert _values(st)["reason"].startswith("no update for") and _values(st)["filter"] == "kf"
    diag.destroy()


# ---------------------------------------------------------------------------- QoS
def test_input_qos_hears_reliable_and_best_effort_sensor_publishers(make_node):
    node = make_node("qos_test")
    got = {"reliable": 0, "best_effort": 0}
    subs = {k: node.create_subscription(Imu, f"qos_test/{k}",
                                        lambda m, k=k: got.__setitem__(k, got[k] + 1),
                                        Q.input_qos()) for k in got}
    pubs = {"reliable": node.create_publisher(Imu, "qos_test/reliable",
                                              Q.sensor_publisher_qos()),
            "best_effort": node.create_publisher(Imu, "qos_test/best_effort",
                                                 qos_profile_sensor_data)}
    reliable_sub = node.create_subscription(Imu, "qos_test/best_effort", lambda m: None,
                                            Q.output_qos())
    ex = SingleThreadedExecutor(context=node.context)
    ex.add_node(node)
    try:
        assert _spin_until(ex, lambda: all(p.get_subscription_count() >= 1
                                           for p in pubs.values()))
        for _ in range(5):
            for p in pubs.values():
                p.publish(Imu())
        assert _spin_until(ex, lambda: got == {"reliable": 5, "best_effort": 5})
        # why inputs are best effort: a reliable reader never matches a best-effort driver
        assert pubs["best_effort"].get_subscription_count() == 1
        assert Q.input_qos().depth == 200
        assert Q.output_qos().reliability == ReliabilityPolicy.RELIABLE
    finally:
        ex.shutdown()
        node.destroy_subscription(reliable_sub)
        for s in subs.values():
            node.destroy_subscription(s)


def test_status_carries_the_verdict_and_the_extra_estimates():
    import dataclasses

    out = dataclasses.replace(_output(), quality=0.4, advice="needs a heading change",
                              extra={"master_latency_s": (0.05, 0.001)})
    values = _values(D.status_from_output(out, "n: alignment", "imu", "achinf"))
    assert values["quality"] == "0.4" and values["advice"] == "needs a heading change"
    assert values["master_latency_s"] == "0.05" and values["master_latency_s_std"] == "0.001"


def _six_digits(text: str, value: float) -> bool:
    """``text`` is ``value`` at 6 significant digits: it reads back as the e-format rounding
    (another formatter) and holds no more digits."""
    if not math.isfinite(value):
        return text == str(value)
    digits = text.lstrip("-").split("e")[0].replace(".", "").lstrip("0")
    return float(text) == float(f"{value:.5e}") and len(digits) <= 6


def test_status_values_read_back_at_six_significant_digits():
    rng = np.random.default_rng(7)
    scalars = list(rng.normal(size=200) * 10.0 ** rng.integers(-12, 12, size=200))
    scalars += [0.0, -0.0, 0.5, 123456.5, 1234565.0, 999999.5, 1e-300, math.nan, -math.inf]
    for v in scalars:
        assert _six_digits(D.format_value(v), v)
        assert D.format_value(np.float64(v)) == D.format_value(v)
    for n in range(6):
        vec = rng.choice(scalars[:200], size=n)
        for arr in (vec, vec.astype(np.float32)):
            text = D.format_value(arr)
            assert text.startswith("[") and text.endswith("]")
            parts = [p for p in text[1:-1].split(", ") if p]
            assert len(parts) == n
            assert all(_six_digits(p, float(x)) for p, x in zip(parts, arr.tolist()))
    assert D.format_value(np.array([3, -4])) == "[3, -4]"
    assert D.format_value(np.array([[1.5, 2.0], [0.25, 1e7]])) == "[[1.5, 2], [0.25, 1e+07]]"
    assert D.format_value(np.array([True, False])) == "[true, false]"
    assert (D.format_value(7), D.format_value(True), D.format_value(None)) == ("7", "true", "")
    assert D.format_value(AlignmentState.ALIGNED) == "ALIGNED"


def test_formatting_a_status_s_values_together_equals_one_by_one():
    """format_values (one format per sequence of kinds) against format_value per value: every
    kind, vectors of every length and dtype, special floats, a string holding the format's
    separator (the per-value path then), the same kinds again with other values (the cached
    format) and a vector whose length changes."""
    rng = np.random.default_rng(3)
    specials = [0.0, -0.0, math.nan, math.inf, -math.inf, 1e-300, 123456.5, 1e300]
    kinds = [lambda: float(rng.normal() * 10.0 ** rng.integers(-9, 9)),
             lambda: float(rng.choice(specials)), lambda: int(rng.integers(-10**12, 10**12)),
             lambda: "text %s %d %%", lambda: "", lambda: "nul\x00inside", lambda: "\u00e9",
             lambda: rng.normal(size=int(rng.integers(0, 7))),
             lambda: rng.normal(size=3).astype(np.float32), lambda: np.array([1, 2]),
             lambda: np.ones((2, 2)), lambda: True, lambda: None, lambda: np.float64(2.5),
             lambda: np.int64(4), lambda: AlignmentState.FAILED, lambda: (1.5, 2),
             lambda: [0.25]]
    for _ in range(300):
        picks = rng.integers(0, len(kinds), size=int(rng.integers(0, 12)))
        for _ in range(2):
            values = [kinds[i]() for i in picks]
            assert D.format_values(values) == [D.format_value(v) for v in values]

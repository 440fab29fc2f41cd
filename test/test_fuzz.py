"""Property-based fuzzing (hypothesis) of the message intake and the aligner.

1. convert.py: random rclpy messages (any float including NaN, Inf and huge values, any
   covariance length, any stamp, frame and status) never make a check raise; what a check
   passes converts without raising, and the aligner takes the converted sample without raising.
2. MessageIntake + Aligner (the node's path): random interleavings of random messages never
   raise and every output is finite.
3. Aligner: a valid stationary recording mutated at random (fields replaced by NaN, Inf,
   huge, wrong sizes; stamps moved back, ahead, duplicated, zeroed; events dropped, swapped,
   inserted; resets and live parameter changes in between) never raises and never emits a
   non-finite number in any output field (xi may be inf: the Kalman filter's).
"""
import math

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu, NavSatFix

from test_aligner_intake import merged, stationary_events
from test_robustness_core import all_finite
from transfer_alignment.align.aligner import Aligner
from transfer_alignment.align.types import ImuSample, MasterNavSample
from transfer_alignment.ros import convert as C
from transfer_alignment.ros.intake import MessageIntake

FUZZ = settings(max_examples=60, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

SPECIAL = [0.0, -0.0, 1.0, -1.0, 9.8, 1e-300, 5e-324, 1e15, -1e15, 1e308, -1e308, math.nan,
           math.inf, -math.inf]
floats = st.one_of(st.sampled_from(SPECIAL), st.floats(allow_nan=True, allow_infinity=True),
                   st.floats(-20.0, 20.0))
covariances = st.one_of(st.lists(floats, min_size=9, max_size=9),
                        st.lists(floats, max_size=40),
                        st.lists(floats, min_size=9, max_size=9).map(lambda c: [-1.0] + c[1:]))
frames = st.sampled_from(["", "enu", "master_body", "slave_imu", "ned", "base_link"])


@st.composite
def stamps(draw):
    """builtin_interfaces/Time of any sec (int32) and nanosec (uint32, also beyond 1e9)."""
    stamp = C.stamp_from_s(0.0)
    stamp.sec = draw(st.one_of(st.integers(-2 ** 31, 2 ** 31 - 1), st.integers(0, 2000)))
    stamp.nanosec = draw(st.one_of(st.integers(0, 2 ** 32 - 1), st.integers(0, 999_999_999)))
    return stamp


def _vector(v, values):
    v.x, v.y, v.z = values


@st.composite
def imu_msgs(draw):
    msg = Imu()
    msg.header.stamp = draw(stamps())
    msg.header.frame_id = draw(frames)
    _vector(msg.angular_velocity, draw(st.tuples(floats, floats, floats)))
    _vector(msg.linear_acceleration, draw(st.tuples(floats, floats, floats)))
    o = msg.orientation
    o.x, o.y, o.z, o.w = draw(st.tuples(floats, floats, floats, floats))
    msg.angular_velocity_covariance = draw(covariances)
    msg.linear_acceleration_covariance = draw(covariances)
    msg.orientation_covariance = draw(covariances)
    return msg


@st.composite
def odometry_msgs(draw):
    msg = Odometry()
    msg.header.stamp = draw(stamps())
    msg.header.frame_id = draw(frames)
    msg.child_frame_id = draw(frames)
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = draw(st.one_of(
        st.tuples(floats, floats, floats, floats),
        st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1))))
    _vector(msg.pose.pose.position, draw(st.tuples(floats, floats, floats)))
    _vector(msg.twist.twist.linear, draw(st.tuples(floats, floats, floats)))
    _vector(msg.twist.twist.angular, draw(st.tuples(floats, floats, floats)))
    msg.pose.covariance = draw(st.lists(floats, max_size=40))
    msg.twist.covariance = draw(st.lists(floats, max_size=40))
    return msg


@st.composite
def fix_msgs(draw):
    msg = NavSatFix()
    msg.header.stamp = draw(stamps())
    msg.header.frame_id = draw(frames)
    msg.status.status = draw(st.integers(-128, 127))
    msg.latitude = draw(st.one_of(floats, st.floats(-90, 90)))
    msg.longitude = draw(st.one_of(floats, st.floats(-180, 180)))
    msg.altitude = draw(floats)
    msg.position_covariance = draw(covariances)
    msg.position_covariance_type = draw(st.integers(0, 255))
    return msg


# ------------------------------------------------------------------ 1. convert.py
@FUZZ
@given(imu_msgs(), st.booleans())
def test_imu_checks_never_raise_and_what_they_pass_converts(msg, frd):
    reason = C.check_imu(msg)
    assert isinstance(reason, str)
    if not reason:
        sample = C.imu_from_msg(msg, frd=frd)
        assert np.isfinite(np.r_[sample.t, sample.gyro_flu, sample.accel_flu]).all()
        Aligner().add_slave_imu(sample)
        Aligner().add_master_imu(sample)


@FUZZ
@given(odometry_msgs(), fix_msgs(), st.booleans())
def test_master_checks_never_raise_and_what_they_pass_converts(odom, fix, ned):
    reasons = [C.check_odometry(odom), C.check_nav_sat_fix(fix), C.check_same_stamp(odom, fix),
               C.check_stamp(odom.header.stamp)]
    assert all(isinstance(r, str) for r in reasons)
    if not (reasons[0] or reasons[1]):
        sample = C.master_nav_from_msgs(odom, fix, ned=ned)
        assert abs(float(np.linalg.norm(sample.q_flu_enu)) - 1.0) < 1e-9
        C.position_enu_from_odometry(odom, ned=ned)
        Aligner().add_master_nav(sample)


# ------------------------------------------------------------------ 2. the node's intake
@st.composite
def message_streams(draw):
    """A random interleaving of random messages of the four input topics."""
    kinds = st.sampled_from(["slave", "odom", "fix", "master_imu"])
    out = []
    for kind in draw(st.lists(kinds, min_size=1, max_size=40)):
        out.append((kind, draw({"slave": imu_msgs(), "master_imu": imu_msgs(),
                                "odom": odometry_msgs(), "fix": fix_msgs()}[kind])))
    return out


@FUZZ
@given(message_streams())
def test_the_intake_takes_any_messages_in_any_order_without_raising(stream):
    intake = MessageIntake(Aligner(), {"frame_id_check": "strict", "world_frame": "",
                                       "master_frame": "", "slave_frame": ""})
    handlers = {"slave": intake.on_slave_imu, "odom": intake.on_master_odometry,
                "fix": intake.on_master_fix, "master_imu": intake.on_master_imu}
    outs = []
    for kind, msg in stream:
        outs += handlers[kind](msg)
    outs += intake.flush()
    event("outputs" if outs else "no output")
    event("some accepted" if intake.aligner.counters else "all refused by the checks")
    assert all(map(all_finite, outs))
    # Nothing unaccounted for: every message counted, unmatched, or waiting for its partner.
    held = sum(map(len, intake._waiting.values()))
    assert (sum(c.received for c in intake.counters.values()) + sum(intake.unmatched.values())
            + held == len(stream))


BASE = merged(*stationary_events(2.5))
int32 = st.integers(-2 ** 31, 2 ** 31 - 1)
#: Message fields a mutation may set: (topic, attribute path) -> values of the field's type.
MESSAGE_FIELDS = {
    ("slave", "header.stamp.sec"): int32, ("slave", "header.stamp.nanosec"):
    st.integers(0, 2 ** 32 - 1), ("slave", "header.frame_id"): frames,
    ("slave", "angular_velocity.x"): floats, ("slave", "linear_acceleration.z"): floats,
    ("slave", "angular_velocity_covariance"): covariances,
    ("slave", "linear_acceleration_covariance"): covariances,
    ("odom", "header.stamp.sec"): int32, ("odom", "child_frame_id"): frames,
    ("odom", "pose.pose.orientation.w"): floats, ("odom", "pose.pose.orientation.x"): floats,
    ("odom", "twist.twist.linear.y"): floats,
    ("odom", "pose.covariance"): st.lists(floats, max_size=40),
    ("fix", "header.stamp.sec"): int32, ("fix", "latitude"): floats, ("fix", "altitude"): floats,
    ("fix", "status.status"): st.integers(-128, 127), ("fix", "position_covariance"): covariances,
}
field_settings = st.sampled_from(sorted(MESSAGE_FIELDS)).flatmap(
    lambda key: st.tuples(st.just("set"), st.just(key), MESSAGE_FIELDS[key]))


def _messages():
    """BASE as the intake's input messages (topic, message), in the same order."""
    out = []
    for kind, sample in BASE:
        if kind == "slave_imu":
            out.append(("slave", C.imu_to_msg(sample, "slave_imu")))
        else:
            out.append(("odom", C.odometry_from_nav(sample, "enu", "master_body")))
            out.append(("fix", C.fix_from_nav(sample, "master_body")))
    return out


def _set(msg, path, value):
    *parents, name = path.split(".")
    for part in parents:
        msg = getattr(msg, part)
    setattr(msg, name, value)


@FUZZ
@given(st.lists(st.tuples(st.integers(0, 10 ** 6), st.one_of(
    st.tuples(st.just("drop")), st.tuples(st.just("swap")),
    field_settings)), max_size=30))
def test_the_intake_takes_a_mutated_recording_without_raising(ops):
    """The node's path on a valid recording with message fields, order and content broken."""
    stream = _messages()
    for i, op in ops:
        i %= len(stream)
        if op[0] == "drop":
            del stream[i]
        elif op[0] == "swap" and i + 1 < len(stream):
            stream[i], stream[i + 1] = stream[i + 1], stream[i]
        elif op[0] == "set":
            j = next((k for k in range(i, len(stream)) if stream[k][0] == op[1][0]), None)
            if j is not None:
                _set(stream[j][1], op[1][1], op[2])
    intake = MessageIntake(Aligner())
    handlers = {"slave": intake.on_slave_imu, "odom": intake.on_master_odometry,
                "fix": intake.on_master_fix}
    outs = []
    for kind, msg in stream:
        outs += handlers[kind](msg)
    outs += intake.flush()
    event("outputs" if outs else "no output")
    assert all(map(all_finite, outs))


# ------------------------------------------------------------------ 3. the aligner
IMU_FIELDS, NAV_FIELDS = ("gyro_flu", "accel_flu"), ("q_flu_enu", "v_enu", "lat", "lon", "h")
STAMP_MOVES = [-1e9, -100.0, -1.5, -0.3, -0.005, 0.0, 1e-3, 0.02, 0.3, 2.0, 50.0, 1e6]

values = st.one_of(
    floats,
    st.lists(floats, min_size=3, max_size=3).map(tuple),
    st.lists(floats, min_size=4, max_size=4).map(tuple),
    st.lists(floats, max_size=6),
    st.sampled_from([None, "abc", (), [[1.0, 2.0, 3.0]]]),
)
mutations = st.one_of(
    st.tuples(st.just("drop")),
    st.tuples(st.just("swap")),
    st.tuples(st.just("stamp"), st.one_of(st.sampled_from(STAMP_MOVES), floats)),
    st.tuples(st.just("zero_stamp")),
    st.tuples(st.just("field"), st.integers(0, 4), values),
    st.tuples(st.just("insert"), st.sampled_from(["slave_imu", "master_nav", "master_imu"]),
              floats, values, values),
    st.tuples(st.just("cut"), st.floats(0.05, 1.5)),
    st.tuples(st.just("shift"), st.booleans(), st.sampled_from(STAMP_MOVES)),
    st.tuples(st.just("reset")),
    st.tuples(st.just("live"), st.sampled_from([
        {"master_timeout_s": 0.01}, {"max_slave_gap_s": 0.004}, {"reset_on_time_jump": True},
        {"time_jump_confirm_s": 0.0}, {"divergence_nis": 1e-9, "divergence_window_s": 0.2},
        {"xi": 1e-3, "max_positivity_failure_s": 0.2}, {"max_clock_offset_s": 1e-4},
        {"max_gyro_rate_rad_s": 1e-6}, {"frame_check_window_s": 0.05},
        {"update_rate_hz": 200.0}, {"max_covariance_asymmetry": 1e-30}])),
)
configs = st.fixed_dictionaries({
    "filter": st.sampled_from(["kf", "hinf", "achinf"]),
    "correction": st.sampled_from(["feedback", "open_loop"]),
    "align_duration_s": st.sampled_from([0.0, 1.0]),
    "model": st.sampled_from(["paper12", "mount15", "flex21"]),
})


def _mutated(sample, field_index, value):
    fields = IMU_FIELDS if isinstance(sample, ImuSample) else NAV_FIELDS
    return sample._replace(**{fields[field_index % len(fields)]: value})


def _random_sample(kind, t, a, b):
    if kind == "master_nav":
        return MasterNavSample(t, a, b, 0.5, 2.0, 100.0)
    return ImuSample(t, a, b)


def _script(ops):
    """The base events with the mutations applied, as ('event' | 'reset' | 'live', ...)."""
    script = [("event",) + e for e in BASE]
    for i, op in ops:
        i %= len(script)
        entry = script[i]
        if op[0] == "drop":
            del script[i]
        elif op[0] == "swap" and i + 1 < len(script):
            script[i], script[i + 1] = script[i + 1], entry
        elif op[0] in ("reset", "live"):
            script.insert(i, op)
        elif op[0] in ("cut", "shift") and entry[0] == "event":
            t0 = entry[2].t
            if op[0] == "cut":      # a master outage from here
                script[i:] = [e for e in script[i:] if not (
                    e[0] == "event" and e[1] != "slave_imu" and t0 <= e[2].t <= t0 + op[1])]
            else:                   # one stream's clock jumps from here on
                script[i:] = [("event", e[1], e[2]._replace(t=e[2].t + op[2]))
                              if e[0] == "event" and (e[1] == "slave_imu") == op[1] else e
                              for e in script[i:]]
        elif op[0] == "insert":
            t = (entry[2].t if entry[0] == "event" else 100.0) + op[2] * 1e-3
            script.insert(i, ("event", op[1], _random_sample(op[1], t, op[3], op[4])))
        elif op[0] in ("stamp", "zero_stamp", "field") and entry[0] == "event":
            kind, s = entry[1], entry[2]
            if op[0] == "stamp":
                s = s._replace(t=s.t + op[1])
            elif op[0] == "zero_stamp":
                s = s._replace(t=0.0)
            else:
                s = _mutated(s, op[1], op[2])
            script[i] = ("event", kind, s)
    return script


@settings(FUZZ, max_examples=100)
@given(configs, st.lists(st.tuples(st.integers(0, 10 ** 6), mutations), max_size=25))
def test_the_aligner_never_raises_and_never_emits_a_non_finite_number(config, ops):
    al = Aligner(config)
    outs = []
    for entry in _script(ops):
        if entry[0] == "reset":
            al.reset()
        elif entry[0] == "live":
            al.set_params(entry[1])
        elif entry[1] == "slave_imu":
            outs += al.add_slave_imu(entry[2])
        elif entry[1] == "master_nav":
            outs += al.add_master_nav(entry[2])
        else:
            outs += al.add_master_imu(entry[2])
    outs += al.flush()
    for out in outs:
        assert all_finite(out), out
        assert math.isfinite(out.quality)
        for value, std in out.extra.values():
            assert np.isfinite(np.r_[value, std]).all()
    numbers = [v for v in al.diagnostics().values() if not isinstance(v, str)]
    assert np.isfinite(numbers).all()
    for state in sorted({o.state.value for o in outs}) or ["no output"]:
        event(state)

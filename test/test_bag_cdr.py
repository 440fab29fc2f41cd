"""The bag commands' fast CDR against the two reference implementations: decoded inputs equal
rosbags' deserialisation of rclpy's bytes, field by field; encoded outputs deserialise with
rclpy (and rosbags) to the very message encoded."""
import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped
from hypothesis import given, settings
from hypothesis import strategies as st
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu, NavSatFix
from std_msgs.msg import Float64

from transfer_alignment.bag import cdr, io
from transfer_alignment.ros import convert as C
from transfer_alignment.ros.imu_fields import imu_fields_many

FLOATS = st.floats(allow_nan=False, width=64)
# ROS strings are C strings: no NUL inside, and UTF-8 (no lone surrogates).
ROS_CHARACTERS = st.characters(codec="utf-8", exclude_categories=("Cs",),
                               exclude_characters="\x00")
TEXT = st.text(ROS_CHARACTERS, max_size=13)
STAMPS = st.builds(lambda s, n: Time(sec=s, nanosec=n), st.integers(0, 2**31 - 1),
                   st.integers(0, 999_999_999))
SETTINGS = settings(max_examples=60, deadline=None)
_UNSET = object()


def _fields(obj, prefix=""):
    """{dotted field name: value} of a message object (rclpy, rosbags or the fast decoder's),
    sequences as tuples of floats."""
    names = getattr(obj, "__slots__", None)
    if hasattr(obj, "get_fields_and_field_types"):
        names = list(obj.get_fields_and_field_types())
    elif hasattr(obj, "__dataclass_fields__"):
        names = [n for n in obj.__dataclass_fields__ if n != "__msgtype__"]
    out = {}
    for name in names:
        v = getattr(obj, name, _UNSET)
        if name.startswith("_") or name.isupper() or v is _UNSET:
            continue
        if isinstance(v, bytes):  # rclpy's 'byte' fields; rosbags gives an int
            v = v[0]
        if isinstance(v, (int, float, str)):
            out[prefix + name] = v
        elif isinstance(v, np.ndarray) or (isinstance(v, (list, tuple)) and all(
                isinstance(x, (int, float)) for x in v)):
            out[prefix + name] = tuple(float(x) for x in v)
        elif isinstance(v, (list, tuple)):
            for i, x in enumerate(v):
                out.update(_fields(x, f"{prefix}{name}[{i}]."))
        else:
            out.update(_fields(v, prefix + name + "."))
    return out


def _decoded_equal(msg, msgtype):
    raw = serialize_message(msg)
    fast = cdr.FAST[msgtype](raw)
    reference = io.typestore().deserialize_cdr(raw, msgtype)
    a, b = _fields(fast), _fields(reference)
    assert a.keys() == b.keys()
    for k in a:
        assert a[k] == b[k], k


@SETTINGS
@given(STAMPS, TEXT, st.lists(FLOATS, min_size=37, max_size=37))
def test_fast_imu_decoding_equals_rosbags(stamp, frame, v):
    m = Imu()
    m.header.stamp, m.header.frame_id = stamp, frame
    o, w, a = m.orientation, m.angular_velocity, m.linear_acceleration
    o.x, o.y, o.z, o.w = v[0:4]
    m.orientation_covariance = v[4:13]
    w.x, w.y, w.z = v[13:16]
    m.angular_velocity_covariance = v[16:25]
    a.x, a.y, a.z = v[25:28]
    m.linear_acceleration_covariance = v[28:37]
    _decoded_equal(m, "sensor_msgs/msg/Imu")


def _odometry(stamp, frame, child, v) -> Odometry:
    """An Odometry with every field from ``v`` (85 floats: pose, its covariance, twist, its
    covariance)."""
    m = Odometry()
    m.header.stamp, m.header.frame_id, m.child_frame_id = stamp, frame, child
    p, o = m.pose.pose.position, m.pose.pose.orientation
    p.x, p.y, p.z, o.x, o.y, o.z, o.w = v[0:7]
    m.pose.covariance = v[7:43]
    t = m.twist.twist
    t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z = v[43:49]
    m.twist.covariance = v[49:85]
    return m


@SETTINGS
@given(STAMPS, TEXT, TEXT, st.lists(FLOATS, min_size=85, max_size=85))
def test_fast_odometry_decoding_equals_rosbags(stamp, frame, child, v):
    _decoded_equal(_odometry(stamp, frame, child, v), "nav_msgs/msg/Odometry")


def _imu(stamp, frame, v) -> Imu:
    """An Imu with every field from ``v`` (37 floats: orientation, its covariance, rate, its
    covariance, specific force, its covariance)."""
    m = Imu()
    m.header.stamp, m.header.frame_id = stamp, frame
    o, w, a = m.orientation, m.angular_velocity, m.linear_acceleration
    o.x, o.y, o.z, o.w = v[0:4]
    m.orientation_covariance = v[4:13]
    w.x, w.y, w.z = v[13:16]
    m.angular_velocity_covariance = v[16:25]
    a.x, a.y, a.z = v[25:28]
    m.linear_acceleration_covariance = v[28:37]
    return m


def _bulk_equals_one_by_one(msgs, msgtype):
    """The bulk decoder on the serialised ``msgs`` gives the one-by-one decoder's objects, bit
    for bit (-0.0 kept apart from 0.0)."""
    raws = [serialize_message(m) for m in msgs]
    bulk = cdr.BULK[msgtype](raws)
    assert bulk is not None
    bulk = list(bulk)
    assert len(bulk) == len(raws)
    for got, raw in zip(bulk, raws):
        a, b = _fields(got), _fields(cdr.FAST[msgtype](raw))
        assert a.keys() == b.keys()
        for k in a:
            assert repr(a[k]) == repr(b[k]), k


BATCH_VALUES = st.lists(FLOATS | st.sampled_from([0.0, -0.0, 1.0]), min_size=85,
                        max_size=85)


@SETTINGS
@given(st.lists(st.tuples(STAMPS, BATCH_VALUES), min_size=1, max_size=6), TEXT, TEXT,
       st.booleans())
def test_bulk_decoding_equals_decoding_one_by_one(items, frame, child, constant_covariance):
    """A batch of odometry of one layout (the same frame ids), covariances constant over the
    batch (shared by the bulk decoder) or not."""
    if constant_covariance:
        v0 = items[0][1]
        items = [(stamp, v[:4] + v0[4:13] + v[13:16] + v0[16:25] + v[25:28] + v0[28:43]
                  + v[43:49] + v0[49:85]) for stamp, v in items]
    _bulk_equals_one_by_one([_odometry(stamp, frame, child, v) for stamp, v in items],
                            "nav_msgs/msg/Odometry")


#: IMU values with what check_imu refuses (or whose sum overflows), -0.0 and REP-145's -1.
IMU_VALUES = st.lists(FLOATS | st.sampled_from([0.0, -0.0, -1.0, math.nan, math.inf, -math.inf,
                                                1e308]), min_size=37, max_size=37)


@SETTINGS
@given(st.lists(st.tuples(STAMPS, IMU_VALUES), min_size=1, max_size=8), TEXT, st.booleans())
def test_imu_columns_give_the_fields_of_each_message(items, frame, constant_covariance):
    """The bulk IMU path (cdr.imu_columns -> imu_fields.imu_fields_many) against the message
    path (cdr.imu -> convert.check_imu, convert.imu_fields): where it gives fields, the message
    passes check_imu and its fields are the same bit for bit; where it gives None, the fast
    test fails (a value not finite or its sum overflowing, a covariance marked -1)."""
    if constant_covariance:
        v0 = items[0][1]
        items = [(stamp, v[:16] + v0[16:25] + v[25:28] + v0[28:37]) for stamp, v in items]
    raws = [serialize_message(_imu(stamp, frame, v)) for stamp, v in items]
    columns = cdr.imu_columns(raws)
    assert columns is not None
    fields = imu_fields_many(*columns)
    assert len(fields) == len(raws)
    for got, raw in zip(fields, raws):
        msg = cdr.imu(raw)
        w, a = msg.angular_velocity, msg.linear_acceleration
        if got is None:
            assert (not math.isfinite(w.x + w.y + w.z + a.x + a.y + a.z)
                    or msg.angular_velocity_covariance[0] == -1.0
                    or msg.linear_acceleration_covariance[0] == -1.0)
            continue
        assert C.check_imu(msg) == ""
        want = C.imu_fields(msg)
        assert repr(tuple(got)) == repr(tuple(want))
        assert all(type(x) is type(y) for x, y in zip(got, want))
        for frd in (False, True):
            assert repr(C.imu_from_fields(got, frd)) == repr(C.imu_from_msg(msg, frd))


def test_bulk_decoding_refuses_batches_of_mixed_layouts():
    stamp, v = Time(sec=5, nanosec=7), [0.5] * 85
    imus = [serialize_message(_imu(stamp, "imu", v[:37])) for _ in range(2)]
    assert cdr.imu_columns(imus) is not None
    for mixed in ([serialize_message(_imu(stamp, f, v[:37])) for f in ("imu", "imv")],
                  [serialize_message(_imu(stamp, f, v[:37])) for f in ("imu", "imu_2")],
                  [imus[0], imus[0] + b"\x00"], [imus[0], imus[0][:-8]],
                  [imus[0], b"\x00\x00" + imus[0][2:]]):
        assert cdr.imu_columns(mixed) is None
    odoms = [serialize_message(_odometry(stamp, "enu", c, v)) for c in ("a", "a", "b")]
    assert cdr.odometry_many(odoms[:2]) is not None and cdr.odometry_many(odoms) is None


def _fix(stamp, frame, status, service, v, cov_type) -> NavSatFix:
    """A NavSatFix with every field given (``v``: latitude, longitude, altitude, then the 9
    position covariance entries)."""
    m = NavSatFix()
    m.header.stamp, m.header.frame_id = stamp, frame
    m.status.status, m.status.service = status, service
    m.latitude, m.longitude, m.altitude = v[0:3]
    m.position_covariance = v[3:12]
    m.position_covariance_type = cov_type
    return m


@SETTINGS
@given(STAMPS, TEXT, st.integers(-2, 2), st.integers(0, 15), st.lists(FLOATS, min_size=12,
                                                                       max_size=12),
       st.integers(0, 3))
def test_fast_nav_sat_fix_decoding_equals_rosbags(stamp, frame, status, service, v, cov_type):
    _decoded_equal(_fix(stamp, frame, status, service, v, cov_type), "sensor_msgs/msg/NavSatFix")


@SETTINGS
@given(st.lists(st.tuples(STAMPS, st.integers(-2, 2), st.integers(0, 15),
                          st.lists(FLOATS | st.sampled_from([0.0, -0.0]), min_size=12,
                                   max_size=12), st.integers(0, 3)), min_size=1, max_size=6),
       TEXT, st.booleans())
def test_bulk_fix_decoding_equals_decoding_one_by_one(items, frame, constant_covariance):
    """A batch of NavSatFix of one frame id: status, service, position, covariance (constant
    over the batch or not) and its type per message."""
    if constant_covariance:
        c0 = items[0][3][3:]
        items = [(stamp, status, service, v[:3] + c0, kind)
                 for stamp, status, service, v, kind in items]
    msgs = [_fix(stamp, frame, status, service, v, kind)
            for stamp, status, service, v, kind in items]
    _bulk_equals_one_by_one(msgs, "sensor_msgs/msg/NavSatFix")
    raws = [serialize_message(m) for m in msgs]
    other = serialize_message(_fix(items[0][0], frame + "x", 0, 1, [0.5] * 12, 0))
    assert cdr.nav_sat_fix_many(raws + [other]) is None
    assert cdr.nav_sat_fix_many(raws + [raws[0] + b"\x00"]) is None


def test_big_endian_cdr_goes_to_rosbags():
    ts = io.typestore()
    Imu_, Header, Time_ = (ts.types[n] for n in ("sensor_msgs/msg/Imu", "std_msgs/msg/Header",
                                                 "builtin_interfaces/msg/Time"))
    V3, Q = ts.types["geometry_msgs/msg/Vector3"], ts.types["geometry_msgs/msg/Quaternion"]
    msg = Imu_(header=Header(stamp=Time_(sec=5, nanosec=7), frame_id="slave_imu"),
               orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0), orientation_covariance=np.zeros(9),
               angular_velocity=V3(x=0.1, y=0.2, z=0.3), angular_velocity_covariance=np.zeros(9),
               linear_acceleration=V3(x=1.0, y=2.0, z=9.8),
               linear_acceleration_covariance=np.zeros(9))
    raw = bytes(ts.serialize_cdr(msg, "sensor_msgs/msg/Imu", little_endian=False))
    assert raw[:2] == b"\x00\x00"
    decoded = cdr.decoder("sensor_msgs/msg/Imu", ts)(raw)
    assert (decoded.angular_velocity.y, decoded.header.stamp.nanosec) == (0.2, 7)


def _round_trip(msg):
    raw = cdr.encoder(io.type_string(type(msg)))(msg)
    assert deserialize_message(raw, type(msg)) == msg
    reference = io.typestore().deserialize_cdr(raw, io.type_string(type(msg)))
    assert _fields(reference) == _fields(msg)


@SETTINGS
@given(STAMPS, TEXT, st.lists(FLOATS, min_size=3, max_size=3), FLOATS)
def test_vector3_stamped_and_float64_encoding_round_trips(stamp, frame, v, x):
    m = Vector3Stamped()
    m.header.stamp, m.header.frame_id = stamp, frame
    m.vector.x, m.vector.y, m.vector.z = v
    _round_trip(m)
    _round_trip(Float64(data=x))


@SETTINGS
@given(STAMPS, TEXT, TEXT, st.lists(FLOATS, min_size=85, max_size=85))
def test_odometry_encoding_round_trips(stamp, frame, child, v):
    _round_trip(_odometry(stamp, frame, child, v))


@SETTINGS
@given(STAMPS, TEXT, st.integers(-2, 2), st.integers(0, 15),
       st.lists(FLOATS, min_size=12, max_size=12), st.integers(0, 3))
def test_nav_sat_fix_encoding_round_trips(stamp, frame, status, service, v, cov_type):
    _round_trip(_fix(stamp, frame, status, service, v, cov_type))


STATUS = st.builds(
    lambda level, name, message, hw, kvs: DiagnosticStatus(
        level=bytes([level]), name=name, message=message, hardware_id=hw,
        values=[KeyValue(key=k, value=v) for k, v in kvs]),
    st.integers(0, 3), TEXT, TEXT, TEXT, st.lists(st.tuples(TEXT, TEXT), max_size=6))


@SETTINGS
@given(STATUS, STAMPS, TEXT, st.lists(STATUS, max_size=3))
def test_diagnostics_encoding_round_trips(status, stamp, frame, statuses):
    _round_trip(status)
    arr = DiagnosticArray(status=statuses)
    arr.header.stamp, arr.header.frame_id = stamp, frame
    raw = cdr.encoder("diagnostic_msgs/msg/DiagnosticArray")(arr)
    assert deserialize_message(raw, DiagnosticArray) == arr


@SETTINGS
@given(STATUS, STAMPS, st.lists(st.tuples(TEXT | st.text(ROS_CHARACTERS, max_size=1100), TEXT | st.sampled_from(
    ["a" * 1023, "b" * 1024, "\u00e9" * 600, "%s", ""])), max_size=8))
def test_a_status_made_of_texts_encodes_as_its_key_values(status, stamp, kvs):
    """cdr.DiagnosticStatus.from_texts (values packed by slices; long texts one by one)
    against the same status with its KeyValue list: the same bytes alone and in an array
    (after a status ending anywhere modulo 4), and the KeyValues it gives when read."""
    keys, texts = tuple(k for k, _ in kvs), [v for _, v in kvs]
    level = status.level
    made = cdr.DiagnosticStatus.from_texts(level, status.name, status.message,
                                           status.hardware_id, keys, texts)
    listed = cdr.DiagnosticStatus(level, status.name, status.message, status.hardware_id,
                                  [cdr.KeyValue(k, v) for k, v in kvs])
    reference = DiagnosticStatus(level=level, name=status.name, message=status.message,
                                 hardware_id=status.hardware_id,
                                 values=[KeyValue(key=k, value=v) for k, v in kvs])
    raw = cdr.encode_diagnostic_status(made)
    assert raw == cdr.encode_diagnostic_status(listed) == cdr.encode_diagnostic_status(reference)
    assert deserialize_message(raw, DiagnosticStatus) == reference
    arr = cdr.DiagnosticArray(cdr.Header(cdr.Time(stamp.sec, stamp.nanosec)), [status, made])
    raw = cdr.encode_diagnostic_array(arr)
    want = DiagnosticArray(status=[status, reference])
    want.header.stamp = stamp
    assert deserialize_message(raw, DiagnosticArray) == want
    assert [(kv.key, kv.value) for kv in made.values] == kvs
    assert cdr.encode_diagnostic_status(made) == cdr.encode_diagnostic_status(listed)
    made.values = made.values[:1]
    assert deserialize_message(cdr.encode_diagnostic_status(made), DiagnosticStatus).values \
        == reference.values[:1]


def test_other_types_are_left_to_rclpy():
    from rosgraph_msgs.msg import Clock

    assert cdr.encoder("rosgraph_msgs/msg/Clock") is serialize_message
    m = Clock(clock=Time(sec=3, nanosec=4))
    assert deserialize_message(cdr.encoder("rosgraph_msgs/msg/Clock")(m), Clock) == m


# ---------------------------------------------------------------------------- align-bag's outputs
VEC3 = st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3).map(np.array)
UNIT_QUATS = st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(
    lambda q: np.linalg.norm(q) > 0.1).map(lambda q: np.array(q) / np.linalg.norm(q))
VALUES = st.dictionaries(TEXT, st.one_of(st.integers(-10**9, 10**9), st.floats(), TEXT,
                                         VEC3, st.booleans()), max_size=8)


@st.composite
def alignment_outputs(draw):
    from transfer_alignment.align.types import AlignmentOutput, AlignmentState, NavSolution

    t = draw(st.floats(0.0, 2e9))
    nav = NavSolution(t, draw(UNIT_QUATS), draw(VEC3), draw(st.floats(-1.5, 1.5)),
                      draw(st.floats(-3.1, 3.1)), draw(st.floats(-100.0, 1e4)), draw(VEC3))
    extra = draw(st.dictionaries(st.sampled_from(["lever_arm_m", "master_latency_s"]),
                                 st.tuples(VEC3, VEC3), max_size=2))
    return AlignmentOutput(
        t=t, state=draw(st.sampled_from(list(AlignmentState))), phi_enu=draw(VEC3) * 1e-3,
        gyro_bias_flu=draw(VEC3) * 1e-6, accel_bias_flu=draw(VEC3) * 1e-4,
        phi_std=np.abs(draw(VEC3)) * 1e-4, gyro_bias_std_flu=np.abs(draw(VEC3)) * 1e-7,
        accel_bias_std_flu=np.abs(draw(VEC3)) * 1e-5, xi=draw(st.floats(0.1, 1e3)),
        innovation=np.array(draw(st.lists(st.floats(-1.0, 1.0), max_size=6))), nav=nav,
        reason=draw(TEXT), diagnostics=draw(st.dictionaries(TEXT, st.integers(0, 10**6),
                                                            max_size=6)),
        extra=extra, quality=draw(st.floats(0.0, 1.0)), advice=draw(TEXT))


@SETTINGS
@given(alignment_outputs(), st.one_of(st.none(), st.tuples(st.floats(-1.5, 1.5),
                                                           st.floats(-3.1, 3.1),
                                                           st.floats(-100.0, 1e4))),
       VALUES, TEXT, TEXT)
def test_align_bag_writes_the_node_messages(out, origin, values, world, slave):
    # The live node builds rclpy messages; align-bag fills cdr's plain objects with the same
    # builder.  Its bytes must deserialise (rclpy) to the node's message and equal the
    # encoding of the node's message itself (rclpy leaves padding unset, so no byte compare
    # with serialize_message).
    from transfer_alignment.ros.convert import MessageTypes
    from transfer_alignment.ros.outputs import OUTPUT_TOPICS, OutputBuilder

    frames = {"world_frame": world, "slave_frame": slave}
    node = OutputBuilder(frames, "alignment: alignment", "imu-1", "achinf")
    offline = OutputBuilder(frames, "alignment: alignment", "imu-1", "achinf",
                            MessageTypes(**cdr.MESSAGE_CLASSES))
    live, plain = node.build(out, origin, values), offline.build(out, origin, values)
    for name, (_, cls) in OUTPUT_TOPICS.items():
        encode = cdr.encoder(io.type_string(cls))
        raw = encode(getattr(plain, name))
        assert deserialize_message(raw, cls) == getattr(live, name), name
        assert raw == encode(getattr(live, name)), name
    arr = DiagnosticArray(status=[live.status])
    arr.header.stamp = live.misalignment.header.stamp
    st_ = arr.header.stamp
    raw = cdr.encode_diagnostic_array(
        cdr.DiagnosticArray(cdr.Header(cdr.Time(st_.sec, st_.nanosec)), [plain.status]))
    assert deserialize_message(raw, DiagnosticArray) == arr


@pytest.mark.parametrize("labels, n", [(["full15,full21"], 2), (["a"], 0), (["ab", "abc"], 3),
                                       ([], 1)])
def test_the_multi_array_encoder_is_rclpy_s_layout_with_zero_padding(labels, n):
    """The model weights' encoder: rclpy decodes it to the same message, its length is
    rclpy's, and the same message gives the same bytes (rclpy leaves its padding unset)."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=lb, size=n, stride=n) for lb in labels]
    msg.data = [0.25 * (i + 1) for i in range(n)]
    raw = cdr.encode_float64_multi_array(msg)
    assert deserialize_message(raw, Float64MultiArray) == msg
    assert len(raw) == len(serialize_message(msg))
    assert raw == cdr.encoder("std_msgs/msg/Float64MultiArray")(msg)


def test_the_recorded_schemas_are_the_typestore_s(tmp_path):
    """bag/schemas.py against rosbags' Jazzy typestore: the same definitions and hashes, the
    module's text as its generator writes it, and BagWriter's connection of an output type
    (from the table) equal to the typestore's."""
    from pathlib import Path

    from transfer_alignment.bag import schemas

    ts = io.typestore()
    assert schemas.SCHEMAS == schemas.generate(ts)
    text = Path(schemas.__file__).read_text()
    assert text.endswith(schemas._MARK + schemas.source(schemas.SCHEMAS))
    with io.BagWriter(tmp_path / "bag") as bag:
        for msgtype in schemas.TYPES:
            conn = bag.add_topic("/" + msgtype.replace("/", "_"), msgtype)
            msgdef, _ = ts.generate_msgdef(msgtype, ros_version=2)
            assert (conn.msgdef.data, conn.digest) == (msgdef, ts.hash_rihs01(msgtype))
            assert conn.msgdef.format.name == "MSG"
        with pytest.raises(io.BagError, match="not a ROS 2 Jazzy type"):
            bag.add_topic("/x", "nope_msgs/msg/Nothing")


@pytest.mark.parametrize("weights", [{"full15": 0.75, "full21": 0.25}, {"a": 1}, {}])
def test_the_model_weights_message_encodes_as_rclpy_s(weights):
    """outputs.model_weights_msg (bag/messages.py's objects) against the rclpy message of the
    same weights: the same bytes, which rclpy decodes to that message."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    from transfer_alignment.ros.outputs import model_weights_msg

    class Out:
        model_weights = weights

    msg = Float64MultiArray()
    n = len(weights)
    msg.layout.dim = [MultiArrayDimension(label=",".join(weights), size=n, stride=n)]
    msg.data = [float(w) for w in weights.values()]
    raw = cdr.encoder("std_msgs/msg/Float64MultiArray")(model_weights_msg(Out()))
    assert raw == cdr.encode_float64_multi_array(msg)
    assert deserialize_message(raw, Float64MultiArray) == msg

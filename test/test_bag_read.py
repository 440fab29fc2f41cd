"""align-bag on bags it did not write: other topic names (remapped), a namespace, extra topics,
sqlite3 storage, rosbags' serialiser (other padding) and big-endian CDR, a bare .mcap file all
give the estimates of the plain bag; unusable bags end in a one-line error and exit code 1."""
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer

from transfer_alignment.bag import align, io, make, mcap
from transfer_alignment.bag.io import BagError

SCENARIO = {"extends": "short", "duration_s": 8.0, "align_duration_s": 6.0}
SEED = 5
RENAMED = {"/slave/imu": "/wing/imu/data", "/master/odometry": "/ins/odom",
           "/master/fix": "/ins/fix", "/master/imu": "/ins/imu"}
CLI = [sys.executable, "-m", "transfer_alignment.cli"]


@pytest.fixture(scope="module")
def plain(tmp_path_factory):
    """A make-bag bag and align-bag's outputs on it."""
    bag, _, _ = make.make_bag(SCENARIO, SEED, tmp_path_factory.mktemp("plain") / "flight")
    params, node, _ = align.load_parameters(str(bag / make.PARAMS_FILE), {})
    result = align.align_bag(bag, tmp_path_factory.mktemp("plain_out") / "out", params, node)
    assert len(result.outputs) > 40
    return bag, params, node, result


def rewrite(src, dst, names, storage="sqlite3", extra=True, big_endian=(), version=8):
    """Copy ``src`` into a new bag written by rosbags itself (its serialiser, another storage and
    format version) with topics renamed by ``names``, optional extra topics interleaved and the
    ``big_endian`` topics in big-endian CDR."""
    ts = io.typestore()
    String = ts.types["std_msgs/msg/String"]
    with io.open_bag(src) as reader, Writer(dst, version=version,
                                            storage_plugin=StoragePlugin[storage.upper()]) as w:
        types = io.topic_types(reader)
        conns = {t: w.add_connection(names.get(t, t), types[t], typestore=ts) for t in types}
        if extra:
            text = w.add_connection("/camera/status", "std_msgs/msg/String", typestore=ts)
            pose = w.add_connection("/vehicle/pose", "geometry_msgs/msg/PoseStamped",
                                    typestore=ts)
            decoy = w.add_connection("/spare/imu", "sensor_msgs/msg/Imu", typestore=ts)
        for k, (topic, log_ns, raw) in enumerate(io.messages(reader)):
            msg = ts.deserialize_cdr(raw, types[topic])
            data = ts.serialize_cdr(msg, types[topic], little_endian=topic not in big_endian)
            w.write(conns[topic], log_ns, data)
            if extra and k % 20 == 0:
                w.write(text, log_ns, ts.serialize_cdr(String(data=f"frame {k}"),
                                                       "std_msgs/msg/String"))
                w.write(pose, log_ns, ts.serialize_cdr(_pose(ts, log_ns),
                                                       "geometry_msgs/msg/PoseStamped"))
            if extra and topic == "/slave/imu" and k % 7 == 0:
                msg.angular_velocity.x += 1.0       # another IMU, never to be used
                w.write(decoy, log_ns, ts.serialize_cdr(msg, types[topic]))
    return dst


def _pose(ts, log_ns):
    T = ts.types
    return T["geometry_msgs/msg/PoseStamped"](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
            sec=log_ns // 10**9, nanosec=log_ns % 10**9), frame_id="map"),
        pose=T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=1.0, y=2.0,
                                                                               z=3.0),
                                         orientation=T["geometry_msgs/msg/Quaternion"](
                                             x=0.0, y=0.0, z=0.0, w=1.0)))


def same_estimates(a, b):
    assert len(a.outputs) == len(b.outputs)
    for x, y in zip(a.outputs, b.outputs):
        assert x.t == y.t and x.state == y.state
        for f in ("phi_enu", "gyro_bias_flu", "accel_bias_flu", "phi_std"):
            np.testing.assert_array_equal(getattr(x, f), getattr(y, f))


def test_renamed_topics_in_a_foreign_sqlite3_bag_give_the_same_estimates(plain, tmp_path):
    bag, params, node, ref = plain
    foreign = rewrite(bag, tmp_path / "foreign", RENAMED, big_endian=("/master/odometry",))
    remap = io.parse_remaps([f"{v}:={k.lstrip('/')}" for k, v in RENAMED.items()])
    result = align.align_bag(foreign, tmp_path / "out", params, node, remap=remap)
    assert result.topics == {k.lstrip("/"): v for k, v in RENAMED.items()}
    assert result.messages == ref.messages       # the extra topics are not read
    same_estimates(result, ref)


def test_a_namespaced_bag_and_a_bare_mcap_file_give_the_same_estimates(plain, tmp_path):
    bag, params, node, ref = plain
    ns = rewrite(bag, tmp_path / "ns", {t: "/left_wing" + t for t in RENAMED}, "mcap",
                 extra=False, version=9)
    result = align.align_bag(ns, tmp_path / "out", params, node, namespace="/left_wing")
    same_estimates(result, ref)
    with io.open_bag(tmp_path / "out") as reader:
        assert "/left_wing/alignment/misalignment" in io.topic_types(reader)
    bare = align.align_bag(bag / "flight.mcap", tmp_path / "out2", params, node)
    same_estimates(bare, ref)


def test_a_bag_without_the_inputs_lists_its_topics_and_suggests_a_remap(plain, tmp_path):
    bag = rewrite(plain[0], tmp_path / "renamed", RENAMED)
    with pytest.raises(BagError) as err:
        align.align_bag(bag, tmp_path / "out", plain[1], plain[2])
    text = str(err.value)
    assert "/wing/imu/data  [sensor_msgs/msg/Imu]" in text and "--remap" in text
    with pytest.raises(BagError, match="needs sensor_msgs/msg/Imu"):
        align.input_topics({"/ins/odom": "nav_msgs/msg/Odometry"}, "/",
                           {"/ins/odom": "/slave/imu"})


def test_reading_mcap_chunks_directly_keeps_rosbags_order(plain, tmp_path):
    """The direct chunk reader against rosbags' reader: the same messages in the same order,
    also within time bounds, from a bare .mcap file, and from a bag whose chunks overlap in
    time (written out of order: rosbags' merge is used then)."""
    bag = plain[0]
    shuffled = tmp_path / "shuffled"
    with io.open_bag(bag) as reader, Writer(shuffled, version=9,
                                            storage_plugin=StoragePlugin.MCAP) as w:
        types = io.topic_types(reader)
        conns = {t: w.add_connection(t, types[t], typestore=io.typestore()) for t in types}
        items = list(io.messages(reader))
        span = items[-1][1] - items[0][1] + 1
        items = [(t, log_ns + k * span, raw) for k in range(4) for t, log_ns, raw in items]
        for i in np.random.default_rng(1).permutation(len(items)):     # > 1 MB: 3+ chunks
            topic, log_ns, raw = items[i]
            w.write(conns[topic], log_ns, raw)
    for path, direct in ((bag, True), (bag / "flight.mcap", True), (shuffled, False)):
        with io.open_bag(path) as reader:
            assert (mcap.chunk_batches(reader, {"/slave/imu"}, None, None) is not None) == direct
            t0 = reader.start_time
            for topics, lo, hi in ((None, None, None),
                                   (["/slave/imu", "/master/fix"], t0 + 10**9, t0 + 3 * 10**9)):
                conns = [c for c in reader.connections if topics is None or c.topic in topics]
                ours = list(io.messages(reader, topics, lo, hi))
                theirs = [(c.topic, t, raw) for c, t, raw in reader.messages(conns, lo, hi)]
                assert ours == theirs and len(ours) > 100


def test_writing_mcap_chunks_directly_gives_rosbags_bytes(plain, tmp_path):
    """BagWriter's direct mcap writer (a message at a time, and runs of messages of one log
    time as align-bag writes an epoch) against rosbags' Writer.write: the same messages (out
    of time order too, over several chunks, compressed by chunk and not) give the same files
    byte for byte, and the same metadata.yaml; other storages are left to rosbags."""
    from rosbags.rosbag2 import CompressionFormat, CompressionMode

    with io.open_bag(plain[0]) as reader:
        types = io.topic_types(reader)
        items = list(io.messages(reader))
    span = items[-1][1] - items[0][1] + 1
    items = [(t, log_ns + k * span, raw) for k in range(3) for t, log_ns, raw in items]
    order = np.random.default_rng(2).permutation(len(items))
    order[:len(order) // 2].sort()
    # Runs of 1 to 12 messages share the log time of their first.
    sizes = np.random.default_rng(3).integers(1, 13, size=len(items)).tolist()
    runs, k = [], 0
    while k < len(order):
        run = [items[i] for i in order[k:k + sizes[k]]]
        runs.append([(t, run[0][1], raw) for t, _, raw in run])
        k += len(run)

    def write(path, compression, how):      # one bag name: the mcap file holds it
        path.parent.mkdir()
        w = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        if compression is not None:
            w.set_compression(compression, CompressionFormat.ZSTD)
        with w:
            conns = {t: w.add_connection(t, types[t], typestore=io.typestore()) for t in types}
            direct = mcap.direct_writer(w)
            if compression == CompressionMode.MESSAGE:
                assert direct is None
                return
            put, put_many = direct if how != "rosbags" else (w.write, None)
            for run in runs:
                if how == "many":
                    put_many(run[0][1], [(conns[topic], raw) for topic, _, raw in run])
                else:
                    for topic, log_ns, raw in run:
                        put(conns[topic], log_ns, raw)
        return (path / "bag.mcap").read_bytes(), (path / "metadata.yaml").read_text()

    for k, compression in enumerate((CompressionMode.STORAGE, None)):
        theirs = write(tmp_path / f"rosbags{k}" / "bag", compression, "rosbags")
        assert len(theirs[0]) > 3 * 2 ** 20 / (20 if compression else 1)
        for how in ("one", "many"):
            assert write(tmp_path / f"{how}{k}" / "bag", compression, how) == theirs, how
    write(tmp_path / "per_message" / "bag", CompressionMode.MESSAGE, "one")
    with Writer(tmp_path / "sqlite", version=9) as w:
        assert mcap.direct_writer(w) is None


def run_cli(*args, env=None):
    return subprocess.run(CLI + [str(a) for a in args], capture_output=True, text=True,
                          timeout=120, env=env or dict(os.environ))


def assert_clear_error(proc, *phrases):
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stderr.startswith("error: "), proc.stderr
    for phrase in phrases:
        assert phrase in proc.stderr, proc.stderr


def test_cli_remaps_a_foreign_bag(plain, tmp_path):
    foreign = rewrite(plain[0], tmp_path / "foreign", RENAMED)
    proc = run_cli("align-bag", foreign, "--output", tmp_path / "out", "--params-file",
                   plain[0] / make.PARAMS_FILE, *sum((["--remap", f"{v}:={k.lstrip('/')}"]
                                                      for k, v in RENAMED.items()), []))
    assert proc.returncode == 0, proc.stderr
    assert "slave/imu <- /wing/imu/data" in proc.stdout
    assert "FREE_INERTIAL" in proc.stdout


def test_unusable_bags_end_in_a_one_line_error(plain, tmp_path):
    bag = plain[0]
    out = tmp_path / "out"
    assert_clear_error(run_cli("align-bag", tmp_path / "nowhere", "-o", out),
                       "no such file or directory")
    (tmp_path / "empty").mkdir()
    assert_clear_error(run_cli("align-bag", tmp_path / "empty", "-o", out), "not a rosbag2")
    garbage = tmp_path / "garbage"
    shutil.copytree(bag, garbage)
    (garbage / "metadata.yaml").write_text("rosbag2_bagfile_information: [1, 2\n")
    assert_clear_error(run_cli("align-bag", garbage, "-o", out), "cannot open the bag")

    truncated = tmp_path / "truncated"
    shutil.copytree(bag, truncated)
    mcap = truncated / "flight.mcap"
    os.truncate(mcap, mcap.stat().st_size // 2)
    assert_clear_error(run_cli("align-bag", truncated, "-o", out), "corrupt or truncated")

    corrupt = tmp_path / "corrupt"
    shutil.copytree(bag, corrupt)
    data = bytearray((corrupt / "flight.mcap").read_bytes())
    middle = len(data) // 3
    data[middle:middle + 4096] = os.urandom(4096)
    (corrupt / "flight.mcap").write_bytes(bytes(data))
    proc = run_cli("align-bag", corrupt, "-o", out)
    assert_clear_error(proc, "corrupt")
    assert len(proc.stderr.strip().splitlines()) == 1

    db = rewrite(bag, tmp_path / "db", {}, extra=False)
    db3 = next(db.glob("*.db3"))
    os.truncate(db3, db3.stat().st_size // 2)
    assert_clear_error(run_cli("align-bag", db, "-o", tmp_path / "out_db"), "corrupt")

    renamed = rewrite(bag, tmp_path / "renamed", RENAMED)
    assert_clear_error(run_cli("align-bag", renamed, "-o", tmp_path / "out_r"), "--remap",
                       "/ins/odom  [nav_msgs/msg/Odometry]")
    assert_clear_error(run_cli("align-bag", bag, "-o", bag), "exists already")


def test_refused_parameters_name_the_parameter(plain, tmp_path):
    proc = run_cli("align-bag", plain[0], "-o", tmp_path / "out", "-p", "filter:=ukf")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "filter" in proc.stderr
    proc = run_cli("align-bag", plain[0], "-o", tmp_path / "out", "-p", "no_such:=1")
    assert proc.returncode == 2 and "no_such" in proc.stderr

"""align-bag against independent references: on a bag of a simulated flight it gives the
aligner's own estimates on that flight (fed without messages or bags), and on the bundled demo
flight it reaches ALIGNED with estimates near the truth beside the bag."""
import math
import subprocess
import sys

import numpy as np
import pytest

from test_bag_roundtrip import read_back
from transfer_alignment.align.aligner import Aligner
from transfer_alignment.align.types import AlignmentState
from transfer_alignment.bag import align, cdr, demo_bag, io, make
from transfer_alignment.eval import metrics
from transfer_alignment.eval.run import installation_params
from transfer_alignment.sim import simulate

DEG_H = math.pi / 180.0 / 3600.0
ARCMIN = math.pi / 180.0 / 60.0


def test_align_bag_gives_the_aligners_estimates_on_the_simulated_flight(tmp_path):
    """The reference: the aligner fed the simulator's samples directly, at the stamps the
    messages carry (whole nanoseconds).  The messages differ from the samples by rounding only
    (a normalised quaternion, the body-frame twist, degrees)."""
    scenario = {"extends": "short", "duration_s": 30.0, "align_duration_s": 25.0}
    bag, truth, _ = make.make_bag(scenario, 7, tmp_path / "flight", start_time_s=0.0)
    params, node, _ = align.load_parameters(str(bag / make.PARAMS_FILE), {})
    result = align.align_bag(bag, tmp_path / "out", params, node)
    flight = simulate(scenario, seed=7)
    assert params == {**params, **installation_params(flight.truth)}
    events = ((kind, s._replace(t=float(make.bag_seconds(0, [t])[0])))
              for kind, t, s in flight.events())
    reference = Aligner(params).run(events)
    assert [o.t for o in result.outputs] == [o.t for o in reference]
    for a, b in zip(result.outputs, reference):
        assert a.state == b.state
        np.testing.assert_allclose(a.phi_enu, b.phi_enu, rtol=0, atol=1e-13)
        np.testing.assert_allclose(a.gyro_bias_flu, b.gyro_bias_flu, rtol=0, atol=1e-9 * DEG_H)
        np.testing.assert_allclose(a.accel_bias_flu, b.accel_bias_flu, rtol=0, atol=1e-13)


def test_shadow_filters_are_written_as_each_filter_alone_would_give(tmp_path):
    """shadow_filters: the output bag holds alignment/<filter>/... for each shadow, equal to
    align-bag run with that filter as the main one; the main outputs are unchanged."""
    scenario = {"extends": "short", "duration_s": 12.0, "align_duration_s": 10.0}
    bag, _, _ = make.make_bag(scenario, 5, tmp_path / "flight", start_time_s=0.0)
    params, node, _ = align.load_parameters(str(bag / make.PARAMS_FILE), {})
    side = align.align_bag(bag, tmp_path / "side", params, {**node, "shadow_filters": "kf,hinf"})
    main = align.align_bag(bag, tmp_path / "main", params, node)
    written = read_back(tmp_path / "side")
    assert set(side.shadow_outputs) == {"kf", "hinf"} - {params["filter"]}
    assert [o.phi_enu.tolist() for o in side.outputs] == [o.phi_enu.tolist()
                                                          for o in main.outputs]
    for name, outs in side.shadow_outputs.items():
        alone = align.align_bag(bag, tmp_path / name, {**params, "filter": name}, node)
        assert len(outs) == len(alone.outputs) > 50
        mis = written[f"/alignment/{name}/misalignment"]
        xi = written[f"/alignment/{name}/xi"]
        assert len(mis) == len(xi) == len(outs)
        for (_, m), (_, x), a in zip(mis, xi, alone.outputs):
            assert (m.vector.x, m.vector.y, m.vector.z) == tuple(a.phi_enu)
            assert x.data == a.xi or (math.isnan(x.data) and math.isnan(a.xi))
        gyro = written[f"/alignment/{name}/gyro_bias"][-1][1].vector
        assert (gyro.x, gyro.y, gyro.z) == tuple(alone.outputs[-1].gyro_bias_flu)
    assert "filters side by side" in align.summary(side)


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    bag = demo_bag()
    out = tmp_path_factory.mktemp("demo") / "aligned"
    proc = subprocess.run([sys.executable, "-m", "transfer_alignment.cli", "align-bag",
                           str(bag), "--output", str(out), "--params-file",
                           str(bag / make.PARAMS_FILE)], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    params, node, _ = align.load_parameters(str(bag / make.PARAMS_FILE), {})
    result = align.align_bag(bag, tmp_path_factory.mktemp("demo2") / "aligned", params, node)
    return bag, proc.stdout, result, make.load_truth(bag / make.TRUTH_FILE)


def test_the_demo_bag_is_small_and_self_contained(demo):
    bag = demo[0]
    size = sum(f.stat().st_size for f in bag.iterdir())
    assert size < 10e6
    assert {p.name for p in bag.iterdir()} >= {"metadata.yaml", make.TRUTH_FILE,
                                               make.PARAMS_FILE}


def test_the_demo_params_file_holds_the_whole_table_and_the_flights_installation(demo):
    """Regenerate it with ``make.write_params(bag, make.load_truth(bag / 'truth.npz'))``."""
    from transfer_alignment.align.params import PARAMETERS
    from transfer_alignment.ros.node_params import read_params_file

    bag, _, _, truth = demo
    values = read_params_file(bag / make.PARAMS_FILE)
    assert set(values) == {p.name for p in PARAMETERS}
    for name, value in installation_params(truth).items():
        assert values[name] == pytest.approx(value, abs=1e-12), name


def test_demo_alignment_reaches_aligned_with_estimates_near_the_truth(demo):
    _, stdout, result, truth = demo
    outs = result.outputs
    assert metrics.first_time_in_state(outs, AlignmentState.ALIGNED) is not None
    k = metrics.end_of_alignment(outs)
    assert k is not None and outs[k - 1].state == AlignmentState.ALIGNED
    errors = metrics.run_errors(outs, truth)
    # At the end of the alignment: the paper's arcminute-level attitude and the slave gyro
    # drift (1.2 deg/h per axis) estimated to a fraction of itself.
    level = np.hypot(errors.attitude_enu[k, 0], errors.attitude_enu[k, 1]) / ARCMIN
    assert level < 1.0 and abs(errors.attitude_enu[k, 2]) / ARCMIN < 3.0
    assert np.all(np.abs(errors.gyro_bias_flu[k]) < 0.5 * np.abs(truth.gyro_bias_flu))
    assert "ALIGNED after" in stdout and "truth" in stdout


def test_summary_outputs_keep_the_first_the_first_aligned_and_the_last():
    from types import SimpleNamespace

    S = AlignmentState
    outs = [SimpleNamespace(t=float(k), state=s) for k, s in enumerate(
        [S.ALIGNING, S.ALIGNING, S.ALIGNED, S.ALIGNING, S.ALIGNED, S.FREE_INERTIAL])]
    kept = align.SummaryOutputs()
    assert kept.kept() == [] and kept.count == 0
    for o in outs:
        kept.add(o)
    assert kept.count == 6 and [o.t for o in kept.kept()] == [0.0, 2.0, 5.0]
    assert metrics.first_time_in_state(kept.kept(), S.ALIGNED) == 2.0
    once = align.SummaryOutputs()
    once.add(outs[2])
    assert once.kept() == [outs[2]]


def test_streamed_outputs_give_the_same_summary_and_the_same_bag(demo, tmp_path):
    """keep_outputs=False (the command) keeps at most three outputs of each filter, and the
    summary, side by side with a shadow filter too, and the output bag are those of the run
    that keeps every output."""
    bag, stdout, result, truth = demo
    node = {**result.node_params, "shadow_filters": "kf"}
    every = align.align_bag(bag, tmp_path / "every", result.params, node)
    streamed = align.align_bag(bag, tmp_path / "streamed", result.params, node,
                               keep_outputs=False)
    assert streamed.epochs == every.epochs == len(every.outputs) > 100
    assert len(streamed.outputs) <= 3 and all(len(o) <= 3 for o in
                                              streamed.shadow_outputs.values())
    text = align.summary(every, truth).splitlines()
    assert align.summary(streamed, truth).splitlines()[1:] == text[1:]
    small = make.load_truth(bag / make.TRUTH_FILE, at_s=[o.t for o in streamed.outputs])
    assert len(small.t) <= 3 and align.summary(streamed, small).splitlines()[1:] == text[1:]
    assert any(line.startswith("filters side by side") for line in text)
    assert stdout.splitlines()[1:] == align.summary(result, truth).splitlines()[1:]
    raw = []
    for name in ("every", "streamed"):
        with io.open_bag(tmp_path / name) as reader:
            raw.append(list(io.messages(reader)))
    assert raw[0] == raw[1] and len(raw[0]) > 1000


def test_imus_checked_in_bulk_give_what_the_intake_gives_message_by_message(demo, tmp_path):
    """align-bag decodes and checks the IMU messages a chunk at a time (cdr.imu_columns,
    imu_fields.imu_fields_many); on the demo bag with refused slave and master IMU messages
    scattered in (a NaN rate, a rate covariance marked -1, a sum that overflows, a frame id
    that changes for one message, a negative stamp) its outputs and the intake's counters
    are those of the intake fed the messages one by one."""
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import Imu

    from transfer_alignment.ros.intake import MessageIntake

    bag, _, result, _ = demo

    def spoil(k, msg):
        kind = k % 4
        if k == 5:      # once: its chunk is decoded message by message (another layout)
            msg.header.frame_id = msg.header.frame_id[:-1] + "X"
        elif kind == 0:
            msg.angular_velocity.x = math.nan
        elif kind == 1:
            msg.angular_velocity_covariance[0] = -1.0
        elif kind == 2:
            msg.angular_velocity.x = msg.linear_acceleration.z = 1e308
        else:
            msg.header.stamp.sec = -1

    spoilt = tmp_path / "spoilt"
    with io.open_bag(bag) as reader:
        types = io.topic_types(reader)
        with io.BagWriter(spoilt) as out:
            conns = {t: out.add_topic(t, types[t]) for t in types}
            k = 0
            for topic, log_ns, raw in io.messages(reader):
                if types[topic] == "sensor_msgs/msg/Imu":
                    k += 1
                    if k % 97 == 0:
                        msg = deserialize_message(raw, Imu)
                        spoil(k // 97, msg)
                        raw = serialize_message(msg)
                out.write_raw(conns[topic], log_ns, raw)
    bulk = align.align_bag(spoilt, tmp_path / "aligned", result.params, result.node_params)
    with io.open_bag(spoilt) as reader:
        kinds = [type(m).__name__ for topic, _, m in align.decoded_messages(reader, types, bag)
                 if types[topic] == "sensor_msgs/msg/Imu"]
    assert kinds.count("ImuFields") > 0.8 * len(kinds) and kinds.count("Imu") > 100

    intake = MessageIntake(Aligner(result.params), result.node_params)
    handler = {"/slave/imu": intake.on_slave_imu, "/master/odometry": intake.on_master_odometry,
               "/master/fix": intake.on_master_fix, "/master/imu": intake.on_master_imu}
    decode = {t: cdr.decoder(types[t], io.typestore()) for t in types}
    outs = []
    with io.open_bag(spoilt) as reader:
        for topic, _, raw in io.messages(reader):
            if topic in handler:
                outs += handler[topic](decode[topic](raw))
    outs += intake.flush()
    for topic, counters in intake.counters.items():
        got = bulk.intake.counters[topic]
        assert (got.received, got.rejected) == (counters.received, counters.rejected), topic
    rejected = intake.counters["slave/imu"].rejected
    assert {"not finite", "not provided", "bad frame", "bad stamp"} <= set(rejected)
    assert intake.counters["master/imu"].rejected_total > 0
    assert len(bulk.outputs) == len(outs) > 100
    for a, b in zip(bulk.outputs, outs):
        assert a.t == b.t and a.state == b.state
        assert np.array_equal(a.phi_enu, b.phi_enu) and np.array_equal(a.gyro_bias_flu,
                                                                        b.gyro_bias_flu)


def test_align_bag_collects_garbage_rarely_and_restores_the_collector():
    """align_bag's collector settings (align._collecting_rarely): inside, the objects alive
    before frozen and the youngest generation's threshold raised; after, the settings of
    before, also when the run raises."""
    import gc

    seen = []

    @align._collecting_rarely
    def run(fail):
        seen.append((gc.get_threshold()[0], gc.get_freeze_count() > 0))
        if fail:
            raise io.BagError("failed")
        return 7

    before = gc.get_threshold()
    assert run(False) == 7
    with pytest.raises(io.BagError):
        run(True)
    assert seen == [(align.GC_THRESHOLD, True)] * 2
    assert gc.get_threshold() == before and gc.get_freeze_count() == 0

"""``align-bag``: the aligner over a bag's contract input topics as fast as the machine allows,
every output topic into a new bag, and a short summary.

The messages go through the same two modules as in the live node: ros/intake.py
(``MessageIntake``: checks, frames, time order, odometry/fix pairing, conversion) and
ros/outputs.py (``OutputBuilder``: every output message of an epoch; here it fills bag/cdr.py's
plain objects of the same fields, which encode to the bytes of the node's rclpy messages), so
the same messages give the same estimates live and offline.  The inputs are read in log-time
order (the order a subscriber would have received them); the aligner's estimates depend only on
the stamps and the per-topic order.

Outputs: the seven topics of ``OUTPUT_TOPICS`` at every epoch, stamped at the epoch (the slave
stamp) with log time = stamp, and ``/diagnostics`` (a DiagnosticArray of the status) at the
first epoch of every ``diagnostics_period_s`` of bag time, as the node's timer; with the node
parameter ``shadow_filters``, each shadow filter's estimates under ``alignment/<filter>/`` as
the node publishes them; a model with mounting states, ``alignment/mounting`` and
``alignment/mounting_std`` at every epoch; all under ``namespace``.  The status's input ages
are taken at the epoch's stamp.

Topics: the contract's relative names resolved under ``namespace`` (default '/'), or any bag
topic remapped onto them (``{"/imu/data": "slave/imu"}``).  A bag without slave/imu,
master/odometry or master/fix gets a BagError listing its topics and how to remap them.
"""
from __future__ import annotations

import functools
import gc
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Mapping

from . import io
from .io import BagError

#: Contract input topic -> message type; master/imu is optional.
INPUTS = {
    "slave/imu": "sensor_msgs/msg/Imu",
    "master/odometry": "nav_msgs/msg/Odometry",
    "master/fix": "sensor_msgs/msg/NavSatFix",
    "master/imu": "sensor_msgs/msg/Imu",
}
REQUIRED = ("slave/imu", "master/odometry", "master/fix")
#: The node whose params-file sections apply (as the live alignment node's).
NODE_NAME = "/alignment"
DIAGNOSTICS_TOPIC = "/diagnostics"
NS_PER_S = 1_000_000_000


# ---------------------------------------------------------------------------- parameters
def load_parameters(params_file: str | None, overrides: Mapping[str, Any]
                    ) -> tuple[dict, dict, list[str]]:
    """(aligner parameters, node parameters, ignored names): defaults, then the params file's
    sections for :data:`NODE_NAME` (and ``/**``), then ``overrides``, each validated by its
    table.  Node parameters are the alignment node's own (frames and axes of the intake,
    ``diagnostics_period_s``, ...).  An unknown name in ``overrides`` is a ParameterError; in
    the file it is ignored (other nodes of the graph may share the file) and returned."""
    from transfer_alignment.align import params as P
    from transfer_alignment.align.params import ParameterError
    from transfer_alignment.ros.node_params import NODE_PARAMETERS, ROS_BUILTIN, read_params_file

    aligner_names = {p.name for p in P.PARAMETERS}
    node_params = {p.name: p for p in NODE_PARAMETERS}
    values: dict[str, Any] = {}
    ignored: list[str] = []
    if params_file:
        try:
            from_file = read_params_file(params_file, NODE_NAME)
        except (OSError, ValueError) as err:
            raise BagError(f"params file {params_file}: {err}") from None
        for name, value in from_file.items():
            if name in aligner_names or name in node_params:
                values[name] = value
            elif name not in ROS_BUILTIN:
                ignored.append(name)
    for name, value in overrides.items():
        if name not in aligner_names and name not in node_params:
            raise ParameterError(name, "unknown parameter")
        values[name] = value
    aligner = P.validate({k: v for k, v in values.items() if k in aligner_names})
    node = {name: p.validate(values.get(name, p.default)) for name, p in node_params.items()}
    return aligner, node, ignored


# ---------------------------------------------------------------------------- topics
def input_topics(types: Mapping[str, str], namespace: str = "/",
                 remap: Mapping[str, str] | None = None) -> dict[str, str]:
    """{contract input topic: bag topic} of a bag with topic ``types`` ({topic: msgtype}).
    ``remap``: {bag topic: contract topic}, names absolute (io.parse_remaps).  BagError for a
    remapped topic the bag lacks, a wrong type, or a required input missing."""
    remap = dict(remap or {})
    wanted = {io.resolve(c, namespace): c for c in INPUTS}
    chosen: dict[str, str] = {}
    for src, dst in remap.items():
        if src not in types:
            raise BagError(f"--remap {src}:={dst}: the bag has no topic {src}")
        if dst not in wanted:
            names = ", ".join(sorted(wanted))
            raise BagError(f"--remap {src}:={dst}: {dst} is not an input topic ({names})")
        chosen[wanted[dst]] = src
    for name, contract in wanted.items():
        if contract not in chosen and name in types and name not in remap:
            chosen[contract] = name
    for contract, topic in chosen.items():
        if types[topic] != INPUTS[contract]:
            raise BagError(f"topic {topic} has type {types[topic]}, but {contract} needs "
                           f"{INPUTS[contract]}")
    missing = [c for c in REQUIRED if c not in chosen]
    if missing:
        listing = "\n".join(f"  {t}  [{types[t]}]" for t in sorted(types)) or "  (none)"
        raise BagError(
            f"the bag has no {', '.join(io.resolve(c, namespace) for c in missing)}; its "
            f"topics are:\n{listing}\nremap recorded names onto the inputs, e.g. "
            f"--remap /imu/data:={missing[0]}" + ("" if namespace == "/" else
                                                  f" (namespace {namespace})"))
    return chosen


# ---------------------------------------------------------------------------- the run
def decoded_messages(reader, types: Mapping[str, str], source) -> Iterator[tuple[str, int, Any]]:
    """``(bag topic, log time ns, message)`` of the topics ``types`` ({bag topic: msgtype}) of
    an open reader in log-time order.  IMU messages are decoded and checked a batch at a time
    (cdr.imu_columns, ros/imu_fields.py): each one that passes ``convert.check_imu``
    comes as its ``ImuFields``, the others as messages; odometry and fixes are decoded in
    bulk (cdr.BULK), from an indexed mcap chunk without cutting their payloads out first
    (io.message_columns), anything else one by one (cdr.decoder).  BagError naming the first
    corrupt message (of bag ``source``); the messages before it are delivered."""
    from transfer_alignment.ros.imu_fields import imu_fields_many

    from . import cdr

    ts = io.LazyTypestore()
    one = {topic: cdr.decoder(msgtype, ts) for topic, msgtype in types.items()}
    bulk = {topic: cdr.BULK.get(msgtype) for topic, msgtype in types.items()}
    imus = {topic for topic, msgtype in types.items() if msgtype == "sensor_msgs/msg/Imu"}
    n = 0
    for batch in io.message_columns(reader, list(types)):
        # Per topic, its messages in order: decoded ones, or payloads (bytes) to decode below.
        streams = {}
        for topic in set(batch.topics):
            got = None
            try:
                rows = batch.rows(topic)
                if rows is not None and topic in imus:
                    columns = cdr.imu_columns(rows)
                    if columns is not None:
                        got = imu_fields_many(*columns)
                        if None in got:     # refused by the fast test: checked whole
                            got = [f if f is not None else raw
                                   for f, raw in zip(got, batch.payloads(topic))]
                elif rows is not None and bulk[topic] is not None:
                    got = bulk[topic](rows)
            except Exception:  # noqa: BLE001 - decoded one by one below, naming the culprit
                got = None
            streams[topic] = iter(batch.payloads(topic) if got is None else got)
        for topic, log_ns in zip(batch.topics, batch.log_ns):
            n += 1
            msg = next(streams[topic])
            if type(msg) is bytes:
                try:
                    msg = one[topic](msg)
                except Exception as err:  # noqa: BLE001 - a corrupt message payload
                    raise BagError(f"{source}: message {n} ({topic}, log time {log_ns} ns) "
                                   f"is corrupt ({io.describe(err)})") from None
            yield topic, log_ns, msg


def intake_handlers(intake) -> dict[str, Any]:
    """{contract input topic: the ``ros.intake.MessageIntake`` method} for the items of
    :func:`decoded_messages` (an IMU topic's handler takes messages and ImuFields)."""
    from transfer_alignment.ros.imu_fields import ImuFields

    def imu(on_msg, on_fields):
        def handle(msg):
            return on_fields(msg) if type(msg) is ImuFields else on_msg(msg)

        return handle

    return {"slave/imu": imu(intake.on_slave_imu, intake.on_slave_imu_fields),
            "master/odometry": intake.on_master_odometry, "master/fix": intake.on_master_fix,
            "master/imu": imu(intake.on_master_imu, intake.on_master_imu_fields)}


class SummaryOutputs:
    """What :func:`summary` reads of a stream of outputs, in constant memory: the first, the
    first ALIGNED and the latest output (:meth:`kept`, in time order) and the ``count``."""

    __slots__ = ("count", "_first", "_aligned", "_last")

    def __init__(self):
        self.count = 0
        self._first = self._aligned = self._last = None

    def add(self, out) -> None:
        from transfer_alignment.align.types import AlignmentState

        self.count += 1
        if self._first is None:
            self._first = out
        if self._aligned is None and out.state == AlignmentState.ALIGNED:
            self._aligned = out
        self._last = out

    def kept(self) -> list:
        """The kept outputs, in time order, each once."""
        out: list = []
        for o in (self._first, self._aligned, self._last):
            if o is not None and all(o is not k for k in out):
                out.append(o)
        return out


@dataclass
class AlignBagResult:
    """What an align-bag run did: the aligner ``outputs`` (every one, or with
    ``keep_outputs=False`` only the :class:`SummaryOutputs` ones) and their number
    ``epochs``, the ``intake`` (its counters), the ``topics`` used ({contract: bag topic}), the
    number of input ``messages`` read, the bag time they span (``span_s``), the wall time
    (``elapsed_s``) and the output bag with the number of messages ``written``; the aligner
    ``params`` and the ``node_params``; the outputs of each shadow filter
    (``shadow_filters``) in ``shadow_outputs`` (every one, or the kept ones)."""

    outputs: list
    epochs: int
    intake: Any
    topics: dict
    messages: int
    span_s: float
    elapsed_s: float
    output: Path
    written: int
    params: dict
    node_params: dict
    ignored_params: list = field(default_factory=list)
    shadow_outputs: dict = field(default_factory=dict)

    @property
    def real_time_factor(self) -> float:
        """Bag time aligned per wall-clock second."""
        return self.span_s / self.elapsed_s if self.elapsed_s > 0 else math.inf


def _collecting_rarely(run):
    """``run`` with the objects alive before it frozen out of the garbage collector
    (gc.freeze: the modules, numba's and scipy's internals) and the youngest generation
    collected every :data:`GC_THRESHOLD` allocations instead of 700; both restored after.
    align-bag makes a few short-lived objects per message, which made the collector's passes
    8-15 % of its CPU time (834 s flight)."""
    @functools.wraps(run)
    def wrapped(*args, **kwargs):
        threshold = gc.get_threshold()
        gc.freeze()
        gc.set_threshold(GC_THRESHOLD, *threshold[1:])
        try:
            return run(*args, **kwargs)
        finally:
            gc.set_threshold(*threshold)
            gc.unfreeze()

    return wrapped


#: Allocations between two collections of the youngest generation during align-bag.
GC_THRESHOLD = 10_000


@_collecting_rarely
def align_bag(input_bag: str | Path, output: str | Path, params: Mapping[str, Any] | None = None,
              node_params: Mapping[str, Any] | None = None,
              remap: Mapping[str, str] | None = None, namespace: str = "/",
              storage: str = "mcap", overwrite: bool = False,
              progress: bool = False, keep_outputs: bool = True) -> AlignBagResult:
    """Run the aligner over ``input_bag`` and write every output topic to the new bag
    ``output`` (module docstring).  ``params``: aligner parameters (validated; defaults for
    the rest); ``node_params``: the alignment node's own (intake frames and axes,
    ``diagnostics_period_s``; defaults for the rest).  ``keep_outputs=False`` keeps only what
    :func:`summary` reads (:class:`SummaryOutputs`), so that memory stays flat with the length
    of the flight (the ``align-bag`` command)."""
    from transfer_alignment.align import params as P
    from transfer_alignment.align.aligner import Aligner
    from transfer_alignment.align.shadow import SideBySide, parse_shadow_filters
    from transfer_alignment.ros.node_params import NODE_PARAMETERS
    from transfer_alignment.ros.convert import MessageTypes
    from transfer_alignment.ros.intake import MessageIntake
    from transfer_alignment.ros.outputs import (MODEL_WEIGHTS_TOPIC, MOUNTING_TOPICS,
                                                OUTPUT_TOPICS, OutputBuilder, has_mounting,
                                                model_weights_msg, shadow_topics)
    from transfer_alignment.ros.qos import output_qos

    from . import cdr

    params = P.validate(dict(params or {}))
    node_params = {**{p.name: p.default for p in NODE_PARAMETERS}, **(node_params or {})}
    diag_period_ns = round(node_params["diagnostics_period_s"] * NS_PER_S)
    out_path = io.prepare_output(output, overwrite)
    t_start = time.perf_counter()
    with io.open_bag(input_bag) as reader:
        topics = input_topics(io.topic_types(reader), namespace, remap)
        by_bag = {bag: contract for contract, bag in topics.items()}
        counts = {c.topic: c.msgcount for c in reader.connections}
        total = sum(counts[t] for t in by_bag)
        shadows = parse_shadow_filters(node_params["shadow_filters"], params["filter"])
        # Without shadows the bare aligner (SideBySide's fan-out costs 2 % of the run).
        aligner = SideBySide(params, shadows) if shadows else Aligner(params)
        intake = MessageIntake(aligner, node_params)
        handler = intake_handlers(intake)
        handle_of = {bag: handler[c] for bag, c in by_bag.items()}
        builder = OutputBuilder(node_params, f"{NODE_NAME.strip('/')}: alignment",
                                node_params["slave_frame"], params["filter"],
                                MessageTypes(**cdr.MESSAGE_CLASSES))
        kept = SummaryOutputs()
        outputs: list | None = [] if keep_outputs else None
        shadow_kept = {name: SummaryOutputs() for name in shadows}
        shadow_outputs: dict[str, list] | None = ({name: [] for name in shadows}
                                                  if keep_outputs else None)
        first_ns = last_ns = None
        n = 0
        with io.BagWriter(out_path, storage) as bag:
            qos = output_qos()
            conns = [(name, bag.add_topic(io.resolve(topic, namespace), io.type_string(cls), qos),
                      cdr.encoder(io.type_string(cls)))
                     for name, (topic, cls) in OUTPUT_TOPICS.items()]
            diag_conn = bag.add_topic(DIAGNOSTICS_TOPIC, "diagnostic_msgs/msg/DiagnosticArray",
                                      qos)
            weights_type = io.type_string(MODEL_WEIGHTS_TOPIC[1])
            weights_conn = (bag.add_topic(io.resolve(MODEL_WEIGHTS_TOPIC[0], namespace),
                                          weights_type, qos)
                            if params["model"] == "auto" else None)
            encode_weights = cdr.encoder(weights_type)
            mounting_conns = ([(bag.add_topic(io.resolve(topic, namespace), io.type_string(cls),
                                              qos), cdr.encoder(io.type_string(cls)))
                               for topic, cls in MOUNTING_TOPICS.values()]
                              if has_mounting(params) else [])
            shadow_conns = {
                name: [(field, bag.add_topic(io.resolve(topic, namespace), io.type_string(cls),
                                             qos), cdr.encoder(io.type_string(cls)))
                       for field, (topic, cls) in shadow_topics(name).items()]
                for name in shadows}
            next_diag_ns = None

            def write(outs: list) -> None:
                nonlocal next_diag_ns
                for out in outs:
                    msgs = builder.build(out, intake.origin, intake.values(out.t))
                    st = msgs.misalignment.header.stamp
                    log_ns = st.sec * NS_PER_S + st.nanosec
                    items = [(conn, encode(getattr(msgs, name))) for name, conn, encode in conns]
                    if next_diag_ns is None or log_ns >= next_diag_ns:
                        arr = cdr.DiagnosticArray(cdr.Header(cdr.Time(st.sec, st.nanosec)),
                                                  [msgs.status])
                        items.append((diag_conn, cdr.encode_diagnostic_array(arr)))
                        next_diag_ns = log_ns + diag_period_ns
                    mounting = builder.mounting(out) if mounting_conns else None
                    if mounting is not None:
                        items += [(conn, encode(msg))
                                  for (conn, encode), msg in zip(mounting_conns, mounting)]
                    if weights_conn is not None and out.model_weights:
                        items.append((weights_conn, encode_weights(model_weights_msg(out))))
                    bag.write_many(log_ns, items)
                    kept.add(out)
                    if outputs is not None:
                        outputs.append(out)
                for name, outs_of in (aligner.take_shadow_outputs() if shadows else {}).items():
                    for out in outs_of:
                        est = builder.estimates(out)
                        st = est.misalignment.header.stamp
                        log_ns = st.sec * NS_PER_S + st.nanosec
                        bag.write_many(log_ns, [(conn, encode(getattr(est, field)))
                                                for field, conn, encode in shadow_conns[name]])
                    for out in outs_of:
                        shadow_kept[name].add(out)
                    if shadow_outputs is not None:
                        shadow_outputs[name] += outs_of

            stream = decoded_messages(reader, {bag: INPUTS[c] for bag, c in by_bag.items()},
                                      input_bag)
            if progress:
                from tqdm import tqdm

                stream = tqdm(stream, total=total, unit="msg", unit_scale=True,
                              desc="align-bag", file=sys.stderr, mininterval=0.5)
            try:
                for topic, log_ns, msg in stream:
                    if first_ns is None:
                        first_ns = log_ns
                    last_ns = log_ns
                    n += 1
                    outs = handle_of[topic](msg)
                    if outs:
                        write(outs)
                write(intake.flush())
            except BagError as err:
                raise BagError(f"{err}; the outputs up to there are in {out_path}") from None
            finally:
                if progress:
                    stream.close()
            written = bag.count
    span = 0.0 if first_ns is None else (last_ns - first_ns) / NS_PER_S
    if outputs is None:
        outputs = kept.kept()
        shadow_outputs = {name: k.kept() for name, k in shadow_kept.items()}
    return AlignBagResult(outputs, kept.count, intake, topics, n, span,
                          time.perf_counter() - t_start, out_path, written, params, node_params,
                          shadow_outputs=shadow_outputs)


# ---------------------------------------------------------------------------- summary
def summary(result: AlignBagResult, truth=None) -> str:
    """Final estimates with their standard deviations, the state, the time to ALIGNED and what
    each input delivered; with a ``truth`` (make.BagTruth) the errors against it too."""
    from transfer_alignment.align.types import AlignmentState
    from transfer_alignment.eval import metrics
    from transfer_alignment.eval.run import ARCMIN, DEG_H, MG, estimate_table

    outs = result.outputs
    lines = [f"{result.messages} input messages over {result.span_s:.1f} s of bag time in "
             f"{result.elapsed_s:.2f} s ({result.real_time_factor:.0f}x real time); "
             f"{result.epochs} epochs, {result.written} messages written to {result.output}",
             "inputs: " + ", ".join(f"{c} <- {t}" for c, t in sorted(result.topics.items()))]
    for topic, counters in result.intake.counters.items():
        if counters.received:
            rej = ", ".join(f"{k} {v}" for k, v in sorted(counters.rejected.items()))
            lines.append(f"  {topic}: {counters.received} received, "
                         f"{counters.rejected_total} refused" + (f" ({rej}; last: "
                                                               f"{counters.last_rejection})"
                                                               if rej else ""))
    unmatched = {k: v for k, v in result.intake.unmatched.items() if v}
    if unmatched:
        lines.append("  unpaired: " + ", ".join(f"{k} {v}" for k, v in unmatched.items()))
    if result.ignored_params:
        lines.append("params file: ignored (not the aligner's): "
                     + ", ".join(result.ignored_params))
    if not outs:
        lines.append("no alignment output: the inputs never covered each other (see above)")
        return "\n".join(lines)
    lines.append(f"filter {result.params['filter']}")
    if truth is not None:
        lines.append(estimate_table(outs, _FlightTruth(truth)))
        return "\n".join(lines + _side_by_side(result))
    final = outs[-1]
    rows = []
    for i, ax in enumerate("xyz"):
        rows.append((f"gyro bias {ax} (deg/h)", final.gyro_bias_flu[i] / DEG_H,
                     final.gyro_bias_std_flu[i] / DEG_H))
    for i, ax in enumerate("xy"):
        rows.append((f"accel bias {ax} (mg)", final.accel_bias_flu[i] / MG,
                     final.accel_bias_std_flu[i] / MG))
    for i, ax in enumerate(("east", "north", "up")):
        rows.append((f"misalignment {ax} (arcmin)", final.phi_enu[i] / ARCMIN,
                     final.phi_std[i] / ARCMIN))
    lines.append(f"{'quantity':<28}{'estimate':>11}{'1-sigma':>10}")
    lines += [f"{name:<28}{est:11.4f}{sd:10.4f}" for name, est, sd in rows]
    t_aligned = metrics.first_time_in_state(outs, AlignmentState.ALIGNED)
    t0 = outs[0].t
    lines.append(f"state {final.state.value} at t = {final.t - t0:.1f} s; ALIGNED after "
                 + ("never" if t_aligned is None else f"{t_aligned - t0:.1f} s")
                 + f"; xi = {final.xi:.3g}")
    return "\n".join(lines + _side_by_side(result))


def _side_by_side(result: AlignBagResult) -> list[str]:
    """The final estimates of the main filter and of each shadow filter, one line each."""
    from transfer_alignment.eval.run import ARCMIN, DEG_H

    if not result.shadow_outputs:
        return []
    runs = {result.params["filter"] + " (main)": result.outputs, **result.shadow_outputs}
    lines = ["filters side by side, final estimates: misalignment E N U (arcmin), "
             "gyro bias x y z (deg/h)"]
    for name, outs in runs.items():
        if not outs:
            lines.append(f"  {name:<14} no output")
            continue
        o = outs[-1]
        lines.append(f"  {name:<14} {o.state.value:<13} "
                     + " ".join(f"{v:8.3f}" for v in o.phi_enu / ARCMIN) + "   "
                     + " ".join(f"{v:8.3f}" for v in o.gyro_bias_flu / DEG_H))
    return lines


class _FlightTruth:
    """A truth sidecar where eval.run.estimate_table expects a flight (``.truth``)."""

    def __init__(self, truth):
        self.truth = truth

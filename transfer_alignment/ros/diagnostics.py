"""Diagnostics of the alignment (REP-107), without diagnostic_updater.

Level of each status word (the contract's "OK, WARN, ERROR, STALE"):
    WAITING -> STALE (inputs missing: nothing to judge yet), ALIGNING / ALIGNED / FREE_INERTIAL
    -> OK, DEGRADED -> WARN (an input stale or rejected, the filter coasts), FAILED -> ERROR.
The status ``message`` is the word alone; the why is the ``reason`` value.

Key/values of an alignment status, in this order: ``filter``, ``reason``, ``stamp_s``, ``xi``,
``innovation`` (slave minus master: dVE, dVN (and dVU with ``model`` full15 / full21) in m/s,
then the attitude residuals in rad),
``compensations`` (adaptive filter P_cp replacements so far), the estimates and their standard
deviations in the units of the parameter table (misalignment ENU arcmin, gyro drift FLU deg/h,
accelerometer bias FLU mg), the installation states' estimates, ``model_weight_<name>`` per
candidate with ``model: auto``, then the aligner's counters, then whatever the node adds (input
ages and counts from :class:`InputCounters`, keyed ``"<topic> <what>"``).
"""
from __future__ import annotations

import enum
import math
from typing import Any, Mapping

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node

from transfer_alignment.align.aligner import ARCMIN, DEG_H, MG
from transfer_alignment.align.types import AlignmentOutput, AlignmentState

from transfer_alignment.bag import cdr

from .convert import ROS_TYPES, MessageTypes
from .qos import output_qos
from .wire import CDR_TYPES, WirePublisher

LEVELS: dict[AlignmentState, bytes] = {
    AlignmentState.WAITING: DiagnosticStatus.STALE,
    AlignmentState.ALIGNING: DiagnosticStatus.OK,
    AlignmentState.ALIGNED: DiagnosticStatus.OK,
    AlignmentState.FREE_INERTIAL: DiagnosticStatus.OK,
    AlignmentState.DEGRADED: DiagnosticStatus.WARN,
    AlignmentState.FAILED: DiagnosticStatus.ERROR,
}


def status_name(node: Node, task: str = "alignment") -> str:
    """REP-107 status name "<node>: <task>", the node with its namespace (unique per graph)."""
    return f"{node.get_fully_qualified_name().lstrip('/')}: {task}"


#: "[%.6g, %.6g, ...]" by vector length (one formatting call per vector).
_VECTOR_FORMATS: dict[int, str] = {}


def format_value(value: Any) -> str:
    """A diagnostic value as text: floats with 6 significant digits, vectors as [a, b, c]."""
    kind = type(value)
    # The common cases first (a status has about 45 values per epoch).
    if kind is float:
        return f"{value:.6g}"
    if kind is str:
        return value
    if kind is int:
        return str(value)
    if kind is np.ndarray and value.ndim == 1 and value.dtype.kind == "f":
        n = value.shape[0]
        fmt = _VECTOR_FORMATS.get(n) or _VECTOR_FORMATS.setdefault(
            n, "[" + ", ".join(["%.6g"] * n) + "]")
        return fmt % tuple(value.tolist())
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, enum.Enum):
        return str(value.value)
    if isinstance(value, str):
        return value
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, np.floating):
        return f"{float(value):.6g}"
    return "" if value is None else str(value)


#: The format of :func:`format_values` by the kinds of the values (float, int, str, or the
#: length of a float vector); cleared when it reaches _FORMATS_MAX entries.
_FORMATS: dict[tuple, str] = {}
_FORMATS_MAX = 256
_SEPARATOR = "\x00"
_SCALAR_FORMATS = {float: "%.6g", int: "%d", str: "%s"}


def _values_format(kinds: tuple) -> str:
    fmt = _SEPARATOR.join([_SCALAR_FORMATS[k] if type(k) is type else
                           "[" + ", ".join(["%.6g"] * k) + "]" for k in kinds])
    if len(_FORMATS) >= _FORMATS_MAX:
        _FORMATS.clear()
    _FORMATS[kinds] = fmt
    return fmt


def format_values(values) -> list[str]:
    """``[format_value(v) for v in values]`` with one formatting call for the floats, ints,
    strings and float vectors (a status has about 50 values); the others are formatted by
    :func:`format_value` first."""
    args: list = []
    kinds: list = []
    put, extend, kind = args.append, args.extend, kinds.append
    for v in values:
        k = type(v)
        if k is float or k is str or k is int:
            put(v)
            kind(k)
        elif k is np.ndarray and v.ndim == 1 and v.dtype.kind == "f":
            x = v.tolist()
            extend(x)
            kind(len(x))
        else:
            put(format_value(v))
            kind(str)
    key = tuple(kinds)
    texts = ((_FORMATS.get(key) or _values_format(key)) % tuple(args)).split(_SEPARATOR)
    if len(texts) != len(kinds):        # a string held the separator
        return list(map(format_value, values))
    return texts


def status(name: str, hardware_id: str, state: AlignmentState,
           values: Mapping[str, Any] | None = None,
           types: MessageTypes = ROS_TYPES) -> DiagnosticStatus:
    """DiagnosticStatus (``types.DiagnosticStatus``) of a state word: level from
    :data:`LEVELS`, message = the word.  bag/cdr.py's status is made from the keys and texts
    (``from_texts``), which its encoder packs in one go."""
    values = values or {}
    texts = format_values(values.values()) if values else []
    from_texts = getattr(types.DiagnosticStatus, "from_texts", None)
    if from_texts is not None:
        return from_texts(LEVELS[state], name, state.value, hardware_id, tuple(values), texts)
    return types.DiagnosticStatus(
        level=LEVELS[state], name=name, message=state.value, hardware_id=hardware_id,
        values=list(map(types.KeyValue, values.keys(), texts)))


def output_values(out: AlignmentOutput, filter_name: str) -> dict[str, Any]:
    """The key/values of one AlignmentOutput (module docstring), unit in each key."""
    counters = dict(out.diagnostics)
    values = {
        "filter": filter_name,
        "reason": out.reason,
        "stamp_s": out.t,
        "xi": out.xi,
        "innovation": out.innovation,
        "compensations": counters.pop("compensations", 0),
        "misalignment_enu_arcmin": np.asarray(out.phi_enu) / ARCMIN,
        "misalignment_std_enu_arcmin": np.asarray(out.phi_std) / ARCMIN,
        "gyro_bias_flu_deg_h": np.asarray(out.gyro_bias_flu) / DEG_H,
        "gyro_bias_std_flu_deg_h": np.asarray(out.gyro_bias_std_flu) / DEG_H,
        "accel_bias_flu_mg": np.asarray(out.accel_bias_flu) / MG,
        "accel_bias_std_flu_mg": np.asarray(out.accel_bias_std_flu) / MG,
        "quality": out.quality,
        "advice": out.advice,
    }
    for name, (value, std) in out.extra.items():
        values[name] = value
        values[name + "_std"] = std
    for name, weight in out.model_weights.items():
        values["model_weight_" + name] = weight
    values.update(counters)
    return values


def status_from_output(out: AlignmentOutput, name: str, hardware_id: str, filter_name: str,
                       values: Mapping[str, Any] | None = None,
                       types: MessageTypes = ROS_TYPES) -> DiagnosticStatus:
    """The alignment status of one output, with the node's ``values`` appended."""
    return status(name, hardware_id, out.state, {**output_values(out, filter_name),
                                                 **(values or {})}, types)


class InputCounters:
    """What one input topic delivered, for the diagnostics: the node calls :meth:`accept` or
    :meth:`reject` once per received message.  Rejections are counted by the category of
    their reason (the text before the first ':', as the intake checks of convert.py give)."""

    def __init__(self, topic: str):
        self.topic = topic
        self._keys = tuple(f"{topic} {what}" for what in ("received", "rejected",
                                                           "last rejection", "age_s"))
        self.received = 0
        self.rejected: dict[str, int] = {}
        self.last_rejection = ""
        #: stamp (s) of the latest accepted message.
        self.last_stamp_s: float | None = None

    def accept(self, stamp_s: float) -> None:
        self.received += 1
        self.last_stamp_s = stamp_s

    def reject(self, reason: str) -> None:
        self.received += 1
        category = reason.split(":", 1)[0].strip() or "unspecified"
        self.rejected[category] = self.rejected.get(category, 0) + 1
        self.last_rejection = reason

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())

    def age_s(self, now_s: float) -> float:
        """``now_s`` minus the latest accepted stamp, s (NaN before the first)."""
        return math.nan if self.last_stamp_s is None else now_s - self.last_stamp_s

    def values(self, now_s: float) -> dict[str, Any]:
        """Key/values "<topic> received", "<topic> rejected", "<topic> rejected: <category>",
        "<topic> last rejection", "<topic> age_s"."""
        received, rejected, last, age = self._keys
        out: dict[str, Any] = {received: self.received, rejected: self.rejected_total}
        if self.rejected:
            out.update({f"{rejected}: {c}": n for c, n in sorted(self.rejected.items())})
        out[last] = self.last_rejection
        out[age] = self.age_s(now_s)
        return out


class DiagnosticsPublisher:
    """Publishes each status given to :meth:`update` on ``status_topic`` at once and the latest
    one as a DiagnosticArray on ``/diagnostics`` every ``period_s`` (node clock), as CDR bytes
    (ros/wire.py: the statuses may be rclpy's messages or bag/cdr.py's objects; the ones built
    here are the latter).

    Until the first update the status is WAITING.  With ``stale_after_s``, a status not updated
    for that long (node clock) goes out as WAITING / STALE with the reason "no update for ...".
    """

    def __init__(self, node: Node, name: str, hardware_id: str, period_s: float = 1.0,
                 status_topic: str = "alignment/status", stale_after_s: float | None = None):
        self._node = node
        self.name = name
        self.hardware_id = hardware_id
        self.stale_after_s = stale_after_s
        wires = (WirePublisher(node, DiagnosticStatus, status_topic, output_qos()),
                 WirePublisher(node, DiagnosticArray, "/diagnostics", output_qos()))
        self._status_pub, self._array_pub = (w.publisher for w in wires)
        self._publish_status, self._publish_array = (w.publish for w in wires)
        self.latest = status(name, hardware_id, AlignmentState.WAITING,
                             {"reason": "no alignment output yet"}, CDR_TYPES)
        self._updated = node.get_clock().now()
        self._timer = node.create_timer(period_s, self.publish_array)

    def update(self, st: DiagnosticStatus) -> None:
        """Publish ``st`` on the status topic; it is the array's content from now on."""
        self.latest = st
        self._updated = self._node.get_clock().now()
        self._publish_status(st)

    def current(self) -> DiagnosticStatus:
        """The status the array carries now (the latest, or STALE when it is too old)."""
        now = self._node.get_clock().now()
        age = (now - self._updated).nanoseconds * 1e-9
        if self.stale_after_s is None or age <= self.stale_after_s:
            return self.latest
        values = [kv for kv in self.latest.values if kv.key != "reason"]
        values.insert(0, CDR_TYPES.KeyValue("reason", f"no update for {age:.1f} s"))
        return CDR_TYPES.DiagnosticStatus(level=LEVELS[AlignmentState.WAITING], name=self.name,
                                          message=AlignmentState.WAITING.value,
                                          hardware_id=self.hardware_id, values=values)

    def publish_array(self) -> None:
        """Publish :meth:`current` as a DiagnosticArray stamped with the node clock."""
        sec, nanosec = self._node.get_clock().now().seconds_nanoseconds()
        self._publish_array(cdr.DiagnosticArray(cdr.Header(cdr.Time(sec, nanosec)),
                                                [self.current()]))

    def destroy(self) -> None:
        self._node.destroy_timer(self._timer)
        self._node.destroy_publisher(self._status_pub)
        self._node.destroy_publisher(self._array_pub)

"""The one path from input messages to the aligner, shared by the live node and the offline bag
command: checks, frame ids, NED/FRD conversion, odometry/fix pairing, in per-topic order.

Messages are read by attribute only (rclpy or rosbags messages).  Per message:

1. the convert.py check of its type (a reason ``"<category>: <detail>"`` refuses it);
2. its frame ids (``bad frame``), by ``frame_id_check``: ``first_seen`` (the default) learns
   each topic's ids from its first message that passes step 1 and refuses a later change;
   ``strict`` requires the names of ``world_frame`` / ``master_frame`` / ``slave_frame`` (an
   empty name accepts any).  Either way the outputs are written in the configured names.  The
   refusal names the parameter that changes it;
3. conversion (FRD -> FLU, NED -> ENU when the flags say the driver uses them) and hand-over:
   ``slave/imu`` and ``master/imu`` at once; ``master/odometry`` and ``master/fix`` are paired
   by exact stamp (either may come first) into one master sample.  Each pairing buffer holds
   :data:`PAIR_BUFFER` messages; a message whose partner can no longer come (the other topic
   has passed its stamp, or it fell out of the buffer) is counted ``unmatched``.

Time order is the aligner's (duplicates, out-of-order stamps, time jumps of a looping bag or a
restarted /clock): the intake hands every message over in the order it came, and a stamp not
later than its topic's previous one only drops from the pairing buffers (counted unmatched)
what belongs to the old time base: that topic's waiting messages and the other's later ones.

Every refusal is counted per topic by category in :class:`InputCounters` (also the aligner's
own refusals, category ``refused by the aligner``); nothing refused is used.  An odometry or
fix waiting for its partner is counted when the pair is handed over (or as unmatched).
"""
from __future__ import annotations

from collections import OrderedDict
from typing import Any, Mapping

from transfer_alignment.align.aligner import Aligner
from transfer_alignment.align.types import AlignmentOutput, ImuSample

from . import convert as C
from .diagnostics import InputCounters
from .node_params import INTAKE_PARAMETERS

SLAVE_IMU = "slave/imu"
MASTER_ODOMETRY = "master/odometry"
MASTER_FIX = "master/fix"
MASTER_IMU = "master/imu"
#: The input topics of the contract, in the order of the diagnostics.
INPUT_TOPICS = (SLAVE_IMU, MASTER_ODOMETRY, MASTER_FIX, MASTER_IMU)

_new_tuple = tuple.__new__

#: Odometry or fix messages held while waiting for their partner (1 s at 100 Hz).
PAIR_BUFFER = 100

#: (topic, message field) -> the frame parameter that names it.
FRAME_FIELDS = {(SLAVE_IMU, "frame_id"): "slave_frame",
                (MASTER_ODOMETRY, "frame_id"): "world_frame",
                (MASTER_ODOMETRY, "child_frame_id"): "master_frame",
                (MASTER_FIX, "frame_id"): "master_frame",
                (MASTER_IMU, "frame_id"): "master_frame"}


class MessageIntake:
    """Messages -> ``aligner`` (module docstring).  ``params``: the values of
    :data:`INTAKE_PARAMETERS` (missing names take their defaults).

    ``on_*`` return the aligner outputs the message completed.  :attr:`counters` maps each
    input topic to its :class:`InputCounters`; :attr:`origin` is the geodetic position (lat rad,
    lon rad, h m) of the first master sample handed over (the local ENU origin of the slave
    odometry), None before."""

    def __init__(self, aligner: Aligner, params: Mapping[str, Any] | None = None):
        values = {p.name: p.default for p in INTAKE_PARAMETERS}
        values.update({k: v for k, v in (params or {}).items() if k in values})
        for p in INTAKE_PARAMETERS:
            values[p.name] = p.validate(values[p.name])
        self.aligner = aligner
        #: the aligner's counters (the dict it keeps, read per message for its refusals) and
        #: intake methods.
        self._aligner_counters = aligner.counters
        self._add_slave_imu, self._add_master_imu = aligner.add_slave_imu, aligner.add_master_imu
        self._add_master_nav = aligner.add_master_nav
        self.params = values
        self.counters = {topic: InputCounters(topic) for topic in INPUT_TOPICS}
        self.unmatched = {MASTER_ODOMETRY: 0, MASTER_FIX: 0}
        self.origin: tuple[float, float, float] | None = None
        self._last_ns = {topic: -1 for topic in INPUT_TOPICS}
        #: (topic, field) -> the frame id learnt from the topic's first checked message.
        self._seen_frames: dict[tuple[str, str], str] = {}
        #: (topic, field, frame id) that passed :meth:`_frame_reason` (the per-message test
        #: is a set lookup; forgotten with the learnt ids).
        self._frames_ok: set[tuple[str, str, str]] = set()
        self._slave_frd = bool(values["slave_frd"])
        #: IMU topic -> (the gyro and accel covariance tuples of its latest message, their
        #: conversion): a bulk decoder shares one tuple among many messages.
        self._imu_covs: dict[str, tuple] = {}
        self._waiting: dict[str, OrderedDict[int, Any]] = {MASTER_ODOMETRY: OrderedDict(),
                                                          MASTER_FIX: OrderedDict()}

    # ------------------------------------------------------------------ inputs
    def on_slave_imu(self, msg) -> list[AlignmentOutput]:
        """One sensor_msgs/Imu of the slave."""
        reason = C.check_imu(msg)
        if reason:
            self.counters[SLAVE_IMU].reject(reason)
            return []
        return self.on_slave_imu_fields(C.imu_fields(msg))

    def on_slave_imu_fields(self, f: C.ImuFields) -> list[AlignmentOutput]:
        """:meth:`on_slave_imu` of a message that passed ``convert.check_imu``, given as its
        ``ImuFields`` (ros/imu_fields.py: align-bag decodes and checks the IMU in bulk)."""
        return self._imu(SLAVE_IMU, f, self._slave_frd, "slave_imu_rejected",
                         self._add_slave_imu)

    def on_master_odometry(self, msg) -> list[AlignmentOutput]:
        """One nav_msgs/Odometry of the master (paired with its NavSatFix)."""
        reason = C.check_odometry(msg)
        if not reason:
            ok, frame, child = self._frames_ok, msg.header.frame_id, msg.child_frame_id
            if (MASTER_ODOMETRY, "frame_id", frame) not in ok:
                reason = self._frame_reason(MASTER_ODOMETRY, "frame_id", frame)
            if not reason and (MASTER_ODOMETRY, "child_frame_id", child) not in ok:
                reason = self._frame_reason(MASTER_ODOMETRY, "child_frame_id", child)
        return self._pair(MASTER_ODOMETRY, msg, reason)

    def on_master_fix(self, msg) -> list[AlignmentOutput]:
        """One sensor_msgs/NavSatFix of the master (paired with its Odometry)."""
        reason = C.check_nav_sat_fix(msg)
        if not reason and (MASTER_FIX, "frame_id", msg.header.frame_id) not in self._frames_ok:
            reason = self._frame_reason(MASTER_FIX, "frame_id", msg.header.frame_id)
        return self._pair(MASTER_FIX, msg, reason)

    def on_master_imu(self, msg) -> list[AlignmentOutput]:
        """One sensor_msgs/Imu of the master (body rate for the lever-arm term)."""
        reason = C.check_imu(msg)
        if reason:
            self.counters[MASTER_IMU].reject(reason)
            return []
        return self.on_master_imu_fields(C.imu_fields(msg))

    def on_master_imu_fields(self, f: C.ImuFields) -> list[AlignmentOutput]:
        """:meth:`on_master_imu` of a message that passed ``convert.check_imu``, given as its
        ``ImuFields``."""
        return self._imu(MASTER_IMU, f, self.params["master_ned"], "master_imu_rejected",
                         self._add_master_imu)

    def _imu(self, topic: str, f: C.ImuFields, flipped: bool, rejected_key: str,
             handler) -> list[AlignmentOutput]:
        """The IMU ``f`` of ``topic`` after ``check_imu``: its frame checked, converted to FLU
        (from FRD axes when ``flipped``) and handed to the aligner's ``handler``."""
        if (topic, "frame_id", f.frame_id) not in self._frames_ok:
            reason = self._frame_reason(topic, "frame_id", f.frame_id)
            if reason:
                self.counters[topic].reject(reason)
                return []
        known = self._imu_covs.get(topic)
        if (known is not None and f.gyro_cov is known[0] and f.accel_cov is known[1]
                and not flipped):
            # imu_from_fields' sample (the named tuple made without its Python __new__)
            sample = _new_tuple(ImuSample, (f.t, f.gyro, f.accel, known[2], known[3]))
        else:
            sample = C.imu_from_fields(f, flipped)
            if type(f.gyro_cov) is tuple and type(f.accel_cov) is tuple:   # immutable
                self._imu_covs[topic] = (f.gyro_cov, f.accel_cov, sample.gyro_cov,
                                         sample.accel_cov)
        self._last_ns[topic] = f.ns
        return self._hand_over(topic, f.t, rejected_key, handler, sample)[0]

    def flush(self) -> list[AlignmentOutput]:
        """End of input (a recording): the aligner processes what it still holds."""
        return self.aligner.flush()

    def reset(self) -> None:
        """Restart the alignment (counters and pairing buffers are kept; the frame ids learnt
        by ``first_seen`` are forgotten)."""
        self._seen_frames.clear()
        self._frames_ok.clear()
        self.aligner.reset()

    def last_stamp_ns(self, topic: str) -> int:
        """Stamp (ns) of the latest message of ``topic`` that passed the checks (-1 before the
        first)."""
        return self._last_ns[topic]

    # ------------------------------------------------------------------ diagnostics
    def values(self, now_s: float) -> dict[str, Any]:
        """Diagnostic key/values of every input topic (InputCounters.values) plus the
        ``"<topic> unmatched"`` counts of the pairing, ages against ``now_s`` (s)."""
        out: dict[str, Any] = {}
        for topic, counters in self.counters.items():
            out.update(counters.values(now_s))
            if topic in self.unmatched:
                out[f"{topic} unmatched"] = self.unmatched[topic]
        return out

    # ------------------------------------------------------------------ internals
    def _frame_reason(self, topic: str, field: str, got: str) -> str:
        """'' when frame id ``got`` of ``topic``'s ``field`` passes ``frame_id_check`` (a first
        one is learnt in ``first_seen``), else the ``bad frame`` reason naming the parameter."""
        if (topic, field, got) in self._frames_ok:
            return ""
        name = FRAME_FIELDS[(topic, field)]
        if self.params["frame_id_check"] == "strict":
            expected = self.params[name]
            if not expected or got == expected:
                self._frames_ok.add((topic, field, got))
                return ""
            return (f"bad frame: {topic} {field} '{got}', expected '{expected}' (parameter "
                    f"{name}, or frame_id_check:=first_seen to accept the input's ids)")
        first = self._seen_frames.setdefault((topic, field), got)
        if got == first:
            self._frames_ok.add((topic, field, got))
            return ""
        return (f"bad frame: {topic} {field} '{got}' changed from '{first}' first seen "
                f"(parameter frame_id_check:=strict with {name}:='' accepts any)")

    def _arrived(self, topic: str, ns: int) -> bool:
        """Record a checked message's stamp; True when it is not later than the topic's
        previous one."""
        back = ns <= self._last_ns[topic]
        self._last_ns[topic] = ns
        return back

    def _hand_over(self, topic: str, t: float, rejected_key: str, add,
                   sample) -> tuple[list[AlignmentOutput], bool]:
        """Give ``sample`` to the aligner's ``add``; count its acceptance or its refusal.
        Returns (the outputs, accepted)."""
        counts = self._aligner_counters
        before = counts.get(rejected_key, 0)
        outs = add(sample) or []
        if counts.get(rejected_key, 0) != before:
            self.counters[topic].reject(f"refused by the aligner: {self.aligner.last_rejection}")
            return outs, False
        self.counters[topic].accept(t)
        return outs, True

    def _pair(self, topic: str, msg, reason: str) -> list[AlignmentOutput]:
        if reason:
            self.counters[topic].reject(reason)
            return []
        other = MASTER_FIX if topic == MASTER_ODOMETRY else MASTER_ODOMETRY
        ns = C.stamp_to_ns(msg.header.stamp)
        theirs = self._waiting[other]
        if self._arrived(topic, ns):
            # Out of order or a new time base: this topic's waiting messages and the other's
            # later than this one belong to the old one.
            old = [k for k in theirs if k > ns]
            for k in old:
                del theirs[k]
            self.unmatched[other] += len(old)
            self.unmatched[topic] += len(self._waiting[topic])
            self._waiting[topic].clear()
        # The other topic is in stamp order: its messages older than this one never pair.
        while theirs and next(iter(theirs)) < ns:
            theirs.popitem(last=False)
            self.unmatched[other] += 1
        partner = theirs.pop(ns, None)
        if partner is None:
            mine = self._waiting[topic]
            mine[ns] = msg
            if len(mine) > PAIR_BUFFER:
                mine.popitem(last=False)
                self.unmatched[topic] += 1
            return []
        odom, fix = (msg, partner) if topic == MASTER_ODOMETRY else (partner, msg)
        sample = C.master_nav_from_msgs(odom, fix, ned=self.params["master_ned"])
        outs, accepted = self._hand_over(MASTER_ODOMETRY, sample.t, "master_nav_rejected",
                                         self._add_master_nav, sample)
        self.counters[MASTER_FIX].accept(sample.t)
        if accepted and self.origin is None:
            self.origin = (sample.lat, sample.lon, sample.h)
        return outs

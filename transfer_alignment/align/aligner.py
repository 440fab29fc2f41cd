"""The transfer aligner: slave strapdown + 12-state error filter with velocity plus attitude
matching against an interpolated master (MODEL.md), the same object offline and live.

Data flow per slave IMU sample (FLU; instantaneous or interval means, ``slave_imu_sampling``):
its mean over the interval ending at the stamp (nav/sampling.py) -> bias compensation ("-CP",
Eqs. 20, 22) -> strapdown step (RFU inside) -> every ``1 / update_rate_hz`` seconds a filter
epoch: discretise F over the elapsed interval, predict, and, while aligning and the master
covers the epoch, form the measurement
``[V_s - V_m, yaw_s - yaw_m, pitch_s - pitch_m, roll_s - roll_m]`` (slave minus master, lever
arm and latency compensated) and update the chosen filter.

Time order: slave samples wait in a queue until the master buffer covers their stamp (or the
master is older than ``master_timeout_s``, then the filter coasts), and, while a master IMU
stream is coming, until it covers their stamp too (or is older than ``master_timeout_s``); the
lever-arm term takes the master rate at the epoch, read as ``master_imu_sampling`` declares
the samples.  So the estimates depend only on the stamps and the per-topic order of the
messages, never on how the streams interleave on arrival: the live node and the offline bag
command give the same numbers.

Corrections ("-CP", the paper's three methods):
- ``feedback``: after every update the attitude, velocity and position estimates correct the
  strapdown, the bias estimates add to the compensation of the raw IMU data, and those states
  are zeroed;
- ``open_loop``: the strapdown runs uncorrected (biases compensated only by their initial
  values, zero), the published solution is corrected on the fly, and at the end of alignment
  the estimates are applied once.
After ``align_duration_s`` (if > 0) the filter stops and the slave navigates free-inertially;
the vertical channel is held at the last master height with zero vertical velocity.

Installation states beyond the paper (``model`` mount15 / flex21, ``estimate_delay``,
``estimate_lever_arm``; layout, F, G, H in model/augmented.py). ``model`` full15 / full21 put
them on the full navigation-error core (model/full_model.py: 3-axis velocity and accelerometer
bias, no position): the vertical velocity is matched and integrated by the slave while
aligning, and the slave's position follows the master at every update (model/augmented.py,
vertical channel). With ``feedback`` the mounting,
delay and lever-arm estimates update the nominal values the measurement uses (the mounting
``C_mount``, the time at which the master is read, the lever arm) and are zeroed, like the
paper's states; the flexure, a zero-mean process, always stays in the state. With ``open_loop``
all stay in the state until the end of alignment. ``AlignmentOutput.extra`` reports, as
(value, std), SI units, FLU axes:
``mounting_rad_flu`` (rotation vector mu from the configured ``mounting_rpy_deg`` to the
estimated mounting, slave body axes: ``C_mount = C_configured exp([mu x])``),
``flexure_rad_flu`` and ``flexure_rate_rad_s_flu`` (slave body axes), ``master_latency_s``
(configured plus estimated) and ``lever_arm_m`` (estimated, master body axes). ``model``
auto runs a bank of those models side by side in place of the one loop (align/bank.py).

Robustness (every case counted in :attr:`Aligner.counters`, its latest occurrence in
:attr:`Aligner.last` as ``"<counter>_last"``; both in ``AlignmentOutput.diagnostics`` and
:meth:`Aligner.diagnostics`). Streams: ``slave_imu``, ``master_nav``, ``master_imu``.

- Refused samples (nothing of them is used, the outputs are as if they never came):
  ``<stream>_rejected`` and ``<stream>_rejected_<category>``, category ``bad_size`` (wrong array
  length or type), ``non_finite``, ``implausible`` (beyond ``max_gyro_rate_rad_s``,
  ``max_specific_force_m_s2``, ``max_master_speed_m_s``, ``max_master_height_m``, latitude or
  longitude out of range), ``quaternion`` (not unit), ``duplicate``, ``out_of_order`` (back by
  at most ``max_time_jump_back_s``), ``zero_stamp`` (0 in a running stream: header not set),
  ``time_jump`` (a jump not confirmed yet, below), ``frame`` (master refused, below).
- Time jumps: a stamp back by more than ``max_time_jump_back_s`` (any, with
  ``reset_on_time_jump``), or ahead of its stream beyond its gap limit (``max_slave_gap_s``,
  ``master_timeout_s``) while not agreeing with the other stream's clock, is a jump once
  samples beyond it span ``time_jump_confirm_s`` (until then they are rejected: a single bad
  stamp never moves the stream). Back: the old time base's queued samples are processed, the
  master buffer is emptied, the alignment restarts WAITING (``time_jumps_back``); the other
  stream's own jump back, when it follows within ``max_time_jump_back_s`` of its old stamps, is
  the same reset. Ahead: ``time_jumps_forward``; the slave's gap then restarts the alignment.
- Slave gaps: up to ``max_slave_gap_s`` bridged by one longer step (``slave_gaps_bridged``
  when longer than 1.8 mean intervals), longer ones restart from the master
  (``slave_gaps_restarted``).
- Master stale (older than ``master_timeout_s``): the filter coasts, DEGRADED
  (``degraded_episodes``, ``epochs_coasted``), updates resume when it returns.
- Clock offset: each master sample's stamp (minus ``master_clock_offset_s``) against the
  latest slave stamp at its arrival is ``clock_offset_s``; beyond ``max_clock_offset_s`` the
  master is not used (WAITING / DEGRADED with the reason, ``clock_offset_episodes``) until
  they agree again.
- Gravity direction: the master IMU's mean specific force over ``frame_check_window_s``
  pointing down in ENU (NED/FRD data labelled ENU/FLU) restarts the alignment and refuses the
  master until it points up (``master_frame_faults``, WAITING); the slave's pointing down is
  FAILED (``slave_frame_faults``).
- Filter health, at every epoch: x or P not finite, a negative variance, P asymmetric beyond
  ``max_covariance_asymmetry``, the mean NIS per measurement over ``divergence_window_s``
  beyond ``divergence_nis``, condition (33)/(43) failing on every update for
  ``max_positivity_failure_s``, a non-finite slave navigation or output: FAILED with the
  reason (``filter_failures`` and ``filter_failures_<kind>``: ``non_finite``,
  ``not_positive``, ``asymmetric``, ``numerical`` (the update raised), ``divergence``,
  ``positivity``). The FAILED output carries the last healthy epoch's estimates; the
  alignment restarts from the master at the next slave sample.
- No output carries a non-finite number: ``innovation`` is zero before the first update, xi
  starts at the filter's (inf for the Kalman filter, the only non-finite value, by design).

The rooms, in the order the data flows: align/guards.py (the input checks above, counted in
align/events.py) -> align/pairing.py (the slave queue, the master buffer and rate history) ->
align/loop.py (:class:`~.loop.ErrorStateLoop`: strapdown, error model, filter epoch and
feedback, with the health tests of align/health.py) -> align/machine.py (state, reason and
verdict) -> this facade, which wires them and restarts the loop.
"""
from __future__ import annotations

import math
from typing import Iterable

import numpy as np

from . import params as P
from .bank import ModelBank
from .events import EventLog
from .guards import MASTER_NAV, SLAVE, StreamGuards
from .loop import ErrorStateLoop, mounting_dcm_flu, slave_point
from .machine import AlignmentMachine
from .pairing import Pairing
from .types import AlignmentOutput, AlignmentState, ImuSample, MasterNavSample
from .units import ARCMIN, DEG_H, MG

#: The unit factors and the installation geometry stay importable from here, as before.
__all__ = ["Aligner", "ARCMIN", "DEG_H", "MG", "mounting_dcm_flu", "slave_point"]

#: A slave interval longer than this multiple of the running mean interval is a bridged gap.
_GAP_FACTOR = 1.8


def _output_finite(out: AlignmentOutput) -> bool:
    """Every number of an output finite (xi may be inf: the Kalman filter's).  First their
    sum, finite when every one is (a non-finite one makes it inf or nan); only when it is not
    (a non-finite number, or finite ones beyond 1e308 in all) are they tested one by one."""
    if math.isnan(out.xi):
        return False
    nav = out.nav
    parts = [out.phi_enu, out.gyro_bias_flu, out.accel_bias_flu, out.phi_std,
             out.gyro_bias_std_flu, out.accel_bias_std_flu, out.innovation, nav.q_flu_enu,
             nav.v_enu, nav.gyro_flu]
    for value, std in out.extra.values():
        parts += [value, std]
    total = nav.lat + nav.lon + nav.h + out.quality
    for a in parts:
        total += sum(a.tolist()) if type(a) is np.ndarray and a.ndim == 1 else np.sum(a)
    if math.isfinite(total):
        return True
    return _output_finite_each(out)


def _output_finite_each(out: AlignmentOutput) -> bool:
    """:func:`_output_finite` number by number."""
    nav = out.nav
    parts = [out.phi_enu, out.gyro_bias_flu, out.accel_bias_flu, out.phi_std,
             out.gyro_bias_std_flu, out.accel_bias_std_flu, out.innovation, nav.q_flu_enu,
             nav.v_enu, nav.gyro_flu, (nav.lat, nav.lon, nav.h, out.quality)]
    for value, std in out.extra.values():
        parts += [np.ravel(value), np.ravel(std)]
    return bool(np.isfinite(np.concatenate(parts, dtype=float)).all()) and not math.isnan(out.xi)


class Aligner:
    """Transfer aligner of one slave IMU against one master INS.

    ``params``: overrides of align/params.py (validated; ParameterError names a bad one).
    Feed it with :meth:`add_slave_imu`, :meth:`add_master_nav` and optionally
    :meth:`add_master_imu`; each returns the outputs of the epochs it completed.
    :attr:`state`, :attr:`reason` and :meth:`diagnostics` tell where it stands between outputs
    (before the first one, after a restart).
    """

    def __init__(self, params: dict | None = None):
        self.params = p = P.validate(params or {})
        self._log = EventLog()
        self._guards = StreamGuards(p, self._log)
        self._pairing = Pairing(p)
        self._machine = AlignmentMachine(self._log)
        #: the running error-state loop (a bank of them with ``model: auto``), None until
        #: the master covers a slave stamp.
        self.loop: ErrorStateLoop | ModelBank | None = None
        #: running mean slave interval of the current loop (s), for the gap events.
        self._dt_mean: float | None = None

    @property
    def counters(self) -> dict[str, int]:
        """Event and rejection counts (module docstring: Robustness)."""
        return self._log.counters

    @property
    def last(self) -> dict[str, str]:
        """Latest occurrence of each counted event or rejection: "<counter>_last" -> text."""
        return self._log.last

    @property
    def last_rejection(self) -> str:
        """The latest rejection of any input, "<topic>: <reason>"."""
        return self._log.last_rejection

    # ------------------------------------------------------------------ intake
    def add_slave_imu(self, s: ImuSample) -> list[AlignmentOutput]:
        """Queue one slave IMU sample (FLU); process what the master now covers."""
        guards = self._guards
        checked = guards.check_slave(s)
        if checked is None:
            return []
        s, back_from = checked
        if back_from is None:
            guards.accept_slave(s.t)
            self._pairing.pending.append(s)
            return self._drain()
        outs = self._jumped_back(SLAVE, s.t, back_from)
        guards.accept_slave(s.t)
        self._pairing.pending.append(s)
        return outs + self._drain()

    def add_master_nav(self, m: MasterNavSample) -> list[AlignmentOutput]:
        """Add one master navigation sample; process the slave samples it releases."""
        guards = self._guards
        checked = guards.check_master_nav(m)
        if checked is None:
            return []
        m, back_from = checked
        outs = [] if back_from is None else self._jumped_back(MASTER_NAV, m.t, back_from)
        guards.expire_master_nav(m.t)
        reason = self._pairing.master.add(m)
        if reason:
            return outs + self._log.reject(MASTER_NAV, "out_of_order", reason)
        guards.accept_master_nav(m.t)
        return outs + self._drain()

    def add_master_imu(self, s: ImuSample) -> list[AlignmentOutput]:
        """Master body rate and specific force (FLU): the rate for the lever-arm velocity term,
        the specific force for the gravity-direction check; the outputs of the slave samples
        that waited for its rate."""
        guards, pairing = self._guards, self._pairing
        checked = guards.check_master_imu(s)
        if checked is None:
            return []
        s, back = checked
        if back:
            pairing.clear_master_gyro()
        guards.accept_master_imu(s.t)
        if guards.master_frame_reason:
            pairing.clear_master_gyro()
        else:
            pairing.add_master_gyro(s.t, s.gyro_flu, s.gyro_cov)
        fault = guards.check_master_gravity(s.t, s.accel_flu)
        if fault:
            pairing.master.clear()
            pairing.clear_master_gyro()
            self._restart(fault, AlignmentState.WAITING)
        return self._drain()

    def flush(self) -> list[AlignmentOutput]:
        """Process every queued slave sample (end of a recording: no more master will come)."""
        outs: list[AlignmentOutput] = []
        pending = self._pairing.pending
        while pending:
            outs += self._process(pending.popleft())
        return outs

    def run(self, events: Iterable[tuple[str, object]]) -> list[AlignmentOutput]:
        """Feed ('slave_imu'|'master_nav'|'master_imu', sample) pairs, then flush."""
        outs: list[AlignmentOutput] = []
        for kind, sample in events:
            if kind == "slave_imu":
                outs += self.add_slave_imu(sample)
            elif kind == "master_nav":
                outs += self.add_master_nav(sample)
            elif kind == "master_imu":
                outs += self.add_master_imu(sample)
            else:
                raise ValueError(f"unknown event kind {kind!r}")
        return outs + self.flush()

    # ------------------------------------------------------------------ control
    def set_params(self, changes: dict) -> None:
        """Apply live-changeable parameters (ParameterError for others or bad values)."""
        for name in changes:
            if not P.param(name).live:
                raise P.ParameterError(name, "cannot change while running; restart the node")
        self.params = p = P.validate(changes, base=self.params)
        self._guards.set_params(p)
        self._pairing.set_timeout(p["master_timeout_s"])
        if self.loop is not None:
            self.loop.set_params(p)

    def reset(self) -> None:
        """Restart the alignment from the master at the next slave sample."""
        self._log.count("resets")
        self._restart("reset requested", AlignmentState.WAITING)

    @property
    def state(self) -> AlignmentState:
        return self._machine.state

    @property
    def reason(self) -> str:
        """Why the state is what it is ('' when ALIGNED / FREE_INERTIAL, and when ALIGNING
        unless ALIGNED is withheld for inconsistent innovations)."""
        return self._machine.reason

    def diagnostics(self) -> dict:
        """Counters, their "<counter>_last" texts, ``clock_offset_s`` (master stamp minus the
        latest slave stamp at the master's arrival, once measured) and the running filter's
        event counts (filters/base.py COUNT_KEYS), and where the running loop's process and
        measurement noise come from (``process_noise_source``, ``measurement_noise_source``:
        messages, parameters or mixed; align/loop.py)."""
        out: dict = dict(self._log.counters)
        out.update(self._log.last)
        if self._guards.clock_offset_s is not None:
            out["clock_offset_s"] = self._guards.clock_offset_s
        if self.loop is not None:
            out.update(self.loop.noise_sources)
            if self.loop.last_diag is not None:
                out.update(self.loop.last_diag.counts)
        return out

    # ------------------------------------------------------------------ internals
    def _restart(self, reason: str, state: AlignmentState) -> None:
        self.loop = None
        self._dt_mean = None
        self._machine.restart(reason, state)

    def _jumped_back(self, stream: str, t: float, last: float) -> list[AlignmentOutput]:
        """A confirmed backwards time jump on ``stream`` (now at ``t``, was at ``last``): the
        samples of the old time base still queued are processed, then the alignment restarts
        on the new one. The other stream's jump, when it follows, is the same reset."""
        pairing = self._pairing
        if self._guards.take_expected_jump(stream):
            if stream == MASTER_NAV:
                pairing.master.clear()
            else:
                self._log.count("slave_imu_dropped_waiting", len(pairing.pending))
                pairing.pending.clear()
            self._restart(f"time jumped back on {stream} too; restarted",
                          AlignmentState.WAITING)
            return []
        self._log.event("time_jumps_back", f"{stream} stamp jumped {last - t:.3f} s back, "
                        f"from {last:.3f} to {t:.3f} s; alignment restarted", t)
        outs = self.flush()
        pairing.master.clear()
        self._restart(f"time jumped back {last - t:.3f} s on {stream}; restarted",
                      AlignmentState.WAITING)
        self._guards.expect_jump_after(stream)
        return outs

    def _drain(self) -> list[AlignmentOutput]:
        """Process the queued slave samples the master now covers (or has left stale)."""
        pairing = self._pairing
        pending = pairing.pending
        outs: list[AlignmentOutput] = []
        pop_ready = pairing.pop_ready
        while pending:
            s = pop_ready(0.0 if self.loop is None else self.loop.delay_s)
            if s is None:
                if pairing.master.latest_t is None:
                    # Nothing to start from: keep a bounded queue of the most recent samples.
                    dropped = pairing.drop_old_waiting()
                    if dropped:
                        self._log.count("slave_imu_dropped_waiting", dropped)
                    if self.loop is None:
                        self._machine.reason = (self._guards.master_blocked()
                                                or self._machine.restart_reason
                                                + "; waiting for master navigation data")
                break
            done = self._process(s)
            if done:
                outs += done
        return outs

    def _process(self, s: ImuSample) -> list[AlignmentOutput]:
        """One slave sample released by the pairing: start a loop from the master, or step
        the running one (restarted on a gap beyond ``max_slave_gap_s``)."""
        loop, machine = self.loop, self._machine
        if loop is None:
            blocked = self._guards.master_blocked()
            m = None if blocked else self._pairing.master.at(s.t + 0.0)
            if m is None:
                self._log.count("slave_imu_dropped_waiting")
                machine.reason = blocked or (machine.restart_reason
                                             + "; waiting for the master to cover the slave stamps")
                return []
            self.loop = (ModelBank if self.params["model"] == "auto" else ErrorStateLoop)(
                self.params, s, m)
            machine.started()
            return []
        p = self.params
        dt = s.t - loop.t_prev
        if dt > p["max_slave_gap_s"]:
            self._log.event("slave_gaps_restarted", f"slave IMU gap of {dt:.3f} s; alignment "
                            "restarted from the master", s.t)
            self._restart(f"slave IMU gap of {dt:.3f} s", AlignmentState.WAITING)
            return self._process(s)
        mean = self._dt_mean
        if mean is None:
            self._dt_mean = dt
        elif dt > _GAP_FACTOR * mean:
            self._log.event("slave_gaps_bridged", f"slave IMU gap of {dt:.4f} s "
                            f"({dt / mean:.1f} sample intervals) bridged by one step", s.t)
        else:
            self._dt_mean = mean + 0.05 * (dt - mean)
        due = loop.step(s)
        if p["master_averaging"] and not loop.free_inertial \
                and not self._guards.master_blocked():
            pairing = self._pairing
            loop.observe_master(pairing.master, pairing.master_gyro_at)
        return self._epoch(s.t) if due else []

    def _epoch(self, t: float) -> list[AlignmentOutput]:
        """The loop's filter epoch at slave stamp ``t`` (s) with the master paired to it, then
        the state machine and the output."""
        loop, machine, p = self.loop, self._machine, self.params
        tm = loop.master_time(t)
        blocked = self._guards.master_blocked()
        pairing = self._pairing
        m, gyro_m = (None, None) if loop.free_inertial else pairing.pair(tm, blocked)
        loop.master_gyro_cov = None if gyro_m is None else pairing.master_gyro_cov
        timing = None if m is None else pairing.timing_reference(tm - 0.5 * loop.last_dt)
        ep = loop.epoch(t, m, gyro_m, timing)
        if ep.rates is not None:
            machine.rates(*ep.rates)
        if ep.f_enu is not None and ep.failure is None:
            # The verdict first: ALIGNED tests the window with this epoch's innovations.
            machine.epoch(t, ep.yaw, ep.f_enu, ep.nis, loop.layout.n_meas)
        if ep.coasted:
            machine.coasted(t, pairing.coast_reason(tm, blocked))
        elif m is not None and ep.failure is None:
            machine.updated(t, loop.std_si(), loop.layout, p)
        if ep.failure:
            return self._fail(t, *ep.failure)
        if ep.f_enu is not None:
            if p["align_duration_s"] > 0.0 and t - loop.t_start >= p["align_duration_s"]:
                loop.end_alignment()
                machine.free_inertial()
        out = self._output(t)
        if _output_finite(out):
            return [out]
        # Never publish a non-finite number: withhold it and start over.
        loop.healthy = None
        self._fail(t, "filter_failures_non_finite", "non-finite output withheld")
        return []

    def _fail(self, t: float, key: str, reason: str) -> list[AlignmentOutput]:
        """FAILED at epoch ``t``: count it, report the estimates of the last healthy epoch
        with the reason (when they and the navigation are finite) and restart from the master
        at the next slave sample."""
        self._log.event(key, reason, t)
        if key.startswith("filter_failures_"):
            self._log.event("filter_failures", reason, t)
        reason += "; restarting from the master"
        outs: list[AlignmentOutput] = []
        loop = self.loop
        if loop.restore_healthy():
            self._machine.failed(reason)
            if loop.nav_finite():
                out = self._output(t)
                if _output_finite(out):
                    outs.append(out)
        self._restart(reason, AlignmentState.FAILED)
        return outs

    def _output(self, t: float) -> AlignmentOutput:
        loop, machine = self.loop, self._machine
        sd = loop.std_si()
        return loop.output(t, machine.state, machine.reason, self.diagnostics(),
                           machine.verdict(sd, loop.layout, self.params), sd)

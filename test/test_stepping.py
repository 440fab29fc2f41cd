"""The slave rows formed once (align/stepping.py): a bank's candidates share one SlaveRows and
each integrates it at its epoch; against loops that each form and integrate their own rows, the
strapdown, the held master samples and the epoch's mean residual are the same numbers, also
for a candidate whose master delay differs (it reads its own master samples) and when a
navigation is read between epochs."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from transfer_alignment.align import params as P
from transfer_alignment.align.bank import ModelBank, SharedMaster
from transfer_alignment.align.loop import ErrorStateLoop
from transfer_alignment.align.stepping import SlaveRows
from transfer_alignment.align.sync import MasterBuffer
from transfer_alignment.align.types import ImuSample, MasterNavSample

LAT, LON, H = 0.6, 2.0, 100.0


def _flight(n=300, master_offset_s=0.0):
    """Slave samples at 200 Hz (noisy rate and specific force) and a 50 Hz master buffer."""
    rng = np.random.default_rng(3)
    q0 = Rotation.from_euler("ZYX", [30.0, 2.0, -1.0], degrees=True).as_quat()
    m0 = MasterNavSample(0.0, q0, np.array([40.0, 20.0, 0.0]), LAT, LON, H)
    imu = [ImuSample(0.005 * (i + 1), tuple(rng.normal(0.0, 0.1, 3)),
                     tuple(np.array([0.3, -0.2, 9.8]) + rng.normal(0.0, 0.5, 3)))
           for i in range(n)]
    buf = MasterBuffer()
    for k in range(n // 4 + 4):
        rot = Rotation.from_rotvec(rng.normal(0.0, 1e-4, 3)) * Rotation.from_quat(q0)
        buf.add(MasterNavSample(master_offset_s + 0.02 * k, rot.as_quat(),
                                np.array([40.0, 20.0, 0.0]) + rng.normal(0.0, 0.01, 3),
                                LAT, LON, H))
    return ImuSample(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 9.8)), m0, imu, buf


def _drive(step, loops, imu, buf, read_between=False):
    """Step every sample, hold the master, coast an epoch when due; the per-epoch records
    (held master stamps, slave q and v per held sample, mean residual) of each loop."""
    records = [[] for _ in loops]
    for i, s in enumerate(imu):
        due = step(s)
        if read_between and i % 7 == 3:
            loops[-1].sins                        # one candidate integrates early
        for lp in loops:
            lp.observe_master(buf, lambda t: None)
        if due:
            for lp, rec in zip(loops, records):
                held = lp.average.held
                rec.append(([m.t for m, _, _ in held], [q for _, q, _ in held],
                            [v for _, _, v in held], lp.averaged_residual()[0].copy(),
                            lp.sins.q.copy(), lp.sins.v_enu.copy()))
                lp.epoch(s.t, None, None)          # coasting: a new average
    return records


def _assert_same(a, b):
    assert len(a) == len(b) > 5
    for ra, rb in zip(a, b):
        assert ra[0] == rb[0] and len(ra[0]) > 0
        for xa, xb in zip(ra[1:], rb[1:]):
            np.testing.assert_array_equal(np.asarray(xa), np.asarray(xb))


@pytest.mark.parametrize("read_between", [False, True])
@pytest.mark.parametrize("offset_s", [0.0, 0.002])
def test_shared_rows_integrate_as_each_loops_own(read_between, offset_s):
    p = P.validate({"model": "full21", "master_averaging": True})
    s0, m0, imu, buf = _flight(master_offset_s=offset_s)
    own = [ErrorStateLoop({**p, "model": m}, s0, m0) for m in ("full15", "full21")]
    rows = SlaveRows(p["slave_imu_sampling"], s0)
    shared = [ErrorStateLoop({**p, "model": m}, s0, m0, rows) for m in ("full15", "full21")]
    # A candidate whose master delay differs (a fed-back delay estimate): its own samples.
    own[1].delay_s = shared[1].delay_s = 0.025

    def own_step(s):
        return [lp.step(s) for lp in own][0]

    def shared_step(s):                      # what ModelBank.step does
        if rows.add(s, shared[0]._t_epoch, p["update_rate_hz"]):
            for lp in shared:
                lp.sins
            rows.restart()
            return True
        return False

    a = _drive(own_step, own, imu, buf, read_between)
    b = _drive(shared_step, shared, imu, buf, read_between)
    for ra, rb in zip(a, b):
        _assert_same(ra, rb)
    # the delayed candidate read other master samples than the first
    assert [r[0] for r in a[0]] != [r[0] for r in a[1]]


def test_the_bank_steps_as_its_candidates_alone():
    """ModelBank.step / observe_master (one row per sample, the shared master reads) against
    the same candidates as loops of their own, sample by sample through coasting epochs."""
    p = P.validate({"model": "auto", "master_averaging": True})
    s0, m0, imu, buf = _flight()
    bank = ModelBank(p, s0, m0)
    alone = [ErrorStateLoop({**p, "model": name}, s0, m0) for name in bank.names]
    shared = SharedMaster()
    for s in imu:
        due = bank.step(s)
        assert [lp.step(s) for lp in alone] == [due] * len(alone)
        bank.observe_master(buf, lambda t: None)
        for lp in alone:
            shared.new_step(buf, None)
            lp.observe_master(buf, lambda t: None)
        assert bank.t_prev == s.t and bank.last_dt == alone[0].last_dt
        if due:
            for a, b in zip(bank.loops, alone):
                np.testing.assert_array_equal(a.sins.q, b.sins.q)
                np.testing.assert_array_equal(a.sins.v_enu, b.sins.v_enu)
                np.testing.assert_array_equal(a.averaged_residual()[0], b.averaged_residual()[0])
            bank.epoch(s.t, None, None)
            for lp in alone:
                lp.epoch(s.t, None, None)
    assert math.isfinite(bank.best.sins.lat)


@pytest.mark.parametrize("read_between", [False, True])
@pytest.mark.parametrize("offset_s", [0.0, 0.002])
def test_the_banks_one_observe_for_all_holds_what_each_candidate_holds_alone(read_between,
                                                                              offset_s):
    """ModelBank.observe_master's one step for all candidates (averaging.observe_all: skips,
    master samples named by their row; master stamps at or between the slave stamps) against
    each candidate's own MasterAverage.observe, the held samples compared at every epoch; a
    candidate that integrates its rows early (its row numbers differ) takes the own path."""
    p = P.validate({"model": "auto", "master_averaging": True})
    s0, m0, imu, buf = _flight(master_offset_s=offset_s)
    bank = ModelBank(p, s0, m0)
    alone = ModelBank(p, s0, m0)
    shared_steps = []

    def own_reads(self, master, gyro_at):                # the candidates each on their own
        self._master.new_step(master, gyro_at)
        for lp in self.loops:
            lp.observe_master(self._master, self._master.rate_at)

    for i, s in enumerate(imu):
        due = bank.step(s)
        assert alone.step(s) == due
        if read_between and i % 7 == 3:
            bank.loops[-1].sins
            alone.loops[-1].sins
        held_before = len(bank.loops[0].average._waiting)
        bank.observe_master(buf, lambda t: None)
        own_reads(alone, buf, lambda t: None)
        shared_steps.append(len(bank.loops[0].average._waiting) > held_before)
        if due:
            for a, b in zip(bank.loops, alone.loops):
                np.testing.assert_array_equal(a.sins.q, b.sins.q)
                ha, hb = a.average.held, b.average.held
                assert [m.t for m, _, _ in ha] == [m.t for m, _, _ in hb] and ha
                for (_, qa, va), (_, qb, vb) in zip(ha, hb):
                    np.testing.assert_array_equal(qa, qb)
                    np.testing.assert_array_equal(va, vb)
                np.testing.assert_array_equal(a.averaged_residual()[0], b.averaged_residual()[0])
                assert a.average.interpolating == b.average.interpolating == (offset_s > 0)
            bank.epoch(s.t, None, None)
            alone.epoch(s.t, None, None)
    assert any(shared_steps)                       # samples were held by the one step

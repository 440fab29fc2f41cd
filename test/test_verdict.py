"""The alignment verdict: quality index and advice against manoeuvres with known content."""
import math

import numpy as np
import pytest

from transfer_alignment.align import params as P
from transfer_alignment.align.verdict import HEADING_CHANGE_DEG, VerdictMonitor
from transfer_alignment.eval import run
from transfer_alignment.sim import load_scenario, simulate

PARAMS = P.defaults()


def _converged(mon):
    return mon.verdict(0.1, 0.5, 0.05, PARAMS)


def test_straight_unaccelerated_flight_asks_for_a_turn_and_acceleration():
    mon = VerdictMonitor()
    for k in range(100):
        mon.add(0.1 * k, 0.3, [0.0, 0.0, 9.8], 5.0, 5)
    v = _converged(mon)
    assert v.heading == 0.0 and v.quality == 0.0
    assert "heading change" in v.advice and "horizontal acceleration" in v.advice


def test_a_turn_through_north_counts_its_whole_span():
    mon = VerdictMonitor()
    # yaw from +170 deg through 180 to -160 deg: 30 deg of heading change, not 330.
    for yaw in np.radians(np.linspace(170.0, 200.0, 31)):
        mon.add(0.0, math.remainder(yaw, 2 * math.pi), [1.5, 0.0, 9.8], 5.0, 5)
    assert abs(mon.heading_change_deg - 30.0) < 1e-9
    v = _converged(mon)
    assert v.heading == 1.0 and v.acceleration == 1.0 and v.quality == 1.0 and v.advice == ""


def test_innovations_far_beyond_their_model_are_reported():
    mon = VerdictMonitor()
    for k in range(100):
        mon.add(0.1 * k, 0.01 * k, [2.0, 0.0, 9.8], 60.0, 5)
    v = _converged(mon)
    assert v.consistency == 0.0 and "innovations" in v.advice


def test_unconverged_filter_names_the_worst_quantity():
    mon = VerdictMonitor()
    for k in range(50):
        mon.add(0.1 * k, 0.02 * k, [2.0, 0.0, 9.8], 5.0, 5)
    v = mon.verdict(0.1, 0.5, 3.0, PARAMS)
    assert 0.0 < v.convergence < 0.1 and "gyro drift not converged" in v.advice


def test_aligner_reports_quality_on_a_manoeuvring_flight():
    sc = load_scenario("short")
    sc["master_nav"] = "truth"
    flight = simulate(sc, group=1)
    p = run.load_params(None, run.installation_params(flight.truth))
    outs = run.align_flight(flight, p)
    first, aligned = outs[0], [o for o in outs if o.state.value == "ALIGNED"]
    assert first.quality < 0.5 and "heading change" in first.advice
    assert aligned and aligned[-1].quality > 0.9 and aligned[-1].advice == ""
    assert HEADING_CHANGE_DEG == 30.0


def test_slave_lead_is_the_median_and_mad_of_the_latest_leads_kept_in_order():
    """The running sorted leads and the O(log n) deviation selection against sorting: the
    median and median absolute deviation of the latest ``TIMING_MAX`` leads (ties, evictions)."""
    from transfer_alignment.align import verdict as V

    rng = np.random.default_rng(5)
    for _ in range(200):
        n = int(rng.integers(1, 40))
        v = sorted((rng.normal(size=n) if rng.random() < 0.5
                    else rng.integers(-3, 4, size=n).astype(float)).tolist())
        for k in range(n):
            assert V._kth_deviation(v, n // 2, k) == sorted(abs(x - v[n // 2]) for x in v)[k]
    mon, leads = VerdictMonitor(), []
    for i in range(V.TIMING_MAX + 700):
        d, change = rng.normal(size=3), rng.normal(size=3)
        mon.add_rates(d, change, 0.005, 0.02)
        leads = (leads + [float(d @ change) / float(change @ change)])[-V.TIMING_MAX:]
        if i % 151 == 0 and len(leads) >= V.TIMING_MIN:
            s = sorted(leads)
            med = s[len(s) // 2]
            mad = sorted(abs(x - med) for x in s)[len(s) // 2]
            lead, se = mon.slave_lead()
            assert lead == pytest.approx(med, rel=1e-12, abs=1e-15)
            assert se == pytest.approx(1.253 * 1.4826 * mad / math.sqrt(len(s)), rel=1e-9)

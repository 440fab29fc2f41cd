"""Filters side by side: the main filter's outputs are those of a lone aligner, and each shadow
gives what the same filter gives alone on the same stream."""
import numpy as np
import pytest

from transfer_alignment.align import params as P
from transfer_alignment.align.aligner import Aligner
from transfer_alignment.align.shadow import SideBySide, parse_shadow_filters
from transfer_alignment.eval import run
from transfer_alignment.sim import load_scenario, simulate


def test_parse_shadow_filters_drops_the_main_one_and_refuses_unknown_names():
    assert parse_shadow_filters("kf, hinf,kf", "achinf") == ("kf", "hinf")
    assert parse_shadow_filters("kf,achinf", "achinf") == ("kf",)
    assert parse_shadow_filters("", "achinf") == ()
    with pytest.raises(P.ParameterError, match="shadow_filters"):
        parse_shadow_filters("ukf", "achinf")


def test_side_by_side_equals_each_filter_alone():
    sc = load_scenario("short")
    sc["duration_s"], sc["align_duration_s"] = 40.0, 30.0
    flight = simulate(sc, group=2)
    params = run.load_params(None, run.installation_params(flight.truth))
    events = list(run.flight_events(flight))
    both = SideBySide(params, ("kf", "hinf"))
    main = []
    shadow = {"kf": [], "hinf": []}
    for kind, sample in events:
        outs = {"slave_imu": both.add_slave_imu, "master_nav": both.add_master_nav,
                "master_imu": lambda s: both.add_master_imu(s) or []}[kind](sample)
        main += outs
        for name, o in both.take_shadow_outputs().items():
            shadow[name] += o
    main += both.flush()
    for name, o in both.take_shadow_outputs().items():
        shadow[name] += o
    alone = Aligner(params).run(events)
    assert len(main) == len(alone)
    for a, b in zip(main, alone):
        np.testing.assert_array_equal(a.phi_enu, b.phi_enu)
    for name in ("kf", "hinf"):
        ref = Aligner({**params, "filter": name}).run(events)
        assert len(shadow[name]) == len(ref)
        np.testing.assert_array_equal(shadow[name][-1].gyro_bias_flu, ref[-1].gyro_bias_flu)
    both.set_params({"zeta": 7.0})
    assert all(a.params["zeta"] == 7.0 for a in (both.main, *both.shadows.values()))

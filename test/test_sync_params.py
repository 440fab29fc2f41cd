"""The master buffer's interpolation and the parameter table's validation."""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from transfer_alignment.align import params as P
from transfer_alignment.align.sync import MasterBuffer, slerp
from transfer_alignment.align.types import MasterNavSample


def _sample(t, yaw_deg, v=(1.0, 2.0, 0.0), lat=0.5, lon=2.0, h=100.0):
    q = Rotation.from_euler("z", yaw_deg, degrees=True).as_quat()
    return MasterNavSample(t, q, np.array(v), lat, lon, h)


def test_slerp_matches_scipy_slerp():
    rng = np.random.default_rng(1)
    for _ in range(20):
        r = Rotation.random(2, random_state=rng)
        u = rng.uniform()
        ref = Slerp([0.0, 1.0], r)([u]).as_quat()[0]
        got = slerp(r[0].as_quat(), r[1].as_quat(), u)
        assert min(np.linalg.norm(got - ref), np.linalg.norm(got + ref)) < 1e-9


def test_master_interpolated_to_slave_stamp_linearly_and_by_slerp():
    buf = MasterBuffer()
    buf.add(_sample(1.0, 10.0, v=(0.0, 0.0, 0.0), h=100.0))
    buf.add(_sample(1.1, 20.0, v=(1.0, -1.0, 0.5), h=110.0))
    m = buf.at(1.025)
    assert m.h == pytest.approx(102.5)
    np.testing.assert_allclose(m.v_enu, [0.25, -0.25, 0.125])
    yaw = Rotation.from_quat(m.q_flu_enu).as_euler("zyx", degrees=True)[0]
    assert yaw == pytest.approx(12.5, abs=1e-9)
    assert buf.at(0.99) is None and buf.at(1.1001) is None


def test_latency_shifts_the_time_of_validity():
    buf = MasterBuffer(latency_s=0.05)
    buf.add(_sample(1.05, 0.0, h=0.0))
    buf.add(_sample(1.15, 0.0, h=10.0))
    assert buf.at(1.05).h == pytest.approx(5.0)


def test_duplicate_and_out_of_order_master_refused_with_reason():
    buf = MasterBuffer()
    assert buf.add(_sample(1.0, 0.0)) == ""
    assert buf.add(_sample(1.0, 0.0)) == "duplicate stamp"
    assert buf.add(_sample(0.5, 0.0)) == "out of order"
    assert len(buf) == 1


def test_window_drops_old_samples():
    buf = MasterBuffer(window_s=1.0)
    for k in range(50):
        buf.add(_sample(0.1 * k, 0.0))
    assert buf.earliest_t >= buf.latest_t - 1.0 - 1e-12


def test_defaults_validate_and_contract_names_exist():
    values = P.validate({})
    for name in ("filter", "xi", "align_duration_s", "lever_arm_m", "master_latency_s"):
        assert name in values
    assert values["filter"] == "achinf" and values["xi"] == 1.89


@pytest.mark.parametrize("name, value", [
    ("filter", "ukf"), ("xi", -1.0), ("xi", "big"), ("lever_arm_m", [1.0, 2.0]),
    ("update_rate_hz", 0.0), ("align_duration_s", math.nan), ("correction", 3),
    ("no_such_parameter", 1.0),
])
def test_bad_value_refused_naming_the_parameter(name, value):
    with pytest.raises(P.ParameterError) as err:
        P.validate({name: value})
    assert name in str(err.value) and err.value.name == name


def test_crossed_xi_bounds_refused():
    with pytest.raises(P.ParameterError, match="xi_min"):
        P.validate({"xi_min": 10.0, "xi_max": 5.0})


def test_every_parameter_has_description_and_valid_default():
    for p in P.PARAMETERS:
        assert len(p.description) > 15, p.name
        assert p.validate(p.default) == p.default


def test_no_interpolation_across_a_master_gap():
    buf = MasterBuffer(max_gap_s=0.5)
    buf.add(_sample(1.0, 0.0))
    buf.add(_sample(3.0, 0.0))
    assert buf.covers(2.0) and buf.at(2.0) is None
    assert buf.at(3.0) is not None

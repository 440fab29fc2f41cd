"""The parameter table on a real rclpy node: descriptors, start-up refusals naming the
parameter, live changes forwarded, non-live ones refused; the params file equals the table."""
from pathlib import Path

import pytest
import yaml
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter

from transfer_alignment.align import params as P
from transfer_alignment.ros import node_params as NP
from transfer_alignment.ros import parameters as RP

CONFIG = Path(__file__).resolve().parents[1] / "config" / "alignment.yaml"
_count = iter(range(10**6))


def _node(make_node, *args, **kwargs):
    """A node with the table declared; ``args``: ROS command-line arguments after --ros-args."""
    node = make_node(f"params_test_{next(_count)}", cli_args=["--ros-args", *args])
    return node, RP.NodeParameters(node, **kwargs)


def test_every_table_parameter_declared_with_description_range_and_mutability(make_node):
    node, _ = _node(make_node)
    for p in P.PARAMETERS:
        d = node.describe_parameter(p.name)
        assert p.description in d.description and (p.range_text in d.description)
        assert d.read_only is (not p.live)
        if p.kind == "float":
            (r,) = d.floating_point_range
            assert (r.from_value, r.to_value) == (p.low, p.high)
        if p.choices:
            assert all(c in d.additional_constraints for c in p.choices)
    assert node.get_parameter("lever_arm_m").type_ == Parameter.Type.DOUBLE_ARRAY


def test_defaults_loaded_and_ready_for_the_aligner(make_node):
    _, prm = _node(make_node)
    assert prm.aligner_values == P.validate({})


@pytest.mark.parametrize("args, name", [
    (["-p", "xi:=-1.0"], "xi"),                     # below the descriptor's range (rclpy)
    (["-p", "xi:=0.0"], "xi"),                      # on the excluded bound (the table)
    (["-p", "filter:=ukf"], "filter"),
    (["-p", "lever_arm_m:=[1.0, 2.0]"], "lever_arm_m"),
    (["-p", "update_rate_hz:=fast"], "update_rate_hz"),
    (["-p", "xi_min:=10.0", "-p", "xi_max:=5.0"], "xi_min"),
])
def test_bad_start_up_value_refused_with_the_name_in_the_message(make_node, args, name):
    with pytest.raises(P.ParameterError) as err:
        _node(make_node, *args)
    assert err.value.name == name and f"'{name}'" in str(err.value)


def test_integers_in_yaml_mean_the_numbers_they_write(make_node):
    _, prm = _node(make_node, "-p", "xi:=2", "-p", "lever_arm_m:=[1, 0, -2]")
    assert prm["xi"] == 2.0 and isinstance(prm["xi"], float)
    assert prm["lever_arm_m"] == [1.0, 0.0, -2.0]


def test_live_change_accepted_and_forwarded_to_the_aligner(make_node):
    forwarded = []
    node, prm = _node(make_node, on_change=forwarded.append)
    result = node.set_parameters([Parameter("xi", value=3.5)])[0]
    assert result.successful, result.reason
    assert forwarded == [{"xi": 3.5}]
    assert prm["xi"] == 3.5 and node.get_parameter("xi").value == 3.5


def test_non_live_change_refused_naming_the_parameter(make_node):
    forwarded = []
    node, prm = _node(make_node, on_change=forwarded.append)
    result = node.set_parameters([Parameter("filter", value="kf")])[0]
    assert not result.successful and "filter" in result.reason
    assert prm["filter"] == "achinf" and node.get_parameter("filter").value == "achinf"
    assert forwarded == []


def test_xi_min_above_xi_max_refused_but_moving_both_together_accepted(make_node):
    forwarded = []
    node, prm = _node(make_node, on_change=forwarded.append)
    result = node.set_parameters([Parameter("xi_min", value=2000.0)])[0]
    assert not result.successful and "xi_min" in result.reason
    assert prm["xi_min"] == P.param("xi_min").default and forwarded == []
    result = node.set_parameters_atomically([Parameter("xi_min", value=2000.0),
                                             Parameter("xi_max", value=3000.0)])
    assert result.successful, result.reason
    assert forwarded == [{"xi_min": 2000.0, "xi_max": 3000.0}]


def test_bad_live_value_and_aligner_refusal_leave_everything_unchanged(make_node):
    def refuse(changes):
        raise P.ParameterError("zeta", "not now")

    node, prm = _node(make_node, on_change=refuse)
    bad = node.set_parameters([Parameter("xi", value="big")])[0]
    assert not bad.successful and "xi" in bad.reason
    refused = node.set_parameters([Parameter("zeta", value=10.0)])[0]
    assert not refused.successful and "not now" in refused.reason
    zeta = P.param("zeta").default
    assert prm["zeta"] == zeta and node.get_parameter("zeta").value == zeta


def test_node_only_parameters_declared_validated_and_forwarded(make_node):
    extra = (P.Param("slave_imu_topic", "slave/imu", "str", "slave IMU topic"),
             P.Param("diagnostics_period_s", 1.0, "float", "diagnostics period, s", 0.1, 60.0,
                     live=True))
    changed = []
    node, prm = _node(make_node, "-p", "slave_imu_topic:=imu/raw", extra=extra, aligner=False,
                      on_node_change=changed.append)
    assert prm.values == {"slave_imu_topic": "imu/raw", "diagnostics_period_s": 1.0}
    assert not node.has_parameter("xi")
    assert node.set_parameters([Parameter("diagnostics_period_s", value=2.0)])[0].successful
    assert changed == [{"diagnostics_period_s": 2.0}]
    assert not node.set_parameters([Parameter("diagnostics_period_s", value=0.0)])[0].successful
    with pytest.raises(P.ParameterError, match="diagnostics_period_s"):
        _node(make_node, "-p", "diagnostics_period_s:=100.0", extra=extra, aligner=False)


def test_misspelt_parameter_reported_as_unknown(make_node):
    node, _ = _node(make_node, "-p", "xi_mn:=1.0", "-p", "use_sim_time:=false")
    assert RP.unknown_overrides(node, ()) == ["xi_mn"]


# ---------------------------------------------------------------------------- params file
def _config_sections():
    """Section key -> the parameters it must hold: the table and the frames for every node,
    then each node's own."""
    from transfer_alignment.ros.config import SHARED_PARAMETERS, node_sections

    return {"/**": SHARED_PARAMETERS, **node_sections()}


def test_shipped_config_equals_the_table():
    from transfer_alignment.ros.config import config_text

    hint = "regenerate: python -m transfer_alignment.ros.config config/alignment.yaml"
    data = yaml.safe_load(CONFIG.read_text())
    sections = _config_sections()
    assert list(data) == list(sections), hint
    assert [p.name for p in sections["/**"][:len(P.PARAMETERS)]] == [
        p.name for p in P.PARAMETERS], hint
    for key, params in sections.items():
        values = data[key]["ros__parameters"]
        assert list(values) == [p.name for p in params], hint
        for p in params:
            assert values[p.name] == p.default and type(values[p.name]) is type(p.default), hint
    assert CONFIG.read_text() == config_text(), hint


def test_every_parameter_has_its_description_as_a_comment_above_it():
    lines = CONFIG.read_text().splitlines()
    starts = {key: lines.index(f"{key}:") for key in _config_sections()}
    ends = sorted(starts.values())[1:] + [len(lines)]
    for key, params in _config_sections().items():
        first = starts[key]
        last = next(e for e in ends if e > first)
        for p in params:
            (k,) = [i for i in range(first, last) if lines[i].strip().startswith(p.name + ":")]
            comment = []
            while lines[k - 1].strip().startswith("#"):
                k -= 1
                comment.insert(0, lines[k].strip().lstrip("# "))
            assert " ".join(comment) == RP.describe(p), (key, p.name)


def test_params_file_written_from_values_is_read_back_by_rcl(make_node, tmp_path):
    changed = {"filter": "hinf", "xi": 1e-7, "lever_arm_m": [0.5, -1.25, 3.0],
               "update_rate_hz": 20.0, "xi_max": 1e12, "correction": "open_loop"}
    path = tmp_path / "p.yaml"
    RP.write_params_file(path, changed)
    _, prm = _node(make_node, "--params-file", str(path))
    assert prm.aligner_values == P.validate(changed)
    assert P.validate(NP.read_params_file(path)) == P.validate(changed)


def test_read_params_file_follows_rcl_node_patterns(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text(
        "/**:\n  ros__parameters:\n    xi: 2.0\n    zeta: 3.0\n"
        "/**/alignment:\n  ros__parameters:\n    zeta: 4.0\n    qos:\n      depth: 5\n"
        "/other/alignment:\n  ros__parameters:\n    xi: 9.0\n"
        "/*/alignment:\n  ros__parameters:\n    sigma: 7.0\n")
    assert NP.read_params_file(path) == {"xi": 2.0, "zeta": 3.0}
    assert NP.read_params_file(path, "/alignment") == {"xi": 2.0, "zeta": 4.0, "qos.depth": 5}
    assert NP.read_params_file(path, "/left/alignment") == {
        "xi": 2.0, "zeta": 4.0, "qos.depth": 5, "sigma": 7.0}
    assert NP.read_params_file(path, "/other/alignment")["xi"] == 9.0
    bad = tmp_path / "bad.yaml"
    bad.write_text("xi: 1.0\n")
    with pytest.raises(ValueError, match="ros__parameters"):
        NP.read_params_file(bad)


def test_descriptor_types_follow_the_table_kinds():
    kinds = {"float": ParameterType.PARAMETER_DOUBLE, "str": ParameterType.PARAMETER_STRING,
             "bool": ParameterType.PARAMETER_BOOL,
             "float[3]": ParameterType.PARAMETER_DOUBLE_ARRAY}
    for p in P.PARAMETERS:
        d = RP.descriptor(p)
        assert d.type == kinds[p.kind] and d.dynamic_typing
        if p.open_low:
            assert "excluded" in d.additional_constraints

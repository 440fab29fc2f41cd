"""``-p name:=value`` overrides and the YAML of parameter files: numbers as ROS 2 reads them."""
import pytest

from transfer_alignment.align import params as P
from transfer_alignment.eval.run import load_params
from transfer_alignment.overrides import load_yaml, parse_overrides


def test_exponent_without_dot_is_a_number():
    """YAML 1.1 reads '1e-6' as a string; ROS 2 (and YAML 1.2) read it as a float."""
    got = parse_overrides(["xi_min:=1e-6", "xi_max:=2E3", "zeta:=1.5e+2", "a:=-3e4",
                           "lever_arm_m:=[1e-3, 2, 3.0]", "n:=10", "s:=abc", "t:=1e", "b:=true"])
    assert got == {"xi_min": 1e-6, "xi_max": 2000.0, "zeta": 150.0, "a": -30000.0,
                   "lever_arm_m": [0.001, 2, 3.0], "n": 10, "s": "abc", "t": "1e", "b": True}
    assert isinstance(got["n"], int) and isinstance(got["xi_min"], float)
    assert P.validate({"xi_min": got["xi_min"]})["xi_min"] == 1e-6


def test_params_file_reads_exponents(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("/**:\n  ros__parameters:\n    xi_min: 1e-6\n    zeta: 5e1\n")
    got = load_params(str(f), {})
    assert got["xi_min"] == 1e-6 and got["zeta"] == 50.0
    assert load_yaml("[.inf, 1_000, 0x10]") == [float("inf"), 1000, 16]


def test_malformed_override_says_what_to_write():
    with pytest.raises(SystemExit, match="name:=value"):
        parse_overrides(["xi_min=1e-6"])

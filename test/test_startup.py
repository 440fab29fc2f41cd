"""What a start-up loads: each check imports in a new interpreter (the modules a process has
already loaded would hide an import) and lists the modules it must not have loaded."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEMO_PARAMS = ROOT / "bags" / "demo" / "params.yaml"
ROS = ("rclpy", "rcl_interfaces", "sensor_msgs", "nav_msgs", "std_srvs", "diagnostic_msgs")


def loaded(code: str, prefixes: tuple[str, ...]) -> list[str]:
    """The modules named in ``prefixes`` (packages or dotted names) that running ``code`` in
    a new interpreter loaded."""
    probe = (f"{code}\nimport json, sys\n"
             f"print(json.dumps(sorted(p for p in {list(prefixes)!r} if p in sys.modules)))")
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.splitlines()[-1])


def test_align_bags_parameter_loading_loads_neither_ros_nor_the_kernels():
    code = ("from transfer_alignment.bag import align\n"
            f"a, n, _ = align.load_parameters({str(DEMO_PARAMS)!r}, {{'xi': 2.0, "
            "'diagnostics_period_s': 0.5})\n"
            "assert a['xi'] == 2.0 and n['diagnostics_period_s'] == 0.5, (a, n)")
    assert loaded(code, (*ROS, "numba", "scipy")) == []


def test_the_probe_sees_an_import():
    assert "rclpy" in loaded("import rclpy", ROS)


def test_the_alignment_node_declares_the_table_align_bag_reads():
    from transfer_alignment.ros import alignment_node, node_params

    assert alignment_node.NODE_PARAMETERS is node_params.NODE_PARAMETERS


def test_the_aligner_loads_no_scipy_spatial():
    # scipy.spatial (with scipy.special) is 0.1-0.15 s of every start; only rare paths need it.
    code = ("from transfer_alignment.ros import alignment_node\n"
            "from transfer_alignment.align.reference import mounting_dcm_flu\n"
            "mounting_dcm_flu([0.1, -0.2, 0.5])")
    assert loaded(code, ("scipy.spatial", "scipy.special")) == []

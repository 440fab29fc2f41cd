"""What a start-up loads: each check imports in a new interpreter (the modules a process has
already loaded would hide an import) and lists the modules it must not have loaded."""
from __future__ import annotations

import json
import os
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
                          cwd=ROOT, timeout=600)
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


def test_the_aligner_loads_its_kernels_without_numbas_implementation_modules_or_scipy_linalg():
    # Twice: a first start after a kernel changed compiles it (numba's compiler loads all).
    code = "from transfer_alignment.ros import alignment_node"
    absent = ("scipy.linalg", "numba.np.linalg", "numba.np.arraymath",
              "numba.np.random.generator_core")
    loaded(code, absent)
    assert loaded(code, absent) == []


def test_the_lapack_routines_loaded_alone_are_scipy_linalgs_to_the_bit():
    code = """
import sys
import numpy as np
from transfer_alignment.filters import lapack as L
assert "scipy.linalg" not in sys.modules
from scipy.linalg import lapack as S
assert L.dpotrf is not S.dpotrf
rng = np.random.default_rng(3)
for n in (3, 12, 15, 21, 24):
    a = rng.normal(size=(n, n))
    A = a @ a.T + n * np.eye(n)
    b = rng.normal(size=n)
    c, info = L.dpotrf(A, lower=1, clean=1)
    c_ref, info_ref = S.dpotrf(A, lower=1, clean=1)
    assert info == info_ref == 0 and np.array_equal(c, c_ref), n
    assert np.array_equal(L.dtrtri(c, lower=1)[0], S.dtrtri(c, lower=1)[0]), n
    assert np.array_equal(L.dtrtrs(c, b, lower=1)[0], S.dtrtrs(c, b, lower=1)[0]), n
assert L.dpotrf(-np.eye(3), lower=1, clean=1)[1] == S.dpotrf(-np.eye(3), lower=1, clean=1)[1] > 0
"""
    assert loaded(code, ()) == []


KERNEL_MODULE = """
import numpy as np
from numba import types as nt
from transfer_alignment.jit import kernel


@kernel(nt.float64[::1](nt.float64[::1], nt.float64))
def scaled(a, k):
    out = np.empty(a.shape[0])
    for i in range(a.shape[0]):
        out[i] = k * a[i]
    return out
"""


def test_a_kernel_compiles_into_the_cache_then_loads_from_it(tmp_path):
    (tmp_path / "kmod.py").write_text(KERNEL_MODULE)
    run = ("import json, sys\nimport numpy as np\nimport kmod\n"
           "print(json.dumps([kmod.scaled(np.arange(3.0), 2.0).tolist(),"
           " sum(kmod.scaled.stats.cache_hits.values()),"
           " sum(kmod.scaled.stats.cache_misses.values()),"
           " 'numba.np.arraymath' in sys.modules]))")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"),
           "PYTHONPATH": os.pathsep.join([str(tmp_path), str(ROOT)])}

    def start() -> list:
        proc = subprocess.run([sys.executable, "-c", run], capture_output=True, text=True,
                              env=env, cwd=tmp_path, timeout=300)
        assert proc.returncode == 0, proc.stderr
        return json.loads(proc.stdout.splitlines()[-1])

    # compiled (numba's compiler loads its implementations), then loaded without them
    assert start() == [[0.0, 2.0, 4.0], 0, 1, True]
    assert start() == [[0.0, 2.0, 4.0], 1, 0, False]


def test_the_bridges_load_neither_the_aligner_nor_numba_nor_scipy_spatial():
    code = "from transfer_alignment.ros import master_bridge, slave_imu"
    assert loaded(code, ("transfer_alignment.align.aligner", "numba", "scipy.spatial")) == []

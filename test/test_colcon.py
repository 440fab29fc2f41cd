"""The package builds with colcon as an ament_python package and installs what `ros2 run` and
`ros2 launch` look for: every console script of setup.py under lib/transfer_alignment, the
params file and the launch file under share/transfer_alignment."""
import ast
import os
import py_compile
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = "transfer_alignment"
COLCON = Path(sys.executable).parent / "colcon"


def console_scripts() -> list[str]:
    """Names of the console scripts in setup.py's entry_points (read, not run)."""
    tree = ast.parse((REPO / "setup.py").read_text())
    for call in ast.walk(tree):
        if isinstance(call, ast.Call) and getattr(call.func, "id", "") == "setup":
            for kw in call.keywords:
                if kw.arg == "entry_points":
                    scripts = ast.literal_eval(kw.value)["console_scripts"]
                    return [s.split("=", 1)[0].strip() for s in scripts]
    raise AssertionError("setup.py has no setup(entry_points=...) literal")


def _colcon(args, env, cwd):
    result = subprocess.run([str(COLCON), *args], env=env, cwd=cwd, capture_output=True,
                            text=True, timeout=180)
    assert result.returncode == 0, f"colcon {args[0]} failed:\n{result.stdout}\n{result.stderr}"
    return result.stdout


@pytest.fixture(scope="module")
def colcon_env(ros_env, tmp_path_factory):
    env = dict(ros_env)
    env["COLCON_HOME"] = str(tmp_path_factory.mktemp("colcon_home"))
    return env


@pytest.fixture(scope="module")
def install(colcon_env, tmp_path_factory):
    """colcon build into a temporary build/install base; returns the package's prefix."""
    base = tmp_path_factory.mktemp("colcon")
    _colcon(["--log-base", str(base / "log"), "build", "--base-paths", str(REPO),
             "--build-base", str(base / "build"), "--install-base", str(base / "install")],
            colcon_env, base)
    return base / "install" / PACKAGE


def test_colcon_builds_it_as_an_ament_python_package(install):
    # An invalid maintainer e-mail in package.xml makes colcon build plain Python silently,
    # without the hook that puts the prefix on AMENT_PREFIX_PATH.
    hook = install / "share" / PACKAGE / "hook" / "ament_prefix_path.dsv"
    assert "AMENT_PREFIX_PATH" in hook.read_text()


def test_ros2_run_finds_every_console_script(install, monkeypatch):
    from ament_index_python.packages import get_package_prefix

    monkeypatch.setenv("AMENT_PREFIX_PATH", f"{install}{os.pathsep}{sys.prefix}")
    prefix = Path(get_package_prefix(PACKAGE))
    assert prefix == install
    names = console_scripts()
    assert "transfer-alignment" in names
    for name in names:
        exe = prefix / "lib" / PACKAGE / name
        assert exe.is_file() and os.access(exe, os.X_OK), exe
        interpreter = exe.read_text().splitlines()[0].removeprefix("#!").split()[0]
        assert os.access(interpreter, os.X_OK), f"{exe}: interpreter {interpreter}"
    site = prefix / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}"
    assert (site / "site-packages" / PACKAGE / "ros" / "convert.py").is_file()


def test_params_file_launch_file_and_manifest_installed(install):
    share = install / "share" / PACKAGE
    assert (share / "config" / "alignment.yaml").read_text() == \
        (REPO / "config" / "alignment.yaml").read_text()
    assert (share / "launch" / "transfer_alignment.launch.py").is_file()
    assert (share / "package.xml").is_file()
    assert (install / "share" / "ament_index" / "resource_index" / "packages" / PACKAGE).is_file()


def test_launch_file_compiles(tmp_path):
    py_compile.compile(str(REPO / "launch" / "transfer_alignment.launch.py"),
                       cfile=str(tmp_path / "launch.pyc"), doraise=True)


def test_every_cached_kernel_module_is_compiled_at_the_install():
    from transfer_alignment.compile_kernels import KERNEL_MODULES

    cached = sorted(
        ".".join(path.relative_to(REPO).with_suffix("").parts)
        for path in (REPO / PACKAGE).rglob("*.py")
        if path != REPO / PACKAGE / "jit.py" and ("@kernel(" in (text := path.read_text()) or (
            "import numba" in text and "cache=True" in text)))
    assert sorted(KERNEL_MODULES) == cached


def test_the_install_carries_the_compiled_kernels(install):
    """colcon's install ran compile_kernels: each kernel module's cache index (numba's
    ``*.nbi``, beside the installed source) is there, so `ros2 run`'s first start loads them."""
    from transfer_alignment.compile_kernels import KERNEL_MODULES

    site = install / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}"
    for name in KERNEL_MODULES:
        source = site / "site-packages" / Path(*name.split(".")).with_suffix(".py")
        index = list((source.parent / "__pycache__").glob(f"{source.stem}.*.nbi"))
        assert index, f"no compiled kernels of {name} under {source.parent}"

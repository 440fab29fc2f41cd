"""ament_python package and plain Python project in one (see README)."""
import os
import subprocess
import sys
from glob import glob

from setuptools import find_packages, setup
from setuptools.command.install import install

PACKAGE = "transfer_alignment"


def tree(folder):
    """data_files entries installing every file under ``folder`` into share/<package>/, keeping
    the sub-folders (a rosbag2 is a folder of files)."""
    entries = {}
    for path in sorted(glob(os.path.join(folder, "**", "*"), recursive=True)):
        if os.path.isfile(path):
            target = os.path.join("share", PACKAGE, os.path.dirname(path))
            entries.setdefault(target, []).append(path)
    return sorted(entries.items())


class InstallCompilingKernels(install):
    """install, then the numba kernels compiled into the installed package's cache
    (transfer_alignment/compile_kernels.py), so that the first start after `colcon build`
    loads them; skipped when staging into --root (a wheel), whose files move afterwards."""

    def run(self):
        super().run()
        if self.root is not None:
            return
        # Run in the installed tree: ``-m`` puts the working directory first on sys.path.
        if subprocess.run([sys.executable, "-m", PACKAGE + ".compile_kernels"],
                          cwd=self.install_lib).returncode:
            self.warn("the numba kernels were not compiled at the install: the first start "
                      "compiles them (about 20 s)")


setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, PACKAGE + ".*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", glob("config/*.yaml")),
        ("share/" + PACKAGE + "/config/scenarios", glob("config/scenarios/*.yaml")),
        ("share/" + PACKAGE + "/launch", glob("launch/*.launch.py")),
    ] + tree("bags"),
    package_data={PACKAGE: ["py.typed"]},
    install_requires=["setuptools", "numpy", "scipy", "pyyaml"],
    zip_safe=True,
    maintainer="transfer_alignment maintainers",
    maintainer_email="maintainers@transfer-alignment.org",
    description="Live SINS transfer alignment with an adaptive compensation H-infinity filter.",
    license="Apache-2.0",
    tests_require=["pytest"],
    cmdclass={"install": InstallCompilingKernels},
    entry_points={
        "console_scripts": [
            "transfer-alignment = transfer_alignment.cli:main",
            "master_bridge = transfer_alignment.ros.master_bridge:main",
            "slave_imu = transfer_alignment.ros.slave_imu:main",
            "alignment = transfer_alignment.ros.alignment_node:main",
        ],
    },
)

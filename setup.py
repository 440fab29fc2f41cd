"""ament_python package and plain Python project in one (see README)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "transfer_alignment"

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
        ("share/" + PACKAGE + "/bags", glob("bags/**/*", recursive=True)),
    ],
    package_data={PACKAGE: ["py.typed"]},
    install_requires=["setuptools", "numpy", "scipy", "pyyaml"],
    zip_safe=True,
    maintainer="transfer_alignment maintainers",
    maintainer_email="maintainers@transfer-alignment.org",
    description="Live SINS transfer alignment with an adaptive compensation H-infinity filter.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "transfer-alignment = transfer_alignment.cli:main",
        ],
    },
)

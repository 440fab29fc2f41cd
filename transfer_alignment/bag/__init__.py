"""rosbag2 tools on rosbags: ``align-bag`` (align.py), ``replay`` (replay.py), ``record``
(record.py), ``make-bag`` (make.py); storage I/O and errors in io.py, fast CDR in cdr.py.

The bundled demo flight (bags/demo: the short scenario as an mcap bag of the input topics, its
truth and params files) is found by :func:`demo_bag`.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

DEMO_BAG = "demo"


def bag_dirs() -> list[Path]:
    """Where bundled bags are looked up: the source tree's bags/, then the installed share
    directories (AMENT_PREFIX_PATH, sys.prefix)."""
    dirs = [Path(__file__).resolve().parents[2] / "bags"]
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    for prefix in prefixes + [sys.prefix]:
        dirs.append(Path(prefix) / "share" / "transfer_alignment" / "bags")
    return dirs


def demo_bag(name: str = DEMO_BAG) -> Path:
    """The bundled bag directory ``name`` (default: the demo flight); FileNotFoundError naming
    the places searched."""
    for d in bag_dirs():
        if (d / name / "metadata.yaml").is_file():
            return d / name
    raise FileNotFoundError(f"no bundled bag {name!r} in " + ", ".join(map(str, bag_dirs())))

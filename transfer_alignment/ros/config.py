"""The shipped params file, ``config/alignment.yaml``: the aligner's table and the graph's frame
names for every node (``/**``), then each node's own parameters in its section
(``/**/alignment``, ``/**/master_bridge``, ``/**/slave_imu``: any namespace), every one with its
description as a comment.  ``python -m transfer_alignment.ros.config [PATH]`` writes it: this
writer sits above the nodes whose parameter tables it collects.
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Sequence

from transfer_alignment.align.params import PARAMETERS, Param

from .node_params import FRAME_PARAMETERS, NODE_PARAMETERS
from .parameters import params_file_text
from .sources import MASTER, SLAVE, bridge_parameters

#: Parameters every node reads (the ``/**`` section).
SHARED_PARAMETERS: tuple[Param, ...] = (*PARAMETERS, *FRAME_PARAMETERS)


def node_sections() -> dict[str, tuple[Param, ...]]:
    """Section key -> the node's own parameters (the shared ones left out)."""
    shared = {p.name for p in SHARED_PARAMETERS}
    nodes = {"alignment": NODE_PARAMETERS, "master_bridge": bridge_parameters(MASTER),
             "slave_imu": bridge_parameters(SLAVE)}
    return {f"/**/{name}": tuple(p for p in params if p.name not in shared)
            for name, params in nodes.items()}


def config_text() -> str:
    """The whole params file at the defaults."""
    text = params_file_text(params=SHARED_PARAMETERS)
    for key, params in node_sections().items():
        section = params_file_text(params=params, node=key)
        text += section[section.index(f"\n{key}:\n"):]
    return text


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m transfer_alignment.ros.config [PATH]``: write the shipped params file (the
    table and every node's own parameters, at their defaults) to PATH (default
    config/alignment.yaml)."""
    args = list(sys.argv[1:] if argv is None else argv)
    path = Path(args[0] if args else "config/alignment.yaml")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(config_text())
    print(f"wrote {path} ({len(PARAMETERS)} aligner parameters and the nodes' own)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

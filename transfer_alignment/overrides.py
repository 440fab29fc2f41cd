"""``name:=value`` parameter overrides (ROS style ``-p``), shared by the command line and the
experiment, and the YAML reading of every parameter and scenario file."""
from __future__ import annotations

import re

import yaml


class _Loader(yaml.SafeLoader):
    """YAML 1.1 safe loading with the floats of YAML 1.2 and of ROS 2's parameter parser:
    ``1e-6`` and ``2E3`` (no dot) are numbers, not strings."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


def load_yaml(text):
    """The YAML document in ``text`` (a string or an open file), floats read as ROS reads them."""
    return yaml.load(text, Loader=_Loader)


def parse_overrides(items: list[str]) -> dict:
    """``-p name:=value`` pairs (ROS style) to a dict; values parsed as YAML scalars/lists."""
    out = {}
    for item in items:
        if ":=" not in item:
            raise SystemExit(f"error: -p expects name:=value, got {item!r}")
        name, value = item.split(":=", 1)
        out[name.strip()] = load_yaml(value)
    return out

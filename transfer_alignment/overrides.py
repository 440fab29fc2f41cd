"""``name:=value`` parameter overrides (ROS style ``-p``), shared by the command line and the
experiment."""
from __future__ import annotations


def parse_overrides(items: list[str]) -> dict:
    """``-p name:=value`` pairs (ROS style) to a dict; values parsed as YAML scalars/lists."""
    import yaml

    out = {}
    for item in items:
        if ":=" not in item:
            raise SystemExit(f"error: -p expects name:=value, got {item!r}")
        name, value = item.split(":=", 1)
        out[name.strip()] = yaml.safe_load(value)
    return out

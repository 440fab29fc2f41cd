"""ROS parameters from the one table (align/params.py): declaration with descriptors, start-up
validation, live changes, and the YAML params file with every description as a comment.

On a node, :class:`NodeParameters` declares every aligner parameter (and node-only ones given as
extra :class:`Param` objects: topic and frame names, ...):

- each with a ParameterDescriptor: description with unit, range and whether it is live,
  FloatingPointRange / IntegerRange for scalars with both bounds, ``read_only`` when not live
  (a params file or ``-p`` still sets it at start-up; ``ros2 param set`` is refused);
- ``dynamic_typing``: the table, not the ROS type, decides what is valid, so ``xi: 2`` or
  ``lever_arm_m: [0, 0, 0]`` (integers in YAML) are accepted as the numbers they mean;
- start-up values are validated by ``align.params.validate``; a bad one raises ParameterError
  naming the parameter (the node lets it end start-up with that message);
- overrides that match no declared or table parameter (typos) are logged as warnings;
- later changes: non-live ones are refused by rclpy (read-only, naming the parameter); live ones
  pass an on-set-parameters callback that refuses bad values with the table's message and
  forwards accepted ones to ``on_change`` (table names, e.g. ``Aligner.set_params``, whose
  ParameterError also refuses the change) or ``on_node_change`` (extra names) before they apply.

The params file (``config/alignment.yaml``) is written from the same table by
:func:`params_file_text` (``python -m transfer_alignment.ros.config [PATH]`` regenerates it)
and read without rclpy by ``node_params.read_params_file``.
"""
from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import yaml
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node

from transfer_alignment.align.params import PARAMETERS, Param, ParameterError, validate

from .node_params import ROS_BUILTIN

_ROS_TYPE = {"float": ParameterType.PARAMETER_DOUBLE, "int": ParameterType.PARAMETER_INTEGER,
             "bool": ParameterType.PARAMETER_BOOL, "str": ParameterType.PARAMETER_STRING,
             "float[3]": ParameterType.PARAMETER_DOUBLE_ARRAY}


def _facts(p: Param) -> tuple[str, str]:
    """(the description with its unit, the range or choices and whether it is live)."""
    limits = ""
    if p.choices:
        limits = f"One of: {p.range_text}. "
    elif p.range_text:
        limits = f"Range {p.range_text}" + (" per element. " if p.kind == "float[3]" else ". ")
    live = "Live: may change while running." if p.live else "Fixed after start-up."
    return p.description + ".", limits + live


def describe(p: Param) -> str:
    """The descriptor's text: description with unit, range or choices, live or not."""
    return " ".join(_facts(p))


def descriptor(p: Param) -> ParameterDescriptor:
    """The ParameterDescriptor of one table entry (see the module docstring)."""
    d = ParameterDescriptor(name=p.name, type=_ROS_TYPE[p.kind], description=describe(p),
                            read_only=not p.live, dynamic_typing=True)
    if p.choices:
        d.additional_constraints = "one of: " + ", ".join(p.choices)
    elif p.open_low:
        d.additional_constraints = f"> {p.low:g} (the range's lower bound is excluded)"
    if p.low is not None and p.high is not None:
        if p.kind == "float":
            d.floating_point_range = [FloatingPointRange(from_value=float(p.low),
                                                         to_value=float(p.high), step=0.0)]
        elif p.kind == "int":
            d.integer_range = [IntegerRange(from_value=int(p.low), to_value=int(p.high),
                                            step=0)]
    return d


def _ros_value(p: Param, value: Any) -> Any:
    """A validated value as rclpy stores it (lists for arrays)."""
    return list(value) if p.kind == "float[3]" else value


class NodeParameters:
    """Declares, validates and watches a node's parameters (module docstring).

    ``aligner``: declare the whole table of align/params.py (False for nodes that need only
    their ``extra`` parameters).  ``values`` holds every current validated value;
    :attr:`aligner_values` the table's part, ready for ``Aligner(params)``.
    Raises ParameterError at construction when a start-up value is refused.
    """

    def __init__(self, node: Node, extra: Sequence[Param] = (), aligner: bool = True,
                 on_change: Callable[[dict[str, Any]], None] | None = None,
                 on_node_change: Callable[[dict[str, Any]], None] | None = None):
        self.node = node
        self.on_change = on_change
        self.on_node_change = on_node_change
        self._table = {p.name: p for p in (PARAMETERS if aligner else ())}
        self._extra = {p.name: p for p in extra}
        clash = set(self._table) & set(self._extra)
        if clash:
            raise ValueError(f"extra parameters redefine table parameters: {sorted(clash)}")
        raw = {}
        for p in (*self._table.values(), *self._extra.values()):
            raw[p.name] = self._declare(p)
        self.values: dict[str, Any] = {}
        if aligner:
            self.values.update(validate({n: raw[n] for n in self._table}))
        for name, p in self._extra.items():
            self.values[name] = p.validate(raw[name])
        unknown = unknown_overrides(node, (*self._table, *self._extra))
        if unknown:
            node.get_logger().warning(
                "parameters given but not declared by this node (misspelt?): "
                + ", ".join(unknown))
        node.add_on_set_parameters_callback(self._on_set)

    @property
    def aligner_values(self) -> dict[str, Any]:
        """The current values of the table's parameters."""
        return {n: self.values[n] for n in self._table}

    def __getitem__(self, name: str) -> Any:
        return self.values[name]

    def _declare(self, p: Param) -> Any:
        try:
            return self.node.declare_parameter(p.name, _ros_value(p, p.default),
                                               descriptor(p)).value
        except (InvalidParameterValueException, InvalidParameterTypeException) as err:
            # rclpy refused the start-up value (a range): say why in the table's words.
            given = getattr(self.node, "_parameter_overrides", {}).get(p.name)
            if given is not None:
                p.validate(given.value)
            raise ParameterError(p.name, str(err)) from None

    def _on_set(self, params: list) -> SetParametersResult:
        # Non-live parameters never get here: their read_only descriptors refuse the change.
        table = {p.name: p.value for p in params if p.name in self._table}
        extra = {p.name: p.value for p in params if p.name in self._extra}
        if not (table or extra):
            return SetParametersResult(successful=True)
        try:
            merged = validate(table, base=self.aligner_values) if table else {}
            accepted_table = {n: merged[n] for n in table}
            accepted_extra = {n: self._extra[n].validate(v) for n, v in extra.items()}
            if accepted_table and self.on_change is not None:
                self.on_change(accepted_table)
            if accepted_extra and self.on_node_change is not None:
                self.on_node_change(accepted_extra)
        except ParameterError as err:
            return SetParametersResult(successful=False, reason=str(err))
        self.values.update(accepted_table)
        self.values.update(accepted_extra)
        return SetParametersResult(successful=True)


def unknown_overrides(node: Node, declared: Iterable[str]) -> list[str]:
    """Names set for this node by params files or ``-p`` that are neither ``declared``, in the
    table (a shared ``/**`` file configures every node) nor ROS's own (sorted)."""
    known = set(declared) | {p.name for p in PARAMETERS} | set(ROS_BUILTIN)
    # rclpy keeps the overrides of params files and -p only in this attribute.
    given = getattr(node, "_parameter_overrides", {})
    return sorted(n for n in given if n not in known and not n.startswith("qos_overrides."))


# ---------------------------------------------------------------------------- params file
_HEADER = """\
# Parameters of transfer_alignment, in the ROS 2 params-file format: the live nodes read it
# (`--ros-args --params-file`, the launch file) and so does the offline command
# (`transfer-alignment align-bag --params-file`), with the same names.
# Generated from the table in transfer_alignment/align/params.py by
# `python -m transfer_alignment.ros.config config/alignment.yaml`; change values here,
# names and descriptions there.
"""


def _yaml_scalar(value: Any) -> str:
    """A value in YAML flow style that reads back as the same type (floats keep a '.')."""
    text = yaml.safe_dump(value, default_flow_style=True, width=1000)
    return text.removesuffix("\n...\n").strip()


def params_file_text(values: dict[str, Any] | None = None,
                     params: Sequence[Param] = PARAMETERS, node: str = "/**") -> str:
    """The params file of ``params`` for ``node`` (a node name or wildcard), each parameter
    preceded by its description as a comment; values from ``values`` (defaults otherwise)."""
    values = values or {}
    lines = [_HEADER.rstrip("\n"), f"{node}:", "  ros__parameters:"]
    indent = " " * 4
    for p in params:
        value = values.get(p.name, p.default)
        for fact in _facts(p):
            lines += textwrap.wrap(fact, width=96, initial_indent=indent + "# ",
                                   subsequent_indent=indent + "# ", break_on_hyphens=False)
        lines.append(f"{indent}{p.name}: {_yaml_scalar(_ros_value(p, value))}")
    return "\n".join(lines) + "\n"


def write_params_file(path: str | Path, values: dict[str, Any] | None = None,
                      params: Sequence[Param] = PARAMETERS, node: str = "/**") -> None:
    """Write :func:`params_file_text` to ``path``."""
    Path(path).write_text(params_file_text(values, params, node))

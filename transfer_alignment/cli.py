"""The ``transfer-alignment`` command: one entry point, a subcommand per job.

Each subcommand imports its module lazily, so ``transfer-alignment --help`` is instant and the
offline jobs never load rclpy.
"""
from __future__ import annotations

import argparse
import sys

from transfer_alignment.align.params import ParameterError


def _parse_overrides(items: list[str]) -> dict:
    """``-p name:=value`` pairs (ROS style) to a dict; values parsed as YAML scalars/lists."""
    import yaml

    out = {}
    for item in items:
        if ":=" not in item:
            raise SystemExit(f"error: -p expects name:=value, got {item!r}")
        name, value = item.split(":=", 1)
        out[name.strip()] = yaml.safe_load(value)
    return out


def _add_simulation_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", default="short",
                   help="scenario name in config/scenarios or a YAML path (default: short)")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: the scenario's)")
    p.add_argument("-p", "--param", action="append", default=[], metavar="NAME:=VALUE",
                   help="aligner parameter override, e.g. -p filter:=kf (repeatable)")
    p.add_argument("--params-file", default=None, help="ROS parameters YAML (alignment.yaml)")


def _cmd_simulate(args) -> int:
    from transfer_alignment.eval import run

    params = run.load_params(args.params_file, _parse_overrides(args.param))
    return run.simulate_and_align(args.scenario, args.seed, params)


def _cmd_experiment(args) -> int:
    from transfer_alignment.eval import experiment

    return experiment.main(args)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="transfer-alignment",
        description="SINS transfer alignment: simulation, experiment, bags and the live graph.")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("simulate", help="align a simulated flight offline and compare the "
                       "estimates with the simulated truth")
    _add_simulation_args(p)
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("experiment", help="the paper's experiment: Kalman-CP, H-inf-CP and "
                       "AC-H-inf-CP over groups of random flights, tables and figures")
    p.add_argument("--scenario", default="paper", help="scenario (default: paper)")
    p.add_argument("--groups", type=int, default=7, help="number of random flights (default 7)")
    p.add_argument("--output", default="results", help="directory for tables and figures")
    p.add_argument("-p", "--param", action="append", default=[], metavar="NAME:=VALUE",
                   help="aligner parameter override for every method (repeatable)")
    p.set_defaults(func=_cmd_experiment)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ParameterError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())

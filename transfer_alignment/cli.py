"""The ``transfer-alignment`` command: one entry point, a subcommand per job.

Each subcommand imports its module lazily, so ``transfer-alignment --help`` is instant and the
offline jobs never load rclpy.
"""
from __future__ import annotations

import argparse
import sys

from transfer_alignment.align.params import ParameterError
from transfer_alignment.overrides import parse_overrides


def _add_simulation_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", default="short",
                   help="scenario name in config/scenarios or a YAML path (default: short)")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: the scenario's)")
    p.add_argument("-p", "--param", action="append", default=[], metavar="NAME:=VALUE",
                   help="aligner parameter override, e.g. -p filter:=kf (repeatable)")
    p.add_argument("--params-file", default=None, help="ROS parameters YAML (alignment.yaml)")


def _cmd_simulate(args) -> int:
    from transfer_alignment.eval import run

    overrides = parse_overrides(args.param)
    params = run.load_params(args.params_file, overrides)
    return run.simulate_and_align(args.scenario, args.seed, params, overrides)


def _cmd_experiment(args) -> int:
    from transfer_alignment.eval import experiment

    return experiment.main(args)


# --------------------------------------------------------------------------- bags
def _bag_errors(run):
    """Run a bag command; its BagError is one line on stderr and exit code 1."""
    from transfer_alignment.bag.io import BagError

    try:
        return run()
    except BagError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1


def _cmd_align_bag(args) -> int:
    def run() -> int:
        from pathlib import Path

        from transfer_alignment.bag import align, io, make

        params, node_params, ignored = align.load_parameters(args.params_file,
                                                             parse_overrides(args.param))
        remap = io.parse_remaps(args.remap, args.namespace)
        truth = None
        truth_file = args.truth or (None if args.no_truth else make.truth_path(args.input))
        result = align.align_bag(args.input, args.output, params, node_params, remap,
                                 args.namespace, args.storage, args.overwrite,
                                 progress=not args.no_progress and sys.stderr.isatty(),
                                 keep_outputs=False)
        result.ignored_params = ignored
        if truth_file:      # after the run, and only the samples of the kept outputs
            try:
                truth = make.load_truth(truth_file, at_s=[o.t for o in result.outputs])
            except (OSError, ValueError) as err:
                raise io.BagError(f"truth file {truth_file}: {err}") from None
        print(align.summary(result, truth))
        sidecar = Path(args.input) / make.PARAMS_FILE
        if args.params_file is None and sidecar.is_file():
            print(f"note: {sidecar} holds the installation of this simulated flight "
                  f"(lever arm, mounting); pass --params-file {sidecar}", file=sys.stderr)
        if not result.outputs:
            raise io.BagError("the aligner produced no output (see the input counts above)")
        return 0

    return _bag_errors(run)


def _cmd_make_bag(args) -> int:
    def run() -> int:
        from transfer_alignment.bag import make

        start = make.DEFAULT_START_TIME_S if args.start_time is None else args.start_time
        out, truth, count = make.make_bag(args.scenario, args.seed, args.output, args.storage,
                                          start, args.overwrite, progress=sys.stderr.isatty())
        size = sum(f.stat().st_size for f in out.iterdir()) / 1e6
        span = truth.t[-1] - truth.t[0]
        print(f"wrote {out}: {count} messages, {span:.1f} s of scenario "
              f"'{truth.scenario['name']}' (seed {truth.seed}), {size:.1f} MB with "
              f"{make.TRUTH_FILE} and {make.PARAMS_FILE}")
        print(f"align it: transfer-alignment align-bag {out} --output {out}_aligned "
              f"--params-file {out / make.PARAMS_FILE}")
        return 0

    return _bag_errors(run)


def _cmd_replay(args) -> int:
    def run() -> int:
        from transfer_alignment.bag import io, replay

        stats = replay.replay(args.bag, rate=args.rate, loop=args.loop, clock_hz=args.clock,
                              start_offset_s=args.start_offset, topics=args.topics or None,
                              remap=io.parse_remaps(args.remap), delay_s=args.delay,
                              wait_for_subscribers=args.wait_for_subscribers,
                              ros_args=args.ros_args or ())
        return 130 if stats.stopped_by == "SIGINT" else 0

    return _bag_errors(run)


def _cmd_record(args) -> int:
    def run() -> int:
        from transfer_alignment.bag import record

        record.record(args.output, args.topics, args.storage, args.overwrite,
                      ros_args=args.ros_args or (), duration_s=args.duration)
        return 0

    return _bag_errors(run)


def _add_bag_parsers(sub) -> None:
    """align-bag, replay, record, make-bag."""
    storage = {"choices": ("mcap", "sqlite3"), "default": "mcap",
               "help": "storage of the new bag (default mcap)"}
    ros_args = {"nargs": argparse.REMAINDER, "default": None, "dest": "ros_args",
                "help": "ROS arguments for the node, e.g. --ros-args -p use_sim_time:=true"}
    p = sub.add_parser("align-bag", help="align a rosbag2 (sqlite3 or mcap) offline and write "
                       "every output topic into a new bag")
    p.add_argument("input", help="input bag (directory, .mcap or .db3)")
    p.add_argument("--output", "-o", required=True, help="output bag directory (must not exist)")
    p.add_argument("--params-file", default=None, help="ROS parameters YAML (alignment.yaml)")
    p.add_argument("-p", "--param", action="append", default=[], metavar="NAME:=VALUE",
                   help="parameter override, aligner or intake (frames), e.g. -p filter:=kf")
    p.add_argument("--remap", action="append", default=[], metavar="FROM:=TO",
                   help="read bag topic FROM as input TO, e.g. /imu/data:=slave/imu")
    p.add_argument("--namespace", default="/",
                   help="namespace of the contract topics in the bag (default /)")
    p.add_argument("--storage", **storage)
    p.add_argument("--truth", default=None,
                   help="truth file of make-bag to compare with (default: INPUT/truth.npz "
                   "if present)")
    p.add_argument("--no-truth", action="store_true", help="ignore INPUT/truth.npz")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output bag")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_align_bag)

    p = sub.add_parser("replay", help="publish a bag through the live graph with its recorded "
                       "timing, like ros2 bag play")
    p.add_argument("bag", help="bag (directory, .mcap or .db3)")
    p.add_argument("--rate", "-r", type=float, default=1.0, help="time scale (default 1)")
    p.add_argument("--loop", "-l", action="store_true", help="start again at the end")
    p.add_argument("--clock", type=float, nargs="?", const=100.0, default=None, metavar="HZ",
                   help="publish /clock at HZ of bag time (default 100) for use_sim_time")
    p.add_argument("--start-offset", type=float, default=0.0, metavar="S",
                   help="skip the first S seconds of the bag")
    p.add_argument("--topics", nargs="+", default=None, metavar="TOPIC",
                   help="only these topics (default: all)")
    p.add_argument("--remap", action="append", default=[], metavar="FROM:=TO",
                   help="publish bag topic FROM as TO (repeatable)")
    p.add_argument("--wait-for-subscribers", action="store_true",
                   help="start when every topic has a subscriber")
    p.add_argument("--delay", type=float, default=0.0, metavar="S",
                   help="wait S seconds before the first message")
    p.add_argument("--ros-args", **ros_args)
    p.set_defaults(func=_cmd_replay)

    p = sub.add_parser("record", help="record topics of the live graph into a new bag "
                       "(Ctrl-C or SIGTERM closes it)")
    p.add_argument("output", help="output bag directory (must not exist)")
    p.add_argument("topics", nargs="*", help="topics (default: every topic of the graph)")
    p.add_argument("--storage", **storage)
    p.add_argument("--overwrite", action="store_true", help="replace an existing output bag")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="stop after S seconds (default: at Ctrl-C / SIGTERM)")
    p.add_argument("--ros-args", **ros_args)
    p.set_defaults(func=_cmd_record)

    p = sub.add_parser("make-bag", help="simulate a flight and write it as a bag of the input "
                       "topics, with its truth and params files")
    p.add_argument("output", help="output bag directory (must not exist)")
    p.add_argument("--scenario", default="short",
                   help="scenario name in config/scenarios or a YAML path (default: short)")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: the scenario's)")
    p.add_argument("--storage", **storage)
    p.add_argument("--start-time", type=float, default=None, metavar="UNIX_S",
                   help="stamp of the simulation's t = 0 (default 2020-07-07 00:00:00 UTC)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output bag")
    p.set_defaults(func=_cmd_make_bag)


def _cmd_demo(args) -> int:
    from transfer_alignment.ros.demo import run_demo

    return run_demo(args.scenario, args.seed, args.rate, args.params_file,
                    parse_overrides(args.param))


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
    p.add_argument("--jobs", type=int, default=2,
                   help="worker processes (default 2; results do not depend on it)")
    p.add_argument("--methods", default=None,
                   help="comma-separated subset of Kalman-CP,H-inf-CP,AC-H-inf-CP,Oracle "
                   "(default: all)")
    p.add_argument("--align-s", type=float, default=None,
                   help="alignment duration, s (default: the scenario's, 234 for paper)")
    p.add_argument("--free-s", type=float, default=None,
                   help="free-inertial duration, s (default: the rest of the scenario's flight, "
                   "600 for paper)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.set_defaults(func=_cmd_experiment)
    _add_bag_parsers(sub)

    p = sub.add_parser("demo", help="a simulated flight through the live ROS graph (three "
                       "node processes): progress of the alignment, then its estimates "
                       "against the simulated truth")
    _add_simulation_args(p)
    p.add_argument("--rate", type=float, default=5.0,
                   help="simulated seconds per wall-clock second (default 5)")
    p.set_defaults(func=_cmd_demo)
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

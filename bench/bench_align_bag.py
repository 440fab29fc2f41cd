"""align-bag's multiple of real time on the paper's flight (834 s, 200 Hz slave, 50 Hz master:
about 290 000 messages), bag reading and output writing included, against the bare aligner on
the same flight in the same run:

    python bench/bench_align_bag.py [--scenario paper] [--repeats 1] [--bag PATH]

The bag is made with make-bag in a temporary directory (about a minute) unless ``--bag`` names
one.  Rows: the aligner fed the simulated samples (no messages), reading + decoding the bag,
reading + the intake + the aligner (no outputs), and the whole align-bag (outputs built and
written); wall and CPU time of the best of ``--repeats`` on one core.
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from transfer_alignment.align.aligner import Aligner
from transfer_alignment.bag import align, cdr, io, make
from transfer_alignment.eval import run
from transfer_alignment.ros.intake import MessageIntake
from transfer_alignment.sim import simulate


def best_of(repeats: int, fn) -> tuple[float, float]:
    """(wall s, CPU s) of the fastest of ``repeats`` calls of ``fn``."""
    best = None
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        t = (time.perf_counter() - w0, time.process_time() - c0)
        best = t if best is None or t[0] < best[0] else best
    return best


def read_only(bag: Path, intake=None) -> int:
    """Read and decode every input message (and hand it to ``intake``)."""
    n = 0
    with io.open_bag(bag) as reader:
        types = io.topic_types(reader)
        decode = {t: cdr.decoder(types[t], io.typestore()) for t in types}
        handle = None
        if intake is not None:
            handle = {"/slave/imu": intake.on_slave_imu,
                      "/master/odometry": intake.on_master_odometry,
                      "/master/fix": intake.on_master_fix, "/master/imu": intake.on_master_imu}
        for topic, _, raw in io.messages(reader):
            msg = decode[topic](raw)
            if handle is not None:
                handle[topic](msg)
            n += 1
    return n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--bag", default=None, help="an existing make-bag bag to use")
    args = ap.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        if args.bag:
            bag = Path(args.bag)
        else:
            t0 = time.perf_counter()
            bag, _, count = make.make_bag(args.scenario, args.seed, Path(tmp) / "flight")
            print(f"make-bag: {count} messages in {time.perf_counter() - t0:.0f} s, "
                  f"{sum(f.stat().st_size for f in bag.iterdir()) / 1e6:.0f} MB")
        truth = make.load_truth(bag / make.TRUTH_FILE)
        params, node, _ = align.load_parameters(str(bag / make.PARAMS_FILE), {})
        flight = simulate(truth.scenario, seed=truth.seed)
        events = list(run.flight_events(flight))
        span = float(truth.t[-1] - truth.t[0])

        rows = [("aligner (simulated samples)",
                 best_of(args.repeats, lambda: Aligner(params).run(events))),
                ("read + decode", best_of(args.repeats, lambda: read_only(bag))),
                ("read + intake + aligner", best_of(args.repeats, lambda: read_only(
                    bag, MessageIntake(Aligner(params), node)))),
                ("align-bag (all outputs)", best_of(args.repeats, lambda: align.align_bag(
                    bag, Path(tmp) / "out", params, node, overwrite=True)))]
        base = rows[0][1][1]
        print(f"{span:.0f} s flight, {read_only(bag)} messages; filter {params['filter']}")
        print(f"{'':<30}{'wall s':>8}{'cpu s':>8}{'x real time':>13}{'cpu / aligner':>15}")
        for name, (wall, cpu) in rows:
            print(f"{name:<30}{wall:8.2f}{cpu:8.2f}{span / cpu:13.0f}{cpu / base:15.2f}")
        print(f"align-bag: {span / rows[-1][1][1]:.0f}x real time on one core (CPU time; target "
              f">= 50x), {span / rows[-1][1][0]:.0f}x by the wall clock")


if __name__ == "__main__":
    main()

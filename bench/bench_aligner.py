"""The whole aligner on 834 s of 200 Hz slave + 50 Hz master data (the paper's flight): the
multiple of real time of each filter, against the bare strapdown on the same samples measured in
the same run (``python bench/bench_aligner.py [--scenario paper] [--repeats 2]``).

The events are built once; each figure is the best of ``--repeats`` runs on one core.
"""
from __future__ import annotations

import argparse
import time

from transfer_alignment.align.aligner import Aligner
from transfer_alignment.eval import run
from transfer_alignment.nav import attitude as att
from transfer_alignment.nav.strapdown import Strapdown
from transfer_alignment.sim import load_scenario, simulate


def best_of(repeats: int, fn) -> float:
    """Minimum wall time of ``repeats`` calls of ``fn``, s."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()

    flight = simulate(load_scenario(args.scenario), group=1)
    events = list(run.flight_events(flight))
    duration = float(flight.slave.t[-1] - flight.slave.t[0])
    params = run.installation_params(flight.truth)

    gyro = att.flu_to_rfu(flight.slave.gyro_flu)
    accel = att.flu_to_rfu(flight.slave.accel_flu)
    C0 = att.dcm_rfu_from_flu(att.dcm_from_quat(flight.truth.q_flu_enu[0]))
    T = flight.truth

    def strapdown_only():
        Strapdown(T.t[0], C0, T.v_enu[0], T.lat[0], T.lon[0], T.h[0]).run(
            flight.slave.t[1:], gyro[1:], accel[1:])

    base = best_of(args.repeats, strapdown_only)
    print(f"{duration:.0f} s flight, {len(flight.slave.t)} slave + {len(flight.master.t)} master "
          f"samples ({len(events)} events)")
    print(f"{'pipeline':<26}{'wall s':>8}{'x real time':>13}{'x strapdown':>13}")
    print(f"{'strapdown alone':<26}{base:8.2f}{duration / base:13.0f}{1.0:13.2f}")
    for name in ("kf", "hinf", "achinf"):
        p = run.load_params(None, {**params, "filter": name})
        wall = best_of(args.repeats, lambda: Aligner(p).run(events))
        print(f"{'aligner ' + name:<26}{wall:8.2f}{duration / wall:13.0f}{wall / base:13.2f}")


if __name__ == "__main__":
    main()

"""One strapdown step (200 Hz samples, moving vehicle), the compiled ``Strapdown`` against the
pure-Python reference mechanization of test/reference_strapdown.py (what the package ran before
it was compiled) in the same run: min over repeats, microseconds per sample, and the ratio.

    python bench/bench_strapdown.py

Rows: ``step`` (one call per sample from Python: the aligner's path) and ``run`` (a batch of
samples in one call: the simulator's and the experiment's path).
"""
from __future__ import annotations

import math
import sys
import timeit
from pathlib import Path

import numpy as np

from transfer_alignment.nav import earth
from transfer_alignment.nav.attitude import dcm_from_euler
from transfer_alignment.nav.strapdown import Strapdown

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test"))
from reference_strapdown import ReferenceStrapdown  # noqa: E402


def per_sample_us(cls, n: int, repeat: int) -> tuple[float, float]:
    """(step, run) of ``cls``: microseconds per sample, the best of ``repeat``."""
    lat = math.radians(32.0)
    C = dcm_from_euler(0.02, -0.1, 0.7)
    gyro = (C.T @ earth.earth_rate_enu(lat) + [0.01, -0.02, 0.05]).tolist()
    accel = (C.T @ np.array([0.0, 0.0, earth.gravity(lat, 1000.0)]) + [0.1, 0.2, 0.0]).tolist()
    ins = cls(0.0, C, [30.0, 40.0, 0.0], lat, 2.0, 1000.0)
    k = [0]

    def step():
        k[0] += 1
        ins.step(k[0] * 0.005, gyro, accel)

    step_us = min(timeit.repeat(step, number=n, repeat=repeat)) / n * 1e6
    t = np.arange(1, n + 1) * 0.005
    gyro_n, accel_n = np.tile(gyro, (n, 1)), np.tile(accel, (n, 1))

    def run():
        cls(0.0, C, [30.0, 40.0, 0.0], lat, 2.0, 1000.0).run(t, gyro_n, accel_n)

    run_us = min(timeit.repeat(run, number=1, repeat=repeat)) / n * 1e6
    return step_us, run_us


def main(n: int = 20000, repeat: int = 5) -> float:
    ref = per_sample_us(ReferenceStrapdown, n, repeat)
    new = per_sample_us(Strapdown, n, repeat)
    print(f"{'us per sample':<16}{'reference':>11}{'compiled':>10}{'speed-up':>10}")
    for name, a, b in zip(("step", "run"), ref, new):
        print(f"{name:<16}{a:11.2f}{b:10.2f}{a / b:9.1f}x")
    return new[0]


if __name__ == "__main__":
    main()

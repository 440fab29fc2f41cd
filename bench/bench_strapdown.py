"""Time one Strapdown.step (200 Hz samples, moving vehicle): min over repeats, microseconds."""
from __future__ import annotations

import math
import timeit

import numpy as np

from transfer_alignment.nav import earth
from transfer_alignment.nav.attitude import dcm_from_euler
from transfer_alignment.nav.strapdown import Strapdown


def main(n: int = 20000, repeat: int = 7) -> float:
    lat = math.radians(32.0)
    C = dcm_from_euler(0.02, -0.1, 0.7)
    gyro = (C.T @ earth.earth_rate_enu(lat) + [0.01, -0.02, 0.05]).tolist()
    accel = (C.T @ np.array([0.0, 0.0, earth.gravity(lat, 1000.0)]) + [0.1, 0.2, 0.0]).tolist()
    ins = Strapdown(0.0, C, [30.0, 40.0, 0.0], lat, 2.0, 1000.0)
    k = [0]

    def step():
        k[0] += 1
        ins.step(k[0] * 0.005, gyro, accel)

    us = min(timeit.repeat(step, number=n, repeat=repeat)) / n * 1e6
    t = np.arange(1, n + 1) * 0.005
    gyro_n, accel_n = np.tile(gyro, (n, 1)), np.tile(accel, (n, 1))

    def run():
        Strapdown(0.0, C, [30.0, 40.0, 0.0], lat, 2.0, 1000.0).run(t, gyro_n, accel_n)

    run_us = min(timeit.repeat(run, number=1, repeat=3)) / n * 1e6
    print(f"Strapdown.step: {us:.2f} us/step; Strapdown.run: {run_us:.2f} us/sample")
    return us


if __name__ == "__main__":
    main()

"""Microseconds per filter step (one predict + one 5-measurement update) of the three filters
at n = 12, and the share of a 10 Hz and a 200 Hz real-time budget it uses.

The problem is a random stable 12-state system observed through 5 measurements, run from a
known truth until P is near steady state; the figure is the minimum over repeats of the mean
over a block of steps (``python bench/bench_filters.py [--steps N] [--repeats N]``).
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from transfer_alignment.filters import make_filter

N_STATES, N_MEAS = 12, 5


def problem(seed: int = 0):
    """(Phi, Qd, H, R) of a random stable system and a generator of (z_k) from its truth."""
    rng = np.random.default_rng(seed)
    Q_orth = np.linalg.qr(rng.normal(size=(N_STATES, N_STATES)))[0]
    Phi = 0.995 * Q_orth @ np.diag(np.linspace(0.9, 1.0, N_STATES)) @ Q_orth.T \
        + 0.01 * rng.normal(size=(N_STATES, N_STATES))
    Phi *= 0.999 / max(abs(np.linalg.eigvals(Phi)))
    Qd = 1e-3 * np.eye(N_STATES)
    H = rng.normal(size=(N_MEAS, N_STATES))
    R = 0.01 * np.eye(N_MEAS)
    return rng, Phi, Qd, H, R


def measurements(rng, Phi, Qd, H, R, steps: int) -> np.ndarray:
    """Measurements of ``steps`` steps of the true system (Gaussian noise)."""
    x = rng.normal(size=N_STATES)
    cq, cr = np.linalg.cholesky(Qd), np.linalg.cholesky(R)
    zs = np.empty((steps, N_MEAS))
    for k in range(steps):
        x = Phi @ x + cq @ rng.normal(size=N_STATES)
        zs[k] = H @ x + cr @ rng.normal(size=N_MEAS)
    return zs


def time_filters(cases, steps: int, repeats: int) -> list[float]:
    """For each (name, params) of ``cases``: the minimum over ``repeats`` of the mean time of
    one predict + update over ``steps`` steps, microseconds.  The filters take turns in every
    repeat so that a change of machine load affects them alike."""
    rng, Phi, Qd, H, R = problem()
    zs = measurements(rng, Phi, Qd, H, R, 200 + steps)
    filters, states = [], []
    for name, params in cases:
        f = make_filter(name, np.zeros(N_STATES), np.eye(N_STATES), **params)
        for z in zs[:200]:
            f.predict(Phi, Qd)
            f.update(z, H, R)
        filters.append(f)
        states.append((f.x.copy(), f.P.copy()))
    best = [float("inf")] * len(cases)
    for _ in range(repeats):
        for i, (f, (x, P)) in enumerate(zip(filters, states)):
            f.x, f.P = x.copy(), P.copy()
            t0 = time.perf_counter()
            for z in zs[200:]:
                f.predict(Phi, Qd)
                f.update(z, H, R)
            best[i] = min(best[i], (time.perf_counter() - t0) / steps)
    return [b * 1e6 for b in best]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=30)
    args = ap.parse_args()
    print(f"n = {N_STATES}, m = {N_MEAS}; one predict + one update")
    print(f"{'filter':<22}{'us/step':>9}{'% of 10 Hz':>12}{'% of 200 Hz':>13}"
          f"{'x real time 10 Hz':>19}")
    labels = ["kf", "hinf", "achinf", "achinf initial_std"]
    cases = [("kf", {}), ("hinf", {}), ("achinf", {}),
             ("achinf", {"hinf_weighting": "initial_std"})]
    for label, us in zip(labels, time_filters(cases, args.steps, args.repeats)):
        print(f"{label:<22}{us:9.1f}{us / 1e5 * 100:12.3f}{us / 5e3 * 100:13.2f}"
              f"{1e5 / us:19.0f}")


if __name__ == "__main__":
    main()

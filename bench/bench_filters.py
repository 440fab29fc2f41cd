"""The filter epoch, the current tree against a baseline commit in the same run (CPU time, so
that other load on the machine counts less):

    python bench/bench_filters.py [--baseline REV] [--steps N] [--repeats N]
                                  [--flight short] [--bank-repeats N]

- microseconds per filter step (one predict + one measurement update) of the three filters at
  n = 12, m = 5 and of the default adaptive filter at the sizes of the other models (15, 21,
  24 states, 6 measurements), with the share of a 10 Hz budget: a random stable system run
  from a known truth until P is near steady state; the minimum over repeats of the mean over a
  block of steps;
- the aligner on a simulated flight (``--flight``, the samples as events, no messages) with
  ``model: auto`` and the default bank of two candidates and a bank of four: CPU seconds and
  the multiple of real time.

The baseline (default: the last commit before the compiled filter epoch) is exported with
``git archive`` and run by the same interpreter in child processes, taking turns with the
current tree.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tarfile
import tempfile
import time
from io import BytesIO
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
#: The last commit before the compiled filter epoch.
BASELINE = "6209720"
#: (label, filter, params, n states, m measurements) of the filter rows.
FILTER_CASES = [("kf", "kf", {}, 12, 5), ("hinf", "hinf", {}, 12, 5),
                ("achinf", "achinf", {}, 12, 5),
                ("achinf initial_std", "achinf", {"hinf_weighting": "initial_std"}, 12, 5),
                ("achinf n=15", "achinf", {}, 15, 6), ("achinf n=21", "achinf", {}, 21, 6),
                ("achinf n=24", "achinf", {}, 24, 6)]
#: (label, bank_models) of the aligner rows.
BANKS = [("bank of 2 (default)", "full15,full21"),
         ("bank of 4", "full15,full21,mount15,flex21")]


def problem(n: int, m: int, seed: int = 0):
    """(rng, Phi, Qd, H, R) of a random stable n-state system with m measurements."""
    rng = np.random.default_rng(seed)
    Q_orth = np.linalg.qr(rng.normal(size=(n, n)))[0]
    Phi = 0.995 * Q_orth @ np.diag(np.linspace(0.9, 1.0, n)) @ Q_orth.T \
        + 0.01 * rng.normal(size=(n, n))
    Phi *= 0.999 / max(abs(np.linalg.eigvals(Phi)))
    return rng, Phi, 1e-3 * np.eye(n), rng.normal(size=(m, n)), 0.01 * np.eye(m)


def measurements(rng, Phi, Qd, H, R, steps: int) -> np.ndarray:
    """Measurements of ``steps`` steps of the true system (Gaussian noise)."""
    n, m = H.shape[1], H.shape[0]
    x = rng.normal(size=n)
    cq, cr = np.linalg.cholesky(Qd), np.linalg.cholesky(R)
    zs = np.empty((steps, m))
    for k in range(steps):
        x = Phi @ x + cq @ rng.normal(size=n)
        zs[k] = H @ x + cr @ rng.normal(size=m)
    return zs


def time_filters(steps: int, repeats: int) -> list[float]:
    """For each case of :data:`FILTER_CASES`: the minimum over ``repeats`` of the mean CPU
    time of one predict + update over ``steps`` steps, microseconds (the filters of the tree
    first on ``sys.path``)."""
    from transfer_alignment.filters import make_filter

    runs = []
    for _, name, params, n, m in FILTER_CASES:
        rng, Phi, Qd, H, R = problem(n, m)
        zs = measurements(rng, Phi, Qd, H, R, 200 + steps)
        f = make_filter(name, np.zeros(n), np.eye(n), **params)
        for z in zs[:200]:
            f.predict(Phi, Qd)
            f.update(z, H, R)
        runs.append((f, f.x.copy(), f.P.copy(), Phi, Qd, H, R, zs[200:]))
    best = [float("inf")] * len(runs)
    for _ in range(repeats):
        for i, (f, x, P, Phi, Qd, H, R, zs) in enumerate(runs):
            f.x, f.P = x.copy(), P.copy()
            t0 = time.process_time()
            for z in zs:
                f.predict(Phi, Qd)
                f.update(z, H, R)
            best[i] = min(best[i], (time.process_time() - t0) / steps)
    return [b * 1e6 for b in best]


def time_banks(flight: str, bank_models: str) -> float:
    """CPU seconds of the aligner over the simulated ``flight`` with ``model: auto`` and
    ``bank_models`` (the tree first on ``sys.path``; the simulation not counted)."""
    from transfer_alignment.align import params as P
    from transfer_alignment.align.aligner import Aligner
    from transfer_alignment.eval import run
    from transfer_alignment.sim import simulate

    fl = simulate(flight)
    events = list(run.flight_events(fl))
    params = P.validate({**P.defaults(), **run.installation_params(fl.truth),
                         "model": "auto", "bank_models": bank_models})
    t0 = time.process_time()
    Aligner(params).run(events)
    return time.process_time() - t0


def flight_span(flight: str) -> float:
    """Duration (s) of the simulated ``flight``."""
    from transfer_alignment.sim import load_scenario

    return float(load_scenario(flight)["duration_s"])


def export(rev: str, dest: Path) -> Path:
    """The package tree (transfer_alignment/, config/) at git revision ``rev`` under ``dest``."""
    data = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "transfer_alignment",
                           "config"],
                          check=True, capture_output=True).stdout
    with tarfile.open(fileobj=BytesIO(data)) as tar:
        tar.extractall(dest, filter="data")
    return dest


def in_child(tree: Path, call: str):
    """The JSON result of ``call`` (an expression on this module) run in a new interpreter
    with ``tree`` first on ``sys.path``."""
    prog = "\n".join((
        "import json, sys", f"sys.path.insert(0, {str(tree)!r})",
        f"sys.path.insert(1, {str(Path(__file__).parent)!r})", "import bench_filters as b",
        f"print(json.dumps(b.{call}))"))
    out = subprocess.run([sys.executable, "-c", prog], check=True, capture_output=True,
                         text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", default=BASELINE, help="git revision to compare against")
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--flight", default="short", help="scenario of the aligner rows")
    ap.add_argument("--bank-repeats", type=int, default=2)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        trees = {"baseline": export(args.baseline, Path(tmp) / "baseline"), "current": ROOT}
        us = {k: [float("inf")] * len(FILTER_CASES) for k in trees}
        for _ in range(2):
            for name, tree in trees.items():
                got = in_child(tree, f"time_filters({args.steps}, {args.repeats})")
                us[name] = [min(a, b) for a, b in zip(us[name], got)]
        print(f"baseline {args.baseline}; one predict + one update, CPU microseconds")
        print(f"{'filter':<22}{'n':>4}{'m':>3}{'baseline':>10}{'current':>9}{'speed-up':>10}"
              f"{'% of 10 Hz':>12}")
        for (label, _, _, n, m), b, c in zip(FILTER_CASES, us["baseline"], us["current"]):
            print(f"{label:<22}{n:4d}{m:3d}{b:10.1f}{c:9.1f}{b / c:9.2f}x{c / 1e5 * 100:12.3f}")

        span = flight_span(args.flight)
        print(f"\naligner on the simulated '{args.flight}' flight ({span:.0f} s, samples as "
              f"events), model auto, CPU s (x real time)")
        print(f"{'':<22}{'baseline':>16}{'current':>16}{'speed-up':>10}")
        for label, models in BANKS:
            cpu = {k: float("inf") for k in trees}
            for _ in range(args.bank_repeats):
                for name, tree in trees.items():
                    cpu[name] = min(cpu[name], in_child(tree, f"time_banks({args.flight!r}, "
                                                              f"{models!r})"))
            b, c = cpu["baseline"], cpu["current"]
            print(f"{label:<22}{b:8.2f} ({span / b:4.0f}x){c:8.2f} ({span / c:4.0f}x)"
                  f"{b / c:9.2f}x")


if __name__ == "__main__":
    main()

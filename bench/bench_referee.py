"""The aligner judged by the independent referee (../shared/referee): per scenario and seed,
the 10-minute free-inertial horizontal position error after align end divided by the oracle's
floor on the same flight (``floor`` nominal, ``floor_ideal`` disturbed), the gyro drift error
and the attitude errors at align end, per filter:

    python bench/bench_referee.py [--scenarios nominal disturbed] [--seeds 1 2 ... 10]
        [--filters kf hinf achinf] [--cache results/referee] [--out results/referee_bench]
        [--jobs 2] [-p name:=value ...] [--tag NAME] [--mount-deg-max X]

Flights are made by gen.py with its default flags into ``--cache/<scenario>-s<seed>`` (about
13 s and 23 MB each; reused when present) and the oracle's JSON is kept beside them.  Each
flight is aligned by ``transfer-alignment align-bag`` with the defaults plus what the
installation requires (the lever arm, the mounting when the flight has one) and the protocol
(``align_duration_s`` = the flight's align end, then free inertial), plus the ``-p``
overrides.  ``--mount-deg-max X``: each seed's flight gets a mounting drawn uniform in +-X deg
per axis (gen.py ``--mount-deg``; from a stream of its own seeded by the seed, independent of
the referee's; cached as ``<scenario>-s<seed>-mount<x>_<y>_<z>``) that the aligner is not told
(only the lever arm); the ``mount_am`` column is then the error of the ``alignment/mounting``
estimate at align end (norm of the rotation between it and the flight's mounting, arcmin).
Prints one row per flight and filter and the medians; writes ``<tag>.txt``,
``.csv``, ``.json`` and ``.png`` under ``--out``.
"""
from __future__ import annotations

import argparse
import csv
import json
import shutil
import statistics
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation
from tqdm import tqdm

from transfer_alignment.bag import io

from transfer_alignment.overrides import parse_overrides
from transfer_alignment.eval import referee as R

COLUMNS = ("scenario", "seed", "filter", "ratio", "final_pos_m", "floor_m", "floor_aided_m",
           "gyro_err_dph", "accel_err_mg", "roll_arcmin", "pitch_arcmin", "heading_arcmin",
           "mount_err_arcmin", "xi_min", "xi_p05", "xi_p95", "xi_max")

#: The first entropy word of the mounting draws (``--mount-deg-max``), the seed the second.
MOUNT_STREAM = 0x6D6F756E


def mount_draw(seed: int, max_deg: float) -> list[float]:
    """The mounting of seed ``seed`` (deg per axis, uniform in +-``max_deg``, to 1e-4 deg)."""
    rng = np.random.default_rng([MOUNT_STREAM, seed])
    return [round(float(v), 4) for v in rng.uniform(-max_deg, max_deg, 3)]


def prepare(cache: str, scenario: str, seed: int, mount_deg: list[float] | None = None) -> str:
    """Generate the flight (unless cached; with the mounting ``mount_deg``, deg, if given) and
    its oracle run; the flight folder."""
    name, args = R.flight_name(scenario, seed), []
    if mount_deg is not None:
        name += "-mount" + "_".join(f"{v:g}" for v in mount_deg)
        args = ["--mount-deg", *map(str, mount_deg)]
    flight = R.generate(Path(cache) / name, scenario, seed, args)
    R.oracle(flight)
    return str(flight)


def align_end_readings(output_bag: Path, truth: dict) -> dict:
    """From the output bag, up to align end: ``mount_err_arcmin``, the norm of the rotation
    between the last ``alignment/mounting`` estimate and the flight's slave-to-master mounting
    (nan without the topic), and ``xi_min``, ``xi_max``, ``xi_p05``, ``xi_p95`` of the
    ``alignment/xi`` values (nan without any)."""
    ts, end, last, xi = io.typestore(), truth["align_end_stamp_ns"], None, []
    with io.open_bag(output_bag) as reader:
        types = io.topic_types(reader)
        for topic, log_ns, raw in io.messages(reader, ["/alignment/mounting", "/alignment/xi"]):
            if log_ns > end:
                continue
            msg = ts.deserialize_cdr(raw, types[topic])
            if topic == "/alignment/xi":
                xi.append(msg.data)
            else:
                last = msg.vector
    xi = np.array(xi, dtype=float)
    xi = xi[np.isfinite(xi)]
    out = dict(zip(("xi_min", "xi_p05", "xi_p95", "xi_max"),
                   np.percentile(xi, [0, 5, 95, 100]) if xi.size else [float("nan")] * 4))
    out["mount_err_arcmin"] = float("nan")
    if last is not None:
        err = (Rotation.from_quat(truth["mount"]["quat_slave_to_master_xyzw"]).inv()
               * Rotation.from_rotvec([last.x, last.y, last.z])).magnitude()
        out["mount_err_arcmin"] = float(np.degrees(err) * 60.0)
    return {k: float(v) for k, v in out.items()}


def run_one(flight: str, filter_name: str, overrides: dict, work: str,
            mount_unknown: bool = False) -> dict:
    """Align ``flight`` with ``filter_name`` and score it; the summary row.  ``mount_unknown``:
    give the aligner the lever arm only (not the flight's mounting)."""
    truth = R.truth(Path(flight))
    install = R.installation_params(truth)
    if mount_unknown:
        install.pop("mounting_rpy_deg", None)
    params = {**install, "align_duration_s": float(truth["config"]["align_s"]),
              "filter": filter_name, **overrides}
    out = Path(work) / f"{Path(flight).name}-{filter_name}"
    try:
        R.align(Path(flight), out, params)
        scored = R.score(Path(flight), out)
        readings = align_end_readings(out, truth)
    finally:
        shutil.rmtree(out, ignore_errors=True)
    row = R.summary(scored, R.oracle(Path(flight)))
    row.update(scenario=truth["config"]["scenario"], seed=int(truth["config"]["seed"]),
               filter=filter_name, **readings)
    return row


def xi_spread(r: dict, lo: str = "xi_min", hi: str = "xi_max") -> float:
    """The factor by which xi moved over the alignment (``hi`` / ``lo`` of row ``r``)."""
    return r.get(hi, float("nan")) / r.get(lo, float("nan"))


def xi_span(r: dict) -> str:
    """'min-max (ratio)' and the 5-95 % ratio of xi over the alignment, for the table."""
    return (f"{r.get('xi_min', float('nan')):>9.3g}-{r.get('xi_max', float('nan')):<8.3g}"
            f"({xi_spread(r):>5.3g}) {xi_spread(r, 'xi_p05', 'xi_p95'):>8.3g}")


def table(rows: list[dict], scenarios, filters) -> str:
    """The per-flight rows and the medians per scenario and filter, as text."""
    head = (f"{'scenario':<10} {'seed':>4} {'filter':<7} {'ratio':>7} {'10-min m':>9} "
            f"{'floor m':>8} {'gyro dph':>9} {'acc mg':>7} {'roll_am':>8} {'pitch_am':>8} "
            f"{'head_am':>8} {'mount_am':>8} {'xi min-max (ratio)':>24} {'xi 5-95 %':>8}")
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(f"{r['scenario']:<10} {r['seed']:>4} {r['filter']:<7} {r['ratio']:>7.2f} "
                     f"{r['final_pos_m']:>9.1f} {r['floor_m']:>8.1f} {r['gyro_err_dph']:>9.3f} "
                     f"{r.get('accel_err_mg', float('nan')):>7.4f} {r['roll_arcmin']:>8.3f} "
                     f"{r['pitch_arcmin']:>8.3f} {r['heading_arcmin']:>8.3f} "
                     f"{r['mount_err_arcmin']:>8.3f} {xi_span(r)}")
    lines += ["", "median over seeds (|x| for the errors)",
              f"{'scenario':<10} {'filter':<7} {'n':>3} {'ratio':>7} {'gyro dph':>9} {'acc mg':>7} "
              f"{'|roll|':>7} {'|pitch|':>7} {'|head|':>7} {'mount':>7} {'least xi ratio':>14}"]
    for sc in scenarios:
        for f in filters:
            sel = [r for r in rows if r["scenario"] == sc and r["filter"] == f]
            if not sel:
                continue

            def med(key, rows=sel):
                return statistics.median(abs(r[key]) for r in rows)

            lines.append(f"{sc:<10} {f:<7} {len(sel):>3} {med('ratio'):>7.2f} "
                         f"{med('gyro_err_dph'):>9.3f} {med('accel_err_mg'):>7.4f} "
                         f"{med('roll_arcmin'):>7.3f} "
                         f"{med('pitch_arcmin'):>7.3f} {med('heading_arcmin'):>7.3f} "
                         f"{med('mount_err_arcmin'):>7.3f} "
                         f"{min(xi_spread(r) for r in sel):>14.3g}")
    pairs = [(sc, f) for sc in scenarios for f in filters if f != "kf" and "kf" in filters]
    for sc, f in pairs:
        kf = {r["seed"]: r["final_pos_m"] for r in rows if r["scenario"] == sc
              and r["filter"] == "kf"}
        q = [r["final_pos_m"] / kf[r["seed"]] for r in rows if r["scenario"] == sc
             and r["filter"] == f and r["seed"] in kf]
        if q:
            lines.append(f"{sc}: 10-min error {f} / kf, median over {len(q)} flights "
                         f"{statistics.median(q):.2f} (per flight "
                         + ", ".join(f"{v:.2f}" for v in q) + ")")
    return "\n".join(lines)


def plot(rows: list[dict], scenarios, filters, path: Path, title: str) -> None:
    """Ratio to the floor per seed (dots) and median (bar) per scenario and filter."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(scenarios), figsize=(5 * len(scenarios), 4), squeeze=False)
    for ax, sc in zip(axes[0], scenarios):
        for i, f in enumerate(filters):
            vals = [r["ratio"] for r in rows if r["scenario"] == sc and r["filter"] == f]
            if not vals:
                continue
            ax.scatter([i] * len(vals), vals, alpha=0.6)
            ax.hlines(statistics.median(vals), i - 0.3, i + 0.3, color="k")
            ax.annotate(f"{statistics.median(vals):.2f}", (i + 0.32, statistics.median(vals)),
                        va="center")
        ax.axhline(1.0, color="grey", lw=0.8, ls="--")
        ax.set_xticks(range(len(filters)), filters)
        ax.set_yscale("log")
        ax.set_title(f"{sc}: 10-min error / oracle floor")
        ax.set_ylabel("ratio")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", nargs="+", default=list(R.SCENARIOS))
    ap.add_argument("--seeds", nargs="+", type=int, default=list(range(1, 11)))
    ap.add_argument("--filters", nargs="+", default=list(R.FILTERS), choices=R.FILTERS)
    ap.add_argument("--cache", default="results/referee", help="flight cache folder")
    ap.add_argument("--out", default="results/referee_bench", help="results folder")
    ap.add_argument("--jobs", type=int, default=2, help="parallel processes")
    ap.add_argument("-p", "--param", action="append", default=[], metavar="NAME:=VALUE",
                    help="extra align-bag parameter override (repeatable)")
    ap.add_argument("--tag", default=None, help="results file name (default from the options)")
    ap.add_argument("--mount-deg-max", type=float, default=None, metavar="X",
                    help="a mounting per seed, uniform in +-X deg per axis, not told to the "
                         "aligner")
    a = ap.parse_args(argv)
    if R.referee_dir() is None:
        print(f"the referee is absent (expected at {R.REFEREE_DIR}; set REFEREE_DIR)",
              file=sys.stderr)
        return 2
    overrides = parse_overrides(a.param)
    tag = a.tag or "defaults" + "".join(f"_{k}-{v}" for k, v in overrides.items())
    tag = "".join(c if c.isalnum() or c in "-_." else "_" for c in tag)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    partial = out / f"{tag}.partial.jsonl"     # the rows so far, for an interrupted run
    partial.write_text("")
    flights_args = [(sc, s) for sc in a.scenarios for s in a.seeds]
    rows: list[dict] = []
    failures: list[str] = []
    with ProcessPoolExecutor(a.jobs) as ex, tempfile.TemporaryDirectory() as work:
        mounts = {s: (mount_draw(s, a.mount_deg_max) if a.mount_deg_max is not None else None)
                  for s in a.seeds}
        futs = {ex.submit(prepare, a.cache, sc, s, mounts[s]): (sc, s) for sc, s in flights_args}
        flights = []
        for fut in tqdm(as_completed(futs), total=len(futs), desc="flights + oracle"):
            try:
                flights.append(fut.result())
            except R.RefereeError as err:
                failures.append(f"{futs[fut]}: {err}")
        # The default filter first, so that an interrupted run has its figures.
        order = sorted(a.filters, key=lambda f: f != "achinf")
        unknown = a.mount_deg_max is not None
        futs = {ex.submit(run_one, fl, f, overrides, work, unknown): (Path(fl).name, f)
                for f in order for fl in sorted(flights)}
        for fut in tqdm(as_completed(futs), total=len(futs), desc="align + score"):
            try:
                rows.append(fut.result())
            except R.RefereeError as err:
                failures.append(f"{futs[fut]}: {err}")
                continue
            with open(partial, "a") as fh:
                fh.write(json.dumps(rows[-1]) + "\n")
    rows.sort(key=lambda r: (a.scenarios.index(r["scenario"]), r["seed"],
                             a.filters.index(r["filter"])))
    given = ("lever arm (mounting unknown, up to "
             f"{a.mount_deg_max:g} deg per axis)" if a.mount_deg_max is not None
             else "lever arm/mounting")
    title = (f"align-bag defaults + {given} + align_duration_s"
             + (f"; overrides {overrides}" if overrides else ""))
    text = f"{title}\n\n{table(rows, a.scenarios, a.filters)}"
    if failures:
        text += "\n\nFAILED:\n" + "\n".join(failures)
    print(text)
    partial.unlink()
    (out / f"{tag}.txt").write_text(text + "\n")
    with open(out / f"{tag}.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    (out / f"{tag}.json").write_text(json.dumps(dict(overrides=overrides, rows=rows,
                                                     failures=failures), indent=1))
    if rows:
        plot(rows, a.scenarios, a.filters, out / f"{tag}.png", title)
    print(f"wrote {out / tag}.{{txt,csv,json,png}}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())

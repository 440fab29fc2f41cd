"""align-bag on the paper's flight (834 s, 200 Hz slave, 50 Hz master: about 290 000
messages), the current tree against a baseline commit in the same run:

    python bench/bench_align_bag.py [--scenario paper] [--bag PATH] [--baseline REV]
                                    [--repeats 1] [-p NAME:=VALUE ...]

The bag is made with make-bag in a temporary directory (about a minute) unless ``--bag`` names
one.  The baseline is the package at git revision ``--baseline`` (default: the last commit
before the compiled strapdown and the streamed outputs), exported with ``git archive`` to a
temporary directory (its kernels compiled into its own cache first) and run by the same
interpreter; ``-p`` overrides go to both trees (``-p model:=full15``: one model instead of the
default bank).

Rows:
- start-up: importing what align-bag imports (the numba kernels loaded from their cache; once
  more with an empty cache, as after a fresh install, where they are compiled);
- the ``align-bag`` command (a new process: start-up, reading, intake, aligner, writing every
  output), wall and CPU time of the best of ``--repeats``, max RSS, multiple of real time and
  the ratio to the baseline; the two output bags are compared message by message;
- in this process, for the current tree: the aligner fed the simulated samples (no
  messages), reading + decoding the bag (as align-bag: the IMU checked in bulk), reading + the
  intake + the aligner (no outputs).
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tarfile
import tempfile
import time
from io import BytesIO
from pathlib import Path

import numpy as np

from transfer_alignment.align.aligner import Aligner
from transfer_alignment.bag import align, io, make
from transfer_alignment.eval import run
from transfer_alignment.overrides import parse_overrides
from transfer_alignment.ros.intake import MessageIntake
from transfer_alignment.sim import simulate

ROOT = Path(__file__).resolve().parents[1]
#: The last commit with the pure-Python strapdown and every align-bag output kept in memory.
BASELINE = "fac1f91"
IMPORTS = ("import transfer_alignment.bag.align, transfer_alignment.bag.make, "
           "transfer_alignment.align.aligner, transfer_alignment.ros.intake, "
           "transfer_alignment.ros.outputs, transfer_alignment.ros.alignment_node, "
           "transfer_alignment.eval.run")
CLI = "from transfer_alignment.cli import main; sys.exit(main())"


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
    """Read and decode every input message as align-bag does (the IMU checked in bulk) and
    hand it to ``intake``."""
    n = 0
    with io.open_bag(bag) as reader:
        types = io.topic_types(reader)
        types = {t: types[t] for t in align.input_topics(types).values()}
        handle = None
        if intake is not None:
            by_contract = align.intake_handlers(intake)
            handle = {t: by_contract[c] for c, t in align.input_topics(types).items()}
        for topic, _, msg in align.decoded_messages(reader, types, bag):
            if handle is not None:
                handle[topic](msg)
            n += 1
    return n


def export(rev: str, dest: Path) -> Path:
    """The package tree (transfer_alignment/, config/) at git revision ``rev`` under ``dest``."""
    data = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "transfer_alignment",
                           "config"], check=True, capture_output=True).stdout
    with tarfile.open(fileobj=BytesIO(data)) as tar:
        tar.extractall(dest, filter="data")
    return dest


def child(tree: Path, code: str, *args: str, env: dict | None = None
          ) -> tuple[float, float, float]:
    """Run ``code`` with ``tree`` first on sys.path in a new interpreter (environment
    variables ``env`` added): (wall s, CPU s, max RSS MB).  The RSS is the child's own VmHWM
    (the ru_maxrss of a child counts the memory of this process it was forked from)."""
    with tempfile.NamedTemporaryFile("r", suffix=".hwm") as hwm:
        prog = "\n".join((
            "import sys", f"sys.path.insert(0, {str(tree)!r})", f"sys.argv[1:] = {list(args)!r}",
            "try:", f"    {code}", "finally:", f"    open({hwm.name!r}, 'w').write(next(",
            "        s for s in open('/proc/self/status') if s.startswith('VmHWM')))"))
        w0 = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-c", prog], stdout=subprocess.DEVNULL,
                                env={**os.environ, **(env or {})})
        _, status, ru = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - w0
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode:
            raise SystemExit(f"{tree}: {code} {' '.join(args)} failed ({proc.returncode})")
        rss_mb = int(hwm.read().split()[1]) / 1024.0      # "VmHWM:  123456 kB"
    return wall, ru.ru_utime + ru.ru_stime, rss_mb


def _leaves(msg, path=""):
    """(field path, value) of every leaf of a decoded message (arrays as their elements)."""
    fields = getattr(msg, "__dataclass_fields__", None)
    if fields:
        for f in fields:
            yield from _leaves(getattr(msg, f), f"{path}.{f}")
    elif isinstance(msg, (list, tuple, np.ndarray)):
        for i, v in enumerate(msg):
            yield from _leaves(v, f"{path}[]")
    else:
        yield path, msg


_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def _same_text(u: str, v: str, rtol: float = 2e-5) -> bool:
    """Two status strings equal but for the last printed digit of their numbers."""
    if _NUMBER.sub("#", u) != _NUMBER.sub("#", v):
        return False
    return all(abs(float(a) - float(b)) <= rtol * max(abs(float(a)), abs(float(b)))
               for a, b in zip(_NUMBER.findall(u), _NUMBER.findall(v)))


def same_bags(a: Path, b: Path, rtol: float = 1e-8) -> str:
    """'identical (N messages)', 'equal to rounding (...)' when only numbers differ (floats by at
    most ``rtol`` of the largest magnitude of their field over the bag, the numbers printed in
    the status strings in their last digit), or where the two bags' messages first differ."""
    n = exact = 0
    worst: dict[str, list[float]] = {}
    with io.open_bag(a) as ra, io.open_bag(b) as rb:
        types = io.topic_types(ra)
        if types != io.topic_types(rb):
            return "DIFFERENT topics"
        store = io.typestore()
        for x, y in zip(io.messages(ra), io.messages(rb)):
            n += 1
            if x == y:
                exact += 1
                continue
            if x[:2] != y[:2]:
                return f"DIFFERENT at message {n - 1} ({x[0]} / {y[0]})"
            ma = store.deserialize_cdr(x[2], types[x[0]])
            mb = store.deserialize_cdr(y[2], types[y[0]])
            for (path, u), (_, v) in zip(_leaves(ma), _leaves(mb)):
                if u == v:
                    continue
                if isinstance(u, str) and isinstance(v, str) and _same_text(u, v):
                    continue
                if not isinstance(u, float) or not isinstance(v, float):
                    return f"DIFFERENT at message {n - 1} ({x[0]}{path}: {u!r} / {v!r})"
                w = worst.setdefault(x[0] + path, [0.0, 0.0])
                w[0], w[1] = max(w[0], abs(u - v)), max(w[1], abs(u), abs(v))
        if n != sum(c.msgcount for c in ra.connections) or n != sum(
                c.msgcount for c in rb.connections):
            return "DIFFERENT message counts"
    if exact == n:
        return f"identical ({n} messages)"
    rel = max((d / m if m > 0.0 else 0.0 for d, m in worst.values()), default=0.0)
    verdict = "equal to rounding" if rel <= rtol else "DIFFERENT numbers"
    return (f"{verdict} ({n} messages, {exact} byte-identical; largest difference "
            f"{rel:.1e} of the field's largest magnitude)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--bag", default=None, help="an existing make-bag bag to use")
    ap.add_argument("--baseline", default=BASELINE, help="git revision to compare against")
    ap.add_argument("-p", "--param", action="append", default=[], metavar="NAME:=VALUE",
                    help="aligner parameter override for both trees, e.g. -p model:=full15")
    args = ap.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if args.bag:
            bag = Path(args.bag)
        else:
            t0 = time.perf_counter()
            bag, _, count = make.make_bag(args.scenario, args.seed, tmp / "flight")
            print(f"make-bag: {count} messages in {time.perf_counter() - t0:.0f} s, "
                  f"{sum(f.stat().st_size for f in bag.iterdir()) / 1e6:.0f} MB")
        truth = make.load_truth(bag / make.TRUTH_FILE)
        span = float(truth.t[-1] - truth.t[0])
        trees = {"baseline": export(args.baseline, tmp / "baseline"), "current": ROOT}
        # The exported tree's kernels compiled into its cache once, as `make venv` does.
        child(trees["baseline"], IMPORTS)

        print(f"{span:.0f} s flight; baseline {args.baseline}")
        fresh = child(ROOT, IMPORTS, env={"NUMBA_CACHE_DIR": str(tmp / "empty_cache")})
        print(f"start-up of the current tree with an empty kernel cache (an install that "
              f"skipped compile_kernels): {fresh[0]:.2f} s wall, {fresh[1]:.2f} s CPU")
        print(f"{'':<28}{'wall s':>8}{'cpu s':>8}{'max RSS MB':>12}{'x real time':>13}"
              f"{'speed-up wall':>15}{'cpu':>7}")
        for what, code, argv in (
                ("start-up (imports)", IMPORTS, ()),
                ("align-bag", CLI,
                 ("align-bag", str(bag), "--params-file", str(bag / make.PARAMS_FILE),
                  *(a for v in args.param for a in ("-p", v)), "--no-progress",
                  "--overwrite", "--output"))):
            rows = {}
            for name, tree in trees.items():
                out = (str(tmp / f"out_{name}"),) if argv else ()
                rows[name] = min((child(tree, code, *argv, *out) for _ in range(args.repeats)),
                                 key=lambda r: r[0])
            for name, (wall, cpu, rss) in rows.items():
                base = rows["baseline"]
                rt = f"{span / wall:13.0f}" if argv else f"{'':>13}"
                print(f"{what + ' ' + name:<28}{wall:8.2f}{cpu:8.2f}{rss:12.0f}{rt}"
                      f"{base[0] / wall:14.2f}x{base[1] / cpu:6.2f}x")
        print("output bags, baseline vs current:", same_bags(tmp / "out_baseline",
                                                            tmp / "out_current"))

        params, node, _ = align.load_parameters(str(bag / make.PARAMS_FILE),
                                                parse_overrides(args.param))
        flight = simulate(truth.scenario, seed=truth.seed)
        events = list(run.flight_events(flight))
        rows = [("aligner (simulated samples)",
                 best_of(args.repeats, lambda: Aligner(params).run(events))),
                ("read + decode", best_of(args.repeats, lambda: read_only(bag))),
                ("read + intake + aligner", best_of(args.repeats, lambda: read_only(
                    bag, MessageIntake(Aligner(params), node))))]
        print(f"current tree, in this process; filter {params['filter']}")
        print(f"{'':<30}{'wall s':>8}{'cpu s':>8}{'x real time':>13}")
        for name, (wall, cpu) in rows:
            print(f"{name:<30}{wall:8.2f}{cpu:8.2f}{span / cpu:13.0f}")


if __name__ == "__main__":
    main()

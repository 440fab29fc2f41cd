"""Runs of the independent referee (generator ``gen.py``, free-inertial oracle ``oracle.py``,
scorer ``score.py`` in ``../shared/referee`` beside the repository) as subprocesses, and the
alignment of its flights with ``transfer-alignment align-bag``.  Nothing of the referee is
imported: its scripts run with this interpreter, in their own folder.

A flight folder ``<scenario>-s<seed>`` holds ``bag/`` and ``truth.json`` (gen.py) and, once
computed, ``oracle.json`` (oracle.py's JSON); each is written under a temporary name and
renamed, so that concurrent runs sharing a cache folder never see half a flight.

The figure of merit is the 10-minute free-inertial horizontal position error after align end
divided by the oracle floor of the same flight (``floor`` for nominal, ``floor_ideal`` -- the
Markov drift at align end and the scale factors removed too -- for the other scenarios), both
fully free (the vertical channel unaided).
"""
from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import uuid
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

#: The referee beside the repository (../shared/referee of the checkout); the environment
#: variable ``REFEREE_DIR`` points elsewhere.
REFEREE_DIR = Path(os.environ.get("REFEREE_DIR")
                   or Path(__file__).resolve().parents[2].parent / "shared" / "referee")
SCENARIOS = ("nominal", "disturbed")
FILTERS = ("kf", "hinf", "achinf")
#: The output topics score.py reads.
SCORED_TOPICS = ("/alignment/gyro_bias", "/alignment/accel_bias", "/alignment/misalignment",
                 "/slave/odometry", "/slave/fix")


class RefereeError(RuntimeError):
    """A referee script or the aligner failed; the message holds its stderr tail."""


def referee_dir() -> Path | None:
    """The referee folder (:data:`REFEREE_DIR`), or None when it is absent."""
    ok = all((REFEREE_DIR / f).is_file() for f in ("gen.py", "oracle.py", "score.py"))
    return REFEREE_DIR if ok else None


def _run(cmd: Sequence[str], cwd: Path | None = None) -> str:
    """Run ``cmd``; its stdout, or RefereeError with the tail of its stderr."""
    r = subprocess.run(list(cmd), cwd=cwd, capture_output=True, text=True)
    if r.returncode != 0:
        tail = "\n".join((r.stderr or r.stdout).strip().splitlines()[-8:])
        raise RefereeError(f"{' '.join(map(str, cmd))} exited {r.returncode}:\n{tail}")
    return r.stdout


def _script(name: str) -> list[str]:
    where = referee_dir()
    if where is None:
        raise RefereeError(f"the referee is absent (expected at {REFEREE_DIR})")
    return [sys.executable, str(where / name)]


def flight_name(scenario: str, seed: int) -> str:
    """The cache folder name of a flight made with gen.py's default flags."""
    return f"{scenario}-s{seed}"


def _temp_beside(path: Path) -> Path:
    return path.parent / f".{path.name}.tmp-{uuid.uuid4().hex[:8]}"


def generate(out: Path, scenario: str, seed: int, gen_args: Sequence[str] = ()) -> Path:
    """The flight folder ``out`` (bag/ and truth.json), made by gen.py unless it exists.
    ``gen_args``: further gen.py flags (e.g. ``--align-s 20``); keep them out of the default
    ``<scenario>-s<seed>`` names."""
    out = Path(out)
    if (out / "truth.json").is_file() and (out / "bag").is_dir():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temp_beside(out)
    try:
        _run([*_script("gen.py"), "--out", str(tmp), "--seed", str(seed), "--scenario",
              scenario, *map(str, gen_args)], cwd=referee_dir())
        try:
            tmp.rename(out)
        except OSError:              # made meanwhile by another run: keep theirs
            if not (out / "truth.json").is_file():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def truth(flight: Path) -> dict:
    """The flight's truth.json."""
    return json.loads((Path(flight) / "truth.json").read_text())


def oracle(flight: Path) -> dict:
    """oracle.py's JSON of ``flight`` (computed once, kept as ``oracle.json``)."""
    path = Path(flight) / "oracle.json"
    if path.is_file():
        return json.loads(path.read_text())
    out = json.loads(_run([*_script("oracle.py"), str(flight)], cwd=referee_dir()))
    tmp = _temp_beside(path)
    tmp.write_text(json.dumps(out, indent=1))
    os.replace(tmp, path)
    return out


def floor_m(oracle_out: Mapping[str, Any], mode: str = "free") -> tuple[str, float]:
    """(run name, final horizontal position error, m) of the floor to divide by: ``floor`` for
    nominal, ``floor_ideal`` otherwise; ``mode`` ``free`` or ``vertical_aided`` (the oracle's
    up velocity and height reset to truth)."""
    run = "floor" if oracle_out["scenario"] == "nominal" else "floor_ideal"
    return run, float(oracle_out[run][mode]["final"]["pos_error_m"]["total"])


def installation_params(flight_truth: Mapping[str, Any]) -> dict[str, Any]:
    """The aligner parameters the installation requires: ``lever_arm_m`` (master FLU, m) and,
    when the flight has one, ``mounting_rpy_deg`` from the slave-to-master rotation vector
    (master FLU, deg).  The nominal mounting is left to the default."""
    out: dict[str, Any] = {"lever_arm_m": [float(v) for v in flight_truth["lever_arm_m"]]}
    rv = np.asarray(flight_truth["mount"]["rotvec_deg"], dtype=float)
    if np.any(rv != 0.0):
        yaw, pitch, roll = Rotation.from_rotvec(np.radians(rv)).as_euler("ZYX", degrees=True)
        out["mounting_rpy_deg"] = [float(roll), float(pitch), float(yaw)]
    return out


def _value(v: Any) -> str:
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(repr(float(x)) for x in v) + "]"
    return str(v).lower() if isinstance(v, bool) else str(v)


def param_args(params: Mapping[str, Any]) -> list[str]:
    """``-p name:=value`` arguments of ``params``."""
    out: list[str] = []
    for name, v in params.items():
        out += ["-p", f"{name}:={_value(v)}"]
    return out


def align_command(flight: Path, output: Path, params: Mapping[str, Any]) -> list[str]:
    """The ``transfer-alignment align-bag`` command aligning ``flight``'s bag into ``output``."""
    return [sys.executable, "-m", "transfer_alignment.cli", "align-bag", str(Path(flight) / "bag"),
            "--output", str(output), "--overwrite", "--no-progress", *param_args(params)]


def align(flight: Path, output: Path, params: Mapping[str, Any]) -> str:
    """Align ``flight`` with align-bag and ``params`` (-p overrides) into the bag ``output``;
    align-bag's report (stdout)."""
    return _run(align_command(flight, output, params))


def score(flight: Path, output_bag: Path) -> dict:
    """score.py's JSON of ``output_bag`` against ``flight``."""
    return json.loads(_run([*_script("score.py"), str(Path(flight).resolve()),
                            str(Path(output_bag).resolve())], cwd=referee_dir()))


def summary(score_out: Mapping[str, Any], oracle_out: Mapping[str, Any]) -> dict[str, float]:
    """The figures of one aligned flight: ``final_pos_m`` (10-min free-inertial horizontal
    error, m), ``floor_m`` (free), ``ratio`` (their quotient), ``floor_aided_m`` (the floor
    with the vertical channel aided, as the aligner holds the height while free inertial),
    ``gyro_err_dph`` (norm of the gyro drift error at align end, deg/h; against the effective
    drift when the scorer gives it) and the attitude errors at align end
    ``roll/pitch/heading_arcmin`` and ``phi_{E,N,U}_arcmin``, and ``accel_err_mg`` (norm of
    the accelerometer bias error at align end, mg; against the effective bias when given)."""
    a = score_out["align_end"]
    _, floor = floor_m(oracle_out)
    final = float(score_out["final"]["pos_error_m"]["total"])
    gyro = a.get("gyro_bias_error_vs_effective_dph", a["gyro_bias_error_dph"])
    att = a["attitude_error_arcmin"]
    out = dict(final_pos_m=final, floor_m=floor, ratio=final / floor if floor > 0 else math.inf,
               floor_aided_m=floor_m(oracle_out, "vertical_aided")[1],
               gyro_err_dph=float(np.linalg.norm([gyro[k] for k in "xyz"])))
    accel = a.get("accel_bias_error_vs_effective_mg")
    if accel is None and "accel_bias_error_mg" in a:
        accel = {**a["accel_bias_error_mg"], "z": a.get("accel_bias_error_z_mg", 0.0)}
    out["accel_err_mg"] = (float(np.linalg.norm([accel[k] for k in "xyz"])) if accel
                           else math.nan)
    out.update({f"{k}_arcmin": float(att[k]) for k in ("roll", "pitch", "heading", "phi_E",
                                                       "phi_N", "phi_U")})
    return out

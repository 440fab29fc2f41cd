"""Scenarios (YAML) and the flight simulation: ``load_scenario``, ``simulate``, ``paper_groups``.

A scenario file (config/scenarios/<name>.yaml) overrides the defaults below, which are the
paper's experiment (MODEL.md, "The paper's experiment"); ``extends: <name or path>`` starts from
another scenario instead. Every field is validated; a bad one raises ValueError naming it.

``simulate`` produces one ``Flight`` (sim/flight.py): the slave IMU (FLU, the interface's
axes), the master's navigation solution and IMU, and the truth. Group ``g`` draws everything
from seeds derived from (scenario seed, g, stream), one stream per random process, so that
e.g. switching the complex environment on keeps the trajectory, the constant biases and the
white noise.
"""
from __future__ import annotations

import copy
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np
from scipy.spatial.transform import Rotation

from transfer_alignment.nav.attitude import P_FLU_RFU, P_RFU_FLU, dcm_from_rotvec
from transfer_alignment.nav.attitude import flu_to_rfu as _rfu
from transfer_alignment.nav.attitude import rfu_to_flu as _flu
from transfer_alignment.nav.strapdown import Strapdown
from transfer_alignment.overrides import load_yaml
from transfer_alignment.sim import environment as env
from transfer_alignment.sim import imu
from transfer_alignment.sim import trajectory as traj
from transfer_alignment.sim.flight import Flight, MasterData, NavTrack, SlaveImu, Truth

DEG = math.pi / 180.0
#: Margins of the simulated span around [0, duration], s (first sample intervals, flexure grid).
_SPAN_MARGIN_S = 1.0
#: Random streams (with the seed and the group they seed one generator each).
_STREAMS = {"trajectory": 0, "slave_stamps": 1, "master_stamps": 2, "slave_errors": 3,
            "slave_noise": 4, "slave_markov": 5, "master_errors": 6, "master_noise": 7,
            "master_markov": 8, "flexure": 9, "vibration": 10}


# --- the schema ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Field:
    """One scenario field: default, kind and bounds. Kinds: float, int, bool, str (``choices``),
    axes (a number or three, per body axis), vec3 (three numbers), range ([lo, hi] or one
    number, lo <= hi), int_range, yaw (a number or null), segments (a list of segment maps)."""

    default: Any
    kind: str = "float"
    lo: float = -math.inf
    hi: float = math.inf
    choices: tuple = ()
    open_lo: bool = False


def _imu_block(gyro_deg_h, accel_mg, arw, vrw):
    return {
        "sampling": Field("random_sign", "str",
                          choices=("random_sign", "fixed", "gaussian")),
        "output": Field("mean", "str", choices=imu.OUTPUTS),
        "gyro_bias_deg_h": Field(gyro_deg_h, "axes", -1e4, 1e4),
        "accel_bias_mg": Field(accel_mg, "axes", -1e3, 1e3),
        "gyro_arw_deg_sqrt_h": Field(arw, "float", 0.0, 100.0),
        "accel_vrw_ug_sqrt_hz": Field(vrw, "float", 0.0, 1e5),
    }


def _complex_imu_block(sigma, tau, gyro_ppm, accel_ppm):
    return {
        "gyro_markov_sigma_deg_h": Field(sigma, "axes", 0.0, 1e4),
        "gyro_markov_tau_s": Field(tau, "axes", 0.0, 1e6, open_lo=True),
        "gyro_scale_ppm": Field(gyro_ppm, "axes", -1e5, 1e5),
        "accel_scale_ppm": Field(accel_ppm, "axes", -1e5, 1e5),
    }


SCHEMA = {
    "name": Field("custom", "str"),
    "description": Field("", "str"),
    "seed": Field(20200707, "int", 0, 2 ** 63 - 1),
    "duration_s": Field(834.0, "float", 0.0, 1e5, open_lo=True),
    "align_duration_s": Field(234.0, "float", 0.0, 1e5),
    "master_nav": Field("strapdown", "str", choices=("strapdown", "truth")),
    "master_start": Field("levelled", "str", choices=("levelled", "perfect")),
    "rates": {
        "slave_imu_hz": Field(200.0, "float", 1.0, 1e4),
        "master_imu_hz": Field(200.0, "float", 1.0, 1e4),
        "master_nav_hz": Field(50.0, "float", 0.1, 1e4),
        "stamp_jitter_s": Field(0.0, "float", 0.0, 1.0),
    },
    "place": {
        "lat_deg": Field(32.0, "float", -85.0, 85.0),
        "lon_deg": Field(119.0, "float", -180.0, 180.0),
        "height_m": Field(3000.0, "float", -500.0, 30000.0),
    },
    "trajectory": {
        "kind": Field("random", "str", choices=("random", "segments")),
        "initial_yaw_deg": Field(None, "yaw", -360.0, 360.0),
        "random": {
            "speed_m_s": Field([40.0, 70.0], "range", 1.0, 400.0),
            "bank_deg": Field([20.0, 30.0], "range", 0.0, 60.0),
            "straight_s": Field([10.0, 40.0], "range", 0.0, 1e4, open_lo=True),
            "turn_deg": Field([45.0, 180.0], "range", 0.0, 1080.0, open_lo=True),
            "s_turn_leg_deg": Field([20.0, 60.0], "range", 0.0, 360.0, open_lo=True),
            "s_turn_legs": Field([2, 4], "int_range", 1, 50),
            "s_turn_probability": Field(0.4, "float", 0.0, 1.0),
            "transition_s": Field([4.0, 8.0], "range", 0.0, 100.0, open_lo=True),
            "speed_hold_s": Field([20.0, 100.0], "range", 0.0, 1e4, open_lo=True),
            "speed_accel_m_s2": Field(0.5, "float", 0.0, 20.0, open_lo=True),
        },
        "segments": Field([], "segments"),
        "pitch": {
            "trim_deg": Field([1.0, 3.0], "range", -30.0, 30.0),
            "swing_deg": Field([1.0, 4.0], "range", 0.0, 30.0),
            "swing_period_s": Field([8.0, 40.0], "range", 0.0, 1e4, open_lo=True),
            "components": Field(3, "int", 0, 20),
        },
    },
    "mounting_rpy_deg": Field([0.1, -0.2, 0.5], "vec3", -180.0, 180.0),
    "lever_arm_m": Field([1.5, -6.0, 0.3], "vec3", -1000.0, 1000.0),
    "imu": {
        "master": _imu_block(0.02, 0.05, 0.002, 5.0),
        "slave": _imu_block(1.2, 0.1, 0.05, 50.0),
    },
    "complex": {
        "enabled": Field(False, "bool"),
        "master": _complex_imu_block(0.005, 300.0, 5.0, 5.0),
        "slave": _complex_imu_block(0.3, 100.0, 50.0, 100.0),
        "vibration": {
            "rate_per_s": Field(0.05, "float", 0.0, 100.0),
            "amplitude_deg": Field([0.01, 0.05], "range", 0.0, 10.0),
            "frequency_hz": Field([5.0, 20.0], "range", 0.0, 1e4, open_lo=True),
            "duration_s": Field([2.0, 6.0], "range", 0.0, 1e4, open_lo=True),
        },
        "flexure": {
            "sigma_deg": Field([0.1, 0.05, 0.02], "axes", 0.0, 10.0),
            "beta_rad_s": Field([1.0, 1.0, 1.0], "axes", 0.0, 20.0, open_lo=True),
        },
        "master_latency_s": Field(0.01, "float", 0.0, 10.0),
    },
}

_SEGMENT = {
    "duration_s": Field(None, "float", 0.0, 1e5, open_lo=True),
    "speed_m_s": Field(None, "float", 0.0, 400.0),
    "bank_deg": Field(0.0, "float", -60.0, 60.0),
    "transition_s": Field(5.0, "float", 0.0, 1e4),
}


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _check_bounds(path: str, f: Field, x: float) -> None:
    if x < f.lo or (f.open_lo and x == f.lo):
        raise ValueError(f"scenario field '{path}' must be {'>' if f.open_lo else '>='} {f.lo}"
                         f" (got {x})")
    if x > f.hi:
        raise ValueError(f"scenario field '{path}' must be <= {f.hi} (got {x})")


def _check_field(path: str, f: Field, v):
    """The validated, normalised value of one field."""
    if f.kind == "float":
        if not _is_number(v):
            raise ValueError(f"scenario field '{path}' must be a number (got {v!r})")
        _check_bounds(path, f, float(v))
        return float(v)
    if f.kind == "int":
        if not isinstance(v, int) or isinstance(v, bool):
            raise ValueError(f"scenario field '{path}' must be an integer (got {v!r})")
        _check_bounds(path, f, v)
        return v
    if f.kind == "bool":
        if not isinstance(v, bool):
            raise ValueError(f"scenario field '{path}' must be true or false (got {v!r})")
        return v
    if f.kind == "str":
        if not isinstance(v, str) or (f.choices and v not in f.choices):
            want = f"one of {list(f.choices)}" if f.choices else "a string"
            raise ValueError(f"scenario field '{path}' must be {want} (got {v!r})")
        return v
    if f.kind == "yaw":
        return None if v is None else _check_field(path, Field(None, "float", f.lo, f.hi), v)
    if f.kind in ("axes", "vec3"):
        if f.kind == "axes" and _is_number(v):
            v = [v] * 3
        if not (isinstance(v, (list, tuple)) and len(v) == 3 and all(map(_is_number, v))):
            want = "a number or a list of 3" if f.kind == "axes" else "a list of 3 numbers"
            raise ValueError(f"scenario field '{path}' must be {want} (got {v!r})")
        for i, x in enumerate(v):
            _check_bounds(f"{path}[{i}]", f, float(x))
        return [float(x) for x in v]
    if f.kind in ("range", "int_range"):
        ok = _is_number if f.kind == "range" else (
            lambda x: isinstance(x, int) and not isinstance(x, bool))
        if ok(v):
            v = [v, v]
        if not (isinstance(v, (list, tuple)) and len(v) == 2 and all(map(ok, v))):
            kind = "number" if f.kind == "range" else "integer"
            raise ValueError(f"scenario field '{path}' must be a {kind} or [lo, hi] (got {v!r})")
        for i, x in enumerate(v):
            _check_bounds(f"{path}[{i}]", f, x)
        if v[0] > v[1]:
            raise ValueError(f"scenario field '{path}' must have lo <= hi (got {v!r})")
        return [float(x) for x in v] if f.kind == "range" else [int(x) for x in v]
    if f.kind == "segments":
        if not isinstance(v, list):
            raise ValueError(f"scenario field '{path}' must be a list of segments (got {v!r})")
        return [_check_map(f"{path}[{i}]", _SEGMENT, s, required=("duration_s", "speed_m_s"))
                for i, s in enumerate(v)]
    raise AssertionError(f.kind)


def _check_map(path: str, schema: dict, value, required=()) -> dict:
    """Validate a mapping against ``schema``, filling defaults."""
    if not isinstance(value, dict):
        raise ValueError(f"scenario field '{path or '<top>'}' must be a mapping (got {value!r})")
    for key in value:
        if key not in schema:
            raise ValueError(f"scenario field '{_join(path, key)}' is unknown (expected one of "
                             f"{sorted(schema)})")
    out = {}
    for key, f in schema.items():
        p = _join(path, key)
        if isinstance(f, dict):
            out[key] = _check_map(p, f, value.get(key, {}))
        elif key in value:
            out[key] = _check_field(p, f, value[key])
        elif key in required:
            raise ValueError(f"scenario field '{p}' is required")
        else:
            out[key] = copy.deepcopy(f.default)
    return out


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def validate(scenario: dict) -> dict:
    """A complete, validated copy of a scenario mapping (defaults filled in); ValueError naming
    the first bad field."""
    sc = _check_map("", SCHEMA, scenario)
    if sc["align_duration_s"] > sc["duration_s"]:
        raise ValueError("scenario field 'align_duration_s' must be <= duration_s "
                         f"({sc['align_duration_s']} > {sc['duration_s']})")
    r = sc["rates"]
    ratio = r["master_imu_hz"] / r["master_nav_hz"]
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ValueError("scenario field 'rates.master_nav_hz' must divide rates.master_imu_hz "
                         f"(got {r['master_imu_hz']} / {r['master_nav_hz']})")
    fastest = max(r["slave_imu_hz"], r["master_imu_hz"])
    if r["stamp_jitter_s"] > 0.25 / fastest:
        raise ValueError("scenario field 'rates.stamp_jitter_s' must be <= a quarter of the "
                         f"shortest sample interval ({0.25 / fastest} s)")
    tr = sc["trajectory"]
    if tr["kind"] == "segments":
        if not tr["segments"]:
            raise ValueError("scenario field 'trajectory.segments' must not be empty when "
                             "trajectory.kind is 'segments'")
        for i, s in enumerate(tr["segments"]):
            if s["speed_m_s"] == 0.0 and s["bank_deg"] != 0.0:
                raise ValueError(f"scenario field 'trajectory.segments[{i}].bank_deg' must be 0 "
                                 "at speed 0 (a coordinated turn needs airspeed)")
            if i > 0 and s["transition_s"] > s["duration_s"]:
                raise ValueError(f"scenario field 'trajectory.segments[{i}].transition_s' must "
                                 "be <= its duration_s")
    f_hi = sc["complex"]["vibration"]["frequency_hz"][1]
    if f_hi > r["slave_imu_hz"] / 4.0:
        raise ValueError("scenario field 'complex.vibration.frequency_hz' must stay below a "
                         f"quarter of rates.slave_imu_hz ({r['slave_imu_hz'] / 4.0} Hz)")
    return sc


# --- loading ---------------------------------------------------------------------------------
def scenario_dirs() -> list[Path]:
    """Where scenario names are looked up: the source tree's config/scenarios, then the
    installed share directories (AMENT_PREFIX_PATH, sys.prefix)."""
    dirs = [Path(__file__).resolve().parents[2] / "config" / "scenarios"]
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    for prefix in prefixes + [sys.prefix]:
        dirs.append(Path(prefix) / "share" / "transfer_alignment" / "config" / "scenarios")
    return dirs


def _resolve(name_or_path: str, base: Path | None = None) -> Path:
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or len(p.parts) > 1:
        if not p.is_absolute() and base is not None and (base / p).exists():
            p = base / p
        if not p.exists():
            raise FileNotFoundError(f"scenario file {str(p)!r} does not exist")
        return p
    for d in scenario_dirs():
        if (d / f"{name_or_path}.yaml").exists():
            return d / f"{name_or_path}.yaml"
    names = sorted({q.stem for d in scenario_dirs() if d.is_dir() for q in d.glob("*.yaml")})
    raise FileNotFoundError(f"no scenario named {name_or_path!r} (available: {names})")


def _deep_merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        out[k] = _deep_merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k),
                                                                              dict) else v
    return out


def _read(path: Path, seen: tuple = ()) -> dict:
    """The raw mapping of a scenario file with its ``extends`` chain merged in."""
    path = path.resolve()
    if path in seen:
        raise ValueError(f"scenario field 'extends' forms a cycle through {str(path)!r}")
    with open(path, encoding="utf-8") as fh:
        raw = load_yaml(fh) or {}
    if not isinstance(raw, dict):
        raise ValueError(f"scenario file {str(path)!r} must hold a mapping")
    parent = raw.pop("extends", None)
    if parent is None:
        return raw
    if not isinstance(parent, str):
        raise ValueError(f"scenario field 'extends' must be a scenario name or path (got "
                         f"{parent!r})")
    return _deep_merge(_read(_resolve(parent, path.parent), seen + (path,)), raw)


def load_scenario(name_or_path) -> dict:
    """A validated scenario from a name (config/scenarios/<name>.yaml, in the source tree or
    an installed share directory), a YAML path, or a mapping (which may also ``extends``)."""
    if isinstance(name_or_path, dict):
        raw = copy.deepcopy(name_or_path)
        parent = raw.pop("extends", None)
        if parent is not None:
            raw = _deep_merge(_read(_resolve(str(parent))), raw)
        return validate(raw)
    return validate(_read(_resolve(str(name_or_path))))


def error_free(scenario) -> dict:
    """The scenario with every sensor error and the complex environment switched off (same
    trajectory, lever arm and mounting)."""
    sc = load_scenario(scenario)
    for block in sc["imu"].values():
        for key in ("gyro_bias_deg_h", "accel_bias_mg"):
            block[key] = [0.0, 0.0, 0.0]
        block["gyro_arw_deg_sqrt_h"] = block["accel_vrw_ug_sqrt_hz"] = 0.0
    sc["complex"]["enabled"] = False
    return sc


# --- the flight ------------------------------------------------------------------------------
def _quat_flu(C_rfu_n) -> np.ndarray:
    """xyzw quaternions (N, 4), w >= 0, of the FLU body attitudes of RFU DCMs (N, 3, 3)."""
    q = Rotation.from_matrix(C_rfu_n @ P_RFU_FLU).as_quat()
    return np.where(q[:, 3:] < 0.0, -q, q)


def _nav_track(k: traj.Kinematics) -> NavTrack:
    return NavTrack(k.t, _quat_flu(k.C_b_n), k.v_enu, k.lat, k.lon, k.h)


def _plan(sc: dict, rng) -> traj.FlightPlan:
    pl, tr = sc["place"], sc["trajectory"]
    lat0, lon0, h0 = pl["lat_deg"] * DEG, pl["lon_deg"] * DEG, pl["height_m"]
    yaw0 = None if tr["initial_yaw_deg"] is None else tr["initial_yaw_deg"] * DEG
    if tr["kind"] == "random":
        return traj.random_plan(rng, sc["duration_s"], tr["random"], tr["pitch"], yaw0, lat0,
                                lon0, h0)
    if yaw0 is None:
        yaw0 = rng.uniform(-math.pi, math.pi)
    return traj.plan_from_segments(tr["segments"], yaw0, traj.random_pitch(rng, tr["pitch"]),
                                   lat0, lon0, h0)


def simulate(scenario, seed: int | None = None, group: int = 0) -> Flight:
    """Simulate one flight of ``scenario`` (name, path or mapping); ``seed`` None: the
    scenario's. Group ``g`` is the g-th of the paper-like repeated flights (paper_groups)."""
    sc = load_scenario(scenario)
    seed = sc["seed"] if seed is None else int(seed)

    def rng(stream: str):
        return np.random.default_rng([seed, int(group), _STREAMS[stream]])

    T = sc["duration_s"]
    rates, cx = sc["rates"], sc["complex"]
    on = cx["enabled"]
    t_begin, t_end = -_SPAN_MARGIN_S, T + _SPAN_MARGIN_S
    plan = _plan(sc, rng("trajectory"))

    # The slave's attitude relative to the master: mounting, flexure, vibration.
    roll, pitch, yaw = np.asarray(sc["mounting_rpy_deg"]) * DEG
    C_mount_flu = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()
    dt_s = 1.0 / rates["slave_imu_hz"]
    n_s = int(round(T * rates["slave_imu_hz"])) + 1
    t_s = imu.make_stamps(n_s, dt_s, rates["stamp_jitter_s"], rng("slave_stamps"))
    flex = vib = None
    if on and any(cx["flexure"]["sigma_deg"]):
        # Knots at the slave stamps (regular before and after them): one smooth piece per sample.
        knots = np.concatenate([t_s[0] - dt_s * np.arange(int(-t_begin / dt_s) + 1, 0, -1), t_s,
                                t_s[-1] + dt_s * np.arange(1, int((t_end - t_s[-1]) / dt_s) + 2)])
        flex = env.Flexure(np.abs(_rfu(np.asarray(cx["flexure"]["sigma_deg"]))) * DEG,
                           np.abs(_rfu(np.asarray(cx["flexure"]["beta_rad_s"]))), knots,
                           rng("flexure"), dt_s)
    v = cx["vibration"]
    if on and v["rate_per_s"] > 0.0:
        vib = env.VibrationBursts(v["rate_per_s"], np.asarray(v["amplitude_deg"]) * DEG,
                                  v["frequency_hz"], v["duration_s"], T, rng("vibration"))
    mount = env.SlaveMount(P_RFU_FLU @ C_mount_flu @ P_FLU_RFU, flex, vib)
    motion = traj.TrueMotion(plan, t_begin, t_end, _rfu(np.asarray(sc["lever_arm_m"])), mount)

    def slave_truth(t):
        k = motion.slave(t)
        return k.w_ib_b, k.f_b

    def master_truth(t):
        k = motion.master(t)
        return k.w_ib_b, k.f_b

    # Slave IMU and truth at its stamps.
    if sc["imu"]["slave"]["output"] == "instantaneous":
        gyro, accel = slave_truth(t_s)
    else:
        gyro, accel = imu.rate_samples(slave_truth, t_s, t_s[0] - dt_s)
    e_s = imu.draw_errors(sc["imu"]["slave"], cx["slave"] if on else None, rng("slave_errors"))
    gyro_s, accel_s, markov = e_s.apply(t_s, t_s[0] - dt_s, dt_s, _flu(gyro), _flu(accel),
                                        rng("slave_noise"), rng("slave_markov"))
    k_s = motion.slave(t_s)
    flex_a, vib_a = mount.angles(t_s)

    # Master IMU at its own rate, navigation (and published IMU) every ratio-th sample.
    ratio = int(round(rates["master_imu_hz"] / rates["master_nav_hz"]))
    dt_m = 1.0 / rates["master_imu_hz"]
    n_nav = int(math.floor(T * rates["master_nav_hz"] + 1e-9)) + 1
    t_m = imu.make_stamps(n_nav * ratio, dt_m, rates["stamp_jitter_s"], rng("master_stamps"))
    t_m = t_m - (ratio - 1) * dt_m
    gyro, accel = imu.rate_samples(master_truth, t_m, t_m[0] - dt_m)
    e_m = imu.draw_errors(sc["imu"]["master"], cx["master"] if on else None,
                          rng("master_errors"))
    gyro_m, accel_m, _ = e_m.apply(t_m, t_m[0] - dt_m, dt_m, _flu(gyro), _flu(accel),
                                   rng("master_noise"), rng("master_markov"))
    nav_idx = np.arange(n_nav) * ratio + ratio - 1
    t_nav = t_m[nav_idx]
    k_m = motion.master(t_nav)
    master_true = _nav_track(k_m)
    if sc["master_nav"] == "truth":
        nav = master_true
    else:
        C0 = k_m.C_b_n[0]
        if sc["master_start"] == "levelled":
            # The tilt a levelling alignment leaves: the accelerometer bias balanced by gravity
            # (dV_E' = -f_U phi_N + bias_E = 0, dV_N' = f_U phi_E + bias_N = 0), heading exact,
            # so the master starts in equilibrium instead of a Schuler swing.
            bias_n = C0 @ _rfu(e_m.accel_bias)
            g0 = float(C0[2] @ _rfu(accel_m[nav_idx[0]]))
            C0 = dcm_from_rotvec(-np.array([-bias_n[1] / g0, bias_n[0] / g0, 0.0])) @ C0
        ins = Strapdown(t_nav[0], C0, k_m.v_enu[0], k_m.lat[0], k_m.lon[0],
                        k_m.h[0], vertical="hold")
        first = nav_idx[0] + 1
        run = ins.run(t_m[first:], _rfu(gyro_m[first:]), _rfu(accel_m[first:]))
        sel = nav_idx[1:] - first
        C = Rotation.from_quat(run.q_xyzw[sel]).as_matrix()
        nav = NavTrack(t_nav, np.concatenate([_quat_flu(C0[None]), _quat_flu(C)]),
                       np.concatenate([k_m.v_enu[:1], run.v_enu[sel]]),
                       np.concatenate([k_m.lat[:1], run.lat[sel]]),
                       np.concatenate([k_m.lon[:1], run.lon[sel]]),
                       np.concatenate([k_m.h[:1], run.h[sel]]))
    latency = cx["master_latency_s"] if on else 0.0
    gyro_pub = imu.average_groups(t_m, t_m[0] - dt_m, gyro_m, ratio)
    accel_pub = imu.average_groups(t_m, t_m[0] - dt_m, accel_m, ratio)
    if sc["imu"]["master"]["output"] == "instantaneous":
        # The same errors (noise averaged over the interval) on the true values at the stamps.
        w_t, f_t = (_flu(v) for v in master_truth(t_nav))
        w_mean, f_mean = (imu.average_groups(t_m, t_m[0] - dt_m, _flu(v), ratio)
                          for v in (gyro, accel))
        gyro_pub = gyro_pub + (1.0 + e_m.gyro_scale) * (w_t - w_mean)
        accel_pub = accel_pub + (1.0 + e_m.accel_scale) * (f_t - f_mean)
    master = MasterData(nav.t, nav.q_flu_enu, nav.v_enu, nav.lat, nav.lon, nav.h, gyro_pub,
                        accel_pub, latency)

    truth = Truth(t_s, _quat_flu(k_s.C_b_n), k_s.v_enu, k_s.lat, k_s.lon, k_s.h, master_true,
                  e_s, e_m, np.array([roll, pitch, yaw]), C_mount_flu,
                  np.asarray(sc["lever_arm_m"], float), latency, sc["align_duration_s"],
                  markov, None if flex_a is None else _flu(flex_a),
                  None if vib_a is None else _flu(vib_a), sc["imu"]["slave"]["output"],
                  sc["imu"]["master"]["output"])
    return Flight(sc, seed, int(group), SlaveImu(t_s, gyro_s, accel_s), master, truth)


def paper_groups(scenario, n: int = 7, seed: int | None = None) -> Iterator[Flight]:
    """The paper's repeated experiment: flights of groups 1..n (the paper's group numbers),
    each with its own random trajectory and sensor draws, generated one at a time."""
    sc = load_scenario(scenario)
    for g in range(1, n + 1):
        yield simulate(sc, seed=seed, group=g)

"""The paper's experiment end to end on a short flight, the oracle floor against the simulator's
truth, the metrics against hand-made outputs with known errors (WGS-84 radii written out here),
and the transcription of the paper's tables against their own internal arithmetic."""
from __future__ import annotations

import csv
import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from transfer_alignment import cli
from transfer_alignment.align.types import AlignmentOutput, AlignmentState, NavSolution
from transfer_alignment.eval import experiment as X
from transfer_alignment.eval import metrics, published
from transfer_alignment.sim import error_free, simulate

DEG = math.pi / 180.0
ARCMIN = DEG / 60.0
DEG_H = DEG / 3600.0
MG = 9.80665e-3
A_WGS84, E2_WGS84 = 6378137.0, 6.69437999014e-3


def _radii(lat):
    """Meridian and prime-vertical radii (m), WGS-84, written out independently."""
    w = 1.0 - E2_WGS84 * math.sin(lat) ** 2
    return A_WGS84 * (1.0 - E2_WGS84) / w ** 1.5, A_WGS84 / math.sqrt(w)


# --- the short experiment end to end -----------------------------------------------------------
def test_short_experiment_writes_tables_json_csv_and_figures(tmp_path, capsys):
    out = tmp_path / "results"
    rc = cli.main(["experiment", "--scenario", "short", "--groups", "2", "--align-s", "30",
                   "--free-s", "30", "--jobs", "2", "--output", str(out)])
    assert rc == 0
    printed = capsys.readouterr().out
    doc = json.loads((out / "results.json").read_text())
    runs = {(r["group"], r["method"]) for r in doc["runs"]}
    assert runs == {(g, m) for g in (1, 2) for m in X.ALL_METHODS}
    for r in doc["runs"]:
        assert r["free_duration_s"] == 30.0
        assert r["free_start_s"] == pytest.approx(30.0, abs=0.11)
        assert math.isfinite(r["position_error"]["total"])
    assert doc["experiment"]["methods"]["H-inf-CP"]["xi"] == 1.89
    with open(out / "runs.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 8
    table = (out / "tables.txt").read_text()
    for text in (table, printed):
        for m in X.ALL_METHODS:
            assert m in text
        assert "group 1" in text and "group 2" in text
    for name in ("xi_group1", "misalignment_estimates_group1", "gyro_bias_estimates_group1",
                 "accel_bias_estimates_group1", "free_inertial_velocity_error_group1",
                 "free_inertial_position_error_group1", "position_error_by_group"):
        data = (out / f"{name}.png").read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def test_results_do_not_depend_on_the_number_of_processes():
    config = dict(scenario="short", groups=2, methods=("Kalman-CP", "Oracle"), align_s=10.0,
                  free_s=10.0)
    one, _ = X.run_experiment(X.Config(jobs=1, **config), progress=False)
    two, _ = X.run_experiment(X.Config(jobs=2, **config), progress=False)
    assert [r.summary() for r in one] == [r.summary() for r in two]


def test_the_filter_is_the_methods_choice():
    with pytest.raises(ValueError, match="filter"):
        X.method_params("Kalman-CP", {"filter": "hinf"})
    assert X.method_params("H-inf-CP", {"xi": 5.0}) == {"filter": "hinf", "xi": 5.0}


# --- the oracle ----------------------------------------------------------------------------------
def _short_flight(**slave_imu):
    sc = error_free("short")
    sc["duration_s"], sc["align_duration_s"] = 61.0, 10.0
    sc["imu"]["slave"].update(slave_imu)
    return simulate(sc, group=1)


def _oracle_errors(flight, truth=None):
    nav = X.oracle_navigation(flight.slave, truth or flight.truth, 10.0, 60.0)
    assert nav.t[0] == pytest.approx(10.0) and nav.t[-1] == pytest.approx(60.0)
    return metrics.navigation_errors(nav.t, nav.q_flu_enu, nav.v_enu, nav.lat, nav.lon, nav.h,
                                     flight.truth)


def test_oracle_error_is_tiny_on_error_free_data():
    """The simulator's IMU comes from its own inversion of the navigation equations; the
    oracle's strapdown from the true state must follow its truth for 50 s of manoeuvres (what
    is left is the held vertical channel: V_U of the lever-arm point set to 0)."""
    attitude, velocity, position = _oracle_errors(_short_flight())
    assert np.abs(attitude).max() < 1e-7
    assert np.abs(velocity[:, :2]).max() < 5e-3
    assert np.abs(position[:, :2]).max() < 0.1


def test_oracle_removes_the_true_constant_biases():
    flight = _short_flight(sampling="fixed", gyro_bias_deg_h=[1.2, -0.8, 0.5],
                           accel_bias_mg=[0.1, -0.2, 0.3])
    attitude, velocity, position = _oracle_errors(flight)
    assert np.abs(attitude).max() < 1e-7
    assert np.abs(position[:, :2]).max() < 0.1
    # Without the removal the same flight drifts: the check above can fail.
    t = flight.truth
    blind = SimpleNamespace(t=t.t, q_flu_enu=t.q_flu_enu, v_enu=t.v_enu, lat=t.lat, lon=t.lon,
                            h=t.h, gyro_bias_flu=np.zeros(3), accel_bias_flu=np.zeros(3))
    _, _, position_blind = _oracle_errors(flight, blind)
    assert np.abs(position_blind[:, :2]).max() > 1.0


# --- metrics on hand-made data -------------------------------------------------------------------
LAT, LON, H = 32.0 * DEG, 119.0 * DEG, 3000.0


def _truth(n=11):
    t = np.arange(n) * 10.0
    q = Rotation.from_euler("z", 30.0, degrees=True).as_quat()
    return SimpleNamespace(t=t, q_flu_enu=np.tile(q, (n, 1)),
                           v_enu=np.tile([40.0, -30.0, 0.0], (n, 1)), lat=np.full(n, LAT),
                           lon=np.full(n, LON), h=np.full(n, H),
                           gyro_bias_flu=np.array([1.2, -1.2, 1.2]) * DEG_H,
                           accel_bias_flu=np.array([0.1, -0.1, 0.1]) * MG)


def _output(t, state, truth, d_east_m=0.0, d_north_m=0.0, dv=(0.0, 0.0), phi=(0.0, 0.0, 0.0),
            xi=math.nan, gyro_err=(0.0, 0.0, 0.0), accel_err=(0.0, 0.0)):
    r_m, r_n = _radii(LAT)
    C_true = Rotation.from_quat(truth.q_flu_enu[0]).as_matrix()
    C_est = Rotation.from_rotvec(-np.asarray(phi)).as_matrix() @ C_true
    nav = NavSolution(t, Rotation.from_matrix(C_est).as_quat(),
                      np.array([40.0 + dv[0], -30.0 + dv[1], 0.0]), LAT + d_north_m / (r_m + H),
                      LON + d_east_m / ((r_n + H) * math.cos(LAT)), H, np.zeros(3))
    gyro = truth.gyro_bias_flu + np.asarray(gyro_err) * DEG_H
    accel = truth.accel_bias_flu + np.array([*accel_err, 0.5]) * MG
    z = np.zeros(3)
    return AlignmentOutput(t, state, np.zeros(3), gyro, accel, z, z, z, xi, np.zeros(5), nav)


def test_metrics_of_hand_made_outputs_give_the_known_errors():
    truth = _truth()
    S = AlignmentState
    outs = [_output(0.0, S.ALIGNING, truth, xi=2.0),
            _output(10.0, S.ALIGNED, truth, xi=4.0),
            _output(20.0, S.ALIGNED, truth, xi=0.5),
            _output(30.0, S.FREE_INERTIAL, truth, phi=(0.0, 1.0 * ARCMIN, -2.0 * ARCMIN),
                    gyro_err=(0.1, 0.0, -0.2), accel_err=(0.01, -0.02)),
            _output(40.0, S.FREE_INERTIAL, truth, d_east_m=120.0, d_north_m=-50.0,
                    dv=(0.3, -0.4)),
            _output(50.0, S.FREE_INERTIAL, truth, d_east_m=1e4, dv=(9.0, 9.0))]
    errors = metrics.run_errors(outs, truth)
    k = metrics.end_of_alignment(outs)
    assert k == 3
    np.testing.assert_allclose(errors.attitude_enu[k] / ARCMIN, [0.0, 1.0, -2.0], atol=1e-9)
    np.testing.assert_allclose(errors.gyro_bias_flu[k] / DEG_H, [0.1, 0.0, -0.2], atol=1e-12)
    np.testing.assert_allclose(errors.accel_bias_flu[k] / MG, [0.01, -0.02, 0.0], atol=1e-12)
    fe = metrics.free_inertial_errors(errors, 30.0, 10.0)
    assert (fe.velocity_e, fe.velocity_n, fe.velocity) == pytest.approx((0.3, -0.4, 0.5))
    assert fe.position_e == pytest.approx(120.0, abs=1e-6)
    assert fe.position_n == pytest.approx(-50.0, abs=1e-6)
    assert fe.position == pytest.approx(130.0, abs=1e-6)
    # An epoch between outputs takes the last output before it.
    assert metrics.free_inertial_errors(errors, 30.0, 19.9).position == pytest.approx(130.0)
    assert metrics.first_time_in_state(outs, S.ALIGNED) == 10.0
    xi = metrics.xi_statistics(outs, xi_min=0.5, xi_max=1e3)
    assert (xi.min, xi.max, xi.mean, xi.median) == pytest.approx((0.5, 4.0, 6.5 / 3, 2.0))
    assert xi.fraction_at_min == pytest.approx(1 / 3) and xi.fraction_at_max == 0.0


def test_extra_estimate_errors_of_a_hand_made_output_are_the_errors_put_in():
    """The mounting estimate is relative to the configured mounting and its error is the
    rotation from the true slave-to-master rotation to the estimated one (slave axes); the
    flexure is compared at the output's stamp."""
    truth = _truth()
    conf_rpy, true_rpy = [0.1, -0.2, 0.5], [0.3, 0.1, -0.4]
    # Roll, pitch, yaw applied yaw first about z, then y, then x (the aligner's convention).
    C_conf, C_true = (Rotation.from_euler("ZYX", np.radians(rpy[::-1])).as_matrix()
                      for rpy in (conf_rpy, true_rpy))
    delta = np.array([1.0, -2.0, 0.5]) * ARCMIN
    mu = Rotation.from_matrix(C_conf.T @ C_true @ Rotation.from_rotvec(delta).as_matrix())
    flexure = np.outer(np.arange(11), [1.0, -1.0, 2.0]) * ARCMIN
    truth = SimpleNamespace(**vars(truth), C_mount_flu=C_true, flexure_flu=flexure,
                            master_latency_s=0.05, lever_arm_m=np.array([1.5, -6.0, 0.3]))
    out = _output(30.0, AlignmentState.FREE_INERTIAL, truth)
    out.extra.update({"mounting_rad_flu": (mu.as_rotvec(), np.ones(3)),
                      "flexure_rad_flu": (flexure[3] + [0.2 * ARCMIN, 0.0, 0.0], np.ones(3)),
                      "master_latency_s": (0.052, 1e-3),
                      "lever_arm_m": (np.array([1.51, -6.02, 0.33]), np.ones(3))})
    errors = metrics.extra_errors(out, truth, conf_rpy)
    np.testing.assert_allclose(errors["mounting"], [1.0, -2.0, 0.5], atol=1e-9)
    np.testing.assert_allclose(errors["flexure"], [0.2, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(errors["master_latency"], [2.0], atol=1e-9)
    np.testing.assert_allclose(errors["lever_arm"], [0.01, -0.02, 0.03], atol=1e-12)
    assert metrics.extra_errors(_output(30.0, AlignmentState.ALIGNED, truth), truth,
                                conf_rpy) == {}


def test_a_model_option_gets_its_own_columns_and_table(tmp_path):
    results, info = X.run_experiment(X.Config(
        scenario="short", groups=1, methods=("Kalman-CP", X.ORACLE), align_s=30.0, free_s=5.0,
        overrides={"model": "mount15"}, jobs=1), progress=False)
    kalman = next(r for r in results if r.method == "Kalman-CP")
    assert set(kalman.extra_error) == {"mounting"}
    # The installation is known exactly: the mounting estimate stays near zero error.
    assert max(abs(v) for v in kalman.extra_error["mounting"]) < 1.0
    X.write_outputs(results, info, str(tmp_path), figures=False)
    with open(tmp_path / "runs.csv", newline="") as f:
        rows = {r["method"]: r for r in csv.DictReader(f)}
    assert float(rows["Kalman-CP"]["mounting_error_z_arcmin"]) == pytest.approx(
        kalman.extra_error["mounting"][2])
    assert rows[X.ORACLE]["mounting_error_z_arcmin"] == ""
    table = (tmp_path / "tables.txt").read_text()
    assert "Model options" in table and "mounting err arcmin" in table


def test_summary_gives_mean_and_range_per_method():
    def run(method, pos, att, gyro, aligned):
        return SimpleNamespace(method=method, position_error={"total": pos},
                               velocity_error={"total": pos / 100.0},
                               attitude_error_arcmin=att, gyro_bias_error_deg_h=gyro,
                               time_to_aligned_s=aligned)

    s = metrics.summarise_runs([run("A", 100.0, [3.0, 4.0, -1.0], [0.1, 0.2, 0.2], 5.0),
                                run("A", 300.0, [0.0, 0.0, 3.0], [0.0, 0.0, 0.0], None),
                                run("B", 50.0, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], None)])
    a = s["A"]
    assert a["runs"] == 2 and a["aligned_runs"] == 1
    assert a["position_m"] == {"mean": 200.0, "min": 100.0, "max": 300.0}
    assert a["level_attitude_arcmin"] == {"mean": 2.5, "min": 0.0, "max": 5.0}
    assert a["up_attitude_arcmin"] == {"mean": 2.0, "min": 1.0, "max": 3.0}
    assert a["gyro_bias_deg_h"]["max"] == pytest.approx(0.3)
    assert a["time_to_aligned_s"]["mean"] == 5.0
    assert math.isnan(s["B"]["time_to_aligned_s"]["mean"])


# --- the paper's numbers -------------------------------------------------------------------------
@pytest.mark.parametrize("table, rel", [(published.TABLE1_VELOCITY_M_S, 0.025),
                                        (published.TABLE2_POSITION_M, 0.001)])
def test_published_totals_are_the_norms_of_their_components(table, rel):
    """The paper's totals are the horizontal norms of its east and north errors, up to its own
    rounding (the velocity totals are up to 2 % above the norm of the rounded components)."""
    for values in table.values():
        norm = math.hypot(values["east"], values["north"])
        assert norm == pytest.approx(values["total"], rel=rel)


def test_published_group_one_and_reductions_agree_with_tables_1_and_2():
    for m in published.METHODS:
        assert published.TABLE3_POSITION_M[m][0] == published.TABLE2_POSITION_M[m]["total"]
        assert len(published.TABLE3_POSITION_M[m]) == 7
    pairs = {"north_velocity": (published.TABLE1_VELOCITY_M_S, "north"),
             "velocity": (published.TABLE1_VELOCITY_M_S, "total"),
             "north_position": (published.TABLE2_POSITION_M, "north"),
             "position": (published.TABLE2_POSITION_M, "total")}
    for key, (table, col) in pairs.items():
        ac = abs(table["AC-H-inf-CP"][col])
        for ref, pct in zip(("Kalman-CP", "H-inf-CP"), published.REDUCTION_PERCENT[key]):
            base = abs(table[ref][col])
            assert 100.0 * (base - ac) / base == pytest.approx(pct, abs=0.01)
    for g in range(7):  # the paper: AC-H-inf best in every group, H-inf better than Kalman
        col = [published.TABLE3_POSITION_M[m][g] for m in published.METHODS]
        assert col[2] < col[1] < col[0]


def test_flight_covers_alignment_and_free_flight_of_the_paper():
    """Defaults: the scenario's 234 s alignment and the rest of its 834 s flight (600 s); the
    simulated flight gets one second of margin; explicit durations replace both."""
    sc, align_s, free_s = X.flight_scenario(X.Config(scenario="paper"))
    assert (align_s, free_s) == (published.SETTINGS["align_duration_s"],
                                 published.SETTINGS["free_inertial_duration_s"])
    assert sc["duration_s"] == 835.0
    sc, align_s, free_s = X.flight_scenario(X.Config(scenario="short", align_s=12.0, free_s=8.0))
    assert (align_s, free_s, sc["duration_s"], sc["align_duration_s"]) == (12.0, 8.0, 21.0, 12.0)

"""Kalman, H-infinity and adaptive compensation H-infinity filters against independent oracles:
the information form of the H-infinity Riccati recursion, a textbook Kalman filter written with
explicit inverses, the closed forms of Eqs. 44-52, eigenvalues, and chi-square consistency."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from transfer_alignment.filters import (COUNT_KEYS, AdaptiveHInfFilter, HInfFilter,
                                        KalmanFilter, make_filter)

N, M = 12, 5
inv = np.linalg.inv


def random_spd(rng, n, scale=1.0, cond=10.0):
    """Random symmetric positive definite matrix with eigenvalues in scale * [1, cond]."""
    q = np.linalg.qr(rng.normal(size=(n, n)))[0]
    return scale * q @ np.diag(rng.uniform(1.0, cond, n)) @ q.T


def random_problem(rng, n=N, m=M):
    """A well-conditioned (x, P, H, R, Phi, Q) and a measurement z."""
    P = random_spd(rng, n)
    H = rng.normal(size=(m, n))
    R = random_spd(rng, m, 0.1)
    Phi = np.eye(n) + 0.1 * rng.normal(size=(n, n))
    Q = random_spd(rng, n, 0.01)
    x = rng.normal(size=n)
    z = H @ x + rng.normal(size=m)
    return x, P, H, R, Phi, Q, z


def mixing_system(seed=1):
    """Random stable 12-state system observed through 5 measurements: Phi = 0.97 x a random
    rotation (every direction reaches the measurements), Qd = 0.01 I, R = 0.01 I."""
    rng = np.random.default_rng(seed)
    Phi = 0.97 * np.linalg.qr(rng.normal(size=(N, N)))[0]
    H = rng.normal(size=(M, N)) / math.sqrt(N)
    return Phi, 0.01 * np.eye(N), H, 0.01 * np.eye(M)


def is_pd(A):
    return bool(np.allclose(A, A.T, rtol=0, atol=1e-12 * np.abs(A).max())
                and np.linalg.eigvalsh(A).min() > 0.0)


def textbook_kalman(x, P, z, H, R):
    """Kalman update with explicit inverses and the short covariance form (I - K H) P."""
    K = P @ H.T @ inv(H @ P @ H.T + R)
    return x + K @ (z - H @ x), (np.eye(len(x)) - K @ H) @ P


# --- Eqs. 36-42 --------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", range(6))
def test_hinf_recursion_equals_information_form(seed):
    rng = np.random.default_rng(seed)
    x, P, H, R, Phi, Q, z = random_problem(rng)
    l_w = None if seed % 2 == 0 else rng.uniform(0.5, 2.0, N) * (np.arange(N) != seed)
    L = np.eye(N) if l_w is None else np.diag(l_w)
    info = inv(P) + H.T @ inv(R) @ H
    xi = math.sqrt(2.0 * np.linalg.eigvalsh(L @ inv(info) @ L.T).max())    # (33) holds
    oracle = Phi @ inv(info - xi**-2 * L.T @ L) @ Phi.T + Q
    # the paper's recursion, literally (Eqs. 37-40)
    Ks = P @ H.T @ inv(R + H @ P @ H.T)
    Y = (np.eye(N) - Ks @ H) @ P
    U = Y @ L.T @ inv(-xi**2 * np.eye(N) + L @ Y @ L.T) @ L
    paper = Phi @ P @ Phi.T - Phi @ ((np.eye(N) - U) @ Ks @ H + U) @ P @ Phi.T + Q
    np.testing.assert_allclose(paper, oracle, rtol=1e-9, atol=1e-12)
    f = HInfFilter(x, P, xi=xi, hinf_weighting="identity" if l_w is None else l_w)
    d = f.update(z, H, R)
    f.predict(Phi, Q)
    np.testing.assert_allclose(f.P, oracle, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(f.x, Phi @ (x + Ks @ (z - H @ x)), rtol=1e-10, atol=1e-12)
    assert not d.positivity_failed and d.fallback == ""
    innovation = z - H @ x
    assert d.normalised_innovation_sq == pytest.approx(
        innovation @ inv(H @ P @ H.T + R) @ innovation, rel=1e-10)


def test_initial_std_weighting_is_L_of_inverse_initial_std():
    rng = np.random.default_rng(7)
    x, P, H, R, Phi, Q, z = random_problem(rng)
    P = P @ np.diag([1e-6, 1e-6, 1e-2, 1e-2] + [1e-4] * (N - 4)) @ P     # mixed "units"
    P = 0.5 * (P + P.T)
    L = np.diag(1.0 / np.sqrt(np.diag(P)))
    info = inv(P) + H.T @ inv(R) @ H
    xi = 1.5 * math.sqrt(np.linalg.eigvalsh(L @ inv(info) @ L).max())
    f = HInfFilter(x, P, xi=xi, hinf_weighting="initial_std")
    f.update(z, H, R)
    np.testing.assert_allclose(f.P, inv(info - xi**-2 * L @ L), rtol=1e-7)


def test_hinf_matrix_bounds_kalman_covariance():
    """The H-infinity Riccati matrix dominates the Kalman covariance (Loewner order) for any
    xi sequence: each step adds a positive semidefinite term and the Riccati map is monotone."""
    Phi, Qd, H, R = mixing_system()
    rng = np.random.default_rng(3)
    kf, hf = KalmanFilter(np.zeros(N), np.eye(N)), HInfFilter(np.zeros(N), np.eye(N), xi=2.0)
    af = AdaptiveHInfFilter(np.zeros(N), np.eye(N), xi_min=0.05)
    for _ in range(60):
        z = rng.normal(size=M)
        for f in (kf, hf, af):
            f.predict(Phi, Qd)
            f.update(z, H, R)
        for f in (hf, af):
            assert np.linalg.eigvalsh(f.P - kf.P).min() > -1e-12
    assert af.counts["compensations"] == 0 and hf.counts["positivity_failures"] == 0


# --- the Kalman limit ----------------------------------------------------------------------

def test_hinf_tends_to_kalman_as_xi_grows():
    Phi, Qd, H, R = mixing_system()
    rng = np.random.default_rng(11)
    x0, P0 = rng.normal(size=N), np.eye(N)
    filters = [KalmanFilter(x0, P0), HInfFilter(x0, P0, xi=1e8),
               AdaptiveHInfFilter(x0, P0, xi_min=1e8, xi_max=1e9),
               AdaptiveHInfFilter(x0, P0, zeta=1e30, xi_max=math.inf)]
    x_ref, P_ref = x0.copy(), P0.copy()
    truth = rng.normal(size=N)
    for _ in range(50):
        truth = Phi @ truth + 0.1 * rng.normal(size=N)
        z = H @ truth + 0.1 * rng.normal(size=M)
        x_ref, P_ref = Phi @ x_ref, Phi @ P_ref @ Phi.T + Qd
        x_ref, P_ref = textbook_kalman(x_ref, P_ref, z, H, R)
        for f in filters:
            f.predict(Phi, Qd)
            d = f.update(z, H, R)
            assert not d.positivity_failed and d.fallback == ""
            np.testing.assert_allclose(f.x, x_ref, rtol=0, atol=1e-9)
            np.testing.assert_allclose(f.P, P_ref, rtol=0, atol=1e-9)
    assert filters[2].counts["xi_min_hits"] == 50
    assert filters[3].xi > 1e20


# --- Section 4: compensation ---------------------------------------------------------------

def forced_failure_case(seed=5):
    """Large P (about 100 I) and xi = 0.5: (43) fails for every state not measured.  H selects
    five states with different gains and R is diagonal (as the velocity match of the model), so
    H^T R^-1 H is diagonal and P_z of Eq. 46 exists."""
    rng = np.random.default_rng(seed)
    H = np.zeros((M, N))
    H[np.arange(M), [2, 3, 4, 5, 6]] = rng.uniform(0.5, 2.0, M)
    R = np.diag(rng.uniform(0.05, 0.2, M))
    x = rng.normal(size=N)
    return x, random_spd(rng, N, 100.0, 2.0), H, R, H @ x + rng.normal(size=M)


@pytest.mark.parametrize("order", ["adapt_first", "check_first"])
def test_forced_failure_of_condition_33_triggers_compensation_and_PD(order):
    x, P, H, R, z = forced_failure_case()
    xi, sigma, p = 0.5, 1.0, 2.0
    M_43 = inv(P) + H.T @ inv(R) @ H - xi**-2 * np.eye(N)
    assert np.linalg.eigvalsh(M_43).min() < 0.0                  # (43) really fails
    f = AdaptiveHInfFilter(x, P, xi_min=0.1, xi_max=xi, xi0=xi, sigma=sigma, order=order)
    d = f.update(z, H, R)
    assert d.positivity_failed and d.compensated
    G = np.diag(np.abs(np.diag(M_43)))                           # Eq. 44
    P_z = inv(G + xi**-2 * np.eye(N) - H.T @ inv(R) @ H)         # Eq. 46
    np.testing.assert_allclose(d.P_used, sigma * P_z + xi**-p * P_z, rtol=1e-9)  # Eqs. 47-48
    assert is_pd(d.P_used) and is_pd(f.P)
    assert d.counts["compensations"] == 1 and d.counts["positivity_failures"] == 1
    x_cp = x + d.P_used @ H.T @ inv(H @ d.P_used @ H.T + R) @ (z - H @ x)
    np.testing.assert_allclose(f.x, x_cp, rtol=1e-9, atol=1e-9)
    if order == "adapt_first":
        assert d.xi_bound_active == "max" and d.xi == xi


def test_plain_hinf_drops_the_hinf_term_when_condition_33_fails():
    x, P, H, R, z = forced_failure_case()
    f = HInfFilter(x, P, xi=0.5)
    d = f.update(z, H, R)
    assert d.positivity_failed and not d.compensated and d.fallback == "hinf_term_dropped"
    np.testing.assert_allclose(f.P, textbook_kalman(x, P, z, H, R)[1], rtol=1e-9, atol=1e-9)
    assert is_pd(f.P) and d.counts["fallbacks"] == 1


def test_compensated_matrix_failing_condition_33_drops_the_hinf_term():
    """sigma = 100 makes P_cp ~ 100 P_z, too large for (33) with xi = 0.5."""
    x, P, H, R, z = forced_failure_case()
    f = AdaptiveHInfFilter(x, P, xi_min=0.1, xi_max=0.5, sigma=100.0)
    d = f.update(z, H, R)
    assert d.compensated and d.fallback == "hinf_term_dropped"
    np.testing.assert_allclose(f.P, textbook_kalman(x, d.P_used, z, H, R)[1], rtol=1e-8)
    assert is_pd(f.P)


@pytest.mark.parametrize("seed", range(8))
def test_adaptive_filter_never_produces_a_non_positive_matrix(seed):
    """Random dense H (H^T R^-1 H not diagonal), large P, small xi: whatever path the step
    takes (compensation or a fallback), P stays positive definite and the events are counted."""
    rng = np.random.default_rng(seed)
    x, P, H, R, Phi, Q, z = random_problem(rng)
    f = AdaptiveHInfFilter(x, 100.0 * P, xi_min=0.05, xi_max=0.3, sigma=rng.uniform(0.5, 5.0))
    for _ in range(5):
        d = f.update(z, H, R)
        assert d.positivity_failed == (d.compensated or d.fallback != "")
        assert is_pd(f.P) and is_pd(d.P_used)
        f.predict(Phi, Q)
    c = f.counts
    assert c["positivity_failures"] > 0
    assert c["compensations"] <= c["positivity_failures"] <= c["compensations"] + c["fallbacks"]


def test_non_positive_P_z_falls_back_to_a_kalman_step_with_the_prior():
    """One precise measurement of x1 + x2: M = P^-1 + H^T R^-1 H - xi^-2 I has eigenvalue -4,
    and G + xi^-2 I - H^T R^-1 H (Eq. 46) is indefinite, so P_z does not exist."""
    x, P = np.zeros(2), 100.0 * np.eye(2)
    H, R, z = np.array([[1.0, 1.0]]), np.array([[1e-4]]), np.array([0.3])
    f = AdaptiveHInfFilter(x, P, xi_min=0.1, xi_max=0.5)
    d = f.update(z, H, R)
    assert d.positivity_failed and not d.compensated and d.fallback == "kalman_prior"
    x_kf, P_kf = textbook_kalman(x, P, z, H, R)
    np.testing.assert_allclose(f.x, x_kf, rtol=1e-10)
    np.testing.assert_allclose(f.P, P_kf, rtol=1e-6, atol=1e-9)
    assert d.counts["fallbacks"] == 1 and d.counts["compensations"] == 0


# --- Eqs. 49-52: adaptation of xi ------------------------------------------------------------

def xi_oracle(P, H, R, innovation, zeta, n):
    phi = zeta / (n * innovation @ inv(R) @ innovation)
    return (1.0 + phi) * math.sqrt(np.linalg.eigvalsh(inv(inv(P) + H.T @ inv(R) @ H)).max())


def test_xi_falls_when_innovation_grows_and_rises_when_it_shrinks():
    rng = np.random.default_rng(2)
    x, P, H, R, _, _, _ = random_problem(rng)
    delta = rng.normal(size=M)
    xis = []
    for scale in (0.1, 1.0, 10.0):
        f = AdaptiveHInfFilter(x, P, zeta=50.0, xi_min=1e-6, xi_max=1e6)
        d = f.update(H @ x + scale * delta, H, R)
        assert d.xi_bound_active == "" and not d.positivity_failed
        assert d.xi == pytest.approx(xi_oracle(P, H, R, scale * delta, 50.0, N), rel=1e-10)
        assert d.phi == pytest.approx(50.0 / (N * scale**2 * delta @ inv(R) @ delta), rel=1e-10)
        xis.append(d.xi)
    assert xis[0] > xis[1] > xis[2]


def test_zero_innovation_puts_xi_at_its_upper_bound():
    rng = np.random.default_rng(4)
    x, P, H, R, _, _, _ = random_problem(rng)
    f = AdaptiveHInfFilter(x, P, xi_max=40.0)
    d = f.update(H @ x, H, R)
    assert d.phi == math.inf and d.xi == 40.0 and d.xi_bound_active == "max"
    assert d.counts["xi_max_hits"] == 1


def test_identity_innovation_weight_uses_the_plain_innovation_square():
    rng = np.random.default_rng(6)
    x, P, H, R, _, _, z = random_problem(rng)
    f = AdaptiveHInfFilter(x, P, zeta=3.0, innovation_weight="identity", xi_min=1e-6)
    d = f.update(z, H, R)
    assert d.phi == pytest.approx(3.0 / (N * np.sum((z - H @ x) ** 2)), rel=1e-12)


def test_matrix_innovation_weight_uses_its_quadratic_form():
    rng = np.random.default_rng(7)
    x, P, H, R, _, _, z = random_problem(rng)
    W = np.diag(np.arange(1.0, len(z) + 1.0))
    f = AdaptiveHInfFilter(x, P, zeta=3.0, innovation_weight=W, xi_min=1e-6)
    d = f.update(z, H, R)
    delta = z - H @ x
    assert d.phi == pytest.approx(3.0 / (N * (delta @ W @ delta)), rel=1e-12)


# --- interface -----------------------------------------------------------------------------

def test_two_identical_runs_are_bit_identical():
    def run(name):
        Phi, Qd, H, R = mixing_system()
        rng = np.random.default_rng(9)
        f = make_filter(name, np.zeros(N), 4.0 * np.eye(N))
        out = []
        for _ in range(40):
            f.predict(Phi, Qd)
            d = f.update(rng.normal(size=M), H, R)
            out.append((f.x.copy(), f.P.copy(), d.xi, d.phi, d.normalised_innovation_sq))
        return out
    for name in ("kf", "hinf", "achinf"):
        a, b = run(name), run(name)
        for ra, rb in zip(a, b):
            assert all(np.array_equal(u, v, equal_nan=True) for u, v in zip(ra, rb))


def test_correct_states_returns_the_estimates_and_zeroes_them():
    rng = np.random.default_rng(8)
    x, P, H, R, _, _, z = random_problem(rng)
    f = make_filter("achinf", x, P)
    f.update(z, H, R)
    x_before, P_before = f.x.copy(), f.P.copy()
    mask = np.zeros(N, bool)
    mask[[4, 5, 6]] = True
    fed = f.correct_states(mask)
    np.testing.assert_array_equal(fed[mask], x_before[mask])
    assert not fed[~mask].any() and not f.x[mask].any()
    np.testing.assert_array_equal(f.x[~mask], x_before[~mask])
    np.testing.assert_array_equal(f.P, P_before)
    fed = f.correct_states([0, 1])
    np.testing.assert_array_equal(fed[:2], x_before[:2])
    f.correct_states()
    assert not f.x.any()


def test_reset_restores_initial_conditions_and_counters():
    rng = np.random.default_rng(10)
    x, P, H, R, _, _, z = random_problem(rng)
    f = AdaptiveHInfFilter(x, P, xi0=2.0)
    d = f.update(z, H, R)
    assert d.counts["updates"] == 1 and set(d.counts) == set(COUNT_KEYS)
    f.reset(np.zeros(N), np.eye(N))
    assert f.xi == 2.0 and f.counts["updates"] == 0 and not f.x.any()


def test_kalman_diagnostics_report_infinite_xi():
    rng = np.random.default_rng(12)
    x, P, H, R, _, _, z = random_problem(rng)
    d = make_filter("kf", x, P).update(z, H, R)
    assert d.xi == math.inf and math.isnan(d.phi) and d.fallback == "" and d.xi_bound_active == ""


# --- a 12-state random system with known truth --------------------------------------------

def simulate(kind, runs, steps, seed=100, names=("kf", "hinf", "achinf")):
    """Monte Carlo of the mixing system with truth x ~ N(0, I): per filter, errors (runs, steps,
    n) and NEES (runs, steps).  kind: 'gauss' (the filters' own model), 'outliers' (10 % of
    the measurements get an extra N(0, 1) error, 100 x the nominal variance) or 'model' (the
    true process noise is 10 x the modelled one)."""
    Phi, Qd, H, R = mixing_system()
    err = {k: np.empty((runs, steps, N)) for k in names}
    nees = {k: np.empty((runs, steps)) for k in names}
    q_true = 10.0 if kind == "model" else 1.0
    for r in range(runs):
        rng = np.random.default_rng(seed + r)
        x = rng.normal(size=N)
        filters = {k: make_filter(k, np.zeros(N), np.eye(N)) for k in names}
        for k in range(steps):
            x = Phi @ x + math.sqrt(0.01 * q_true) * rng.normal(size=N)
            v = 0.1 * rng.normal(size=M)
            if kind == "outliers":
                v += (rng.random(M) < 0.1) * rng.normal(size=M)
            z = H @ x + v
            for name, f in filters.items():
                f.predict(Phi, Qd)
                f.update(z, H, R)
                e = x - f.x
                err[name][r, k] = e
                nees[name][r, k] = e @ np.linalg.solve(f.P, e)
    return err, nees


def test_all_filters_converge_and_kalman_is_consistent_on_a_gaussian_random_system():
    err, _ = simulate("gauss", 8, 120)
    for name, e in err.items():
        assert np.all(np.isfinite(e))
        rms_final = math.sqrt(np.mean(e[:, -50:] ** 2))
        assert rms_final < 0.3, (name, rms_final)            # initial error RMS is 1
    runs, steps, burn_in = 30, 120, 30
    _, nees = simulate("gauss", runs, steps, seed=200, names=("kf",))
    anees = nees["kf"][:, burn_in:].mean(axis=0)             # average over runs, per step
    lo, hi = chi2.ppf([0.005, 0.995], N * runs) / runs
    assert np.mean((anees > lo) & (anees < hi)) > 0.9
    assert 0.9 * N < anees.mean() < 1.1 * N


@pytest.mark.parametrize("kind", ["outliers", "model"])
def test_disturbed_random_system(kind):
    """Outside the filters' model the Kalman filter is no longer consistent; the H-infinity
    variants stay finite and converged.  Their relative accuracy is reported, not asserted
    (in this linear system with these disturbances none of them is clearly more accurate)."""
    runs, steps = 12, 120
    err, nees = simulate(kind, runs, steps)
    hi = chi2.ppf(0.995, N * runs * (steps - 30)) / (runs * (steps - 30))
    assert nees["kf"][:, 30:].mean() > hi
    summary = []
    for name, e in err.items():
        assert np.all(np.isfinite(e))
        rms = math.sqrt(np.mean(e[:, -50:] ** 2))
        assert rms < 0.6, (name, rms)
        summary.append(f"{name}: rms {rms:.3f} anees {nees[name][:, 30:].mean():.1f}")
    print(f"\n{kind}: " + "; ".join(summary))


# --- parameter validation ----------------------------------------------------------------

@pytest.mark.parametrize("params, name", [
    ({"zeta": 0.0}, "zeta"), ({"zeta": -1.0}, "zeta"), ({"zeta": math.nan}, "zeta"),
    ({"sigma": 0.0}, "sigma"), ({"sigma": -2.0}, "sigma"),
    ({"xi_min": 0.0}, "xi_min"), ({"xi_min": 5.0, "xi_max": 1.0}, "xi_min"),
    ({"xi_max": -1.0}, "xi_max"), ({"xi0": 1e4}, "xi0"), ({"xi0": 0.0}, "xi0"),
    ({"compensation_exponent": -1.0}, "compensation_exponent"),
    ({"order": "sideways"}, "order"), ({"hinf_weighting": "unit"}, "hinf_weighting"),
    ({"hinf_weighting": np.ones(3)}, "hinf_weighting"),
    ({"hinf_weighting": -np.ones(N)}, "hinf_weighting"),
    ({"innovation_weight": -np.eye(5)}, "innovation_weight"),
    ({"innovation_weight": "R"}, "innovation_weight"),
])
def test_bad_adaptive_parameters_raise_naming_the_parameter(params, name):
    with pytest.raises(ValueError, match=name):
        make_filter("achinf", np.zeros(N), np.eye(N), **params)


@pytest.mark.parametrize("call, name", [
    (lambda: make_filter("hinf", np.zeros(N), np.eye(N), xi=0.0), "xi"),
    (lambda: make_filter("ukf", np.zeros(N), np.eye(N)), "filter"),
    (lambda: make_filter("kf", np.zeros(N), np.eye(N), xi=2.0), "xi"),
    (lambda: make_filter("kf", np.zeros(N), -np.eye(N)), "P0"),
    (lambda: make_filter("kf", np.zeros(N), np.eye(N - 1)), "P0"),
    (lambda: make_filter("kf", np.zeros(N), np.triu(np.ones((N, N)))), "P0"),
    (lambda: make_filter("kf", np.full(N, np.nan), np.eye(N)), "x0"),
])
def test_bad_filter_set_up_raises_naming_the_parameter(call, name):
    with pytest.raises(ValueError, match=name):
        call()


# --- the compiled kernels against the numpy reference ------------------------------------------
def _close(a, b, rel=1e-12):
    """a equals b to ``rel`` of b's largest entry."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return np.abs(a - b).max() <= rel * max(np.abs(b).max(), 1e-300)


@pytest.mark.parametrize("n, m", [(12, 5), (15, 6), (21, 6), (24, 6)])
def test_kernels_agree_with_the_numpy_reference_to_rounding(n, m):
    import reference_filters as ref

    from transfer_alignment.filters import kernels

    rng = np.random.default_rng(n)
    for _ in range(20):
        x, P, H, R, Phi, Q, z = random_problem(rng, n, m)
        d = np.exp(rng.uniform(-4.0, 4.0, n))                  # mixed scales: D P D
        P = d[:, None] * P * d[None, :]
        xp, Pp = kernels.predict(x, P, Phi, Q)
        xr, Pr = ref.predict(x, P, Phi, Q)
        assert _close(xp, xr) and _close(Pp, Pr) and np.array_equal(Pp, Pp.T)
        nu = z - H @ x
        ok, xk, Yk, nis = kernels.kalman(x, P, nu, H, R)
        xr, Yr, nisr = ref.kalman(x, P, nu, H, R)
        assert ok and _close(xk, xr, 1e-11) and _close(Yk, Yr, 1e-11)
        assert nis == pytest.approx(nisr, rel=1e-11) and np.array_equal(Yk, Yk.T)
        lam = np.linalg.eigvalsh(Yr).max()
        for lw in (np.ones(n), rng.uniform(0.0, 2.0, n)):
            lam_w = ref.lambda_max(Yr, lw)
            assert kernels.lambda_max(Yr, lw) == pytest.approx(lam_w, rel=1e-12)
            for xi in (1.5 * math.sqrt(lam_w), 0.9 * math.sqrt(lam_w), math.inf):
                ok, Pk = kernels.hinf_posterior(Yr, xi, lw)
                Pr = ref.hinf_posterior(Yr, xi, lw)
                assert ok == (Pr is not None)
                assert _close(Pk, Pr if ok else Yr, 1e-11) and np.array_equal(Pk, Pk.T)
        assert lam > 0.0
    # A double and a nearly double largest eigenvalue (Newton's slowest case), and L = 0.
    q = np.linalg.qr(rng.normal(size=(n, n)))[0]
    for top in (5.0, 5.0 * (1.0 + 1e-9)):
        ev = np.r_[rng.uniform(0.0, 1.0, n - 2), 5.0, top]
        Y = q @ np.diag(ev) @ q.T
        assert kernels.lambda_max(Y, np.ones(n)) == pytest.approx(
            ref.lambda_max(Y, np.ones(n)), rel=1e-12)
    assert kernels.lambda_max(Y, np.zeros(n)) == 0.0
    # S not positive definite: the kernel says so.
    x, P, H, R, _, _, z = random_problem(rng, n, m)
    assert not kernels.kalman(x, P, z - H @ x, H, -(H @ P @ H.T) - R)[0]
    assert not kernels.kalman(x, P, z - H @ x, H, np.full((m, m), np.nan))[0]


@pytest.mark.parametrize("name, params", [("kf", {}), ("hinf", {"xi": 3.0}), ("achinf", {}),
                                          ("achinf", {"hinf_weighting": "initial_std",
                                                      "order": "check_first"})])
def test_filters_on_the_kernels_follow_the_numpy_reference_over_a_run(name, params,
                                                                      monkeypatch):
    """300 steps of the mixing system: states, matrices and diagnostics the same to rounding."""
    import reference_filters as ref

    Phi, Qd, H, R = mixing_system(3)
    rng = np.random.default_rng(5)
    zs = rng.normal(size=(300, M))

    def run():
        f = make_filter(name, np.zeros(N), np.eye(N), **params)
        diags = []
        for z in zs:
            f.predict(Phi, Qd)
            diags.append(f.update(z, H, R))
        return f, diags

    f, diags = run()
    ref.use_reference(monkeypatch)
    f_ref, diags_ref = run()
    assert _close(f.x, f_ref.x, 1e-9) and _close(f.P, f_ref.P, 1e-9)
    for d, r in zip(diags, diags_ref):
        assert d.counts == r.counts and d.fallback == r.fallback
        assert d.xi == pytest.approx(r.xi, rel=1e-9)
        assert d.normalised_innovation_sq == pytest.approx(r.normalised_innovation_sq, rel=1e-9)


@pytest.mark.parametrize("params", [
    {}, {"innovation_weight": "identity"}, {"innovation_weight": "innovation"},
    {"innovation_weight": np.diag(np.linspace(1.0, 3.0, M))},
    {"hinf_weighting": "initial_std", "noise_adaptation": "sage_husa"},
    {"xi_min": 5.0, "xi_max": 20.0}, {"xi_min": 1e-3, "xi_max": 0.6},
    {"zeta": 1e-4, "xi_max": 2.0, "sigma": 0.5}])
def test_fused_adaptive_step_equals_the_step_by_step_update(params, monkeypatch):
    """AdaptiveHInfFilter 'adapt_first' in one compiled call (kernels.adaptive_step) against
    its steps one by one (the call made to decline) over 200 steps with zero innovations and
    bursts, xi held at its bounds and (43) failing in some: the same to rounding; the fused
    call did the work where (43) held."""
    from transfer_alignment.filters import kernels

    Phi, Qd, H, R = mixing_system(7)
    rng = np.random.default_rng(2)
    zs = rng.normal(size=(200, M)) * np.where(np.arange(200) % 40 < 5, 30.0, 0.1)[:, None]
    zs[17] = 0.0
    fused = kernels.adaptive_step

    def run(step):
        monkeypatch.setattr(kernels, "adaptive_step", step)
        f = AdaptiveHInfFilter(np.zeros(N), np.eye(N), **params)
        out = []
        for z in zs:
            f.predict(Phi, Qd)
            out.append((f.update(z if z.any() else H @ f.x, H, R), f.x.copy(), f.P.copy()))
        return out

    taken = []

    def counted(*args):
        r = fused(*args)
        taken.append(r[0] == 2)
        return r

    one = run(counted)
    steps = run(lambda x, P, *a: (3, x, P, math.nan, math.nan, math.nan, 0, P))
    assert sum(taken) > 100
    for (d, x, P), (e, x_ref, P_ref) in zip(one, steps):
        assert _close(x, x_ref, 1e-9) and _close(P, P_ref, 1e-9)
        assert d.counts == e.counts and d.fallback == e.fallback
        assert d.xi_bound_active == e.xi_bound_active
        assert d.xi == pytest.approx(e.xi, rel=1e-9) and (d.phi == e.phi or d.phi
                                                          == pytest.approx(e.phi, rel=1e-9))
        assert d.normalised_innovation_sq == pytest.approx(e.normalised_innovation_sq,
                                                           rel=1e-9, abs=1e-12)
        assert _close(d.innovation, e.innovation, 1e-9) and d.P_used is not None
    counts = one[-1][0].counts
    if params.get("xi_max") == 2.0:
        assert counts["positivity_failures"] > 0
    assert counts["xi_min_hits"] + counts["xi_max_hits"] > 0


def test_covariance_health_test_reads_finiteness_sign_and_symmetry():
    """align/health.covariance_fault on the compiled summary: the same verdicts as numpy's."""
    from transfer_alignment.align.health import covariance_fault

    rng = np.random.default_rng(9)
    x, P = rng.normal(size=15), random_spd(rng, 15)
    assert covariance_fault(x, P, 1e-6) is None
    bad_x = x.copy()
    bad_x[3] = np.inf
    assert covariance_fault(bad_x, P, 1e-6)[0] == "filter_failures_non_finite"
    bad = P.copy()
    bad[2, 7] = np.nan
    assert covariance_fault(x, bad, 1e-6)[0] == "filter_failures_non_finite"
    bad = P.copy()
    bad[4, 4], bad[9, 9] = -1e-3, -2e-3
    key, reason = covariance_fault(x, bad, 1e-6)
    assert key == "filter_failures_not_positive" and "state 9" in reason
    bad = P.copy()
    bad[1, 5] += 3e-6 * np.diag(P).max()
    assert covariance_fault(x, bad, 1e-6)[0] == "filter_failures_asymmetric"
    assert covariance_fault(x, bad, 1e-5) is None
    assert covariance_fault(x[:, None][:, 0], np.asfortranarray(P), 1e-6) is None


def test_innovation_statistics_are_the_innovation_covariance_and_its_quadratic_form():
    """align/health.innovation_statistics on the compiled kernel: S = H P H^T + R and
    nu^T S^-1 nu as numpy gives them; numpy's solve where S is not positive definite."""
    from types import SimpleNamespace

    from transfer_alignment.align.health import innovation_statistics

    rng = np.random.default_rng(4)
    for n, m in ((12, 5), (21, 6), (25, 6)):
        P, R, H = random_spd(rng, n), random_spd(rng, m, 0.1), rng.normal(size=(m, n))
        d = SimpleNamespace(innovation=rng.normal(size=m), P_used=P,
                            normalised_innovation_sq=-1.0)
        S, nis = innovation_statistics(d, H, R, True)
        S_ref = H @ P @ H.T + R
        assert _close(S, S_ref, 1e-12) and np.array_equal(S - R, (S - R).T)
        assert nis == pytest.approx(d.innovation @ np.linalg.solve(S_ref, d.innovation),
                                    rel=1e-10)
        assert innovation_statistics(d, H, R, False)[1] == -1.0     # the filter's own
    R = -2.0 * np.diag(np.diag(H @ P @ H.T))       # S indefinite: the solve's answer
    S, nis = innovation_statistics(d, H, R, True)
    assert nis == pytest.approx(float(d.innovation @ np.linalg.solve(S, d.innovation)),
                                rel=1e-12)


def test_kernels_agree_with_the_reference_on_a_simulated_flights_epochs(monkeypatch):
    """Every predict and update of the default bank (full15 and full21, the adaptive filter)
    over the first 20 s of the short flight, redone by the numpy reference from the same
    inputs: the same to rounding, step by step."""
    import reference_filters as ref

    from transfer_alignment.align import params as P
    from transfer_alignment.align.aligner import Aligner
    from transfer_alignment.eval.run import flight_events, installation_params
    from transfer_alignment.filters import base, kernels
    from transfer_alignment.sim import simulate

    steps = []
    predict, update = base.Filter.predict, AdaptiveHInfFilter.update

    def recorded_predict(f, Phi, Qd):
        x, P_ = f.x.copy(), f.P.copy()
        predict(f, Phi, Qd)
        steps.append(("predict", (x, P_, Phi.copy(), Qd.copy()), (f.x, f.P)))

    def recorded_update(f, z, H, R):
        x, P_ = f.x.copy(), f.P.copy()
        d = update(f, z, H, R)
        steps.append(("update", (x, P_, z.copy(), H.copy(), R.copy(), f.l_weights), d))
        return d

    monkeypatch.setattr(base.Filter, "predict", recorded_predict)
    monkeypatch.setattr(AdaptiveHInfFilter, "update", recorded_update)
    flight = simulate("short")
    params = P.validate({**P.defaults(), **installation_params(flight.truth)})
    assert params["model"] == "auto" and params["filter"] == "achinf"
    Aligner(params).run([e for e in flight_events(flight) if e[1].t < 20.0])
    kinds = [k for k, _, _ in steps]
    assert kinds.count("update") >= 300 and kinds.count("predict") >= 300
    for kind, args, result in steps:
        if kind == "predict":
            x_ref, P_ref = ref.predict(*args)
            assert _close(result[0], x_ref) and _close(result[1], P_ref)
            continue
        x, P_, z, H, R, lw = args
        nu = z - H @ x
        x_k, Y_k, nis_k = ref.kalman(x, P_, nu, H, R)
        ok, x_c, Y_c, nis_c = kernels.kalman(x, P_, nu, H, R)
        assert ok and _close(x_c, x_k, 1e-11) and _close(Y_c, Y_k, 1e-11)
        assert nis_c == pytest.approx(nis_k, rel=1e-11)
        assert result.normalised_innovation_sq == pytest.approx(nis_k, rel=1e-11)
        w = np.ones(len(x)) if lw is None else lw
        assert kernels.lambda_max(Y_k, w) == pytest.approx(ref.lambda_max(Y_k, w), rel=1e-12)
        if not result.positivity_failed:
            ok, P_c = kernels.hinf_posterior(Y_k, result.xi, w)
            assert ok and _close(P_c, ref.hinf_posterior(Y_k, result.xi, w), 1e-11)

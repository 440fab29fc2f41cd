"""The adaptive filter's extensions against independent oracles: the Sage-Husa noise estimate
(known R on synthetic data, the long-run variance of correlated noise by batch means, bounds and
positive definiteness under outliers), the normalised-innovation reading of Eq. 52 (explicit
inverses), the information form and the Kalman limit with the adapted R."""
from __future__ import annotations

import math

import numpy as np
import pytest

from transfer_alignment.filters import AdaptiveHInfFilter, KalmanFilter, make_filter
from transfer_alignment.filters.noise_adaptation import RHO_MAX, SageHusaR

inv = np.linalg.inv
N, M = 6, 3


def random_spd(rng, n, scale=1.0, cond=10.0):
    q = np.linalg.qr(rng.normal(size=(n, n)))[0]
    return scale * q @ np.diag(rng.uniform(1.0, cond, n)) @ q.T


def observed_system(seed=3):
    """A 6-state random walk observed through 3 measurements (observable: H has full column
    rank over two steps of a rotation)."""
    rng = np.random.default_rng(seed)
    Phi = np.linalg.qr(rng.normal(size=(N, N)))[0]
    H = rng.normal(size=(M, N))
    return rng, Phi, 1e-4 * np.eye(N), H


def run_on_true_noise(R_true, R_nominal, steps, **kw):
    """The adaptive filter (xi -> inf, Sage-Husa) on simulated truth with noise R_true while
    told R_nominal; returns the filter."""
    rng, Phi, Qd, H = observed_system()
    f = AdaptiveHInfFilter(np.zeros(N), np.eye(N), zeta=1e30, xi_max=math.inf,
                           noise_adaptation="sage_husa", **kw)
    x = rng.normal(size=N)
    cR = np.linalg.cholesky(R_true)
    for _ in range(steps):
        x = Phi @ x + rng.multivariate_normal(np.zeros(N), Qd)
        f.predict(Phi, Qd)
        f.update(H @ x + cR @ rng.normal(size=M), H, R_nominal)
    return f


def test_sage_husa_finds_a_known_noise_variance():
    R_true = np.diag([0.04, 0.25, 1.0])
    f = run_on_true_noise(R_true, 0.01 * np.eye(M), 8000, noise_memory=600.0)
    assert np.diag(f.R) == pytest.approx(np.diag(R_true), rel=0.1)
    assert np.all(f.R - np.diag(np.diag(f.R)) == 0.0)        # the nominal off-diagonal (0)


def test_sage_husa_stays_at_the_floor_when_the_noise_is_smaller_than_nominal():
    f = run_on_true_noise(0.01 * np.eye(M), 0.09 * np.eye(M), 1000)
    assert np.array_equal(f.R, 0.09 * np.eye(M))


def test_without_colour_the_estimate_of_white_noise_is_its_variance_with_colour_near_it():
    R_true = np.diag([0.04, 0.25, 1.0])
    for colour, tol in ((False, 0.1), (True, 0.2)):
        f = run_on_true_noise(R_true, 0.01 * np.eye(M), 8000, noise_memory=600.0,
                              noise_colour=colour)
        assert np.diag(f.R) == pytest.approx(np.diag(R_true), rel=tol)


def test_coloured_noise_gives_its_long_run_variance_batch_means_oracle():
    rng = np.random.default_rng(8)
    rho, n = 0.7, 200_000
    e = np.empty(n)
    e[0] = rng.normal()
    w = rng.normal(size=n) * math.sqrt(1 - rho ** 2)
    for k in range(1, n):
        e[k] = rho * e[k - 1] + w[k]
    # oracle: variance of means of batches of 500 samples times the batch length
    long_run = e.reshape(-1, 500).mean(axis=1).var() * 500
    est = SageHusaR(memory=50_000.0, gate=1e3, ceiling=1e6, colour=True)
    R0, zero = np.array([[1e-6]]), np.zeros((1, 1))
    for v in e:
        R = est.adapt(np.array([v]), zero, R0)
    assert R[0, 0] == pytest.approx(long_run, rel=0.1)
    assert long_run == pytest.approx((1 + rho) / (1 - rho), rel=0.1)


def test_outliers_keep_the_noise_estimate_bounded_and_positive_definite():
    rng = np.random.default_rng(5)
    R0 = random_spd(rng, M, 0.01)
    R0 = 0.5 * (R0 + R0.T)
    est = SageHusaR(memory=20.0, gate=5.0, ceiling=100.0, colour=True)
    HPHt = random_spd(rng, M, 0.001)
    diag_prev = None
    for k in range(400):
        delta = rng.normal(size=M) * 0.1
        if k % 7 == 0:
            delta[k % M] = 1e8 * (-1) ** k                  # wild outliers
        R = est.adapt(delta, HPHt, R0)
        assert np.all(np.isfinite(R)) and np.array_equal(R, R.T)
        assert np.linalg.eigvalsh(R - R0).min() >= -1e-15    # floor: R >= R0
        assert np.linalg.eigvalsh(R).min() > 0.0
        d = np.diag(R) - np.diag(R0)
        assert np.all(d <= 100.0 * (1 + RHO_MAX) / (1 - RHO_MAX) * np.diag(R0))
        if diag_prev is not None and k > 10:
            # one gated sample moves the variance by at most d_k g^2 (HPH^T + R) (rho aside)
            assert np.all(est.r <= r_prev + 25.0 * (np.diag(HPHt) + np.maximum(
                r_prev, np.diag(R0))) * 2.0 / 20.0)
        diag_prev, r_prev = np.diag(R), est.r.copy()


def test_one_outlier_moves_a_gated_estimate_far_less_than_an_ungated_one():
    R0 = np.eye(2)
    zero = np.zeros((2, 2))
    gated, open_ = SageHusaR(memory=50.0, gate=3.0), SageHusaR(memory=50.0, gate=1e6)
    rng = np.random.default_rng(1)
    for _ in range(200):
        d = rng.normal(size=2)
        gated.adapt(d, zero, R0)
        open_.adapt(d, zero, R0)
    bad = np.array([1e3, 0.0])
    assert gated.adapt(bad, zero, R0)[0, 0] < 2.0
    assert open_.adapt(bad, zero, R0)[0, 0] > 1e3


@pytest.mark.parametrize("colour", [False, True])
def test_the_compiled_estimate_follows_the_numpy_reference_to_rounding(colour):
    """300 updates with outliers beyond the gate, a zero innovation and a wide ceiling: R_hat
    and the estimator's state as the numpy implementation gives them (test/
    reference_filters.py), update by update."""
    from types import SimpleNamespace

    import reference_filters as ref

    rng = np.random.default_rng(12)
    R0 = random_spd(rng, M, 0.01)
    est = SageHusaR(memory=20.0, gate=3.0, ceiling=30.0, colour=colour)
    oracle = SimpleNamespace(k=0, r=None, c0=None, c1=None, e_prev=None, memory=20.0,
                             gate=3.0, ceiling=30.0, colour=colour)
    adapted = 0
    for k in range(300):
        delta = rng.normal(size=M) * (0.3 if k % 50 < 25 else 0.05)
        if k % 11 == 0:
            delta[k % M] = 40.0 * (-1) ** k
        if k == 7:
            delta[1] = 0.0
        HPHt = random_spd(rng, M, 0.001)
        R = est.adapt(delta, HPHt, R0)
        R_ref = ref.sage_husa(oracle, delta, HPHt, R0)
        assert R == pytest.approx(R_ref, rel=1e-12, abs=1e-18)
        adapted += np.any(np.diag(R) > np.diag(R0))
        assert est.r == pytest.approx(oracle.r, rel=1e-12, abs=1e-18)
        assert est.c0 == pytest.approx(oracle.c0, rel=1e-12, abs=1e-18)
        assert (est.c1 is None) == (oracle.c1 is None)
        if est.c1 is not None:
            assert est.c1 == pytest.approx(oracle.c1, rel=1e-12, abs=1e-18)
    assert adapted > 30                                         # R_hat above the floor
    bad = np.array([np.nan, 0.1, 0.1])                         # nan propagates as in numpy
    assert np.isnan(est.adapt(bad, HPHt, R0)[0, 0]) and np.isnan(
        ref.sage_husa(oracle, bad, HPHt, R0)[0, 0])


def test_the_noise_estimate_refuses_a_changing_measurement_size_and_bad_constants():
    est = SageHusaR()
    est.adapt(np.zeros(2), np.zeros((2, 2)), np.eye(2))
    with pytest.raises(ValueError, match="measurement size"):
        est.adapt(np.zeros(3), np.zeros((3, 3)), np.eye(3))
    for kw, name in (({"memory": 0.0}, "noise_memory"), ({"gate": -1.0}, "noise_gate"),
                     ({"ceiling": 0.5}, "noise_ceiling")):
        with pytest.raises(ValueError, match=name):
            SageHusaR(**kw)
    with pytest.raises(ValueError, match="noise_adaptation"):
        make_filter("achinf", np.zeros(2), np.eye(2), noise_adaptation="vb")


# --- the filter with the adapted R ------------------------------------------------------------

def test_adaptive_filter_with_noise_adaptation_equals_information_form_with_its_R():
    rng, Phi, Qd, H = observed_system(11)
    P0 = random_spd(rng, N)
    f = AdaptiveHInfFilter(np.zeros(N), P0, zeta=5.0, xi_min=1e-9, xi_max=1e9,
                           innovation_weight="innovation", noise_adaptation="sage_husa",
                           noise_memory=10.0, noise_colour=True)
    R0 = 0.01 * np.eye(M)
    for _ in range(30):
        f.predict(Phi, Qd)
        x, P = f.x.copy(), f.P.copy()
        d = f.update(rng.normal(size=M), H, R0)
        Rh = f.R
        assert not d.positivity_failed
        Pi = inv(inv(P) + H.T @ inv(Rh) @ H)
        assert f.P == pytest.approx(inv(inv(P) + H.T @ inv(Rh) @ H - np.eye(N) / d.xi ** 2),
                                    rel=1e-7, abs=1e-12)
        K = P @ H.T @ inv(H @ P @ H.T + Rh)
        assert f.x == pytest.approx(x + K @ d.innovation, rel=1e-9, abs=1e-12)
        S = H @ P @ H.T + Rh
        nis = d.innovation @ inv(S) @ d.innovation
        phi = 5.0 / (N * nis)
        assert d.phi == pytest.approx(phi, rel=1e-9)
        assert d.xi == pytest.approx((1 + phi) * math.sqrt(np.linalg.eigvalsh(Pi).max()),
                                     rel=1e-9)


def test_xi_to_infinity_with_noise_adaptation_is_the_kalman_filter_fed_the_same_R():
    rng, Phi, Qd, H = observed_system(4)
    f = AdaptiveHInfFilter(np.zeros(N), np.eye(N), zeta=1e30, xi_max=math.inf,
                           noise_adaptation="sage_husa", noise_memory=5.0)
    k = KalmanFilter(np.zeros(N), np.eye(N))
    for _ in range(50):
        z = 0.3 * rng.normal(size=M)
        f.predict(Phi, Qd)
        k.predict(Phi, Qd)
        f.update(z, H, 0.01 * np.eye(M))
        k.update(z, H, f.R)
        assert f.x == pytest.approx(k.x, rel=1e-10, abs=1e-13)
        assert f.P == pytest.approx(k.P, rel=1e-10, abs=1e-13)
    assert f.R[0, 0] > 0.02                      # it did adapt (noise 0.09 against 0.01)


def test_xi_falls_when_the_normalised_innovation_grows_up_to_the_gate():
    rng, _, _, H = observed_system(6)
    P, R = random_spd(rng, N), 0.1 * np.eye(M)
    delta = rng.normal(size=M)
    nis1 = delta @ inv(H @ P @ H.T + R) @ delta
    cap = 5.0 ** 2 * M                           # noise_gate 5, M measurements
    xis, below = [], []
    for scale in (0.1, 1.0, 10.0, 100.0, 1000.0):
        f = AdaptiveHInfFilter(np.zeros(N), P, zeta=50.0, xi_min=1e-9, xi_max=1e9,
                               innovation_weight="innovation", noise_gate=5.0)
        d = f.update(scale * delta, H, R)
        nis = scale ** 2 * nis1
        assert d.normalised_innovation_sq == pytest.approx(nis, rel=1e-10)
        assert d.phi == pytest.approx(50.0 / (N * min(nis, cap)), rel=1e-10)
        xis.append(d.xi)
        below.append(nis < cap)
    # Smaller with every larger innovation below the gate, then held: a fault does not take
    # xi to the edge of condition (33).
    assert below[:2] == [True, True] and below[-2:] == [False, False]
    k = below.index(False)
    assert all(a > b for a, b in zip(xis[:k], xis[1:k + 1]))
    assert xis[k] == pytest.approx(xis[-1], rel=1e-12)
    assert xis[0] / xis[-1] > 10.0

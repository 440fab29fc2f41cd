"""model auto (align/bank.py): the weights' arithmetic against closed forms, and on simulated
flights with a 1 deg mounting unknown to the aligner: the rigid model wins a rigid flight and
then gives what it gives alone, the flexure model wins a flight with wing flexure; the weights
reach align-bag's output bag and the live node's topic."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from transfer_alignment.align import bank
from transfer_alignment.align import params as P
from transfer_alignment.align.aligner import Aligner
from transfer_alignment.align.types import AlignmentState
from transfer_alignment.eval.run import flight_events, installation_params
from transfer_alignment.sim import load_scenario, simulate

DEG = math.pi / 180.0
ARCMIN = DEG / 60.0
DEG_H = DEG / 3600.0
#: A 1 deg mounting per axis, unknown to the aligner (mounting_rpy_deg left at zero).
MOUNT_DEG = [1.0, -1.0, 1.0]


def test_weights_sum_to_one_stay_above_the_floor_and_are_bayes_without_it():
    rng = np.random.default_rng(4)
    w = np.full(3, 1 / 3)
    for _ in range(200):
        w = bank.update_weights(w, rng.normal(0.0, 300.0, 3))
        assert abs(w.sum() - 1.0) < 1e-12 and (w >= bank.WEIGHT_FLOOR - 1e-15).all()
    # floor 0: Bayes' rule, posterior proportional to prior times likelihood.
    prior, lik = np.array([0.2, 0.5, 0.3]), np.array([1e-3, 2e-4, 5e-3])
    post = bank.update_weights(prior, np.log(lik), floor=0.0)
    np.testing.assert_allclose(post, prior * lik / (prior * lik).sum(), rtol=1e-12)
    # A candidate at the floor comes back when its likelihood is the better one.
    w = np.array([1 - bank.WEIGHT_FLOOR, bank.WEIGHT_FLOOR])
    for _ in range(20):
        w = bank.update_weights(w, np.array([-5.0, 0.0]))
    assert w[1] > 0.99


def test_log_likelihood_is_the_gaussian_density():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(5, 5))
    S = A @ A.T + 0.1 * np.eye(5)
    nu = rng.normal(size=5)
    assert bank.gaussian_log_lik(nu, S) == pytest.approx(
        multivariate_normal(np.zeros(5), S).logpdf(nu), rel=1e-12)


def test_blend_is_the_mixture_mean_and_variance_and_never_below_the_smallest_std():
    w = np.array([0.25, 0.75])
    x, s = bank.blend(w, [[1.0, 0.0], [3.0, 0.0]], [[1.0, 2.0], [2.0, 1.0]])
    np.testing.assert_allclose(x, [2.5, 0.0])
    # Mixture variance: sum w (s^2 + x^2) - mean^2.
    np.testing.assert_allclose(s ** 2, [0.25 * 2 + 0.75 * 13 - 2.5 ** 2, 0.25 * 4 + 0.75 * 1])
    rng = np.random.default_rng(2)
    for _ in range(100):
        w = rng.dirichlet([1, 1, 1])
        stds = rng.uniform(0.1, 2, (3, 4))
        _, s = bank.blend(w, rng.normal(size=(3, 4)), stds)
        assert (s >= stds.min(axis=0) - 1e-12).all()


def test_candidate_parameters_and_their_checks():
    p = P.validate({"model": "auto", "bank_models": "full15, full21"})
    cands = bank.candidate_params(p)
    assert list(cands) == ["full15", "full21"]
    assert all(c == {**p, "model": name} for name, c in cands.items())
    assert P.param("model").default == "auto"
    for bad in ("full15", "full15,full15", "full15,auto", "full15,nope"):
        with pytest.raises(P.ParameterError, match="bank_models"):
            P.validate({"model": "auto", "bank_models": bad})
    with pytest.raises(P.ParameterError, match="estimate_delay"):
        P.validate({"model": "auto", "estimate_delay": True})


def _flight(flexure: bool):
    """The short flight with MOUNT_DEG; with ``flexure`` the scenario's wing flexure and no
    other effect of the complex environment."""
    sc = {"extends": "short", "mounting_rpy_deg": MOUNT_DEG}
    if flexure:
        still = {"gyro_markov_sigma_deg_h": 0.0, "gyro_scale_ppm": 0.0, "accel_scale_ppm": 0.0}
        sc["complex"] = {"enabled": True, "master": still, "slave": still,
                         "vibration": {"rate_per_s": 0.0}, "master_latency_s": 0.0}
    return simulate(load_scenario(sc), seed=3)


def _align(flight, model: str) -> list:
    p = {**installation_params(flight.truth), "mounting_rpy_deg": [0.0, 0.0, 0.0],
         "model": model}
    return Aligner(p).run(flight_events(flight))


def _aligning(outs):
    return [o for o in outs if o.state in (AlignmentState.ALIGNING, AlignmentState.ALIGNED)]


@pytest.fixture(scope="module")
def rigid():
    f = _flight(False)
    return f, {m: _aligning(_align(f, m)) for m in ("auto", "full15", "full21")}


def test_rigid_flight_goes_to_full15_and_gives_what_full15_gives_alone(rigid):
    flight, runs = rigid
    auto, alone = runs["auto"][-1], runs["full15"][-1]
    w = auto.model_weights
    assert list(w) == ["full15", "full21"] and w["full15"] > 0.99
    assert all(abs(sum(o.model_weights.values()) - 1) < 1e-12 for o in runs["auto"])
    np.testing.assert_allclose(auto.phi_enu, alone.phi_enu, rtol=0, atol=0.02 * ARCMIN)
    np.testing.assert_allclose(auto.gyro_bias_flu, alone.gyro_bias_flu, rtol=0,
                               atol=0.02 * DEG_H)
    np.testing.assert_allclose(auto.extra["mounting_rad_flu"][0],
                               alone.extra["mounting_rad_flu"][0], rtol=0, atol=0.02 * ARCMIN)
    # The mounting is found (to the arcminute) by both.
    np.testing.assert_allclose(alone.extra["mounting_rad_flu"][0],
                               np.radians(MOUNT_DEG), rtol=0, atol=2 * ARCMIN)
    assert (auto.nav.q_flu_enu == alone.nav.q_flu_enu).all()


def test_blended_std_is_never_below_the_smallest_candidates(rigid):
    _, runs = rigid
    assert [o.t for o in runs["auto"]] == [o.t for o in runs["full15"]] == \
        [o.t for o in runs["full21"]]
    for a, b, c in zip(runs["auto"], runs["full15"], runs["full21"]):
        for field in ("phi_std", "gyro_bias_std_flu", "accel_bias_std_flu"):
            low = np.minimum(getattr(b, field), getattr(c, field))
            assert (getattr(a, field) >= low * (1 - 1e-9)).all(), (a.t, field)


def test_flexure_flight_goes_to_full21_and_aligned_reads_the_blended_stds():
    flight = _flight(True)
    p = {**installation_params(flight.truth), "mounting_rpy_deg": [0.0, 0.0, 0.0],
         "model": "auto"}
    aligner = Aligner(p)
    outs = aligner.run(flight_events(flight))
    assert _aligning(outs)[-1].model_weights["full21"] > 0.99
    # What the state machine reads (std_si) is the blend, not the best candidate's own.
    bank_loop = aligner.loop
    sd = bank_loop.std_si()
    np.testing.assert_array_equal(sd[bank_loop.layout.attitude], outs[-1].phi_std)
    assert (sd[bank_loop.layout.attitude] > bank_loop.best.std_si()[bank_loop.layout.attitude]
            ).all()


def test_align_bag_writes_the_weights_topic(tmp_path):
    from test_bag_roundtrip import read_back
    from transfer_alignment.bag import align, make

    scenario = {"extends": "short", "duration_s": 12.0, "align_duration_s": 10.0}
    bag, _, _ = make.make_bag(scenario, 5, tmp_path / "flight", start_time_s=0.0)
    params, node, _ = align.load_parameters(str(bag / make.PARAMS_FILE), {"model": "auto"})
    result = align.align_bag(bag, tmp_path / "out", params, node)
    weights = read_back(tmp_path / "out")["/alignment/model_weights"]
    withw = [o for o in result.outputs if o.model_weights]
    assert len(weights) == len(withw) > 50
    for (_, msg), out in zip(weights, withw):
        assert msg.layout.dim[0].label == "full15,full21"
        assert list(msg.data) == list(out.model_weights.values())
    status = read_back(tmp_path / "out")["/alignment/status"][-1][1]
    keys = {kv.key for kv in status.values}
    assert {"model_weight_full15", "model_weight_full21"} <= keys


def test_live_node_publishes_the_weights(ros_context, make_node):
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64MultiArray
    from test_ros_nodes import _feed, _spin_until, flight_messages, sim_source

    from transfer_alignment.ros.alignment_node import AlignmentNode
    from transfer_alignment.ros.sources import MASTER, flight_geometry_params

    args = ["--ros-args", "-r", "__ns:=/bank_test", "-p", "model:=auto"]
    for key, value in flight_geometry_params(sim_source(MASTER).flight.truth).items():
        args += ["-p", f"{key}:={value}"]
    node = AlignmentNode(context=ros_context, cli_args=args)
    listener = make_node("bank_listener", namespace="/bank_test")
    got = []
    listener.create_subscription(Float64MultiArray, "alignment/model_weights", got.append, 100)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    executor.add_node(listener)
    try:
        assert _spin_until(executor, lambda: node.count_subscribers("alignment/model_weights")
                           >= 1, 5.0)
        _feed(node, flight_messages(2.0))
        n = node.outputs_published
        assert n > 5
        assert _spin_until(executor, lambda: len(got) >= n, 5.0)
        assert got[-1].layout.dim[0].label == "full15,full21"
        assert abs(sum(got[-1].data) - 1.0) < 1e-12
    finally:
        executor.shutdown()
        node.destroy_node()


def test_free_inertial_bank_keeps_its_blend_and_it_is_the_recomputed_one():
    """Once every candidate is free-inertial the bank keeps its blended estimates across the
    epochs (ModelBank._blended): at every later epoch they equal a recomputation from the
    candidates, and a restore drops them."""
    flight = _flight(False)
    p = {**installation_params(flight.truth), "mounting_rpy_deg": [0.0, 0.0, 0.0],
         "model": "auto", "align_duration_s": 20.0}
    al = Aligner(p)
    checked = 0
    for kind, sample in flight_events(flight):
        outs = getattr(al, "add_" + kind)(sample)
        if not outs or al.loop is None:
            continue
        if not al.loop.free_inertial:
            assert not al.loop._cache_frozen      # formed again at every aligning epoch
            continue
        loop = al.loop
        kept = loop._blended()
        assert loop._cache_frozen
        loop._forget()
        fields, sd = loop._blended()
        assert sd.tobytes() == kept[1].tobytes()
        for name in ("phi_enu", "phi_std", "gyro_bias_flu", "accel_bias_std_flu"):
            assert fields[name].tobytes() == kept[0][name].tobytes()
        assert loop._blended()[1] is sd           # kept again
        checked += 1
        if checked == 50:
            break
    assert checked == 50
    loop.restore_healthy()
    assert loop._cache is None and not loop._cache_frozen


def test_the_blend_laid_end_to_end_is_each_quantitys_own_blend():
    """ModelBank._blend blends every quantity in one call: each field (and each common extra
    state) has the bits of bank.blend of that quantity alone, the others the best's."""
    flight = _flight(True)
    p = {**installation_params(flight.truth), "mounting_rpy_deg": [0.0, 0.0, 0.0],
         "model": "auto", "bank_models": "full15,full21,mount15,flex21"}
    al = Aligner(p)
    checked = 0
    for kind, sample in flight_events(flight):
        if not getattr(al, "add_" + kind)(sample) or al.loop is None:
            continue
        b = al.loop
        ests = [lp.estimates(lp.std_si()) for lp in b.loops]
        fields, _ = b._blend(ests)
        for v, s in bank._PAIRS:
            x, sd = bank.blend(b.weights, [e[v] for e in ests], [e[s] for e in ests])
            assert fields[v].tobytes() == x.tobytes() and fields[s].tobytes() == sd.tobytes()
        assert set(fields["extra"]) == set(ests[b._best]["extra"])
        for k, (value, std) in fields["extra"].items():
            if all(k in e["extra"] for e in ests):
                x, sd = bank.blend(b.weights, [e["extra"][k][0] for e in ests],
                                   [e["extra"][k][1] for e in ests])
                assert np.asarray(value).tobytes() == x.tobytes(), k
                assert np.asarray(std).tobytes() == sd.tobytes(), k
            else:
                assert value is ests[b._best]["extra"][k][0], k
        checked += 1
        if checked == 30:
            break
    assert checked == 30 and "flexure_rad_flu" in fields["extra"] and b.names[b._best]

"""Referee flights (../shared/referee, generated short at test time) with a random mounting of
up to 1 deg per axis that the aligner is not told (only the lever arm is given): the default
model estimates it, publishes it on ``alignment/mounting`` / ``alignment/mounting_std`` in the
slave body frame, and the estimate at align end is the referee's mounting to better than 1
arcmin and within 3 of its own sigmas.  Skipped when the referee is absent."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from test_bag_roundtrip import read_back
from transfer_alignment.eval import referee as R

if R.referee_dir() is None:
    pytest.skip(f"the referee is absent (expected at {R.REFEREE_DIR}; set REFEREE_DIR)",
                allow_module_level=True)

ARCMIN = np.pi / (180 * 60)
#: 60 s of alignment (the referee's manoeuvres come in its first minutes), 10 s after it.
SHORT = ["--align-s", "60", "--nav-s", "10"]
SEEDS = (31, 32)
#: The mountings (deg per axis, uniform in +-1), one per seed, from their own fixed stream.
MOUNTS_DEG = np.random.default_rng(1207).uniform(-1.0, 1.0, (len(SEEDS), 3))


@pytest.fixture(scope="module", params=range(len(SEEDS)), ids=[f"s{s}" for s in SEEDS])
def aligned(request, tmp_path_factory):
    """(truth.json, the output bag read back) of one flight aligned with the lever arm only."""
    seed, mount = SEEDS[request.param], MOUNTS_DEG[request.param]
    root = tmp_path_factory.mktemp(f"mount-s{seed}")
    flight = R.generate(root / "flight", "nominal", seed,
                        SHORT + ["--mount-deg", *[f"{v:.6f}" for v in mount]])
    truth = R.truth(flight)
    np.testing.assert_allclose(truth["mount"]["rotvec_deg"], np.round(mount, 6), atol=1e-9)
    params = {"lever_arm_m": R.installation_params(truth)["lever_arm_m"]}
    R.align(flight, root / "aligned", params)
    return truth, read_back(root / "aligned")


def _at(messages, stamp_ns):
    """The last message stamped at or before ``stamp_ns``, as a 3-vector."""
    msg = [m for ns, m in messages if ns <= stamp_ns][-1]
    return np.array([msg.vector.x, msg.vector.y, msg.vector.z]), msg.header.frame_id


def test_the_unknown_mounting_is_estimated_to_an_arcmin_at_align_end(aligned):
    truth, written = aligned
    end = truth["align_end_stamp_ns"]
    mu, frame = _at(written["/alignment/mounting"], end)
    sd, sd_frame = _at(written["/alignment/mounting_std"], end)
    # The referee's slave IMU frame, which align-bag takes from the input.
    assert frame == sd_frame == "slave_imu"
    # truth: the slave-to-master rotation vector (master FLU axes; a rotation's own axis, so
    # the same components in slave axes); the estimate: C_mount = exp([mu x]) from the
    # configured identity, slave FLU axes.
    q_true = truth["mount"]["quat_slave_to_master_xyzw"]
    err = (Rotation.from_quat(q_true).inv() * Rotation.from_rotvec(mu)).as_rotvec()
    true_rv = np.radians(truth["mount"]["rotvec_deg"])
    assert np.linalg.norm(true_rv) > 10 * ARCMIN      # a mounting worth estimating
    assert np.all(np.abs(err) < 1.0 * ARCMIN), (err / ARCMIN, true_rv / ARCMIN)
    assert np.all(np.abs(err) < 3.0 * sd), (err / ARCMIN, sd / ARCMIN)
    assert np.all(sd < 1.0 * ARCMIN), sd / ARCMIN

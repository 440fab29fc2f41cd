"""L of the H-infinity cost as the error-state loop builds it (``hinf_weighting``)."""
import numpy as np
import pytest

from transfer_alignment.align import params as P
from transfer_alignment.align.loop import ErrorStateLoop
from transfer_alignment.align.types import ImuSample, MasterNavSample
from transfer_alignment.nav import earth

LAT, LON, H = 0.6, 0.2, 500.0


def _loop(model: str, weighting: str) -> ErrorStateLoop:
    p = P.validate({"model": model, "filter": "achinf", "hinf_weighting": weighting})
    s = ImuSample(0.0, tuple(earth.earth_rate_enu(LAT)), (0.0, 0.0, earth.gravity(LAT, H)))
    return ErrorStateLoop(p, s, MasterNavSample(0.0, np.array([0.0, 0.0, 0.0, 1.0]),
                                                np.zeros(3), LAT, LON, H))


def _share(loop: ErrorStateLoop) -> np.ndarray:
    """diag(L P L^T) at the start: which states own lambda_max of Eq. 51."""
    return loop.filter.l_weights ** 2 * np.diag(loop.filter.P)


@pytest.mark.parametrize("model", ["full15", "full21", "mount15"])
def test_navigation_is_identity_without_the_installation_states(model):
    ident, nav = _loop(model, "identity"), _loop(model, "navigation")
    core = slice(0, 12)
    np.testing.assert_array_equal(nav.filter.l_weights[core], ident.filter.l_weights[core])
    assert np.all(nav.filter.l_weights[nav.layout.installation] == 0.0)
    assert np.all(ident.filter.l_weights[ident.layout.installation] > 0.0)
    # In SI the 1-degree mounting prior (3e-4 rad^2) is second only to the velocity at the
    # start and stays where the mounting is not observed; 'navigation' leaves it out of Eq. 51.
    share = _share(ident)
    assert share[ident.layout.mounting].max() > np.delete(share, ident.layout.velocity).max() / 2
    assert np.all(_share(nav)[nav.layout.installation] == 0.0)


def test_navigation_equals_identity_on_the_papers_states():
    np.testing.assert_array_equal(_loop("paper12", "navigation").filter.l_weights,
                                  _loop("paper12", "identity").filter.l_weights)

"""A navigation solution sampled at times: the shape that the simulator's records, a bag's
truth sidecar and the evaluation share."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class NavTrack:
    """A navigation solution at times ``t`` (M,) s: ``q_flu_enu`` (M, 4) xyzw FLU body -> ENU,
    ``v_enu`` (M, 3) m/s, ``lat``, ``lon`` (M,) rad, ``h`` (M,) m."""

    t: np.ndarray
    q_flu_enu: np.ndarray
    v_enu: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    h: np.ndarray

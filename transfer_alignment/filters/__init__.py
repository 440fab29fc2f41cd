"""The error-state filters behind one interface: Kalman ('kf'), fixed-xi H-infinity ('hinf')
and the paper's adaptive compensation H-infinity ('achinf'); :func:`make_filter` builds one by
name."""
from __future__ import annotations

import inspect

from .adaptive_hinf import AdaptiveHInfFilter
from .base import COUNT_KEYS, Filter, StepDiagnostics
from .hinf import HInfFilter
from .kalman import KalmanFilter

#: Filter classes by the names of the ``filter`` parameter.
FILTERS: dict[str, type[Filter]] = {"kf": KalmanFilter, "hinf": HInfFilter,
                                    "achinf": AdaptiveHInfFilter}


def make_filter(name: str, x0, P0, **params) -> Filter:
    """The filter called ``name`` ('kf', 'hinf' or 'achinf') started at (``x0``, ``P0``) with the
    keyword ``params`` of its class; ValueError naming the parameter for an unknown name or a
    parameter the filter does not take (or a bad value)."""
    cls = FILTERS.get(name)
    if cls is None:
        raise ValueError(f"filter must be one of {', '.join(FILTERS)}, got {name!r}")
    accepted = set(inspect.signature(cls.__init__).parameters) - {"self", "x0", "P0"}
    unknown = sorted(set(params) - accepted)
    if unknown:
        raise ValueError(f"filter '{name}' does not take parameter(s) {', '.join(unknown)}; "
                         f"it takes {', '.join(sorted(accepted)) or 'none'}")
    return cls(x0, P0, **params)


__all__ = ["AdaptiveHInfFilter", "COUNT_KEYS", "FILTERS", "Filter", "HInfFilter",
           "KalmanFilter", "StepDiagnostics", "make_filter"]

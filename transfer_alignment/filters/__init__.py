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


def adaptation_kwargs(params: dict) -> dict:
    """The keyword arguments of :class:`AdaptiveHInfFilter` beyond the paper's constants, from
    the aligner's parameters (``innovation_weight``, ``noise_*``; the noise memory from seconds
    to updates at ``update_rate_hz``)."""
    weight = params["innovation_weight"]
    return {"innovation_weight": None if weight == "whitened" else weight,
            "noise_adaptation": params["noise_adaptation"],
            "noise_memory": params["noise_memory_s"] * params["update_rate_hz"],
            "noise_gate": params["noise_gate"], "noise_ceiling": params["noise_ceiling"],
            "noise_colour": params["noise_colour"]}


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


__all__ = ["AdaptiveHInfFilter", "adaptation_kwargs", "COUNT_KEYS", "FILTERS", "Filter", "HInfFilter",
           "KalmanFilter", "StepDiagnostics", "make_filter"]

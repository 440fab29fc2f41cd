"""Filters side by side: the main aligner plus shadow aligners (other filters) on the same
synchronised input stream, so the paper's comparison runs live on the user's own vehicle.

:class:`SideBySide` has the Aligner's intake interface (``add_slave_imu``, ``add_master_nav``,
``add_master_imu``, ``flush``, ``reset``, ``set_params``, ``counters``, ``last_rejection``,
``state``, ``reason``, ``diagnostics``): it returns the main aligner's outputs, exactly as if
it were alone, and keeps the shadows' outputs for :meth:`take_shadow_outputs`.  Each shadow
is a full Aligner (strapdown, filter, feedback of its own), so each costs as much CPU as the
main one.
"""
from __future__ import annotations

from .aligner import Aligner
from .params import ParameterError, param
from .types import AlignmentOutput

#: Filters a shadow may run.
SHADOW_CHOICES = param("filter").choices


def parse_shadow_filters(text: str, main_filter: str) -> tuple[str, ...]:
    """``"kf,hinf"`` -> ('kf', 'hinf'); the main filter is dropped; ParameterError naming
    ``shadow_filters`` for an unknown name."""
    names = tuple(dict.fromkeys(n.strip() for n in text.split(",") if n.strip()))
    for n in names:
        if n not in SHADOW_CHOICES:
            raise ParameterError("shadow_filters", f"{n!r} is not one of "
                                 f"{', '.join(SHADOW_CHOICES)}")
    return tuple(n for n in names if n != main_filter)


class SideBySide:
    """The main aligner and one shadow aligner per name in ``shadows`` (same parameters,
    another ``filter``)."""

    def __init__(self, params: dict, shadows: tuple[str, ...]):
        self.main = Aligner(params)
        self.shadows = {name: Aligner({**params, "filter": name}) for name in shadows}
        self._pending: dict[str, list[AlignmentOutput]] = {name: [] for name in shadows}
        #: intake method -> (the main aligner's, ((shadow name, the shadow's), ...)), bound
        #: once (called per message).
        self._fans = {method: (getattr(self.main, method),
                               tuple((name, getattr(a, method))
                                     for name, a in self.shadows.items()))
                      for method in ("add_slave_imu", "add_master_nav", "add_master_imu")}

    def _fan(self, method: str, sample) -> list[AlignmentOutput]:
        main, shadows = self._fans[method]
        outs = main(sample)
        for name, add in shadows:
            self._pending[name] += add(sample)
        return outs

    def add_slave_imu(self, sample) -> list[AlignmentOutput]:
        return self._fan("add_slave_imu", sample)

    def add_master_nav(self, sample) -> list[AlignmentOutput]:
        return self._fan("add_master_nav", sample)

    def add_master_imu(self, sample) -> list[AlignmentOutput]:
        return self._fan("add_master_imu", sample)

    def flush(self) -> list[AlignmentOutput]:
        for name, aligner in self.shadows.items():
            self._pending[name] += aligner.flush()
        return self.main.flush()

    def reset(self) -> None:
        for aligner in (self.main, *self.shadows.values()):
            aligner.reset()

    def set_params(self, changes: dict) -> None:
        """Live changes to every aligner (the main one first: its refusal refuses them all)."""
        self.main.set_params(changes)
        for aligner in self.shadows.values():
            aligner.set_params(changes)

    def take_shadow_outputs(self) -> dict[str, list[AlignmentOutput]]:
        """Shadow outputs produced since the last call, per filter name."""
        out = self._pending
        self._pending = {name: [] for name in self.shadows}
        return out

    @property
    def counters(self) -> dict:
        return self.main.counters

    @property
    def last_rejection(self) -> str:
        return self.main.last_rejection

    @property
    def state(self):
        return self.main.state

    @property
    def reason(self) -> str:
        return self.main.reason

    def diagnostics(self) -> dict:
        return self.main.diagnostics()

    @property
    def params(self) -> dict:
        return self.main.params

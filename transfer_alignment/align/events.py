"""The aligner's event log: counters of events and refused samples, and the latest text of
each (module docstring of align/aligner.py: Robustness), shared by every room of the aligner."""
from __future__ import annotations


class EventLog:
    """``counters`` (name -> count), ``last`` ("<counter>_last" -> text) and
    ``last_rejection`` ("<topic>: <reason>" of the latest refused input)."""

    def __init__(self):
        self.counters: dict[str, int] = {}
        self.last: dict[str, str] = {}
        self.last_rejection = ""

    def count(self, key: str, n: int = 1) -> None:
        self.counters[key] = self.counters.get(key, 0) + n

    def event(self, key: str, text: str, t: float) -> None:
        """Count one event (at stamp ``t``, s) and keep it as the latest of its kind."""
        self.count(key)
        self.last[f"{key}_last"] = f"t = {t:.3f} s: {text}"

    def reject(self, topic: str, category: str, reason: str) -> list:
        """Count a refused sample of ``topic`` under ``category``; nothing of it is used.
        Returns [] (no outputs) for the intake methods to return."""
        self.count(f"{topic}_rejected")
        self.count(f"{topic}_rejected_{category}")
        self.last[f"{topic}_rejected_last"] = f"{category}: {reason}"
        self.last_rejection = f"{topic}: {reason}"
        return []

"""``ekf_node``'s ``/diagnostics`` (no rclpy): the per-input counts with the reasons seen
since the last message (``flags``, PX4-style), the filter's health, the callback latency
over the last 1000 published estimates, and what start-up waits for.

The node only appends one latency per estimate (:meth:`NodeDiagnostics.latency`, a
deque append); everything else is computed at the 1 Hz timer (:meth:`cdr`).
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

from lvnav_fusion.ros.adapters import diagnostics_cdr

__all__ = ['NodeDiagnostics']


class NodeDiagnostics:
    """What ``/diagnostics`` reports beyond the core's own counts (module docstring)."""

    def __init__(self, window: int = 1000) -> None:
        self.latency_s: deque[float] = deque(maxlen=window)
        self.counts_before: dict[str, dict[str, int]] = {}   # at the last message

    def latency(self, seconds: float) -> None:
        """One estimate published ``seconds`` after its input's callback began."""
        self.latency_s.append(seconds)

    def cdr(self, core: Any, t_ns: int, extra: dict[str, Any] | None = None) -> bytes:
        """The ``diagnostic_msgs/DiagnosticArray`` (CDR bytes) of ``core`` (a
        :class:`~lvnav_fusion.estimator.fusion.FusionCore`) at ``t_ns``; ``extra``: more
        key/values of the filter status."""
        extra = dict(extra or {})
        if self.latency_s:
            lat = np.array(self.latency_s) * 1e3
            extra['latency_p50_ms'] = float(np.percentile(lat, 50))
            extra['latency_p99_ms'] = float(np.percentile(lat, 99))
        extra['replayed'] = core.replayed     # filter steps redone for late records
        summary = core.summary()
        for kind, counts in core.counts.items():     # PX4-style: conditions seen now
            before = self.counts_before.get(kind, {})
            summary[kind]['flags'] = ','.join(
                key[len('rejected_'):] for key, n in counts.items()
                if key.startswith('rejected_') and n > before.get(key, 0))
        self.counts_before = {k: dict(v) for k, v in core.counts.items()}
        if not core.initialized:      # what start-up waits for
            extra['waiting_for'] = core.waiting_for()
        return diagnostics_cdr(summary, t_ns, core.initialized, core.estimate(), extra)

"""What keeps ``ekf_node``'s callbacks short: garbage collection between messages, not
inside them (:class:`IdleGc`), and the compiled filter loaded at start
(:func:`warm_up_filter`).

CPython's cyclic collector runs when the count of new container objects passes a
threshold, that is inside whichever callback crosses it, and the message being handled
waits: measured in ``ekf_node`` on this 2-core VM with 20 ms between gyro samples, a
generation-0 pass took ~0.1 ms (every ~11 messages), a generation-1 pass 1-3 ms (every
~110: 1 % of the samples, the p99 itself) and the one full pass of a 20 s run ~100 ms
(it scans every object of rclpy, numpy and rosbags). :class:`IdleGc` instead

- freezes what exists once the node is built (``gc.freeze``: the imported modules and the
  node itself are never scanned again),
- turns the automatic collector off, and
- collects, by CPython's own thresholds and generations (``gc.get_threshold``), right
  after a callback that published an estimate, when the next input is a sample period
  away (:meth:`after_message`); a callback that published nothing collects only at
  ``idle_factor`` times the threshold (a node that never starts still frees its cycles).

No object lives longer than it would: reference counting frees everything that is not
in a cycle at once, as before; only the cycles wait for the next collection.
"""

from __future__ import annotations

import contextlib
import gc
from typing import Any

import numpy as np

__all__ = ['IdleGc', 'warm_up_filter']


class IdleGc:
    """Collector pacing (module docstring); :meth:`start` once the node is built."""

    def __init__(self, idle_factor: int = 20) -> None:
        self.thresholds = gc.get_threshold()        # (700, 10, 10) by default
        self.idle_factor = int(idle_factor)
        self.collections = [0, 0, 0]                # by generation, for /diagnostics
        self.active = False

    def start(self) -> None:
        """Collect once, freeze the survivors, turn automatic collection off."""
        gc.collect()
        gc.freeze()
        gc.disable()
        self.active = True

    def stop(self) -> None:
        """Automatic collection back on (the frozen objects stay frozen)."""
        gc.enable()
        self.active = False

    def after_message(self, published: bool) -> int | None:
        """Collect if due (``published``: the callback just published an estimate);
        the generation collected, or None."""
        if not self.active:
            return None
        t0, t1, t2 = self.thresholds
        n0, n1, n2 = gc.get_count()
        if n0 <= (t0 if published else t0 * self.idle_factor):
            return None
        generation = 2 if n2 > t2 else 1 if n1 > t1 else 0      # as CPython picks it
        gc.collect(generation)
        self.collections[generation] += 1
        return generation


def warm_up_filter(model: Any) -> None:
    """Load the filter's compiled kernels now (``ekf_kernels.warm``: every kernel for the
    argument types the filter passes), then run a throwaway filter of ``model`` (a
    :class:`~lvnav_fusion.estimator.filter_model.FilterModel`) through a prediction and
    an update of each kind it linearizes: numba loads a kernel from its disk cache
    (~0.1-0.3 s each here) or compiles it (seconds) on first use, which would otherwise
    happen in the callback of the first input (or the first gated fix) after start-up,
    and every input queued behind it would wait."""
    from lvnav_fusion.estimator import ekf_kernels
    from lvnav_fusion.estimator.ekf import NavigationEKF

    ekf_kernels.warm()
    x = np.zeros(model.n)
    ekf = NavigationEKF(model, x)
    ekf.predict(0.0, 0.1)
    for kind in model.sensors():
        with contextlib.suppress(Exception):    # kinds that need more than the state
            ekf.update(kind, model.measure(kind, ekf.x)[0])

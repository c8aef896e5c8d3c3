"""When each input's records count (the fusion core's per-input timing configuration).

- ``fusion.<input>.delay_s``: the input's latency; its records are applied that long
  before their stamp says (a GPS fix reporting the instant it was computed for);
- ``fusion.<input>.max_lag_s``: how far behind the newest stamp a lagging input (the
  map-matched pose, computed from the filter's own output) may arrive and still be fused
  at its stamp: its own reorder window (robot_localization's ``smooth_lagged_data`` /
  ``history_length``).

Both keys sit next to the input's topic key (``fusion.gps.topic`` -> ``fusion.gps.delay_s``)
and count only for the inputs the configuration selects.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from lvnav_fusion import sensors

__all__ = ['input_delays', 'input_lags']


def input_delays(cfg: Mapping[str, Any]) -> dict[str, float]:
    """The latency of each record kind, s: ``fusion.<input>.delay_s`` next to its topic
    key (``fusion.gps.topic`` -> ``fusion.gps.delay_s``), of the inputs the configuration
    uses."""
    out: dict[str, float] = {}
    for spec in sensors.INPUTS.values():
        key = spec.topic_key.rsplit('.', 1)[0] + '.delay_s'
        if key in cfg and spec.selected(cfg):
            out[spec.kind] = max(out.get(spec.kind, 0.0), float(cfg[key]))
    return out


def input_lags(cfg: Mapping[str, Any]) -> dict[str, float]:
    """How late (s behind the newest stamp) each record kind with a
    ``fusion.<input>.max_lag_s`` above 0 may arrive and still be applied at its stamp (its
    own reorder window, at least ``filter.reorder_window_s`` plus the delays)."""
    out: dict[str, float] = {}
    base = float(cfg['filter.reorder_window_s']) + max(input_delays(cfg).values(),
                                                       default=0.0)
    for spec in sensors.INPUTS.values():
        key = spec.topic_key.rsplit('.', 1)[0] + '.max_lag_s'
        if key in cfg and spec.selected(cfg) and float(cfg[key]) > 0.0:
            out[spec.kind] = max(out.get(spec.kind, base), float(cfg[key]))
    return out

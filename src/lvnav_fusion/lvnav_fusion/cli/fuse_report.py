"""The statistics of ``lvnav fuse`` (its ``--report``): counts, innovation statistics per
input, the RMS distance of the fused track to the fixes and, with fixes withheld, the
distance to them 30, 60 and 120 s later with the filter's own 1-sigma there (no rclpy)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from lvnav_fusion.estimator.filter_model import State
from lvnav_fusion.estimator.fusion import Estimate, FusionCore

__all__ = ['fuse_report']


def _track(estimates: Sequence[Estimate]) -> tuple[np.ndarray, np.ndarray]:
    """Stamps and positions of the estimates in ``map`` (odom ones are not comparable
    with fixes)."""
    ests = [e for e in estimates if e.frame == 'map']
    t = np.array([e.stamp for e in ests])
    p = np.array([[e.get('px'), e.get('py')] for e in ests])
    return t, p


def _distance_to(t: np.ndarray, p: np.ndarray, pts: Sequence[tuple[float, np.ndarray]]
                 ) -> np.ndarray:
    if not len(t) or not pts:
        return np.zeros(0)
    ts = np.array([a for a, _ in pts])
    zs = np.array([b for _, b in pts])
    keep = (ts >= t[0]) & (ts <= t[-1])
    ex = np.interp(ts[keep], t, p[:, 0])
    ey = np.interp(ts[keep], t, p[:, 1])
    return np.hypot(ex - zs[keep, 0], ey - zs[keep, 1])


def fuse_report(core: FusionCore, estimates: Sequence[Estimate], fixes, withheld,
            adapter_rejects: Mapping[str, Any], gps_until_s: float | None) -> dict[str, Any]:
    t, p = _track(estimates)
    d_fix = _distance_to(t, p, fixes)
    stats: dict[str, Any] = {}
    for sensor in sorted({r.sensor for r in core.innovations}):
        recs = [r for r in core.innovations if r.sensor == sensor]
        nis = np.array([r.nis / r.dim for r in recs if np.isfinite(r.nis)])
        acc = np.array([r.accepted for r in recs])
        stats[sensor] = {
            'updates': len(recs), 'accepted': int(acc.sum()), 'rejected_by_gate': int(
                (~acc).sum()),
            'mean_nis_per_dim': float(nis.mean()) if nis.size else None,
            'median_test_ratio': float(np.median([r.test_ratio for r in recs])),
            'rms_innovation': float(np.sqrt(np.mean(np.concatenate(
                [r.innovation**2 for r in recs])))),
        }
    report: dict[str, Any] = {
        'counts': core.summary(),
        'adapter_rejections': dict(adapter_rejects),
        'innovations': stats,
        'estimates_written': len(estimates),
        'duration_s': (float(estimates[-1].stamp - estimates[0].stamp) if estimates
                       else 0.0),
        'rms_distance_to_fixes_m': float(np.sqrt(np.mean(d_fix**2))) if d_fix.size else None,
    }
    if gps_until_s is not None:
        d = _distance_to(t, p, withheld)
        report['gps_withheld_after_s'] = gps_until_s
        report['dead_reckoning_drift_at_end_m'] = float(d[-1]) if d.size else None
        report['dead_reckoning_drift_max_m'] = float(d.max()) if d.size else None
        if estimates and withheld:
            report['dead_reckoning_seconds'] = float(withheld[-1][0] - withheld[0][0])
            P = estimates[-1].P
            report['final_sigma_position_m'] = float(math.sqrt(
                P[State.PX, State.PX] + P[State.PY, State.PY]))
            report['dead_reckoning_checkpoints'] = _checkpoints(estimates, withheld)
    if estimates:
        last = estimates[-1]
        report['final_position_m'] = [last.get('px'), last.get('py')]
    return report


def _checkpoints(estimates: Sequence[Estimate], withheld, after_s=(30.0, 60.0, 120.0)
                 ) -> list[dict[str, float]]:
    """Distance of the estimate to the withheld fix ``after_s`` after the first withheld
    one, and the estimate's own 1-sigma position radius there (sqrt of the trace)."""
    ests = [e for e in estimates if e.frame == 'map']
    if not ests:
        return []
    stamps = np.array([e.stamp for e in ests])
    t0 = withheld[0][0]
    out = []
    for dt in after_s:
        j = int(np.searchsorted([w[0] for w in withheld], t0 + dt))
        if j >= len(withheld):
            break
        t, z = withheld[j]
        e = ests[int(np.clip(np.searchsorted(stamps, t), 0, len(ests) - 1))]
        out.append({'after_s': dt, 'distance_m': float(math.hypot(
            e.get('px') - z[0], e.get('py') - z[1])), 'sigma_m': float(math.sqrt(
                e.P[State.PX, State.PX] + e.P[State.PY, State.PY]))})
    return out

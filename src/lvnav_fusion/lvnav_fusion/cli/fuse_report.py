"""The statistics of ``lvnav fuse`` (its ``--report``): counts, innovation statistics per
input, the RMS distance of the fused track to the fixes and, with fixes withheld, the
distance to them 30, 60 and 120 s later with the filter's own 1-sigma there; and its
``--innovations`` file, every update's innovation record as one JSON line (no rclpy)."""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np

from lvnav_fusion.estimator.filter_model import State
from lvnav_fusion.estimator.fusion import Estimate, FusionCore
from lvnav_fusion.estimator.innovation import Innovation, nis_per_dim

__all__ = ['fuse_report', 'innovation_row', 'innovation_stats', 'read_innovations',
           'write_innovations']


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


def innovation_stats(records: Sequence[Innovation]) -> dict[str, dict[str, Any]]:
    """The report's ``innovations``: per sensor the updates, how many were fused and
    gated, the mean NIS per dimension over all updates and over the accepted ones
    (:func:`~lvnav_fusion.estimator.innovation.nis_per_dim`; docs/fusion.md says which
    bounds go with which), the median test ratio and the RMS innovation."""
    every = nis_per_dim(records, accepted_only=False)
    fused = nis_per_dim(records, accepted_only=True)
    stats: dict[str, dict[str, Any]] = {}
    for sensor in sorted({r.sensor for r in records}):
        recs = [r for r in records if r.sensor == sensor]
        stats[sensor] = {
            'updates': len(recs), 'accepted': sum(r.accepted for r in recs),
            'rejected_by_gate': sum(r.reason == 'gate' for r in recs),
            'rejected_numerical': sum(r.reason == 'numerical' for r in recs),
            'reset_to_fix': sum(r.reason == 'reset' for r in recs),
            'mean_nis_per_dim_all_updates': _mean(every.get(sensor)),
            'mean_nis_per_dim_accepted': _mean(fused.get(sensor)),
            'median_test_ratio': float(np.median([r.test_ratio for r in recs])),
            'rms_innovation': float(np.sqrt(np.mean(np.concatenate(
                [r.innovation**2 for r in recs])))),
        }
    return stats


def _mean(nis: tuple[np.ndarray, np.ndarray] | None) -> float | None:
    return float(nis[1].mean()) if nis is not None and nis[1].size else None


def fuse_report(core: FusionCore, estimates: Sequence[Estimate], fixes, withheld,
            adapter_rejects: Mapping[str, Any], gps_until_s: float | None) -> dict[str, Any]:
    t, p = _track(estimates)
    d_fix = _distance_to(t, p, fixes)
    stats = innovation_stats(core.innovations)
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


def _finite_or_none(values: Iterable[float]) -> list[float | None]:
    """JSON has no infinity: a non-finite value (an ``S`` not positive definite) is null."""
    return [float(v) if math.isfinite(v) else None for v in values]


def innovation_row(rec: Innovation) -> dict[str, Any]:
    """One line of ``--innovations``: the update's stamp (s), sensor (input kind), whether
    it was fused, the reason it was not (``gate``, ``numerical``; ``''`` when fused), its
    NIS ``y^T S^-1 y`` and dimension ``m``, the innovation ``y = z - h(x)`` (the sensor's
    units, angles wrapped) and the diagonal of its covariance ``S`` (units squared); a
    non-finite number is ``null``."""
    return {'stamp_s': float(rec.stamp), 'sensor': rec.sensor, 'accepted': bool(rec.accepted),
            'reason': rec.reason, 'nis': _finite_or_none([rec.nis])[0], 'dim': rec.dim,
            'innovation': _finite_or_none(np.ravel(rec.innovation)),
            'S_diagonal': _finite_or_none(np.diagonal(np.atleast_2d(rec.S)))}


def write_innovations(out: IO[str], records: Iterable[Innovation]) -> int:
    """Every record as one JSON object per line (JSON lines), in the order the filter
    finalised them (stamp order); returns how many."""
    n = 0
    for rec in records:
        out.write(json.dumps(innovation_row(rec), allow_nan=False) + '\n')
        n += 1
    return n


def read_innovations(path: str | Path) -> list[dict[str, Any]]:
    """The rows of an ``--innovations`` file (:func:`innovation_row`), in file order."""
    with open(path, encoding='utf-8') as f:
        return [json.loads(line) for line in f if line.strip()]

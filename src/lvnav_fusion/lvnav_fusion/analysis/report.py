"""The report of a recorded drive (``make demo``'s ``bags/demo/report/``), without ROS.

:func:`write_full_report` reads a bag (``lvnav_sim.bagio``) and writes, in one folder:

- ``report.md`` and ``report.html`` (the same content, the HTML with the figures inline):
  the configuration (``/lvnav/config``), the error budget at steady state (the step just
  before the first GPS outage) and at the end of that outage (its last step without a
  fix), in the layout of the thesis's Tables 6.2-6.5 (rows: error groups; columns:
  states; entries: percent of the mean-square error; last rows: RMS), the map-matching
  result (cross-track error of the matched position against the truth, fraction of
  time locked), and the filter's health (accepted / rejected inputs per sensor and
  reason, from the last ``ekf_node`` status on ``/diagnostics``);
- figures: ``map.png`` (roads of the configured map, truth, GPS fixes, fused and
  matched tracks), ``rms_vs_time.png`` (RMS error against time with each group's
  contribution, as Figures 6.1-6.12), ``budget_bars.png`` (the budget as stacked bars);
- ``summary.json``: ``{"steady_state": <budget snapshot>, "end_of_outage": <snapshot>,
  "mapmatch": {...}, "health": {...}, "markdown": <the terminal summary table>}``.

The budget is :func:`lvnav_fusion.analysis.budget.compute_bag` /
:func:`~lvnav_fusion.analysis.budget.snapshot`; nothing here recomputes it.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lvnav_fusion.analysis.budget.bag import message_time_s
from lvnav_fusion.analysis.report_html import markdown_to_html
from lvnav_fusion.analysis.report_markdown import (
    REPORT_STATES,
    budget_table,
    health_table,
    report_markdown,
    terminal_summary,
)
from lvnav_sim.frames import yaw_of

__all__ = ['REPORT_STATES', 'DriveRecord', 'budget_instants', 'budget_table', 'filter_health',
           'health_table', 'mapmatch_result', 'markdown_to_html', 'read_drive',
           'report_markdown', 'terminal_summary', 'write_full_report']

_HEALTH_PREFIX = 'ekf_node: input '


@dataclass
class Track:
    """Time-stamped ENU positions (s, m)."""

    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    east: np.ndarray = field(default_factory=lambda: np.zeros(0))
    north: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @classmethod
    def of(cls, rows: list[tuple[float, float, float]]) -> Track:
        """From ``(t, east, north)`` in arrival order; a stamp published again (the
        filter replays after a late input) keeps its last, most informed, value."""
        if not rows:
            return cls()
        last = {t: (e, n) for t, e, n in rows}
        a = np.asarray([(t, *last[t]) for t in sorted(last)])
        return cls(t=a[:, 0], east=a[:, 1], north=a[:, 2])

    def __len__(self) -> int:
        return int(self.t.size)


@dataclass
class DriveRecord:
    """What the report needs from a bag besides the budget."""

    config_yaml: str
    cfg: Any  # lvnav_sim.config.Config
    truth: Track
    truth_yaw: np.ndarray  # ENU yaw (rad, CCW from East) at truth.t
    gps: Track
    fused: Track
    matched: Track
    health: dict[str, dict[str, int]]
    topics: dict[str, tuple[str, int]]  # topic -> (type, count)


def read_drive(path: str | Path) -> DriveRecord:
    """Truth, GPS fixes, fused and matched tracks and the ekf_node's last input counts."""
    from lvnav_fusion.analysis.budget import BudgetError
    from lvnav_sim.bagio import BagReader
    from lvnav_sim.config import Config
    from lvnav_sim.roadmap import Datum

    with BagReader(path) as bag:
        text = bag.config_text()
        if text is None:
            raise BudgetError(f'bag {path} holds no /lvnav/config; it cannot be reported')
        cfg = Config.from_yaml(text)
        datum = Datum(cfg['datum.latitude_deg'], cfg['datum.longitude_deg'])
        rows: dict[str, list] = {k: [] for k in ('truth', 'gps', 'fused', 'matched')}
        yaw: list[tuple[float, float]] = []
        health: dict[str, dict[str, int]] = {}
        wanted = {'/lvnav/truth/odometry', '/lvnav/gps/fix', '/lvnav/fusion/odometry',
                  '/lvnav/mapmatch/pose', '/diagnostics'}
        for mm in bag.messages(topics=[t for t in wanted if t in bag.topics]):
            msg = bag.deserialize(mm.data, mm.msgtype)
            if mm.topic == '/diagnostics':
                for st in msg.status:
                    if st.name.startswith(_HEALTH_PREFIX):
                        health[st.name[len(_HEALTH_PREFIX):]] = {
                            kv.key: int(float(kv.value)) for kv in st.values
                            if re.fullmatch(r'-?[0-9.]+', kv.value)}
                continue
            t = message_time_s(msg, mm.t_ns)
            if mm.topic == '/lvnav/gps/fix':
                e, n = datum.to_enu(msg.latitude, msg.longitude)
                rows['gps'].append((t, float(e), float(n)))
                continue
            p = msg.pose.pose.position
            key = {'/lvnav/truth/odometry': 'truth', '/lvnav/fusion/odometry': 'fused',
                   '/lvnav/mapmatch/pose': 'matched'}[mm.topic]
            rows[key].append((t, p.x, p.y))
            if key == 'truth':
                yaw.append((t, yaw_of(msg.pose.pose.orientation)))
        topics = {name: (info.msgtype, info.count) for name, info in bag.topics.items()}
    yaw_a = np.asarray(sorted(yaw)).reshape(-1, 2)
    return DriveRecord(config_yaml=text, cfg=cfg, truth=Track.of(rows['truth']),
                       truth_yaw=yaw_a[:, 1], gps=Track.of(rows['gps']),
                       fused=Track.of(rows['fused']), matched=Track.of(rows['matched']),
                       health=health, topics=topics)


# -- the numbers ----------------------------------------------------------------------------
def budget_instants(cfg: Any, times: np.ndarray) -> dict[str, float]:
    """The report's instants (s): ``steady_state``, the step just before the first GPS
    outage, and ``end_of_outage``, the last step inside it (no fix yet); without an
    outage inside the drive only ``steady_state`` = the last step."""
    T = float(cfg['run.filter_period_s'])
    t0, t1 = float(times[0]), float(times[-1])
    for start, end in sorted(cfg['gps.outages'] or []):
        if t0 + T <= start <= t1:
            k_start = int(np.searchsorted(times, start - 1e-9)) - 1
            k_end = min(int(np.searchsorted(times, end - 1e-9)) - 1, len(times) - 1)
            return {'steady_state': float(times[max(k_start, 0)]),
                    'end_of_outage': float(times[max(k_end, 0)])}
    return {'steady_state': t1}


def _interp_truth(rec: DriveRecord, t: np.ndarray) -> tuple[np.ndarray, ...]:
    tr = rec.truth
    yaw = np.unwrap(rec.truth_yaw)
    return (np.interp(t, tr.t, tr.east), np.interp(t, tr.t, tr.north),
            np.interp(t, tr.t, yaw))


def track_errors(rec: DriveRecord, track: Track) -> tuple[np.ndarray, np.ndarray]:
    """Cross-track (left of the true direction of travel +) and along-track errors (m)
    of ``track`` against the truth interpolated at its stamps."""
    if len(track) == 0 or len(rec.truth) < 2:
        return np.zeros(0), np.zeros(0)
    inside = (track.t >= rec.truth.t[0]) & (track.t <= rec.truth.t[-1])
    e, n, yaw = _interp_truth(rec, track.t[inside])
    de, dn = track.east[inside] - e, track.north[inside] - n
    return -np.sin(yaw) * de + np.cos(yaw) * dn, np.cos(yaw) * de + np.sin(yaw) * dn


def _rms(x: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(x * x))) if x.size else None


def mapmatch_result(rec: DriveRecord) -> dict[str, Any]:
    """Matched position vs truth: cross-track RMS, fraction of the fused estimates in a
    locked stretch (the matcher publishes only when locked: a pose within half the fused
    period, or within the matcher's own publishing interval, the median between poses,
    when it matches fewer estimates than the filter publishes: ``match_period_s``), the
    fused track's cross-track RMS over the same stamps for comparison."""
    cross, along = track_errors(rec, rec.matched)
    fused, matched = rec.fused, rec.matched
    locked = 0.0
    if len(fused) and len(matched):
        idx = np.clip(np.searchsorted(matched.t, fused.t), 1, len(matched) - 1)
        near = np.minimum(np.abs(matched.t[idx] - fused.t),
                          np.abs(matched.t[idx - 1] - fused.t))
        dt = float(np.median(np.diff(fused.t))) if len(fused) > 1 else 1.0
        between = float(np.median(np.diff(matched.t))) if len(matched) > 1 else 0.0
        locked = float(np.mean(near <= max(0.5 * dt, between) + 1e-6))
    f_cross, _ = track_errors(rec, fused)
    return {'matched_poses': len(rec.matched), 'fused_estimates': len(fused),
            'locked_fraction': locked, 'cross_track_rms_m': _rms(cross),
            'along_track_rms_m': _rms(along), 'fused_cross_track_rms_m': _rms(f_cross)}


def filter_health(rec: DriveRecord) -> dict[str, dict[str, int]]:
    """Per ekf_node input: accepted, rejected and each ``rejected_<reason>`` count (the
    last ``/diagnostics`` status in the bag: the counts are cumulative)."""
    return {k: dict(v) for k, v in sorted(rec.health.items())}


# -- the report -------------------------------------------------------------------------
def write_full_report(bag: str | Path, out: str | Path, budget: Any = None,
                      progress: Callable[[float], None] | None = None) -> dict[str, Any]:
    """Write report.md, report.html, the figures and summary.json into ``out``; returns
    the summary. ``budget``: a :class:`~lvnav_fusion.analysis.budget.Budget` of ``bag`` already
    computed (else :func:`~lvnav_fusion.analysis.budget.compute_bag`); ``progress(fraction)``
    is called with 0..1."""
    from lvnav_fusion.analysis import report_figures as figs
    from lvnav_fusion.analysis.budget import compute_bag, snapshot

    def tick(f: float) -> None:
        if progress is not None:
            progress(f)

    bag, out = str(bag), Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if budget is None:
        budget = compute_bag(bag)
    tick(0.05)
    rec = read_drive(bag)
    tick(0.35)
    instants = budget_instants(rec.cfg, budget.result.times)
    snaps = {name: snapshot(budget, at=t) for name, t in instants.items()}
    mm = mapmatch_result(rec)
    health = filter_health(rec)
    figures = []
    figs.map_figure(rec, out / 'map.png')
    figures.append(('map.png', 'The drive on the map: roads, truth, GPS fixes, fused and '
                                'map-matched tracks'))
    tick(0.6)
    figs.rms_figure(budget, rec.cfg, instants, out / 'rms_vs_time.png')
    figures.append(('rms_vs_time.png', 'RMS error against time (total, the filter\'s own, '
                                        'and each error group\'s contribution)'))
    tick(0.8)
    figs.bars_figure(snaps, out / 'budget_bars.png')
    figures.append(('budget_bars.png', 'Error budget: percent of the mean-square error by '
                                        'group'))
    tick(0.9)
    md = report_markdown(bag, rec, snaps, mm, health, figures)
    (out / 'report.md').write_text(md, encoding='utf-8')
    images = {f: (out / f).read_bytes() for f, _ in figures}
    (out / 'report.html').write_text(markdown_to_html(md, f'lvnav report: {bag}', images),
                                     encoding='utf-8')
    summary = {**snaps, 'bag': bag, 'report': str(out / 'report.md'), 'mapmatch': mm,
               'health': health, 'markdown': terminal_summary(snaps, mm, health)}
    (out / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n', encoding='utf-8')
    tick(1.0)
    return summary

"""Start-up without absolute position: the filter in ``odom`` until fixes align ``map``.

Interface for the TF publishing (``ekf_node``, ``lvnav fuse --out``; helper H6's
:mod:`lvnav_fusion.estimator.odom_frame` and :mod:`lvnav_fusion.ros.tf`)::

    est = core.estimate()        # None before the start
    est.frame                    # 'odom' (dead reckoning, no fix yet) or 'map'
    core.frame                   # the same, None before the start
    core.waiting_for()           # '' once started, else what start-up waits for (text)

``est.frame == 'odom'``: ``px, py, theta`` are odom coordinates (origin where the filter
started) and there is no ``map -> odom`` yet (``absolute=False`` in ``ros/tf.py``).
``est.frame == 'map'``: ENU at the datum as always; ``map -> odom`` is the map pose
composed with the inverse of the continuous odom pose (``odom_frame.map_to_odom``), so
the jump at the alignment, like every later correction, goes into ``map -> odom``.

Start-up (as robot_localization's odom instance): without a fix, the filter starts in
``odom`` at the first record once it has a yaw rate (a gyro record) and a speed (a twist
speed, or two odometer counts) and, when a heading input is configured
(``compass.enabled``, ``gps_heading.enabled``), a heading: at the origin, with that
heading (the orientation input's yaw), else facing ``+x`` (yaw 0, thesis heading pi/2);
position and an arbitrary heading are exact (they define the frame). A fix before that
starts the filter in ``map`` as before (docs/fusion.md, Start-up).

Map alignment: fixes arriving in ``odom`` go through the start-up rule of a filter
without dead reckoning (a heading record of the last 2 s, or the course between two fixes
``fusion.init_distance_m`` apart: the course is the map's; the odom heading is arbitrary);
when it is met the filter restarts in ``map`` at the fix exactly as a filter started
there (position covariance conditional on the fix, ``recovery.conditional_position``).
"""

from __future__ import annotations

import math

import numpy as np

from lvnav_fusion import sensors
from lvnav_fusion.estimator.filter_model import POSITION, FilterModel
from lvnav_fusion.estimator.records import ACCEPTED, Measurement, PushResult
from lvnav_fusion.estimator.recovery import LockoutClock
from lvnav_fusion.estimator.state import State
from lvnav_sim.frames import wrap_angle

__all__ = ['StartUp', 'odom_start_state', 'waiting_text']


def odom_start_state(model: FilterModel, speed_m_s: float,
                     heading_rad: float | None) -> tuple[np.ndarray, np.ndarray]:
    """``x, P`` of a start in ``odom`` at the origin: speed ``speed_m_s``, thesis heading
    ``heading_rad`` (clockwise from North; an orientation input's) or, without one, yaw
    0 (theta = pi/2). Position and heading are exact (they define the frame); with an
    orientation input the heading keeps its initial variance: the filter may later
    learn a heading-sensor bias, which rotates odom against the sensor's frame."""
    x = np.zeros(model.n)
    P = model.initial_covariance()
    x[State.V] = speed_m_s
    x[State.THETA] = wrap_angle(math.pi / 2 if heading_rad is None else heading_rad)
    for i in (State.PX, State.PY) if heading_rad is not None else (
            State.PX, State.PY, State.THETA):
        P[i, :] = 0.0
        P[:, i] = 0.0
    return x, P


def waiting_text(missing: list[str], fix_alternative: str | None) -> str:
    """What start-up waits for, one line: ``missing`` dead-reckoning inputs (e.g.
    ``'a speed (odometer)'``) and, when a position input is configured, the fix that would
    start the filter instead (``fix_alternative``, e.g. ``'a position fix (gps)'``)."""
    parts = list(missing)
    if not parts:
        return fix_alternative or ''
    text = ', '.join(parts)
    return f'{text} or {fix_alternative}' if fix_alternative else text


class StartUp:
    """The start-up half of ``FusionCore`` (a mixin: it uses the core's ``cfg``,
    ``model``, ``ekf``, ``_aux``, ``_newest``, ``_dead_reckoning``, ``init_distance_m``):
    in ``odom`` from dead reckoning, or at a fix once a heading is known (module
    docstring)."""

    def waiting_for(self) -> str:
        """``''`` once started, else what start-up waits for, e.g. ``'a speed (odometer)
        or a position fix (gps)'`` (what ``lvnav fuse`` and ``/diagnostics`` say)."""
        aux, cfg = self._aux, self.cfg
        if aux.initialized:
            return ''
        missing = []
        if self._dead_reckoning and not aux.fix_seen:
            if not aux.rate_seen:
                missing.append('a yaw rate (gyro)')
            if aux.speed is None:
                missing.append('a speed (odometer)')
            missing += [f'a heading ({s})' for s in self.heading_sensors()
                        if aux.heading is None]
        positions = [s.name for s in sensors.enabled(cfg)
                     if any(k.start_cov is not None for k in s.kinds)]
        fix = None
        if aux.fix_seen:
            fix = (f'a heading ({", ".join(self.heading_sensors())}) or ' if
                   self.heading_sensors() else '') + (
                f'a second fix {self.init_distance_m:g} m from the first')
            missing = []
        elif positions:
            fix = f'a position fix ({", ".join(positions)})'
        return waiting_text(missing, fix) or 'a position fix'

    def heading_sensors(self) -> tuple[str, ...]:
        """The heading inputs the configuration has (they give the start-up heading)."""
        return tuple(s.name for s in sensors.enabled(self.cfg)
                     if any(k.note is not None and k.angular for k in s.kinds))

    def _maybe_start_in_odom(self, stamp: float) -> None:
        """Start dead reckoning in ``odom`` once a yaw rate, a speed and (when a heading
        input is configured) a heading have come (:mod:`.startup`)."""
        aux = self._aux
        if not aux.rate_seen or aux.speed is None:
            return
        heading = None
        if self.heading_sensors():
            if aux.heading is None:
                return
            heading = aux.heading
        x, P = odom_start_state(self.model, aux.speed, heading)
        self.ekf.reset(x, P)
        self.ekf.last.clear()
        aux.t = stamp
        aux.initialized = True
        aux.frame = 'odom'

    def _start_R(self, meas: Measurement) -> np.ndarray:
        if meas.cov is not None:
            return meas.cov
        return sensors.kind(meas.kind).start_cov(self.model)

    def try_start(self, meas: Measurement) -> PushResult:
        """A position record before the start: start the filter at it once a heading is
        known (a heading record, or the course between two such records at least
        ``fusion.init_distance_m`` apart), else hold it (``waiting_for_heading``)."""
        aux = self._aux
        aux.fix_seen = True
        z = meas.value
        R = self._start_R(meas)
        heading = None
        heading_var = self.model.initial_rms['theta'] ** 2
        if aux.heading is not None and meas.stamp - aux.heading_t < 2.0:
            heading = aux.heading
        elif aux.pending_fix is not None:
            t0, z0, _ = aux.pending_fix
            d = float(np.hypot(*(z - z0)))
            if d >= self.init_distance_m:
                heading = float(np.arctan2(z[0] - z0[0], z[1] - z0[1]))   # clockwise from N
                heading_var = max(heading_var, 4.0 * float(np.trace(R)) / d**2)
                if aux.speed is None:
                    aux.speed = d / max(meas.stamp - t0, 1e-3)
            elif meas.stamp - t0 > 30.0:
                aux.pending_fix = (meas.stamp, z, R)
        else:
            aux.pending_fix = (meas.stamp, z, R)
        if heading is None:
            return PushResult(False, 'waiting_for_heading')
        self._start(meas, heading, heading_var)
        return ACCEPTED

    def start_at_fix(self, meas: Measurement, heading: float, heading_var: float,
                     speed: float | None = None) -> None:
        """Start the filter at a position record with a given heading (rad) and its
        variance, and speed (default: the last odometer/twist speed, or 0)."""
        if speed is not None:
            self._aux.speed = float(speed)
        self._start(meas, heading, heading_var)
        self._newest = max(self._newest or meas.stamp, meas.stamp)

    def _start(self, meas: Measurement, heading: float, heading_var: float) -> None:
        model = self.model
        n = model.n
        x = np.zeros(n)
        P = model.initial_covariance()
        z = meas.value
        R = self._start_R(meas)
        x[POSITION] = z
        x[State.V] = self._aux.speed or 0.0
        x[State.THETA] = wrap_angle(heading)
        P[State.THETA, State.THETA] = heading_var
        start_covariance = sensors.kind(meas.kind).start_covariance
        if start_covariance is not None:       # e.g. a fix correlated with the GPS bias
            start_covariance(model, P, R)
        else:
            P[:2, :] = 0.0
            P[:, :2] = 0.0
            P[:2, :2] = R
        self.ekf.reset(x, P)
        self.ekf.last.clear()
        self._aux.t = meas.stamp
        self._aux.initialized = True
        self._aux.frame = 'map'
        self._aux.aided_t = meas.stamp
        self._aux.lockout = LockoutClock()
        self._aux.pending_fix = None

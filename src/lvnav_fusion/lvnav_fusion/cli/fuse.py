"""``lvnav fuse --bag IN --out OUT``: the EKF over a bag, no DDS.

Reads the inputs the configuration selects (``ros.inputs.topic_inputs``: one topic may
feed several inputs, e.g. an Imu's rate and orientation; a bag
written by ``lvnav simulate`` / ``bag_record`` carries its configuration on
``/lvnav/config``, used unless ``--preset``/``--config-file`` say otherwise), applies
them with :class:`lvnav_fusion.estimator.fusion.FusionCore` (the bag's log time is the receiver
clock of the future-stamp check) and writes a new bag with ``/lvnav/fusion/odometry``
and ``/lvnav/fusion/sensor_errors`` every ``fusion.output_period_s``, ``/diagnostics``
every second, and ``/lvnav/config``: the same topics and types as ``ekf_node``; with the
odometry, ``/tf`` (``map -> odom -> base_link``, REP-105, so Foxglove shows the frames)
and the fused fix ``/lvnav/fusion/fix`` (``sensor_msgs/NavSatFix``), built by
:mod:`lvnav_fusion.ros.tf` as the node builds them (default frame names).

``--inputs`` keeps only some input kinds (``gyro odometer speed gps compass
gps_heading map``); ``--gps-until S`` withholds fixes from ``S`` seconds after the first
message on (dead reckoning from there); ``--report FILE`` writes the statistics as JSON
(counts, innovation statistics per input, RMS distance to the fixes, final drift;
with ``--gps-until`` the distance to the withheld fixes 30, 60 and 120 s later and the
filter's own 1-sigma there); ``--innovations FILE`` writes every update's innovation
record as JSON lines (:func:`lvnav_fusion.cli.fuse_report.innovation_row`: stamp, sensor,
accepted, reason, NIS, dimension, innovation, diagonal of S), for checking the
consistency of one's own data. Both files are opened before anything is fused (their
missing folders made, as ``--out``'s are): a path that cannot be written is one line
naming the option and the file, exit code 2. Without a fix the filter
starts in ``odom`` from the first yaw rate and speed (the odometry is then in frame
``odom``, ``/tf`` has no ``map -> odom`` and there is no fused fix until fixes align
``map``); a run whose filter never starts ends with one line naming what it waited
for (e.g. ``waiting for a yaw rate (gyro) or a position fix (gps)``), exit code 1.
Sensor mounts from the bag's ``/tf_static`` as ``ekf_node`` takes them from the topic
(:class:`lvnav_fusion.ros.mounting.TfStaticMounts`, in bag order: a frame below
``base_link`` in the static tree wins over ``fusion.<input>.mount_*_deg``; refused
transforms are counted under ``tf_static``); ``--no-tf-static`` ignores it.
``--recover`` fuses the readable part of a truncated or corrupt bag (what was skipped
is in the report's ``bag_problems`` and on stderr); without it a damaged bag ends the
command with one line naming the file and the byte offset, exit code 2.
"""

from __future__ import annotations

import argparse
import heapq
import json
import math
import shutil
import sys
from collections.abc import Iterator, Sequence
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import IO, Any, NamedTuple

import numpy as np

from lvnav_fusion import sensors
from lvnav_fusion.cli.fuse_report import fuse_report, write_innovations
from lvnav_fusion.errors import FusionError, InputRejectedError
from lvnav_fusion.estimator.fusion import Estimate, FusionCore
from lvnav_fusion.ros.adapters import (
    DIAGNOSTICS_TOPIC,
    ODOMETRY_TOPIC,
    SENSOR_ERRORS_TOPIC,
    diagnostics_message,
    finite_estimate,
    odometry_cdr,
    sensor_errors_message,
    serialize,
    to_measurement,
)
from lvnav_fusion.ros.inputs import topic_inputs
from lvnav_fusion.ros.mounting import TF_STATIC_INPUT, TfStaticMounts, transforms_of
from lvnav_fusion.ros.tf import (
    FIX_TOPIC,
    FIX_TYPE,
    TF_STATIC_TOPIC,
    TF_TOPIC,
    TF_TYPE,
    FusionFrames,
    TfSettings,
    datum_of,
    has_absolute_position,
)

__all__ = ['EXIT_NOT_STARTED', 'Fused', 'fuse_bag', 'fuse_run', 'register']

#: Exit code when the filter never started (lvnav's "ran, but the work failed").
EXIT_NOT_STARTED = 1

_KIND_OF = {name: spec.kind for name, spec in sensors.INPUTS.items()}  # input -> kind
#: The input kinds ``--inputs`` takes (the sensor registry's record kinds).
INPUT_KINDS = sensors.RECORD_KINDS


def _input_kind(text: str) -> str:
    """argparse ``type=`` of ``--inputs``."""
    import argparse

    if text not in INPUT_KINDS:
        raise argparse.ArgumentTypeError(
            f'unknown input kind {text!r}; the kinds are {", ".join(INPUT_KINDS)}')
    return text


def register(subparsers: Any) -> None:
    """Add ``fuse`` to the ``lvnav`` command."""
    from lvnav_sim.cli import seconds

    p = subparsers.add_parser('fuse', help='run the EKF over a bag and write the estimates',
                              description=__doc__.split('\n\n')[0])
    p.add_argument('--bag', required=True, metavar='DIR', help='input bag')
    p.add_argument('--out', required=True, metavar='DIR', help='new bag with the estimates')
    p.add_argument('--preset', default=None, help='named preset (default: the bag config)')
    p.add_argument('--config-file', default=None, metavar='FILE', help='YAML over the preset')
    p.add_argument('--set', action='append', metavar='KEY=VALUE', help='edit one key')
    p.add_argument('--inputs', nargs='+', default=None, metavar='KIND', type=_input_kind,
                   help=f'use only these input kinds ({", ".join(INPUT_KINDS)})')
    p.add_argument('--gps-until', type=seconds, default=None, metavar='SECONDS',
                   help='withhold fixes from this many seconds after the start')
    p.add_argument('--no-tf-static', dest='tf_static', action='store_false',
                   help="ignore the bag's /tf_static (sensor mounts: parameters only)")
    p.add_argument('--recover', action='store_true',
                   help='fuse the readable part of a truncated or corrupt bag')
    p.add_argument('--report', default=None, metavar='FILE', help='statistics as JSON')
    p.add_argument('--innovations', default=None, metavar='FILE',
                   help="every update's innovation record, one JSON object a line")
    p.add_argument('--quiet', action='store_true')
    p.set_defaults(func=_main, errors=(FusionError,))


def _config(args: argparse.Namespace) -> Any:
    from lvnav_sim import bagio
    from lvnav_sim.config import Config, load_config, parse_set_arguments

    overrides = parse_set_arguments(args.set)
    if args.preset or args.config_file:
        return load_config(args.preset, overrides=overrides, file=args.config_file)
    text = bagio.read_config(args.bag, recover=args.recover)
    if text:
        cfg = Config.from_yaml(text)
        return cfg.replace(**overrides) if overrides else cfg
    return load_config(None, overrides=overrides)


def _main(args: argparse.Namespace) -> int:
    """The command; bad input raises (``lvnav`` prints it on one line, exit code 2); a
    filter that never started is one line naming what it waited for, exit code 1."""
    cfg = _config(args)
    with ExitStack() as stack:       # --report opened before fusing, like --innovations
        out = stack.enter_context(_output_file('--report', args.report)) if args.report \
            else None
        report = fuse_bag(args.bag, args.out, cfg, inputs=args.inputs,
                          gps_until_s=args.gps_until, recover=args.recover,
                          tf_static=args.tf_static, innovations_out=args.innovations)
        if out is not None:
            out.write(json.dumps(report, indent=2, sort_keys=True))
    for problem in report.get('bag_problems', []):
        print(f'lvnav fuse: damaged bag, skipped: {problem}', file=sys.stderr)
    if not args.quiet:
        print(json.dumps(report, indent=2, sort_keys=True))
    if not report['estimates_written']:
        print(f'lvnav fuse: {args.bag}: the filter never started: waiting for '
              f'{report["waiting_for"]}', file=sys.stderr)
        return EXIT_NOT_STARTED
    return 0


def _first_fix_datum(bag: Any, topic: str) -> tuple[float, float, float] | None:
    for m in bag.messages(topics=[topic]):
        fix = bag.deserialize(m.data, m.msgtype)
        if (int(fix.status.status) >= 0 and math.isfinite(fix.latitude)
                and math.isfinite(fix.longitude) and abs(fix.latitude) <= 90
                and abs(fix.longitude) <= 180):
            alt = float(fix.altitude) if math.isfinite(fix.altitude) else 0.0
            return float(fix.latitude), float(fix.longitude), alt
    return None


class Fused(NamedTuple):
    """What :func:`fuse_run` leaves: the core (its ``innovations``, counts) and the report."""

    core: FusionCore
    report: dict[str, Any]


def fuse_bag(bag_in: str | Path, bag_out: str | Path, cfg: Any,
             inputs: Sequence[str] | None = None,
             gps_until_s: float | None = None, recover: bool = False,
             tf_static: bool = True, innovations_out: str | Path | None = None
             ) -> dict[str, Any]:
    """Fuse ``bag_in`` into ``bag_out`` (module docstring, :func:`fuse_run`); returns the
    statistics. ``innovations_out``: write every update's innovation record there (JSON
    lines, :func:`~lvnav_fusion.cli.fuse_report.write_innovations`), opened before
    fusing: a path that cannot be written raises :class:`FusionError` naming it, and a
    run that fails leaves no file."""
    if innovations_out is None:
        return fuse_run(bag_in, bag_out, cfg, inputs, gps_until_s, recover, tf_static).report
    with _output_file('--innovations', innovations_out) as out:
        run = fuse_run(bag_in, bag_out, cfg, inputs, gps_until_s, recover, tf_static)
        write_innovations(out, run.core.innovations)
    return run.report


@contextmanager
def _output_file(option: str, path: str | Path) -> Iterator[IO[str]]:
    """``path`` open for writing, its missing folders made as ``--out``'s are
    (FusionError naming ``option`` and the path when it cannot be), removed again when
    the work inside fails."""
    try:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        out = open(path, 'w', encoding='utf-8')  # noqa: SIM115 (closed below)
    except OSError as exc:
        raise FusionError(f'{option} {path}: cannot write it: '
                          f'{exc.strerror or exc}') from exc
    try:
        with out:
            yield out
    except BaseException:
        Path(path).unlink(missing_ok=True)
        raise


def fuse_run(bag_in: str | Path, bag_out: str | Path, cfg: Any,
             inputs: Sequence[str] | None = None,
             gps_until_s: float | None = None, recover: bool = False,
             tf_static: bool = True) -> Fused:
    """Fuse ``bag_in`` into ``bag_out`` (module docstring); returns the core and the
    statistics.

    ``tf_static``: take the sensor mounts from the bag's ``/tf_static`` as ``ekf_node``
    does (``TfStaticMounts``; the report's ``tf_static_mounts``, input -> frame, when any).

    ``recover``: read the readable part of a damaged bag (``bagio.BagReader``); the
    report's ``bag_problems`` lists what was skipped. Raises :class:`FusionError` when
    the bag holds none of the inputs."""
    from lvnav_sim import bagio

    topics = _selected_topics(cfg, inputs)
    core = FusionCore(cfg)
    estimates: list[Estimate] = []
    fixes: list[tuple[float, np.ndarray]] = []
    withheld: list[tuple[float, np.ndarray]] = []
    adapter_rejects: dict[str, dict[str, int]] = {}
    with bagio.BagReader(bag_in, recover=recover) as bag:
        present = {t: v for t, v in topics.items() if t in bag.topics}
        if not present:
            raise FusionError(f'{bag_in}: none of the input topics {sorted(topics)} is in '
                              f'the bag (it holds {sorted(bag.topics) or "no topic"})')
        datum = None
        gps_topics = [t for t, (_, names) in present.items() if 'gps' in names]
        if cfg['fusion.datum'] == 'first_fix' and gps_topics:
            datum = _first_fix_datum(bag, gps_topics[0])
        t_first: float | None = None
        with _removed_on_damage(bag_out), bagio.BagWriter(bag_out) as out:
            writer = _EstimateWriter(out, cfg, datum)
            mounts = TfStaticMounts(TfSettings.base_link_frame)
            records = _decoded(bag, present, cfg, datum, core, adapter_rejects,
                               mounts if tf_static and TF_STATIC_TOPIC in bag.topics else None)
            for meas, now in _stamp_ordered(records, core.window_s):
                if t_first is None:
                    t_first = meas.stamp
                if meas.kind == 'gps':
                    if gps_until_s is not None and meas.stamp - t_first >= gps_until_s:
                        withheld.append((meas.stamp, meas.value))
                        continue
                    fixes.append((meas.stamp, meas.value))
                core.push(meas, now=now)
                est = core.estimate()
                if est is not None and not finite_estimate(est):     # as ekf_node does
                    print(f'lvnav fuse: filter state is not finite at {est.stamp:.3f} s: '
                          'resetting', file=sys.stderr)
                    core.reset()
                elif est is not None and writer.write(core, est):
                    estimates.append(est)
            core.flush()
    report = fuse_report(core, estimates, fixes, withheld, adapter_rejects, gps_until_s)
    report['frame'] = core.frame
    report['waiting_for'] = core.waiting_for()
    if mounts.used:
        report['tf_static_mounts'] = dict(mounts.used)
    if bag.problems:
        report['bag_problems'] = list(bag.problems)
    return Fused(core, report)


def _selected_topics(cfg: Any, inputs: Sequence[str] | None) -> dict[str, tuple[str, tuple]]:
    """topic -> (message type, the inputs it feeds) of the configuration, kept to the
    input kinds ``inputs`` when given (``--inputs``)."""
    topics = topic_inputs(cfg)
    if inputs is None:
        return topics
    enabled = sorted({_KIND_OF.get(n, n) for _, names in topics.values() for n in names})
    topics = {t: (msgtype, kept) for t, (msgtype, names) in topics.items()
              if (kept := tuple(n for n in names if _KIND_OF.get(n, n) in inputs))}
    if not topics:
        raise FusionError(f'--inputs {" ".join(inputs)}: the configuration enables none '
                          f'of these input kinds (it enables: {", ".join(enabled)})')
    return topics


def _decoded(bag: Any, present: dict, cfg: Any, datum: Any, core: FusionCore,
             adapter_rejects: dict[str, dict[str, int]],
             mounts: TfStaticMounts | None) -> Iterator[tuple[Any, float]]:
    """``(record, receive time s)`` of every input of every message, in bag order; a
    message an adapter rejects is counted (per kind and reason) in ``adapter_rejects``
    and in the core's counts. With ``mounts``, the bag's ``/tf_static`` in bag order
    feeds it (as the node's subscription) and the Imu inputs read with its mounts."""
    topics = [*present, *([TF_STATIC_TOPIC] if mounts is not None else [])]
    for m in bag.messages(topics=topics):
        msg = bag.deserialize(m.data, m.msgtype)
        if m.topic == TF_STATIC_TOPIC:
            for reason, _ in mounts.add(transforms_of(msg))[1]:
                _count_rejection(core, adapter_rejects, TF_STATIC_INPUT, reason)
            continue
        for kind in present[m.topic][1]:      # one topic, any number of inputs
            try:
                read_cfg = cfg if mounts is None else mounts.config_for(
                    sensors.INPUTS.get(kind), str(msg.header.frame_id), cfg)[0]
                yield to_measurement(kind, msg, read_cfg, datum), m.t_ns * 1e-9
            except InputRejectedError as exc:
                _count_rejection(core, adapter_rejects, _KIND_OF.get(kind, kind), exc.reason)


def _count_rejection(core: FusionCore, adapter_rejects: dict[str, dict[str, int]],
                     name: str, reason: str) -> None:
    c = adapter_rejects.setdefault(name, {})
    c[reason] = c.get(reason, 0) + 1
    core.reject(name, reason)


class _EstimateWriter:
    """The output bag's topics: odometry, /tf, the fused fix and the sensor errors every
    ``fusion.output_period_s`` of filter time, /diagnostics every second."""

    def __init__(self, out: Any, cfg: Any, datum: Any) -> None:
        self.out = out
        self.period = float(cfg['fusion.output_period_s'])
        self.frames = FusionFrames()
        self.fix_datum = datum_of(cfg, datum)
        self.next_out: float | None = None
        self.next_diag: float | None = None
        out.add_topic(ODOMETRY_TOPIC, 'nav_msgs/msg/Odometry')
        out.add_topic(SENSOR_ERRORS_TOPIC, 'diagnostic_msgs/msg/DiagnosticArray')
        out.add_topic(DIAGNOSTICS_TOPIC, 'diagnostic_msgs/msg/DiagnosticArray')
        out.add_topic(TF_TOPIC, TF_TYPE)
        out.add_topic(FIX_TOPIC, FIX_TYPE)
        out.write_config(cfg.to_yaml(), t_ns=0)

    def write(self, core: FusionCore, est: Estimate) -> bool:
        """Write what is due after ``est``; True when it was an output estimate."""
        out, frames = self.out, self.frames
        if (self.next_out is not None
                and est.stamp < self.next_out - self.period - core.reset_jump_s):
            self.next_out = self.next_diag = None          # the filter was reset
            frames.odom.restart_clock()
        map_base, odom_base = frames.advance(est)  # odom integrates every estimate
        written = False
        if self.next_out is None or est.stamp >= self.next_out - 1e-9:
            t_ns = round(est.stamp * 1e9)
            absolute = has_absolute_position(est)   # not before fixes align map
            frame, odom_est = frames.odometry_estimate(est, map_base, odom_base)
            odometry = odometry_cdr(odom_est, t_ns, frame)     # None: not finite
            if odometry is not None:
                out.write(ODOMETRY_TOPIC, t_ns, odometry)
            out.write(TF_TOPIC, t_ns, frames.tf_cdr(map_base, odom_base, t_ns,
                                                    absolute=absolute))
            if absolute:
                out.write(FIX_TOPIC, t_ns, frames.fix_cdr(est, self.fix_datum, t_ns))
            out.write(SENSOR_ERRORS_TOPIC, t_ns, serialize(sensor_errors_message(est, t_ns)))
            self.next_out = est.stamp + self.period
            written = True
        if self.next_diag is None or est.stamp >= self.next_diag:
            t_ns = round(est.stamp * 1e9)
            out.write(DIAGNOSTICS_TOPIC, t_ns, serialize(diagnostics_message(
                core.summary(), t_ns, core.initialized, est)))
            self.next_diag = est.stamp + 1.0
        return written


@contextmanager
def _removed_on_damage(bag_out: str | Path) -> Iterator[None]:
    """A damaged input found while fusing (no ``--recover``) leaves no half-written
    output bag behind."""
    from lvnav_sim.bagio import BagCorruptError

    try:
        yield
    except BagCorruptError:
        shutil.rmtree(bag_out, ignore_errors=True)
        raise


def _stamp_ordered(records, window_s: float):
    """Offline there is no latency to save: hold records ``window_s`` of arrival time
    and release them in stamp order, so the core rarely needs to rewind and replay
    (the node does replay). Ties: the input rate (the gyro) first, as ekf_node's merge
    does (its sample covers the interval ending at its stamp), then arrival order."""
    heap: list[tuple[float, bool, int, Any, float]] = []
    for i, (meas, now) in enumerate(records):
        heapq.heappush(heap, (meas.stamp, not sensors.KINDS[meas.kind].exogenous, i, meas,
                              now))
        while heap and heap[0][0] < meas.stamp - window_s:
            *_, m, t = heapq.heappop(heap)
            yield m, t
    while heap:
        *_, m, t = heapq.heappop(heap)
        yield m, t

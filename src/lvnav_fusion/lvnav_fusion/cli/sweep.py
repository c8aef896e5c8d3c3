"""``lvnav sweep SWEEP.yaml --json OUT``: a trade study on Dask (see :mod:`lvnav_fusion.sweep`).

Exit codes: 0 every point computed; 1 the sweep finished but some points failed (their
errors are in the output); 2 a bad request (sweep file, scheduler, arguments);
130 interrupted (what finished is kept: run the same command again to resume).
"""

from __future__ import annotations

import argparse
import signal
import sys
from typing import Any

from lvnav_fusion.sweep import SweepError, load_sweep, run_sweep, write_parquet

__all__ = ['main', 'register']


def _summary_text(report: dict[str, Any]) -> str:
    """A few lines for the terminal: counts, the best point, which source to improve first."""
    lines = [f'{report["n_ok"]} of {report["n_points"]} point(s) ok, '
             f'{report["n_failed"]} failed']
    summary = report['summary']
    if summary.get('best'):
        obj, best = summary['objective'], summary['best']
        point = ', '.join(f'{k}={v}' for k, v in best['point'].items())
        lines.append(f'lowest {obj["state"]} RMS at t = {obj["label"]}: '
                     f'{best["rms"]:.4g} ({point})')
    if summary.get('sensitivity'):
        top = summary['sensitivity'][0]
        lines.append(f'improve first: {top["group"]} (mean share {100 * top["mean_fraction"]:.1f} %'
                     f' of the mean square; halving it gains {top["mean_rms_gain_if_halved"]:.3g}'
                     ' RMS on average)')
    if summary.get('pareto'):
        lines.append(f'Pareto set (cost vs. RMS): {len(summary["pareto"])} point(s)')
    failed = [r for r in report['rows'] if r['status'] == 'failed']
    for row in failed[:5]:
        lines.append(f'failed point {row["index"]} {row["point"]}: '
                     f'{row["error"]["type"]}: {row["error"]["message"]}')
    if len(failed) > 5:
        lines.append(f'... and {len(failed) - 5} more failed point(s) (see the JSON)')
    return '\n'.join(lines) + '\n'


def _check_parquet() -> None:
    """Fail before the sweep, not after it, when Parquet cannot be written."""
    try:
        import pyarrow.parquet  # noqa: F401
    except ImportError:
        raise SweepError('--parquet needs pyarrow, which is not installed; '
                         'use --csv (or install pyarrow)') from None


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def main(args: argparse.Namespace) -> int:
    """Run the command; returns the exit code."""
    try:
        spec = load_sweep(args.sweep)
        if args.parquet:
            _check_parquet()
        previous = signal.signal(signal.SIGTERM, _raise_interrupt)
        try:
            outcome = run_sweep(
                spec, args.json, csv_path=args.csv, scheduler=args.scheduler,
                workers=args.workers, chunk_size=args.chunk_size,
                retry_failed=args.retry_failed, progress=not args.no_progress,
            )
        finally:
            signal.signal(signal.SIGTERM, previous)
        if args.parquet:
            write_parquet(spec, outcome.report['rows'], args.parquet)
        if args.plots:
            from lvnav_fusion.sweep.plots import write_plots

            for path in write_plots(outcome.report, args.plots):
                sys.stderr.write(f'plot: {path}\n')
    except SweepError as exc:
        sys.stderr.write(f'lvnav sweep: {exc}\n')
        return 2
    sys.stdout.write(_summary_text(outcome.report))
    if outcome.interrupted:
        return 130
    return 1 if outcome.report['n_failed'] else 0


def register(subparsers) -> None:
    """Add ``sweep`` to the ``lvnav`` command (entry point ``lvnav.commands``)."""
    p = subparsers.add_parser(
        'sweep',
        help='trade study: a grid of configurations, error budget at each point, on Dask',
        description=(
            'Run the error budget (and optionally a Monte Carlo) at every point of a grid '
            'of configurations (the axes of SWEEP.yaml), as Dask tasks: a local cluster '
            'sized to the machine, or an existing cluster (--scheduler). A failed point is '
            'recorded and the sweep goes on; running again with the same --json resumes. '
            'File format: docs/sweep.md. Exit: 0 all ok, 1 some points failed, '
            '2 bad request, 130 interrupted.'
        ),
    )
    p.add_argument('sweep', metavar='SWEEP.yaml', help='the sweep file')
    p.add_argument('--json', required=True, metavar='OUT', help='results table (JSON)')
    p.add_argument('--csv', metavar='OUT', help='results table (CSV), a row per point')
    p.add_argument('--parquet', metavar='OUT',
                   help='results table (Parquet; needs pyarrow, not installed by lvnav)')
    p.add_argument('--plots', metavar='DIR',
                   help='write accuracy-per-axis, sensitivity and Pareto plots (PNG) here')
    p.add_argument('--scheduler', metavar='tcp://HOST:PORT',
                   help='an existing Dask scheduler (used unchanged); default: a LocalCluster')
    p.add_argument('--workers', type=int, metavar='N',
                   help='worker processes of the local cluster (default: one per CPU)')
    p.add_argument('--chunk-size', type=int, metavar='N',
                   help='points per Dask task (default: about 4 tasks per worker, <= 250)')
    p.add_argument('--retry-failed', action='store_true',
                   help='when resuming, recompute the points that failed before')
    p.add_argument('--no-progress', action='store_true', help='no progress bar')
    p.set_defaults(func=main)

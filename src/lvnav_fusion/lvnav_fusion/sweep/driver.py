"""The sweep driver: grid -> what is already done -> Dask tasks -> journal -> JSON/CSV."""

from __future__ import annotations

import contextlib
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from lvnav_fusion.sweep.farm import _auto_chunk, _Farm, open_client
from lvnav_fusion.sweep.grid import Point, grid, point_cost
from lvnav_fusion.sweep.output import (
    _previous_runs,
    _write_atomic,
    journal_path,
    open_journal,
    read_existing,
    report_json,
    row_json,
    to_csv,
)
from lvnav_fusion.sweep.pareto import summarize
from lvnav_fusion.sweep.spec import FORMAT_VERSION, SweepSpec

__all__ = ['SweepOutcome', 'run_sweep']

def _report(spec: SweepSpec, points: Sequence[Point], rows_by_id: Mapping[str, dict],
            runs: list[dict[str, Any]], complete: bool) -> dict[str, Any]:
    rows = []
    for p in points:
        if p.id in rows_by_id:
            row = rows_by_id[p.id]
            row['index'] = p.index  # a reused row keeps its place in this sweep's grid
            row['cost'] = point_cost(spec, p.coords)
            rows.append(row)
    return {
        'format': FORMAT_VERSION,
        'sweep': spec.to_dict(),
        'complete': complete,
        'n_points': len(points),
        'n_done': len(rows),
        'n_ok': sum(r['status'] == 'ok' for r in rows),
        'n_failed': sum(r['status'] == 'failed' for r in rows),
        'runs': runs,
        'summary': summarize(spec, rows),
        'rows': rows,
    }


def _row_texts(rows: Sequence[Mapping[str, Any]],
               encoded: Mapping[str, tuple[str, Any, Any]]) -> list[str | None]:
    """Each row's JSON from the journal when the row still has the ``index`` and ``cost``
    it was journalled with (the same values and types; nothing else changes a row after
    :func:`_collect`); None: encode it again."""
    texts: list[str | None] = []
    for row in rows:
        entry = encoded.get(row['id'])
        same = (entry is not None and type(entry[1]) is type(row['index'])
                and entry[1] == row['index'] and type(entry[2]) is type(row['cost'])
                and entry[2] == row['cost'])
        texts.append(entry[0] if same else None)
    return texts


@dataclass
class SweepOutcome:
    """What :func:`run_sweep` did."""

    report: dict[str, Any]
    computed: int
    reused: int
    interrupted: bool
    wall_s: float


def _done_rows(spec: SweepSpec, out: Path, points: Sequence[Point], retry_failed: bool,
               log: Callable[[str], None]) -> dict[str, dict[str, Any]]:
    """The rows of ``out`` and its journal that this sweep reuses (id -> row)."""
    existing = read_existing(out)
    wanted = {p.id for p in points}
    dropped = sum(1 for i in existing if i not in wanted)
    if dropped:
        log(f'sweep: {dropped} row(s) in {out} belong to no point of this sweep; dropped')
    return {i: r for i, r in existing.items()
            if i in wanted and (r.get('status') == 'ok' or not retry_failed)}


def _collect(spec: SweepSpec, farm: _Farm, done: dict[str, dict[str, Any]], journal: Path,
             bar, encoded: dict[str, tuple[str, Any, Any]]) -> int:
    """Wait for the farm's tasks; journal and keep each finished row. Returns the count.

    ``encoded``: each journalled row's JSON with the ``index`` and ``cost`` it was
    written with, for the output (:func:`_row_texts`: a row is encoded once).
    """
    from distributed import as_completed

    computed = 0
    with open_journal(journal) as jf:
        for future in as_completed(farm.futures):
            rows = farm.collect(future)
            lines = []
            for row in rows:
                row['cost'] = point_cost(spec, row['point'])
                text = row_json(row)
                lines.append(text + '\n')
                encoded[row['id']] = (text, row['index'], row['cost'])
                done[row['id']] = row
            jf.write(''.join(lines))
            jf.flush()
            computed += len(rows)
            bar.update(len(rows))
    return computed


def _compute(spec: SweepSpec, todo: Sequence[Point], done: dict[str, dict[str, Any]],
             journal: Path, client, run_info: dict[str, Any], *, chunk_size: int | None,
             progress: bool, n_points: int, point_fn, log,
             encoded: dict[str, tuple[str, Any, Any]]) -> tuple[int, bool]:
    """Farm ``todo`` out on ``client``; ``(computed, interrupted)``."""
    from tqdm import tqdm

    n_workers = max(1, len(client.scheduler_info(n_workers=-1)['workers']))
    run_info.update(scheduler=client.scheduler.address, workers=n_workers)
    block = len(spec.axes[-1].values) if spec.axes else 1
    size = chunk_size or _auto_chunk(len(todo), n_workers, block)
    farm = _Farm(spec, todo, client, size, n_workers, point_fn)
    before = len(done)
    bar = tqdm(total=n_points, initial=before, unit='point', desc='sweep',
               disable=not progress, file=sys.stderr, dynamic_ncols=True)
    try:
        return _collect(spec, farm, done, journal, bar, encoded), False
    except KeyboardInterrupt:
        computed = len(done) - before
        log(f'sweep: interrupted; {computed} point(s) of this run kept, '
            'run again with the same --json to resume')
        client.cancel(farm.futures)
        return computed, True
    finally:
        bar.close()


def _close(client, cluster) -> None:
    with contextlib.suppress(Exception):
        client.close()
    if cluster is not None:
        with contextlib.suppress(Exception):
            cluster.close()


def run_sweep(spec: SweepSpec, out_json: str | os.PathLike, *, csv_path: str | None = None,
              scheduler: str | None = None, workers: int | None = None,
              client=None, chunk_size: int | None = None, retry_failed: bool = False,
              progress: bool = True, point_fn: Callable[..., Any] | None = None,
              log: Callable[[str], None] | None = None) -> SweepOutcome:
    """Run (or resume) a sweep on Dask and write its JSON (and CSV) table.

    ``client``: an existing ``distributed.Client`` to use (it is not closed); otherwise
    one is opened with :func:`open_client` from ``scheduler`` / ``workers`` and closed
    at the end. Rows already in ``out_json`` or its journal with the same point identity
    are reused (failed ones too, unless ``retry_failed``). Ctrl-C stops the sweep, keeps
    what finished and marks the output ``complete: false``.
    """
    log = log or (lambda msg: print(msg, file=sys.stderr))
    out = Path(out_json)
    points = grid(spec)
    done = _done_rows(spec, out, points, retry_failed, log)
    todo = [p for p in points if p.id not in done]
    log(f'sweep: {len(points)} point(s), {len(done)} already done, {len(todo)} to compute')
    run_info: dict[str, Any] = {'started': datetime.now(UTC).isoformat(timespec='seconds'),
                                'computed': 0, 'reused': len(done)}
    runs = [*_previous_runs(out), run_info]
    start = time.perf_counter()
    journal = journal_path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    computed, interrupted = 0, False
    encoded: dict[str, tuple[str, Any, Any]] = {}
    if todo:
        cluster = None
        own = client is None
        if own:
            client, cluster = open_client(scheduler, workers, log=log)
        try:
            computed, interrupted = _compute(
                spec, todo, done, journal, client, run_info, chunk_size=chunk_size,
                progress=progress, n_points=len(points), point_fn=point_fn, log=log,
                encoded=encoded)
        finally:
            if own:
                _close(client, cluster)
    wall = time.perf_counter() - start
    run_info.update(computed=computed, wall_s=wall, interrupted=interrupted)
    complete = not interrupted and all(p.id in done for p in points)
    report = _report(spec, points, done, runs, complete)
    _write_atomic(out, report_json(report, _row_texts(report['rows'], encoded)))
    journal.unlink(missing_ok=True)
    if csv_path:
        _write_atomic(Path(csv_path), to_csv(spec, report['rows']))
    log(f'sweep: {report["n_ok"]} ok, {report["n_failed"]} failed of {len(points)}; '
        f'computed {computed} in {wall:.1f} s -> {out}')
    return SweepOutcome(report=report, computed=computed, reused=len(done) - computed,
                        interrupted=interrupted, wall_s=wall)

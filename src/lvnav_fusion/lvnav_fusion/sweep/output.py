"""What a sweep writes: the journal of finished rows, the JSON (atomically), CSV, Parquet."""

from __future__ import annotations

import io
import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from lvnav_fusion.sweep.spec import SweepError, SweepSpec, _plain

__all__ = ['journal_path', 'open_journal', 'read_existing', 'report_json', 'row_json',
           'to_csv', 'write_parquet']

#: One row as a line of JSON: ``json.dumps``'s text (the same C encoder and options)
#: without its check for circular references (a row is plain data from the workers;
#: 46 instead of 55 us a gm-example row).
row_json = json.JSONEncoder(check_circular=False).encode


def report_json(report: Mapping[str, Any],
                texts: Sequence[str | None] | None = None) -> str:
    """The sweep's JSON text: its fields indented, each row on one line (JSON's C encoder
    writes a row; the indenting encoder is pure Python, 0.3 ms a gm-example row).

    ``texts``: per row, its :func:`row_json` text already made (the journal's line), or
    None to encode it here.
    """
    head = {k: v for k, v in report.items() if k != 'rows'}
    text = json.dumps({**head, 'rows': []}, indent=1)
    rows = report.get('rows') or []
    if not rows:
        return text + '\n'
    assert text.endswith('"rows": []\n}')
    texts = texts if texts is not None else [None] * len(rows)
    body = ',\n'.join('  ' + (t if t is not None else row_json(row))
                       for row, t in zip(rows, texts, strict=True))
    return text[:-len('[]\n}')] + '[\n' + body + '\n ]\n}\n'


def journal_path(out_json: str | os.PathLike) -> Path:
    """Where the rows of a running sweep are appended (one JSON object a line)."""
    return Path(str(out_json) + '.journal.jsonl')


def open_journal(path: Path):
    """The journal opened for appending; a line torn by a killed run is ended first, so
    the rows appended now stay readable."""
    handle = path.open('a', encoding='utf-8')
    if handle.tell() and not path.read_bytes().endswith(b'\n'):
        handle.write('\n')
    return handle


def read_existing(out_json: str | os.PathLike) -> dict[str, dict[str, Any]]:
    """Rows already computed for this output: the final JSON, then the journal (id -> row).

    A torn last line of the journal (a process killed mid-write) is ignored.
    """
    rows: dict[str, dict[str, Any]] = {}
    path = Path(out_json)
    if path.is_file():
        try:
            data = json.loads(path.read_text(encoding='utf-8'))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise SweepError(f'{path} exists but is not a sweep output ({exc}); '
                             'move it away or choose another --json') from None
        if not isinstance(data, dict) or not isinstance(data.get('rows'), list):
            raise SweepError(f'{path} exists but is not a sweep output (no rows); '
                             'move it away or choose another --json')
        rows.update({r['id']: r for r in data['rows'] if isinstance(r, dict) and 'id' in r})
    journal = journal_path(out_json)
    if journal.is_file():
        for line in journal.read_text(encoding='utf-8').splitlines():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(row, dict) and 'id' in row:
                rows[row['id']] = row
    return rows


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + '.tmp')
    tmp.write_text(text, encoding='utf-8')
    os.replace(tmp, path)


def _states_at(row: Mapping[str, Any]) -> list[tuple[float, str, dict[str, Any]]]:
    out = []
    for snap in row.get('budget') or []:
        for state, entry in snap['states'].items():
            out.append((snap['time_s'], state, entry))
    return out


def to_csv(spec: SweepSpec, rows: Sequence[Mapping[str, Any]]) -> str:
    """The results table: a row per point (configuration, RMS per state and time, top groups)."""
    import csv

    columns: list[str] = []
    for row in rows:
        for t, state, entry in _states_at(row):
            tag = f'{state}@{t:g}s'
            for col in (f'{tag}_rms_{entry["unit"]}', f'{tag}_filter_rms_{entry["unit"]}'):
                if col not in columns:
                    columns.append(col)
            for i in range(1, spec.top_groups + 1):
                for col in (f'{tag}_top{i}', f'{tag}_top{i}_fraction'):
                    if col not in columns:
                        columns.append(col)
    mc_cols: list[str] = []
    for row in rows:
        for col in _mc_columns(row):
            if col not in mc_cols:
                mc_cols.append(col)
    head = ['index', 'id', 'status', 'error', *spec.keys]
    if spec.costs is not None:
        head.append('cost')
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator='\n')
    writer.writerow(head + columns + mc_cols)
    for row in rows:
        cells: dict[str, Any] = {}
        for t, state, entry in _states_at(row):
            tag = f'{state}@{t:g}s'
            cells[f'{tag}_rms_{entry["unit"]}'] = entry['rms']
            cells[f'{tag}_filter_rms_{entry["unit"]}'] = math.sqrt(
                max(entry['filter_mean_square'], 0.0))
            ranked = sorted(entry['contributions'].items(),
                            key=lambda kv: -kv[1]['mean_square'])
            for i, (group, c) in enumerate(ranked[:spec.top_groups], start=1):
                cells[f'{tag}_top{i}'] = group
                cells[f'{tag}_top{i}_fraction'] = c['fraction']
        cells.update(_mc_columns(row))
        error = row.get('error') or {}
        line = [row['index'], row['id'], row['status'],
                f'{error.get("type")}: {error.get("message")}' if error else '']
        line += [_csv_value(row['point'].get(k)) for k in spec.keys]
        if spec.costs is not None:
            line.append(row.get('cost'))
        line += [cells.get(c, '') for c in columns + mc_cols]
        writer.writerow(line)
    return buf.getvalue()


def write_parquet(spec: SweepSpec, rows: Sequence[Mapping[str, Any]],
                  path: str | os.PathLike) -> None:
    """The CSV table of :func:`to_csv` as Parquet; needs ``pyarrow`` (not pinned in lvnav)."""
    try:
        import pyarrow.csv as pa_csv
        import pyarrow.parquet as pq
    except ImportError:
        raise SweepError('--parquet needs pyarrow, which is not installed; '
                         'use --csv (or install pyarrow)') from None
    table = pa_csv.read_csv(io.BytesIO(to_csv(spec, rows).encode('utf-8')))
    pq.write_table(table, str(path))


def _mc_columns(row: Mapping[str, Any]) -> dict[str, Any]:
    mc = row.get('monte_carlo') or {}
    cells = {}
    for t, states in zip(mc.get('times_s', []), mc.get('states', []), strict=False):
        for state, entry in states.items():
            cells[f'{state}@{t:g}s_mc_rms'] = entry['rms']
    return cells


def _csv_value(value: Any) -> Any:
    if isinstance(value, list | tuple | dict):
        return json.dumps(_plain(value))
    return value


def _previous_runs(out: Path) -> list[dict[str, Any]]:
    try:
        data = json.loads(out.read_text(encoding='utf-8'))
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        return []
    runs = data.get('runs') if isinstance(data, dict) else None
    return list(runs) if isinstance(runs, list) else []

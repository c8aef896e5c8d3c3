"""Run every benchmark (``bench/bench_*.py``), print a table, write bench/results.json.

Each module exposes ``run() -> dict[str, dict]``: ``{"<benchmark>": {"value": x,
"unit": "...", "baseline": y or None, "ratio": r or None, "what": "one line"}}``.
Baselines are measured in the same process, so ratios compare like with like. Each module
runs in a fresh Python process of its own (``run.py --module PATH --out JSON``), so its
figures do not depend on what ran before it: in one process the garbage of the earlier
modules (rclpy, Dask, ~millions of objects moved to the oldest generation by
``bench_latency``'s ``gc.freeze``) made each full collection of the last module's loops
slower, and its plain-loop baseline moved 165-278 points/s between runs (460 alone).
A module that fails is reported (and makes the exit code non-zero); the others still run.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _load(path: Path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _fmt(value) -> str:
    if value is None:
        return '-'
    if isinstance(value, float):
        return f'{value:.4g}'
    return str(value)


def _run_module(path: Path, out: Path) -> int:
    """Run one module's ``run()`` in this process and write its rows to ``out``."""
    got = _load(path).run()
    rows = {name: {k: row.get(k) for k in ('value', 'unit', 'baseline', 'ratio', 'what')}
            for name, row in got.items()}
    out.write_text(json.dumps(rows) + '\n', encoding='utf-8')
    return 0


def _in_own_process(path: Path) -> dict[str, dict] | None:
    """The rows of one module run in a fresh process (module docstring); None if it
    failed (its traceback is on stderr)."""
    with tempfile.TemporaryDirectory(prefix='lvnav-bench-') as tmp:
        out = Path(tmp) / 'rows.json'
        done = subprocess.run([sys.executable, str(Path(__file__).resolve()), '--module',
                               str(path), '--out', str(out)], check=False)
        if done.returncode != 0 or not out.exists():
            return None
        return json.loads(out.read_text(encoding='utf-8'))


def main(argv: list[str]) -> int:
    if argv[:1] == ['--module'] and len(argv) == 4 and argv[2] == '--out':
        return _run_module(Path(argv[1]), Path(argv[3]))
    only = set(argv)
    results: dict[str, dict] = {}
    failures = []
    for path in sorted(HERE.glob('bench_*.py')):
        if only and path.stem not in only and path.stem.removeprefix('bench_') not in only:
            continue
        start = time.perf_counter()
        got = _in_own_process(path)
        if got is None:  # reported; go on with the other benchmarks
            failures.append(path.name)
            continue
        results.update(got)
        print(f'# {path.name}: {time.perf_counter() - start:.1f} s', file=sys.stderr)
    width = max((len(n) for n in results), default=10)
    print(f'{"benchmark":<{width}}  {"value":>12} {"unit":<14} {"baseline":>12} {"ratio":>8}  what')
    for name, row in results.items():
        print(f'{name:<{width}}  {_fmt(row["value"]):>12} {row["unit"] or "":<14} '
              f'{_fmt(row["baseline"]):>12} {_fmt(row["ratio"]):>8}  {row["what"] or ""}')
    (HERE / 'results.json').write_text(json.dumps(results, indent=2) + '\n', encoding='utf-8')
    print(f'wrote {HERE / "results.json"}')
    if failures:
        print(f'benchmarks that failed: {", ".join(failures)}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))

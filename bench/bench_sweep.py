"""Benchmark of ``lvnav sweep``: points per second on Dask with 1 and 2 workers.

A 1,000-point budget sweep of the Chapter 2 example (``gm-example``: 10 x 10 x 10 values of
tau_r, r_r, q_r; 100 steps each) on a LocalCluster of 1, then 2, single-threaded worker
processes (loopback), made by ``lvnav sweep``'s own :func:`lvnav_fusion.sweep.open_client`.
The cluster is started, and lvnav imported in its workers, before the clock starts (both
reported apart as the start-up: a sweep pays them once, a plain loop in this process has
them done already). Baseline for 1 worker: the same budgets in a plain loop in this process
(no Dask), warmed by the same first points as the workers (``_warm``). The loop, the
1-worker and the 2-worker sweep run in turn, ``GM_ROUNDS`` times (each sweep on a new cluster);
each ratio is taken within a round, the medians of the rounds are reported (with their
range in the 'what' text): the host's speed drifts. "Budget share": the
time spent inside the batched budget (``lvnav_fusion.analysis.budget.compute`` +
``snapshot``, timed inside the workers) over workers x wall time; the rest is Dask
scheduling, pickling, the journal and the output. A small land-vehicle sweep (``sa-on``,
19-state reference system, 3000 steps a point) shows the rate for points that take seconds.

The machine has 2 cores shared with other work: the wall-clock rates move with the load
(reported). So the cost of Dask is also measured in CPU seconds, which the load does not
change: every CPU second the sweep's processes used (the client with the LocalCluster's
scheduler, the nannies, the workers) against the plain loop's CPU seconds for the same
points ("CPU efficiency": 1.0 = Dask costs nothing). The 2-worker scaling is reported
with the cores the workers actually got (worker CPU seconds / wall): with less than two
free cores, the scaling cannot reach 2.
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
import time
from typing import Any

import numpy as np

from lvnav_fusion.sweep import budget_point, grid, open_client, parse_sweep, run_sweep
from lvnav_fusion.sweep.farm import _auto_chunk

GM_1000 = {
    'preset': 'gm-example',
    'axes': {
        'tau_r': {'start': 0.5, 'stop': 2.0, 'num': 10},
        'r_r': {'start': 0.25, 'stop': 4.0, 'num': 10, 'scale': 'log'},
        'q_r': {'start': 0.25, 'stop': 4.0, 'num': 10, 'scale': 'log'},
    },
}
SA_ON_4 = {'preset': 'sa-on', 'axes': {'gps.mode': ['sa_on', 'dgps'],
                                       'odometer.nominal_scale_factor_m_per_pulse': [0.1, 0.2]}}
#: The bundled sensor-selection sweep (54 sa-on points: GPS service x gyro noise x odometer
#: resolution x outage length): points share work (sweep/reuse.py).
SELECTION = 'sensor-selection.yaml'


def _warm() -> None:
    """Import what a point needs and load the compiled kernels and the presets (a first
    point would otherwise): one short sa-on budget and one gm-example point, in the
    workers and, before the plain loop, in this process alike (the first 150 points of a
    cold loop ran at 207 points/s, the next at 460)."""
    from lvnav_fusion.analysis.budget import compute

    compute('sa-on', {'run.duration_s': 20.0, 'gps.outages': [[10.0, 20.0]]})
    gm = parse_sweep(GM_1000)
    budget_point(gm.preset, grid(gm)[0].overrides, gm.at)
    import lvnav_fusion.sweep.evaluate  # noqa: F401


def _selection():
    from importlib import resources

    from lvnav_fusion.sweep import load_sweep

    return load_sweep(resources.files('lvnav_fusion').joinpath('config', 'sweeps', SELECTION))


def _process_cpu() -> tuple[float, int]:
    return time.process_time(), os.getpid()


def _cpu_s(client) -> tuple[float, float]:
    """CPU seconds so far of ``(the workers, the nannies)``; a LocalCluster's nannies
    live in this process (counted with the client), its workers in their own."""
    workers = client.run(_process_cpu)
    nannies = client.run(_process_cpu, nanny=True)
    return (sum(cpu for cpu, _ in workers.values()),
            sum(cpu for cpu, pid in nannies.values() if pid != os.getpid()))


def _forget() -> None:
    """Empty this worker's reuse memo (each measured sweep starts from nothing)."""
    from lvnav_fusion.sweep import reuse

    reuse._PROCESS = None


def _reuse_counts() -> dict[str, int]:
    """What this worker's memo reused (``sweep/reuse.py``)."""
    from lvnav_fusion.sweep.reuse import process_reuse

    return dict(process_reuse().counts)


@contextlib.contextmanager
def _cluster(n_workers: int):
    """The sweep's own LocalCluster, started and warmed: ``(client, start-up seconds)``."""
    t0 = time.perf_counter()
    client, cluster = open_client(workers=n_workers, log=lambda msg: None)
    try:
        client.wait_for_workers(n_workers)
        client.run(_warm)
        yield client, time.perf_counter() - t0
    finally:
        client.close()
        cluster.close()


def _measure(client, spec, n_workers: int, point_fn=None) -> dict[str, float]:
    """One sweep on ``client`` (``point_fn``: ``budget_point`` = every point alone, no
    reuse; None = the sweep's own evaluation, with reuse) and its CPU seconds."""
    client.run(_forget)
    worker0, nanny0 = _cpu_s(client)
    client0 = time.process_time()
    with tempfile.TemporaryDirectory(prefix='lvnav-bench-sweep-') as tmp:
        outcome = run_sweep(spec, f'{tmp}/sweep.json', client=client, progress=False,
                            point_fn=point_fn, log=lambda msg: None)
    client_cpu = time.process_time() - client0
    worker1, nanny1 = _cpu_s(client)
    counts = list(client.run(_reuse_counts).values())
    reused = {k: sum(c[k] for c in counts) for k in counts[0]}
    rows = outcome.report['rows']
    assert outcome.report['n_ok'] == len(rows) == len(grid(spec)), 'a benchmark point failed'
    budget_s = sum(r['budget_s'] for r in rows)
    worker_cpu = worker1 - worker0
    n_tasks = math.ceil(len(rows) / _auto_chunk(len(rows), n_workers,
                                                len(spec.axes[-1].values)))
    return {'points_per_s': len(rows) / outcome.wall_s, 'wall_s': outcome.wall_s,
            'share': budget_s / (n_workers * outcome.wall_s),
            'cpu_s': worker_cpu + (nanny1 - nanny0) + client_cpu,
            'worker_cpu_s': worker_cpu, 'client_cpu_s': client_cpu + (nanny1 - nanny0),
            'point_cpu_s': sum(r['cpu_s'] for r in rows),
            'cores': worker_cpu / outcome.wall_s, 'n': len(rows), 'tasks': n_tasks,
            **reused}


def _sweep_on(spec, n_workers: int) -> dict[str, float]:
    with _cluster(n_workers) as (client, startup):
        return {**_measure(client, spec, n_workers), 'startup_s': startup}


def _mean(runs: list[dict[str, float]]) -> dict[str, float]:
    return {k: sum(r[k] for r in runs) / len(runs) for k in runs[0]}


def _reuse_ab(specs, n_workers: int = 2, rounds: int = 2) -> list[tuple[dict, dict]]:
    """Each sweep with the sweep's reuse and with every point computed alone, alternated
    ``rounds`` times on one cluster (the load drifts): ``[(reuse, alone), ...]``."""
    out = []
    with _cluster(n_workers) as (client, _):
        for spec in specs:
            runs: dict[bool, list] = {True: [], False: []}
            for _ in range(rounds):
                for reuse in (True, False):
                    runs[reuse].append(_measure(client, spec, n_workers,
                                                None if reuse else budget_point))
            out.append((_mean(runs[True]), _mean(runs[False])))
    return out


def _serial(spec, n: int | None = None) -> tuple[float, float]:
    """``(points/s, CPU seconds a point)`` of a plain loop over the first ``n`` points,
    each computed alone (``lvnav budget``'s work, no reuse between points)."""
    points = grid(spec)[:n]
    t0, c0 = time.perf_counter(), time.process_time()
    for p in points:
        budget_point(spec.preset, p.overrides, spec.at)
    return len(points) / (time.perf_counter() - t0), (time.process_time() - c0) / len(points)


def _row(value, unit, what, baseline=None, ratio=None) -> dict[str, Any]:
    return {'value': value, 'unit': unit, 'baseline': baseline, 'ratio': ratio, 'what': what}


def _sa_on_rows(name: str, label: str, reuse: dict[str, float],
                alone: dict[str, float]) -> dict[str, dict[str, Any]]:
    """The rows of an sa-on sweep on 2 workers: rate, CPU a point, Dask's share; with
    the sweep's reuse against every point computed alone, same cluster, alternated."""
    n = reuse['n']
    cpu, cpu_alone = reuse['cpu_s'] / n, alone['cpu_s'] / n
    load = os.getloadavg()[0]
    return {
        f'sweep_{name}_points_per_s_2workers': _row(
            reuse['points_per_s'], 'points/s', f'{label}, 2 workers ({reuse["cores"]:.2f} '
            f'cores, load average {load:.1f}); baseline: the same sweep with every point '
            f'computed alone ({alone["cores"]:.2f} cores); idle 2-core rate = 2 / CPU a '
            f'point: {2.0 / cpu:.1f} (alone {2.0 / cpu_alone:.1f}) points/s',
            alone['points_per_s'], reuse['points_per_s'] / alone['points_per_s']),
        f'sweep_{name}_cpu_per_point': _row(
            cpu, 's', f'{label}: every CPU s of the sweep / points (workers '
            f'{reuse["worker_cpu_s"] / n:.3f}, of which inside the points '
            f'{reuse["point_cpu_s"] / n:.3f}; client + scheduler + nannies '
            f'{reuse["client_cpu_s"] / n:.3f}); baseline: every point computed alone',
            cpu_alone, cpu_alone / cpu),
        f'sweep_{name}_dask_overhead_share': _row(
            1.0 - reuse['point_cpu_s'] / reuse['cpu_s'], 'fraction',
            f'{label}: 1 - CPU inside the points (timed in the workers) / every CPU s of '
            f'the sweep; {n / reuse["tasks"]:.1f} points a task ({reuse["tasks"]:.0f} tasks); '
            f'the workers reused {reuse["prefix_hits"]:.0f} runs as prefixes of '
            f'{reuse["runs"]:.0f}, {reuse["filter_hits"]:.0f} filter passes, '
            f'{reuse["linearize_hits"]:.0f} linearized filters (means of the rounds)'),
    }


#: Rounds of the gm-example figures (the loop, 1 worker, 2 workers, in turn): the host's
#: speed drifts between seconds (one sweep ran at 430 points/s, the next at 685), so each
#: ratio is taken within a round and the median of the rounds is reported.
GM_ROUNDS = 3


def _gm_rounds(gm) -> tuple[list[dict[str, Any]], float]:
    """``GM_ROUNDS`` rounds of (plain loop over 150 points, the 1-worker sweep, the
    2-worker sweep), each sweep on a cluster of its own started for it (an idle cluster
    kept up would add its schedulers' and nannies' ticks to this process's CPU, which
    the overhead share counts); the median start-up seconds of the 2-worker cluster."""
    rounds, startups = [], []
    for _ in range(GM_ROUNDS):
        loop, cpu_point = _serial(gm, 150)
        one = _sweep_on(gm, 1)
        two = _sweep_on(gm, 2)
        startups.append(two['startup_s'])
        rounds.append({'loop': loop, 'cpu_point': cpu_point, 'one': one, 'two': two,
                       'vs_loop': one['points_per_s'] / loop,
                       'scaling': two['points_per_s'] / one['points_per_s'],
                       'share_one': 1.0 - one['point_cpu_s'] / one['cpu_s'],
                       'share_two': 1.0 - two['point_cpu_s'] / two['cpu_s']})
    return rounds, _median(startups)


def _median(values) -> float:
    return float(np.median(list(values)))


def _spread(rounds, key: str, fmt: str = '.2f') -> str:
    """``median (min-max over the rounds)`` of one per-round figure."""
    vals = [r[key] for r in rounds]
    return f'{_median(vals):{fmt}} ({min(vals):{fmt}}-{max(vals):{fmt}})'


def run() -> dict[str, dict[str, Any]]:
    load = os.getloadavg()[0]
    gm, lv = parse_sweep(GM_1000), parse_sweep(SA_ON_4)
    _warm()                                            # as the workers are
    rounds, startup = _gm_rounds(gm)
    sa_on = _sweep_on(lv, 2)
    (lv_reuse, lv_alone), (sel_reuse, sel_alone) = _reuse_ab([lv, _selection()])
    load_end = os.getloadavg()[0]
    med = {k: _median(r[k] for r in rounds) for k in ('loop', 'cpu_point', 'vs_loop',
                                                      'scaling', 'share_one', 'share_two')}
    one = {k: _median(r['one'][k] for r in rounds) for k in rounds[0]['one']}
    two = {k: _median(r['two'][k] for r in rounds) for k in rounds[0]['two']}
    eff = {k: med['cpu_point'] * r['n'] / r['cpu_s'] for k, r in (('one', one), ('two', two))}
    of = f'median of {GM_ROUNDS} rounds (loop, 1 worker, 2 workers in turn, a new cluster each)'
    return {
        'sweep_gm1000_points_per_s_1worker': _row(
            one['points_per_s'], 'points/s', f'1000-point gm-example budget sweep, 1 Dask '
            f'worker, {of}; baseline: plain loop over 150 points in each round; ratio: the '
            f"median of the rounds' ratios, {_spread(rounds, 'vs_loop')}",
            med['loop'], med['vs_loop']),
        'sweep_gm1000_points_per_s_2workers': _row(
            two['points_per_s'], 'points/s', f'same sweep, 2 workers; ratio = scaling over '
            f"1 worker in each round, {_spread(rounds, 'scaling')}; the workers got "
            f'{one["cores"]:.2f} / {two["cores"]:.2f} cores (load average {load:.1f} at the '
            f'start, {load_end:.1f} at the end)',
            one['points_per_s'], med['scaling']),
        'sweep_gm1000_cpu_efficiency_1worker': _row(
            eff['one'], 'fraction', 'plain-loop CPU s of the points / every CPU s of the '
            '1-worker sweep (this process: client, scheduler, nannies; the worker); above '
            '1: the sweep reuses work between points (gm-example varies the truth only, '
            'every point shares one filter pass), Dask overhead in the rows below'),
        'sweep_gm1000_cpu_efficiency_2workers': _row(
            eff['two'], 'fraction', 'the same, 2 workers'),
        'sweep_gm1000_dask_overhead_share_1worker': _row(
            med['share_one'], 'fraction', '1 - CPU inside the points (timed in the worker) '
            f"/ every CPU s of the 1-worker sweep, {_spread(rounds, 'share_one', '.3f')}; "
            f'{one["n"] / one["tasks"]:.0f} points a task'),
        'sweep_gm1000_dask_overhead_share_2workers': _row(
            med['share_two'], 'fraction', 'the same, 2 workers, '
            f"{_spread(rounds, 'share_two', '.3f')}; {two['n'] / two['tasks']:.0f} points a task"),
        'sweep_gm1000_budget_share_1worker': _row(
            one['share'], 'fraction', 'time inside the batched budget / (workers x wall), '
            '1 worker'),
        'sweep_gm1000_budget_share_2workers': _row(
            two['share'], 'fraction', 'time inside the batched budget / (workers x wall), '
            '2 workers'),
        'sweep_cluster_startup_2workers': _row(
            startup, 's', 'LocalCluster start with 2 worker processes and lvnav '
            'imported in them (not in the points/s)'),
        'sweep_sa_on_points_per_s_2workers': _row(
            sa_on['points_per_s'], 'points/s', f'4-point sa-on (19-state) budget sweep, 2 '
            f'workers ({sa_on["cores"]:.2f} cores); budget share {sa_on["share"]:.2f}'),
        **_sa_on_rows('sa_on4', '4-point sa-on (GPS service x odometer resolution: '
                      'nothing to share)', lv_reuse, lv_alone),
        **_sa_on_rows('selection54', f'54-point sa-on {SELECTION}', sel_reuse, sel_alone),
    }


if __name__ == '__main__':
    for name, row in run().items():
        print(f'{name}: {row["value"]:.4g} {row["unit"]} (baseline {row["baseline"]}, '
              f'ratio {row["ratio"]})')

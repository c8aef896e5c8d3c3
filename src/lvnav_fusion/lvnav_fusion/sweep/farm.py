"""The Dask side of a sweep: the client (a LocalCluster or an existing scheduler) and the
tasks (chunks of points, batches of Monte Carlo seeds) with the assembly of their rows."""

from __future__ import annotations

import math
import pickle
from collections.abc import Callable, Sequence
from typing import Any

from lvnav_fusion.sweep.evaluate import (
    _empty_row,
    _failure,
    _mc_batch,
    aggregate_monte_carlo,
    evaluate_chunk,
)
from lvnav_fusion.sweep.grid import Point, tasks_for
from lvnav_fusion.sweep.spec import SweepError, SweepSpec

__all__ = ['open_client']



def _bokeh_available() -> bool:
    try:
        import bokeh  # noqa: F401
    except ImportError:
        return False
    return True


def _local_config(dashboard: bool) -> dict[str, Any]:
    """Dask settings of the sweep's LocalCluster (the nanny hands them to the workers).

    Dask's background work costs CPU per second of wall time, whatever the tasks do:
    each process's event loop "tick" every 20 ms, the system monitor every 0.5 s, the
    nanny's memory check every 0.1 s; and the workers' statistical profiler samples the
    task's stack every 10 ms. On gm-example points (~10-30 ms) that was ~0.05 core in the
    client's process (a LocalCluster's scheduler and nannies live there), 6 ms a point at
    load 10, plus ~8 % of the worker's time: 1 s ticks, 1 s memory checks, a 5 s system
    monitor and no profiler bring the first to ~0.016 core (1.4 ms a point).
    With a dashboard (bokeh installed) the monitor and the profiler keep their defaults,
    which its pages plot. An existing cluster is used as it is configured.
    """
    quiet: dict[str, Any] = {'distributed.admin.tick.interval': '1s',
                             'distributed.worker.memory.monitor-interval': '1s'}
    if not dashboard:
        quiet.update({'distributed.worker.profile.enabled': False,
                      'distributed.admin.system-monitor.interval': '5s'})
    return quiet


def open_client(scheduler: str | None = None, workers: int | None = None,
                log: Callable[[str], None] = print):
    """A Dask client: on an existing cluster (``scheduler``), or on a new LocalCluster.

    The LocalCluster has ``workers`` single-threaded worker processes (default: one per
    CPU the process may use, ``dask.system.CPU_COUNT``: ``os.cpu_count()`` within the
    CPU affinity and cgroup limits) and listens on 127.0.0.1 only. Its dashboard needs bokeh;
    without it the cluster is made with ``dashboard_address=None`` and this is printed.
    Returns ``(client, cluster)``; ``cluster`` is None for an existing cluster (left
    unchanged: no workers added or removed).
    """
    from distributed import Client, LocalCluster

    if scheduler:
        if workers is not None:
            raise SweepError('--workers sizes a local cluster; an existing cluster '
                             '(--scheduler) is used unchanged')
        try:
            client = Client(scheduler, timeout='10s')
        except OSError as exc:
            raise SweepError(f'cannot connect to the Dask scheduler {scheduler}: {exc}') from None
        client.wait_for_workers(1, timeout=60)
        info = client.scheduler_info(n_workers=-1)
        n = len(info['workers'])
        dash = (client.dashboard_link if 'dashboard' in info.get('services', {})
                else 'none (the scheduler serves none)')
        log(f'dask: scheduler {scheduler}, {n} worker(s); dashboard: {dash}')
        return client, None
    if workers is not None and workers < 1:
        raise SweepError(f'--workers must be >= 1, got {workers}')
    import dask
    from dask.system import CPU_COUNT  # os.cpu_count() within affinity and cgroup limits

    n = workers or CPU_COUNT or 1
    has_bokeh = _bokeh_available()
    with dask.config.set(_local_config(has_bokeh)):
        cluster = LocalCluster(
            n_workers=n, threads_per_worker=1, processes=True, host='127.0.0.1',
            dashboard_address='127.0.0.1:0' if has_bokeh else None,
            # Without a dashboard the scheduler still serves /health and /metrics over
            # HTTP, by default on port 8787 (a warning and another port when that is
            # taken): a free loopback port instead.
            scheduler_kwargs={'dashboard_address': '127.0.0.1:0'},
        )
        client = Client(cluster)
    dash = (cluster.dashboard_link if has_bokeh
            else 'off (bokeh is not installed: LocalCluster(dashboard_address=None))')
    log(f'dask: LocalCluster {cluster.scheduler_address}, {n} worker process(es) x 1 thread; '
        f'dashboard: {dash}')
    return client, cluster


#: The most points a task takes by default. A task costs Dask ~10-15 ms of CPU (worker
#: and client) besides its points: at 50 points of ~3 ms (gm-example) that was 10 % of
#: the sweep; 250 of them are under a second.
MAX_CHUNK = 250
#: Tasks per worker by default: enough that an idle worker takes a loaded one's last
#: chunk, few enough that Dask's per-task CPU stays small. 8 a worker cost 1,000
#: gm-example points 18-24 % of the sweep's CPU on 1 worker and 20-22 % on 2; 4 a worker
#: 11 % and 12-13 % (and 2 workers ran 897 against 736 points/s; A/B in one process,
#: 2026-12-18).
TASKS_PER_WORKER = 4


def _auto_chunk(n_points: int, n_workers: int, block: int = 1) -> int:
    """Points per Dask task: about :data:`TASKS_PER_WORKER` tasks per worker, at most
    :data:`MAX_CHUNK` points a task; a multiple of ``block`` (the last axis's length: its
    points are neighbours in the grid, and a task's points reuse each other's work,
    :mod:`.reuse`) while that leaves at least two tasks per worker."""
    size = max(1, min(MAX_CHUNK, math.ceil(n_points / max(1, TASKS_PER_WORKER * n_workers))))
    if block > 1 and n_points >= 2 * max(1, n_workers) * block:
        size = math.ceil(size / block) * block
    return size


def _homes(client, n_chunks: int) -> list[list[str] | None]:
    """A preferred worker per chunk: the grid cut into one contiguous share per worker,
    so neighbouring points (which share work, :mod:`.reuse`: a worker's memo) mostly
    run in one process. A preference only (``allow_other_workers``): Dask still moves
    chunks to an idle worker."""
    workers = sorted(client.scheduler_info(n_workers=-1)['workers'])
    if len(workers) < 2:
        return [None] * n_chunks
    return [[workers[i * len(workers) // n_chunks]] for i in range(n_chunks)]


def _packed_chunk(tasks: Sequence[Any], point_fn) -> bytes:
    """:func:`evaluate_chunk` as a Dask task: its rows pickled into one bytes object.

    Dask sends a list of dicts item by item: it walks every row to size it
    (``dask.sizeof``), pickles each one apart, and the client unpickles them one by one;
    for 125 ``gm-example`` rows (~0.35 kB each) that was most of the per-point CPU of
    the worker's and the client's event loops. One bytes object is sized and sent as
    it is: one ``pickle.loads`` in the client.
    """
    return pickle.dumps(evaluate_chunk(tasks, point_fn), protocol=pickle.HIGHEST_PROTOCOL)


class _Farm:
    """The Dask tasks of a sweep and the assembly of their results into rows.

    Budgets go in chunks of points (:func:`evaluate_chunk`). Monte Carlo runs go in
    batches of seeds, each its own task, so that the runs of one point spread over the
    cluster; a point's row is complete when its budget and all its batches are back.
    """

    def __init__(self, spec: SweepSpec, todo: Sequence[Point], client, chunk_size: int,
                 n_workers: int, point_fn) -> None:
        self.spec = spec
        self.futures: list[Any] = []
        self.kind: dict[str, tuple[str, Any]] = {}
        self.pending: dict[str, dict[str, Any]] = {}
        if spec.budget:
            budget_tasks = tasks_for(spec, todo, monte_carlo_runs=0)
            starts = range(0, len(budget_tasks), chunk_size)
            homes = _homes(client, len(starts))
            for i, home in zip(starts, homes, strict=True):
                chunk = budget_tasks[i:i + chunk_size]
                f = client.submit(_packed_chunk, chunk, point_fn, pure=False,
                                  workers=home, allow_other_workers=home is not None)
                self.futures.append(f)
                self.kind[f.key] = ('budget', chunk)
        runs = spec.monte_carlo_runs
        if runs:
            batch = max(1, math.ceil(runs / (2 * n_workers)))
            for task in tasks_for(spec, todo):
                seeds = list(range(spec.monte_carlo_seed, spec.monte_carlo_seed + runs))
                batches = [seeds[i:i + batch] for i in range(0, runs, batch)]
                self.pending[task.point.id] = {
                    'task': task, 'row': None if spec.budget else _empty_row(task),
                    'batches': [None] * len(batches), 'left': len(batches), 'mc_s': 0.0}
                for b, seeds_b in enumerate(batches):
                    f = client.submit(_mc_batch, spec.preset, task.point.overrides, spec.at,
                                      seeds_b, pure=False)
                    self.futures.append(f)
                    self.kind[f.key] = ('mc', (task.point.id, b))

    def collect(self, future) -> list[dict[str, Any]]:
        """The rows completed by one finished future (possibly none yet)."""
        what, info = self.kind[future.key]
        if what == 'budget':
            try:
                rows = pickle.loads(future.result())
            except Exception as exc:  # the task itself failed (a worker died, unpicklable)
                rows = [{**_empty_row(t), 'status': 'failed', 'error': _failure(exc),
                         'host': 'unknown'} for t in info]
            if not self.spec.monte_carlo_runs:
                return rows
            for row in rows:
                self.pending[row['id']]['row'] = row
            return [r for r in (self._finish(row['id']) for row in rows) if r is not None]
        point_id, b = info
        entry = self.pending[point_id]
        try:
            errors, seconds = future.result()
            entry['batches'][b] = errors
            entry['mc_s'] += seconds
        except Exception as exc:
            entry['batches'][b] = exc
        entry['left'] -= 1
        done = self._finish(point_id)
        return [done] if done is not None else []

    def _finish(self, point_id: str) -> dict[str, Any] | None:
        entry = self.pending[point_id]
        row = entry['row']
        if row is None or entry['left']:
            return None
        failed = [b for b in entry['batches'] if isinstance(b, BaseException)]
        if failed and row['status'] == 'ok':
            row['status'] = 'failed'
            row['error'] = _failure(failed[0])
        elif not failed:
            runs = [run for batch in entry['batches'] for run in batch]
            row['monte_carlo'] = aggregate_monte_carlo(runs, self.spec.monte_carlo_seed)
        row['monte_carlo_s'] = entry['mc_s']
        del self.pending[point_id]
        return row

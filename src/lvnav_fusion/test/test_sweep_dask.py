"""``lvnav sweep`` on Dask: every point against ``lvnav budget``, an external cluster,
failures, interruption and resume.

The sweeps use the ``gm-example`` preset (Section 2.3): each budget takes milliseconds,
so a dozen points cost little more than the cluster start-up. Every Dask process listens
on 127.0.0.1 only.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import time
from importlib import resources
from pathlib import Path

import pytest
import yaml

from lvnav_fusion.sweep import grid, journal_path, load_sweep, run_sweep
from lvnav_sim.cli import main as lvnav

GM_SWEEP = resources.files('lvnav_fusion').joinpath('config', 'sweeps', 'gm-example.yaml')


@pytest.fixture(scope='module')
def client():
    """A LocalCluster with two single-threaded worker processes on loopback."""
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           host='127.0.0.1', dashboard_address=None,
                           scheduler_kwargs={'dashboard_address': '127.0.0.1:0'})
    dask_client = Client(cluster)
    yield dask_client
    dask_client.close()
    cluster.close()


def _direct_budget(tmp_path: Path, preset: str, overrides: dict, at: float | None) -> dict:
    """What ``lvnav budget --preset P --set K=V ... [--at S] --json F`` writes."""
    out = tmp_path / 'direct.json'
    argv = ['budget', '--preset', preset, '--json', str(out)]
    for key, value in overrides.items():
        argv += ['--set', f'{key}={value}']
    if at is not None:
        argv += ['--at', repr(at)]
    assert lvnav(argv) == 0
    return json.loads(out.read_text(encoding='utf-8'))


def _assert_same_budget(got: dict, want: dict) -> None:
    """The same snapshot: identical keys, strings, groups; numbers equal to 1e-9 relative,
    or within 1e-12 of the state's total mean square (a source whose share has decayed
    to 1e-25 may differ in its last digits when BLAS threading differs: Dask workers run
    with OMP_NUM_THREADS=1)."""
    assert sorted(got) == sorted(want)
    assert {k: v for k, v in got.items() if k != 'states'} == {
        k: v for k, v in want.items() if k != 'states'}
    assert sorted(got['states']) == sorted(want['states'])
    for state, w in want['states'].items():
        g = got['states'][state]
        scale = max(w['mean_square'], w['filter_mean_square'])

        def close(a, b, tol=1e-12 * scale):
            return math.isclose(a, b, rel_tol=1e-9, abs_tol=tol)

        assert g['unit'] == w['unit']
        assert close(g['rms'], w['rms'], 0.0), (state, g['rms'], w['rms'])
        for key in ('mean_square', 'filter_mean_square'):
            assert close(g[key], w[key]), (state, key, g[key], w[key])
        assert list(g['contributions']) == list(w['contributions'])
        for group, c in w['contributions'].items():
            assert close(g['contributions'][group]['mean_square'], c['mean_square']), (
                state, group, g['contributions'][group], c)
            assert close(g['contributions'][group]['fraction'], c['fraction'], 1e-12), (
                state, group, g['contributions'][group], c)


def _check_every_point_against_lvnav_budget(tmp_path: Path, spec, report: dict) -> None:
    rows = {r['index']: r for r in report['rows']}
    assert sorted(rows) == list(range(len(grid(spec))))
    for point in grid(spec):
        row = rows[point.index]
        assert row['status'] == 'ok', row['error']
        times = spec.at if spec.at is not None else (None,)
        for snap, t in zip(row['budget'], times, strict=True):
            _assert_same_budget(snap, _direct_budget(tmp_path, spec.preset, point.overrides, t))


def test_dozen_point_sweep_on_two_local_workers_matches_lvnav_budget(client, tmp_path, capsys):
    spec = load_sweep(GM_SWEEP)
    assert len(grid(spec)) == 12
    outcome = run_sweep(spec, tmp_path / 'sweep.json', client=client, progress=False)
    report = json.loads((tmp_path / 'sweep.json').read_text(encoding='utf-8'))
    assert outcome.computed == 12 and report['complete'] and report['n_ok'] == 12
    assert len({r['host'] for r in report['rows']}) == 2  # both workers took points
    _check_every_point_against_lvnav_budget(tmp_path, spec, report)


def test_failed_point_is_recorded_and_the_sweep_goes_on(client, tmp_path):
    sweep = tmp_path / 'bad.yaml'
    sweep.write_text(yaml.safe_dump({
        'preset': 'gm-example', 'set': {'duration_s': 10.0},
        'axes': {'tau_r': [0.5, 'fast', 2.0], 'r_r': [1.0, 2.0]},
    }), encoding='utf-8')
    outcome = run_sweep(load_sweep(sweep), tmp_path / 'out.json', client=client,
                        progress=False)
    report = outcome.report
    failed = [r for r in report['rows'] if r['status'] == 'failed']
    assert report['complete'] and report['n_ok'] == 4 and report['n_failed'] == 2
    assert {r['point']['tau_r'] for r in failed} == {'fast'}
    assert failed[0]['error']['type'] == 'BudgetError'
    assert "tau_r: 'fast' is not a number" in failed[0]['error']['message']


def test_cli_exit_code_is_one_when_a_point_failed(client, tmp_path, capsys):
    sweep = tmp_path / 'bad.yaml'
    sweep.write_text(yaml.safe_dump({'preset': 'gm-example', 'set': {'duration_s': 5.0},
                                     'axes': {'tau_r': [1.0, 'x']}}), encoding='utf-8')
    code = lvnav(['sweep', str(sweep), '--json', str(tmp_path / 'o.json'), '--no-progress',
                  '--scheduler', client.scheduler.address])
    assert code == 1
    assert "failed point 1 {'tau_r': 'x'}: BudgetError" in capsys.readouterr().out


def test_cli_rejects_a_bad_sweep_file_with_exit_code_two(tmp_path, capsys):
    sweep = tmp_path / 'bad.yaml'
    sweep.write_text('preset: gm-example\naxes: {tau_r: {start: 1, stop: 2}}\n',
                     encoding='utf-8')
    assert lvnav(['sweep', str(sweep), '--json', str(tmp_path / 'o.json')]) == 2
    assert 'give exactly one of num and step' in capsys.readouterr().err


def test_workers_and_scheduler_together_are_refused(client, tmp_path, capsys):
    code = lvnav(['sweep', str(GM_SWEEP), '--json', str(tmp_path / 'o.json'),
                  '--scheduler', client.scheduler.address, '--workers', '2'])
    assert code == 2
    assert 'an existing cluster (--scheduler) is used unchanged' in capsys.readouterr().err


def test_csv_table_has_a_row_per_point(client, tmp_path):
    spec = load_sweep(GM_SWEEP)
    run_sweep(spec, tmp_path / 's.json', csv_path=str(tmp_path / 's.csv'), client=client,
              progress=False)
    lines = (tmp_path / 's.csv').read_text(encoding='utf-8').strip().split('\n')
    assert len(lines) == 13
    assert lines[0].startswith('index,id,status,error,tau_r,r_r,cost,x@2s_rms_1,')


def test_plots_are_written_for_a_finished_sweep(client, tmp_path):
    from lvnav_fusion.sweep.plots import write_plots

    outcome = run_sweep(load_sweep(GM_SWEEP), tmp_path / 's.json', client=client,
                        progress=False)
    written = write_plots(outcome.report, tmp_path / 'plots')
    assert [p.name for p in written] == ['accuracy.png', 'sensitivity.png', 'pareto.png']
    assert all(p.stat().st_size > 10_000 for p in written)


# --- resume


def _rows_by_id(path: Path) -> dict[str, dict]:
    return {r['id']: r for r in json.loads(path.read_text(encoding='utf-8'))['rows']}


def test_resume_from_a_journal_recomputes_only_the_missing_points(client, tmp_path):
    """A process killed outright leaves only the journal (maybe with a torn last line)."""
    spec = load_sweep(GM_SWEEP)
    out = tmp_path / 'sweep.json'
    run_sweep(spec, out, client=client, progress=False)
    first = _rows_by_id(out)
    kept = list(first.values())[:5]
    journal_path(out).write_text(''.join(json.dumps(r) + '\n' for r in kept) + '{"id": "to',
                                 encoding='utf-8')
    out.unlink()
    outcome = run_sweep(spec, out, client=client, progress=False)
    assert (outcome.computed, outcome.reused) == (7, 5)
    again = _rows_by_id(out)
    assert all(again[r['id']] == r for r in kept)  # reused verbatim, not recomputed
    assert not journal_path(out).exists()


def test_rerunning_a_finished_sweep_computes_nothing(client, tmp_path):
    spec = load_sweep(GM_SWEEP)
    out = tmp_path / 'sweep.json'
    run_sweep(spec, out, client=client, progress=False)
    outcome = run_sweep(spec, out, client=client, progress=False)
    assert (outcome.computed, outcome.reused) == (0, 12)
    assert len(outcome.report['runs']) == 2


def test_retry_failed_recomputes_only_the_failed_points(client, tmp_path):
    sweep = tmp_path / 'bad.yaml'
    sweep.write_text(yaml.safe_dump({'preset': 'gm-example', 'set': {'duration_s': 5.0},
                                     'axes': {'tau_r': [1.0, 'x', 2.0]}}), encoding='utf-8')
    spec = load_sweep(sweep)
    run_sweep(spec, tmp_path / 'o.json', client=client, progress=False)
    assert run_sweep(spec, tmp_path / 'o.json', client=client, progress=False).computed == 0
    again = run_sweep(spec, tmp_path / 'o.json', client=client, progress=False,
                      retry_failed=True)
    assert again.computed == 1


def _wait_for(condition, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f'timed out after {timeout_s} s waiting for {what}')
        time.sleep(0.05)


def _journal_lines(out: Path) -> int:
    path = journal_path(out)
    return path.read_text(encoding='utf-8').count('\n') if path.exists() else 0


def test_interrupted_sweep_resumes_without_recomputing_finished_points(client, tmp_path):
    """Ctrl-C (SIGINT to the whole process group, as a terminal sends it) mid-sweep."""
    sweep = tmp_path / 'slow.yaml'
    sweep.write_text(yaml.safe_dump({
        'preset': 'gm-example', 'set': {'duration_s': 100.0, 'T': 0.1},
        # 120 points of ~20 ms (compiled kernels; ~0.15 s before): the SIGINT, ~0.05 s
        # after the third point, must find most of them still to do (with 12 points the
        # sweep could finish first and exit 0)
        'axes': {'tau_r': [0.5 + 0.1 * i for i in range(12)],
                 'r_r': [0.5 * (i + 1) for i in range(10)]},
    }), encoding='utf-8')
    n_points = 120
    out = tmp_path / 'slow.json'
    log = (tmp_path / 'stderr.txt').open('w', encoding='utf-8')
    proc = subprocess.Popen(
        [sys.executable, '-m', 'lvnav_sim.cli', 'sweep', str(sweep), '--json', str(out),
         '--workers', '1', '--chunk-size', '1'],
        stdout=subprocess.DEVNULL, stderr=log, start_new_session=True, env=os.environ.copy())
    try:
        _wait_for(lambda: _journal_lines(out) >= 3, 120, 'three finished points')
        os.killpg(proc.pid, signal.SIGINT)
        assert proc.wait(timeout=60) == 130
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        log.close()
    stderr = (tmp_path / 'stderr.txt').read_text(encoding='utf-8')
    assert 'interrupted' in stderr and 'point/s' in stderr  # the tqdm bar ran
    assert 'LocalCluster tcp://127.0.0.1:' in stderr  # loopback only
    from lvnav_fusion.sweep.farm import _bokeh_available

    assert ('dashboard: http://127.0.0.1:' if _bokeh_available()
            else 'dashboard: off (bokeh is not installed') in stderr
    partial = json.loads(out.read_text(encoding='utf-8'))
    assert partial['complete'] is False
    finished = {r['id']: r for r in partial['rows'] if r['status'] == 'ok'}
    assert 3 <= len(finished) < n_points
    outcome = run_sweep(load_sweep(sweep), out, client=client, progress=False)
    assert outcome.report['complete'] and outcome.report['n_ok'] == n_points
    assert outcome.computed == n_points - len(partial['rows'])
    resumed = _rows_by_id(out)
    assert all(resumed[i] == r for i, r in finished.items())


# --- an existing cluster: `dask scheduler` and `dask worker` as separate processes


@pytest.fixture
def external_scheduler(tmp_path):
    """``dask scheduler`` and ``dask worker`` (two worker processes) on 127.0.0.1.

    ``--dashboard-address 127.0.0.1:0``: without a dashboard both still serve HTTP
    (/health, /metrics), by default on every interface (scheduler port 8787)."""
    scheduler_file = tmp_path / 'scheduler.json'
    logs = (tmp_path / 'dask.log').open('w', encoding='utf-8')
    procs = [subprocess.Popen(
        [sys.executable, '-m', 'distributed.cli.dask_scheduler', '--host', '127.0.0.1',
         '--port', '0', '--no-dashboard', '--dashboard-address', '127.0.0.1:0',
         '--scheduler-file', str(scheduler_file)],
        stdout=logs, stderr=subprocess.STDOUT)]
    try:
        _wait_for(lambda: scheduler_file.exists() and scheduler_file.stat().st_size > 0,
                  60, 'the scheduler file')
        address = json.loads(scheduler_file.read_text(encoding='utf-8'))['address']
        procs.append(subprocess.Popen(
            [sys.executable, '-m', 'distributed.cli.dask_worker', address,
             '--host', '127.0.0.1', '--nworkers', '2', '--nthreads', '1', '--no-dashboard',
             '--dashboard-address', '127.0.0.1:0'],  # its HTTP server: loopback too
            # scratch space: DASK_TEMPORARY_DIRECTORY (tools/ros_env.sh), not /tmp
            stdout=logs, stderr=subprocess.STDOUT))
        yield address
    finally:
        from distributed import Client

        with contextlib.suppress(Exception), Client(address, timeout='10s') as admin:
            admin.shutdown()  # closes the scheduler and its workers gracefully
        for proc in reversed(procs):
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        logs.close()


def test_same_sweep_through_an_external_scheduler(external_scheduler, tmp_path, capsys):
    from distributed import Client

    with Client(external_scheduler) as probe:
        probe.wait_for_workers(2, timeout=60)
        workers = set(probe.scheduler_info(n_workers=-1)['workers'])
    assert external_scheduler.startswith('tcp://127.0.0.1:')
    out = tmp_path / 'sweep.json'
    code = lvnav(['sweep', str(GM_SWEEP), '--json', str(out), '--no-progress',
                  '--scheduler', external_scheduler])
    assert code == 0
    assert f'dask: scheduler {external_scheduler}, 2 worker(s)' in capsys.readouterr().err
    report = json.loads(out.read_text(encoding='utf-8'))
    assert {r['host'] for r in report['rows']} <= workers  # ran on the external workers
    _check_every_point_against_lvnav_budget(tmp_path, load_sweep(GM_SWEEP), report)
    with Client(external_scheduler) as probe:  # the cluster is left as it was
        assert set(probe.scheduler_info(n_workers=-1)['workers']) == workers


# --- Monte Carlo through the simulator and the EKF


@pytest.mark.slow
def test_monte_carlo_runs_farmed_out_in_batches_equal_the_runs_done_in_one_place(client,
                                                                                tmp_path):
    from lvnav_fusion.sweep import aggregate_monte_carlo, monte_carlo_errors

    spec = load_sweep(_write(tmp_path / 'mc.yaml', {
        'preset': 'sa-off',
        'set': {'run.duration_s': 30.0, 'gps.outages': [[20.0, 30.0]]},
        'axes': {'gps.mode': ['sa_off', 'dgps']},
        'at': [19.5, 'end'],
        'compute': {'budget': False, 'monte_carlo': {'runs': 3, 'seed': 5}},
    }))
    report = run_sweep(spec, tmp_path / 'mc.json', client=client, progress=False).report
    assert report['n_ok'] == 2
    for point, row in zip(grid(spec), report['rows'], strict=True):
        direct = aggregate_monte_carlo(
            monte_carlo_errors('sa-off', point.overrides, spec.at, [5, 6, 7]), seed=5)
        # The EKF runs vectorized over a batch's runs: another batch size sums in another
        # order, so the figures agree to rounding (measured 4e-16), not bit for bit.
        farmed, here = _leaves(row['monte_carlo']), _leaves(direct)
        assert [v for v in farmed if isinstance(v, str)] == [
            v for v in here if isinstance(v, str)]
        assert [v for v in farmed if not isinstance(v, str)] == pytest.approx(
            [v for v in here if not isinstance(v, str)], rel=1e-12)
        assert row['monte_carlo']['times_s'] == [19.5, 30.0]


def _leaves(tree):
    """The values of a nested dict/list structure, in order (its keys among them)."""
    if isinstance(tree, dict):
        return [v for k in sorted(tree) for v in (k, *_leaves(tree[k]))]
    if isinstance(tree, list):
        return [v for item in tree for v in _leaves(item)]
    return [tree]


def test_monte_carlo_failure_fails_the_point_but_keeps_its_budget(client, tmp_path):
    spec = load_sweep(_write(tmp_path / 'mc.yaml', {
        'preset': 'sa-off', 'set': {'run.duration_s': 20.0, 'gps.outages': []},
        'axes': {'gps.mode': ['sa_off']}, 'at': [0.0],  # the filter starts after t = 0
        'compute': {'budget': True, 'monte_carlo': {'runs': 2, 'seed': 1}},
    }))
    row = run_sweep(spec, tmp_path / 'mc.json', client=client, progress=False).report['rows'][0]
    assert row['status'] == 'failed'
    assert row['error']['type'] == 'SweepError'
    assert 'the EKF had not started by t = 0 s' in row['error']['message']
    assert row['budget'][0]['time_s'] == 0.0


def _write(path: Path, tree: dict) -> Path:
    path.write_text(yaml.safe_dump(tree), encoding='utf-8')
    return path


def test_widening_an_axis_computes_only_the_new_points(client, tmp_path):
    base = {'preset': 'gm-example', 'set': {'duration_s': 5.0}, 'axes': {'tau_r': [1.0, 2.0]}}
    out = tmp_path / 'o.json'
    run_sweep(load_sweep(_write(tmp_path / 'a.yaml', base)), out, client=client,
              progress=False)
    wider = {**base, 'axes': {'tau_r': [0.5, 1.0, 2.0]}}
    outcome = run_sweep(load_sweep(_write(tmp_path / 'b.yaml', wider)), out, client=client,
                        progress=False)
    assert (outcome.computed, outcome.reused) == (1, 2)
    assert [(r['index'], r['point']['tau_r']) for r in outcome.report['rows']] == [
        (0, 0.5), (1, 1.0), (2, 2.0)]


@pytest.mark.slow
def test_land_vehicle_points_with_unit_strings_match_lvnav_budget(client, tmp_path):
    spec = load_sweep(_write(tmp_path / 'lv.yaml', {
        'preset': 'sa-on', 'set': {'run.duration_s': 200.0, 'gps.outages': [[150.0, 200.0]]},
        'axes': {'gyro.noise_rms_rad_s': {'start': 0.01, 'stop': 0.1, 'num': 2,
                                          'unit': 'deg/s'}},
        'at': [149.5, 'end'],
    }))
    report = run_sweep(spec, tmp_path / 'lv.json', client=client, progress=False).report
    assert [r['point']['gyro.noise_rms_rad_s'] for r in report['rows']] == [
        '0.01 deg/s', '0.1 deg/s']
    _check_every_point_against_lvnav_budget(tmp_path, spec, report)
    heading = [r['budget'][1]['states']['heading']['rms'] for r in report['rows']]
    assert heading[1] > heading[0]  # a noisier gyro: a worse heading after 50 s of outage


def _reuse_counts() -> dict[str, int]:
    from lvnav_fusion.sweep.reuse import process_reuse

    return dict(process_reuse().counts)


def test_points_reusing_each_other_on_the_workers_match_lvnav_budget(client, tmp_path):
    """The workers' reuse (a shorter outage that ends the run is the longer one's prefix;
    a truth-only gyro change keeps the filter pass): every point as ``lvnav budget``."""
    spec = load_sweep(_write(tmp_path / 'reuse.yaml', {
        'preset': 'sa-on',
        'axes': {'gyro.noise_rms_rad_s': ['0.01 deg/s', '0.1 deg/s'],
                 'outage': {'zip': {'gps.outages': [[[200.0, 250.0]], [[200.0, 300.0]]],
                                    'run.duration_s': [250.0, 300.0]}}},
        'at': [199.5, 'end'],
    }))
    before = client.run(_reuse_counts)
    report = run_sweep(spec, tmp_path / 'reuse.json', client=client, chunk_size=2,
                       progress=False).report
    after = client.run(_reuse_counts)
    gained = {k: sum(after[w][k] - before[w][k] for w in after) for k in after[next(iter(after))]}
    assert gained['runs'] == 2 and gained['prefix_hits'] == 2, gained   # one per task
    _check_every_point_against_lvnav_budget(tmp_path, spec, report)


def test_parquet_without_pyarrow_is_refused_before_the_sweep(tmp_path, capsys):
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        pass
    else:
        pytest.skip('pyarrow is installed: Parquet is written')
    code = lvnav(['sweep', str(GM_SWEEP), '--json', str(tmp_path / 'o.json'),
                  '--parquet', str(tmp_path / 'o.parquet')])
    assert code == 2
    assert '--parquet needs pyarrow, which is not installed' in capsys.readouterr().err
    assert not (tmp_path / 'o.json').exists()


@pytest.mark.slow
def test_unreachable_scheduler_is_a_clear_error(tmp_path, capsys):
    code = lvnav(['sweep', str(GM_SWEEP), '--json', str(tmp_path / 'o.json'),
                  '--scheduler', 'tcp://127.0.0.1:9'])  # discard port: nothing listens
    assert code == 2
    assert 'cannot connect to the Dask scheduler tcp://127.0.0.1:9' in capsys.readouterr().err


def test_default_local_cluster_is_sized_to_the_machine_and_on_loopback():
    from dask.system import CPU_COUNT

    from lvnav_fusion.sweep import open_client

    lines: list[str] = []
    client, cluster = open_client(log=lines.append)
    try:
        workers = client.scheduler_info(n_workers=-1)['workers']
        assert len(workers) == CPU_COUNT
        assert cluster.scheduler_address.startswith('tcp://127.0.0.1:')
        assert all(address.startswith('tcp://127.0.0.1:') for address in workers)
        assert all(w['nthreads'] == 1 for w in workers.values())
        assert f'{CPU_COUNT} worker process(es) x 1 thread; dashboard: ' in lines[0]
    finally:
        client.close()
        cluster.close()


def test_local_cluster_workers_run_without_the_background_costs():
    # The statistical profiler and the 20 ms event-loop ticks cost CPU per second of wall
    # time (docs/sweep.md); the sweep's own LocalCluster turns them down in its workers.
    import dask

    from lvnav_fusion.sweep import open_client
    from lvnav_fusion.sweep.farm import _bokeh_available

    def settings():
        return (dask.config.get('distributed.worker.profile.enabled'),
                dask.config.get('distributed.admin.tick.interval'),
                dask.config.get('distributed.worker.memory.monitor-interval'))

    client, cluster = open_client(workers=1, log=lambda msg: None)
    try:
        got = list(client.run(settings).values())
    finally:
        client.close()
        cluster.close()
    assert got == [(_bokeh_available(), '1s', '1s')]
    assert dask.config.get('distributed.admin.tick.interval') == '20ms'  # not left changed


@pytest.mark.slow
def test_killed_sweep_leaves_no_workers_and_resumes_from_its_journal(client, tmp_path):
    import psutil

    sweep = _write(tmp_path / 'slow.yaml', {
        'preset': 'gm-example', 'set': {'duration_s': 100.0, 'T': 0.1},
        'axes': {'tau_r': [0.5, 1.0, 1.5], 'r_r': [0.5, 1.0, 2.0, 4.0]},
    })
    out = tmp_path / 'slow.json'
    proc = subprocess.Popen(
        [sys.executable, '-m', 'lvnav_sim.cli', 'sweep', str(sweep), '--json', str(out),
         '--workers', '1', '--chunk-size', '1', '--no-progress'],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_for(lambda: _journal_lines(out) >= 2, 120, 'two finished points')
        children = psutil.Process(proc.pid).children(recursive=True)
        proc.kill()  # SIGKILL: no handler runs, no JSON is written
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    _, alive = psutil.wait_procs(children, timeout=60)
    assert not alive, f'worker processes outlived the killed sweep: {alive}'
    assert not out.exists()
    lines = journal_path(out).read_text(encoding='utf-8').splitlines()
    kept = {}
    for line in lines:
        with contextlib.suppress(json.JSONDecodeError):
            row = json.loads(line)
            kept[row['id']] = row
    outcome = run_sweep(load_sweep(sweep), out, client=client, progress=False)
    assert outcome.reused == len(kept) >= 2
    assert outcome.computed == 12 - len(kept)
    assert all(_rows_by_id(out)[i] == r for i, r in kept.items())

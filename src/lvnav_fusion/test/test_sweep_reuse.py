"""The sweep's reuse between points (``lvnav_fusion.sweep.reuse``): what is reused, what is
not, and that every reused point equals the same configuration run alone.

Short ``sa-on`` runs (19-state reference, 500-600 steps) keep each budget near a tenth of
a second.
"""

from __future__ import annotations

import pytest
from test_sweep_dask import _assert_same_budget

from lvnav_fusion.analysis.budget import compute, snapshot
from lvnav_fusion.sweep import grid, parse_sweep, reuse
from lvnav_fusion.sweep.evaluate import budget_point, evaluate_chunk
from lvnav_fusion.sweep.grid import tasks_for
from lvnav_fusion.sweep.reuse import PointReuse

AT = (199.5, None)
#: An outage that ends the run, 50 or 100 s long: the short run is the long one's prefix.
OUTAGE = {'zip': {'gps.outages': [[[200.0, 250.0]], [[200.0, 300.0]]],
                  'run.duration_s': [250.0, 300.0]}}


def _alone(overrides: dict) -> list[dict]:
    budget = compute('sa-on', dict(overrides))
    return [snapshot(budget, at=t) for t in AT]


def _same(got: list[dict], overrides: dict) -> None:
    for g, w in zip(got, _alone(overrides), strict=True):
        _assert_same_budget(g, w)


@pytest.fixture
def fresh_process_memo(monkeypatch) -> PointReuse:
    """This process's memo, empty (evaluate_chunk uses the process's, as a worker does)."""
    memo = PointReuse()
    monkeypatch.setattr(reuse, '_PROCESS', memo)
    return memo


def test_chunk_reuses_prefixes_and_filter_passes_and_equals_every_point_run_alone(
        fresh_process_memo):
    spec = parse_sweep({'preset': 'sa-on', 'axes': {
        'gyro.noise_rms_rad_s': ['0.01 deg/s', '0.1 deg/s'], 'outage': OUTAGE},
        'at': [199.5, 'end']})
    points = grid(spec)
    rows = evaluate_chunk(tasks_for(spec, points))
    assert [r['index'] for r in rows] == [p.index for p in points]    # the chunk's order
    # the 300-s runs first; each 250-s run is its own gyro's prefix; the second gyro's
    # filter (a truth-only change) is the first's. The linearized filter is not shared:
    # the filter model reads gyro.noise_rms_rad_s (the gyro's typed keys), so a point
    # with another value is another key, and the 250-s nominal is another nominal
    assert fresh_process_memo.counts == {'filter_hits': 1, 'filter_misses': 1,
                                         'prefix_hits': 2, 'runs': 2,
                                         'linearize_hits': 0, 'linearize_misses': 4}
    for row, point in zip(rows, points, strict=True):
        assert row['status'] == 'ok', row['error']
        _same(row['budget'], point.overrides)


def test_a_run_that_differs_before_its_end_is_not_a_prefix():
    memo = PointReuse()
    long = {'gps.outages': [[200.0, 300.0]], 'run.duration_s': 300.0}
    early = {'gps.outages': [[150.0, 250.0]], 'run.duration_s': 250.0}   # outage earlier
    budget_point('sa-on', long, AT, memo)
    got = budget_point('sa-on', early, AT, memo)
    assert memo.counts['prefix_hits'] == 0 and memo.counts['runs'] == 2
    _same(got, early)


def test_a_filter_change_computes_its_own_filter_and_linearization():
    memo = PointReuse()
    base = {'gps.outages': [[200.0, 300.0]], 'run.duration_s': 300.0}
    budget_point('sa-on', base, AT, memo)
    tuned = {**base, 'filter.gps_noise_rms_m': 2.0}                   # the filter's R
    got = budget_point('sa-on', tuned, AT, memo)
    assert memo.counts == {'filter_hits': 0, 'filter_misses': 2, 'prefix_hits': 0,
                           'runs': 2, 'linearize_hits': 0, 'linearize_misses': 2}
    _same(got, tuned)


def test_a_truth_change_shares_the_filter_pass_and_the_linearized_filter():
    memo = PointReuse()
    base = {'gps.outages': [[200.0, 300.0]], 'run.duration_s': 300.0}
    budget_point('sa-on', base, AT, memo)
    truth = {**base, 'gps.noise_rms_m': 2.0}          # the truth's GPS noise only
    got = budget_point('sa-on', truth, AT, memo)
    assert memo.counts == {'filter_hits': 1, 'filter_misses': 1, 'prefix_hits': 0,
                           'runs': 2, 'linearize_hits': 1, 'linearize_misses': 1}
    _same(got, truth)
    assert got != budget_point('sa-on', base, AT)    # a different budget all the same


def test_a_reused_budget_is_not_changed_by_its_prefix_points():
    memo = PointReuse()
    long = {'gps.outages': [[200.0, 300.0]], 'run.duration_s': 300.0}
    first = budget_point('sa-on', long, AT, memo)
    budget_point('sa-on', {'gps.outages': [[200.0, 250.0]], 'run.duration_s': 250.0}, AT,
                 memo)
    assert memo.counts['prefix_hits'] == 1
    assert budget_point('sa-on', long, AT, memo) == first     # the stored run is intact


def test_the_kept_filter_pass_is_unchanged_by_the_runs_that_share_it_and_results_are_read_only():
    import numpy as np

    memo = PointReuse()
    base = {'gps.outages': [[200.0, 300.0]], 'run.duration_s': 300.0}
    budget_point('sa-on', base, AT, memo)
    kept = [a.copy() for a in next(iter(memo._filters.values()))]    # handed out, not copied
    got = budget_point('sa-on', {**base, 'gps.noise_rms_m': 2.0}, AT, memo)   # a filter hit
    assert memo.counts['filter_hits'] == 1
    now = next(iter(memo._filters.values()))
    assert all(np.array_equal(a, b) for a, b in zip(kept, now, strict=True))
    _same(got, {**base, 'gps.noise_rms_m': 2.0})
    stored = memo._results[0].result                               # kept and handed out
    with pytest.raises(ValueError, match='read-only'):
        stored.contributions[0, 0, 0] = 0.0


def test_a_kept_budget_freezes_only_its_own_arrays_not_the_problems_times():
    import numpy as np

    from lvnav_fusion.analysis.sensitivity import BudgetResult

    memo, seen = PointReuse(), []
    analyse = memo.analyse

    def spy(problem):
        seen.append(problem)
        return analyse(problem)
    memo.analyse = spy
    budget_point('sa-on', {'gps.outages': [[200.0, 300.0]], 'run.duration_s': 300.0}, AT,
                 memo)
    times = np.asarray(seen[0].times)
    assert times.flags.writeable                       # the problem's (a build may keep it)
    kept: BudgetResult = memo._results[0].result
    assert not kept.times.flags.writeable and not np.shares_memory(kept.times, times)

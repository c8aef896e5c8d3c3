"""lvnav_fusion.sweep without Dask: the sweep file, the grid, one point, the table, the summary."""

from __future__ import annotations

import json
import math

import pytest

from lvnav_fusion.sweep import (
    PointTask,
    SweepError,
    evaluate_point,
    grid,
    journal_path,
    pareto_front,
    parse_sweep,
    point_cost,
    read_existing,
    summarize,
    tasks_for,
    to_csv,
)


def _spec(**extra):
    tree = {'preset': 'gm-example', 'set': {'duration_s': 10.0},
            'axes': {'tau_r': [0.5, 1.0], 'r_r': [1.0, 2.0, 3.0]}}
    tree.update(extra)
    return parse_sweep(tree)


# --- ranges and axes


def test_num_range_includes_both_ends():
    spec = _spec(axes={'tau_r': {'start': 0.5, 'stop': 2.0, 'num': 4}})
    assert [v[0] for v in spec.axes[0].values] == [0.5, 1.0, 1.5, 2.0]


def test_step_range_includes_stop_when_it_falls_on_a_step():
    spec = _spec(axes={'tau_r': {'start': 0.1, 'stop': 0.3, 'step': 0.05}})
    assert [v[0] for v in spec.axes[0].values] == [0.1, 0.15, 0.2, 0.25, 0.3]


def test_log_range_is_geometric():
    spec = _spec(axes={'q_r': {'start': 0.01, 'stop': 1.0, 'num': 3, 'scale': 'log'}})
    assert [v[0] for v in spec.axes[0].values] == [0.01, 0.1, 1.0]


def test_range_with_unit_gives_unit_strings():
    spec = _spec(axes={'T': {'start': 500, 'stop': 1000, 'num': 2, 'unit': 'ms'}})
    assert [v[0] for v in spec.axes[0].values] == ['500 ms', '1000 ms']


def test_zip_axis_varies_its_keys_together():
    spec = _spec(axes={'noise': {'zip': {'r_r': [1.0, 2.0], 'r_f': [1.0, 2.0]}},
                       'tau_r': [1.0, 1.5]})
    points = grid(spec)
    assert len(points) == 4
    assert all(p.coords['r_r'] == p.coords['r_f'] for p in points)


def test_grid_is_the_product_with_the_first_axis_slowest():
    points = grid(_spec())
    assert [(p.coords['tau_r'], p.coords['r_r']) for p in points] == [
        (0.5, 1.0), (0.5, 2.0), (0.5, 3.0), (1.0, 1.0), (1.0, 2.0), (1.0, 3.0)]
    assert points[4].overrides == {'duration_s': 10.0, 'tau_r': 1.0, 'r_r': 2.0}


def test_point_ids_are_distinct_and_stable_across_parses():
    first, second = grid(_spec()), grid(_spec())
    assert len({p.id for p in first}) == len(first)
    assert [p.id for p in first] == [p.id for p in second]


def _documented_id(spec, point):
    """The point identity as documented (sweep/grid.py ``_PointIds``), encoded whole."""
    import hashlib

    from lvnav_fusion.sweep.spec import _value_text

    ident = {'preset': spec.preset,
             'overrides': {k: _value_text(v) for k, v in point.overrides.items()},
             'at': list(spec.at) if spec.at is not None else None, 'budget': spec.budget,
             'monte_carlo': [spec.monte_carlo_runs, spec.monte_carlo_seed]}
    blob = json.dumps(ident, sort_keys=True).encode()
    return hashlib.sha1(blob, usedforsecurity=False).hexdigest()[:16]


def test_point_ids_are_the_sha1_of_the_documented_json_and_those_written_before():
    from importlib import resources

    from lvnav_fusion.sweep import load_sweep

    selection = load_sweep(resources.files('lvnav_fusion').joinpath(
        'config', 'sweeps', 'sensor-selection.yaml'))      # windows, strings, numbers
    runs = _spec(compute={'budget': False, 'monte_carlo': {'runs': 3, 'seed': 2}})
    for spec in (selection, _spec(at=['end', 5.0]), runs):
        points = grid(spec)
        assert [p.id for p in points] == [_documented_id(spec, p) for p in points]
    # resume finds the rows of outputs written by earlier versions (ids of 2026-12-17)
    assert [p.id for p in grid(selection)[:3]] == [
        '9c86449b405dc386', '7e7544b75675db20', 'f3f0e1f0436266af']


def test_point_id_changes_with_what_is_computed():
    plain = grid(_spec())[0].id
    assert grid(_spec(at=[5.0]))[0].id != plain
    assert grid(_spec(set={'duration_s': 20.0}))[0].id != plain


def test_point_id_treats_one_and_one_point_zero_alike():
    assert grid(_spec(axes={'tau_r': [1]}))[0].id == grid(_spec(axes={'tau_r': [1.0]}))[0].id


def test_end_in_at_means_the_last_step_and_sorts_last():
    spec = _spec(at=['end', 5.0, 2.0], report={'at': 'end'})
    assert spec.at == (2.0, 5.0, None)
    assert spec.report_at is None


# --- bad sweep files: clear errors


@pytest.mark.parametrize(('tree', 'message'), [
    ({'preset': 'gm-example', 'axes': {'tau_r': [1]}, 'axis': {}}, r'unknown field\(s\) axis'),
    ({'axes': {'tau_r': [1]}}, 'preset: required'),
    ({'preset': 'no-such', 'axes': {'tau_r': [1]}}, "unknown preset 'no-such'"),
    ({'preset': 'gm-example'}, 'axes: expected a mapping'),
    ({'preset': 'gm-example', 'axes': {'tau_r': []}}, 'axes.tau_r: an axis needs at least one'),
    ({'preset': 'gm-example', 'axes': {'tau_r': {'start': 2, 'stop': 1, 'num': 3}}},
     'stop 1 is below start 2'),
    ({'preset': 'gm-example', 'axes': {'tau_r': {'start': 1, 'stop': 2}}},
     'give exactly one of num and step'),
    ({'preset': 'gm-example', 'axes': {'tau_r': {'start': 1, 'stop': 2, 'num': 2, 'by': 1}}},
     r'unknown range field\(s\) by'),
    ({'preset': 'gm-example', 'axes': {'tau_r': {'start': 0, 'stop': 2, 'num': 3,
                                                 'scale': 'log'}}}, 'log range needs start > 0'),
    ({'preset': 'gm-example', 'axes': {'n': {'zip': {'r_r': [1, 2], 'r_f': [1]}}}},
     'the value lists differ in length: r_r=2, r_f=1'),
    ({'preset': 'gm-example', 'axes': {'r_r': [1], 'n': {'zip': {'r_r': [1]}}}},
     "key 'r_r' appears in two axes"),
    ({'preset': 'gm-example', 'set': {'tau_r': 1}, 'axes': {'tau_r': [1]}},
     'set and axes both give tau_r'),
    ({'preset': 'gm-example', 'axes': {'tau_r': [1]}, 'at': [-1]}, 'times must be >= 0'),
    ({'preset': 'gm-example', 'axes': {'tau_r': [1]}, 'at': [5], 'report': {'at': 6}},
     'report.at: 6 is not one of the times in at'),
    ({'preset': 'gm-example', 'axes': {'tau_r': [1]}, 'compute': {'budget': False}},
     'nothing to compute'),
    ({'preset': 'gm-example', 'axes': {'tau_r': [1, 2]}, 'costs': {'tau_r': {1: 5}}},
     r'costs.tau_r: no cost for value\(s\) 2'),
    ({'preset': 'gm-example', 'axes': {'tau_r': [1, 2]}, 'costs': {'tau_r': [5]}},
     r'costs.tau_r: 1 cost\(s\) for 2 value\(s\)'),
    ({'preset': 'gm-example', 'axes': {'tau_r': [1]}, 'costs': {'r_r': {1: 5}}},
     'costs.r_r: not a key of any axis'),
    ({'preset': 'gm-example', 'axes': {'tau_r': [1, 2, 1.0]}},
     r'axes.tau_r: repeated value\(s\) 1 \(each point would be computed twice\)'),
])
def test_bad_sweep_file_is_rejected_with_the_reason(tree, message):
    with pytest.raises(SweepError, match=message):
        parse_sweep(tree)


# --- costs and the Pareto set


def test_point_cost_adds_the_prices_of_its_values():
    spec = _spec(costs={'base': 10, 'r_r': [300, 100, 0], 'tau_r': {0.5: 1, 1: 2}})
    costs = [point_cost(spec, p.coords) for p in grid(spec)]
    assert costs == [311, 111, 11, 312, 112, 12]


def test_pareto_front_keeps_only_undominated_points():
    pairs = [(1.0, 5.0), (2.0, 4.0), (2.0, 6.0), (3.0, 4.5), (4.0, 1.0), (1.0, 7.0)]
    assert pareto_front(pairs) == [0, 1, 4]


# --- one point


def _task(spec, index=0):
    return tasks_for(spec, grid(spec))[index]


def test_evaluate_point_returns_the_budget_snapshot_at_each_time():
    from lvnav_fusion.analysis.budget import compute, snapshot

    spec = _spec(at=[2.0, 'end'])
    row = evaluate_point(_task(spec, 4))
    direct = compute('gm-example', {'duration_s': 10.0, 'tau_r': 1.0, 'r_r': 2.0})
    assert row['status'] == 'ok'
    assert row['budget'] == [snapshot(direct, at=2.0), snapshot(direct)]


def test_evaluate_point_records_a_failure_instead_of_raising():
    spec = _spec(axes={'tau_r': ['not-a-number']})
    row = evaluate_point(_task(spec))
    assert row['status'] == 'failed'
    assert row['error']['type'] == 'BudgetError'
    assert "'not-a-number' is not a number" in row['error']['message']
    assert row['budget'] is None


def test_evaluate_point_records_an_unreachable_time_as_a_failure():
    row = evaluate_point(_task(_spec(at=[50.0])))
    assert row['status'] == 'failed'
    assert 'outside the analysed span' in row['error']['message']


def test_top_groups_are_ranked_by_share():
    spec = parse_sweep({'preset': 'gm-example', 'axes': {'r_r': [4.0]},
                        'report': {'top_groups': 2}})
    ranked = evaluate_point(_task(spec))['top_groups'][0]['x']
    assert [g for g, _ in ranked] == ['R', 'Q']  # 4x the measurement noise: R dominates
    assert ranked[0][1] >= ranked[1][1]


# --- resume input


def test_read_existing_ignores_a_torn_last_journal_line(tmp_path):
    out = tmp_path / 'out.json'
    journal = journal_path(out)
    journal.write_text(json.dumps({'id': 'a', 'status': 'ok'}) + '\n'
                       + json.dumps({'id': 'b', 'status': 'failed'}) + '\n'
                       + '{"id": "c", "sta', encoding='utf-8')
    assert sorted(read_existing(out)) == ['a', 'b']


def test_rows_appended_after_a_torn_journal_line_stay_readable(tmp_path):
    from lvnav_fusion.sweep import open_journal

    out = tmp_path / 'out.json'
    journal_path(out).write_text(json.dumps({'id': 'a'}) + '\n{"id": "b", "sta',
                                 encoding='utf-8')
    with open_journal(journal_path(out)) as jf:
        jf.write(json.dumps({'id': 'c', 'status': 'ok'}) + '\n')
    assert sorted(read_existing(out)) == ['a', 'c']


def test_read_existing_refuses_a_file_that_is_not_a_sweep_output(tmp_path):
    out = tmp_path / 'out.json'
    out.write_text('{"time_s": 1.0}', encoding='utf-8')
    with pytest.raises(SweepError, match='is not a sweep output'):
        read_existing(out)


# --- table and summary


def _rows(spec):
    rows = [evaluate_point(t) for t in tasks_for(spec, grid(spec))]
    for row in rows:
        row['cost'] = point_cost(spec, row['point'])
    return rows


def test_csv_has_a_row_per_point_with_configuration_rms_and_top_groups():
    spec = _spec(at=[2.0, 10.0])
    text = to_csv(spec, _rows(spec))
    lines = text.strip().split('\n')
    head = lines[0].split(',')
    assert len(lines) == 1 + 6
    assert head[:6] == ['index', 'id', 'status', 'error', 'tau_r', 'r_r']
    assert 'x@2s_rms_1' in head and 'x@10s_rms_1' in head and 'x@10s_top1' in head
    first = dict(zip(head, lines[1].split(','), strict=True))
    assert first['tau_r'] == '0.5' and first['r_r'] == '1.0'


def test_summary_ranks_sources_by_share_and_halving_gain_follows_linearity():
    spec = _spec()
    rows = _rows(spec)
    summary = summarize(spec, rows)
    shares = [r['mean_fraction'] for r in summary['sensitivity']]
    assert shares == sorted(shares, reverse=True)
    # Halving a group's mean square removes half its share (Section 2.2): check one point.
    entry = rows[0]['budget'][-1]['states']['x']
    q = entry['contributions']['Q']['mean_square']
    expected = entry['rms'] - math.sqrt(entry['mean_square'] - 0.5 * q)
    gains = [summarize(spec, [rows[0]])['sensitivity']]
    q_gain = next(r for r in gains[0] if r['group'] == 'Q')['mean_rms_gain_if_halved']
    assert q_gain == pytest.approx(expected, rel=1e-12)


def test_summary_best_point_has_the_lowest_rms():
    spec = _spec()
    rows = _rows(spec)
    best = summarize(spec, rows)['best']
    assert best['rms'] == min(r['budget'][-1]['states']['x']['rms'] for r in rows)


def test_summary_ignores_failed_points():
    spec = _spec(axes={'tau_r': [1.0, 'bad']})
    rows = _rows(spec)
    summary = summarize(spec, rows)
    assert summary['best']['point'] == {'tau_r': 1.0}


def test_pareto_set_is_listed_when_costs_are_given():
    spec = _spec(costs={'r_r': [300, 100, 0]})
    rows = _rows(spec)
    front = set(summarize(spec, rows)['pareto'])
    score = {r['id']: (r['cost'], r['budget'][-1]['states']['x']['rms']) for r in rows}
    for pid, (cost, rms) in score.items():
        dominated = any(c <= cost and e <= rms and (c, e) != (cost, rms)
                        for c, e in score.values())
        assert (pid in front) == (not dominated)


def test_point_task_is_plain_data():
    import pickle

    task = _task(_spec())
    assert isinstance(pickle.loads(pickle.dumps(task)), PointTask)


# --- Monte Carlo pieces


def test_aggregate_monte_carlo_gives_sample_mean_and_rms_per_state_and_time():
    from lvnav_fusion.sweep import MC_STATES, aggregate_monte_carlo

    runs = [{'times_s': [10.0, 20.0], **{s: [1.0 * k, 2.0 * k] for s in MC_STATES}}
            for k in (1, -3)]
    agg = aggregate_monte_carlo(runs, seed=7)
    assert (agg['runs'], agg['seed'], agg['times_s']) == (2, 7, [10.0, 20.0])
    assert agg['states'][0]['cross_track'] == {'unit': 'm', 'rms': math.sqrt(5.0),
                                               'mean': -1.0, 'n': 2}
    assert agg['states'][1]['heading']['rms'] == pytest.approx(math.sqrt(20.0))
    assert agg['states'][1]['heading']['unit'] == 'deg'


def test_monte_carlo_needs_a_land_vehicle_preset():
    from lvnav_fusion.sweep import monte_carlo_errors

    with pytest.raises(SweepError, match=r"Monte Carlo needs a land-vehicle preset .*'gm-example'"):
        monte_carlo_errors('gm-example', {}, None, [1])


def test_missing_sweep_file_is_a_clear_error(tmp_path):
    from lvnav_fusion.sweep import load_sweep

    with pytest.raises(SweepError, match=r'cannot read sweep file .*nope\.yaml'):
        load_sweep(tmp_path / 'nope.yaml')


def test_sweep_file_that_is_not_yaml_is_a_clear_error(tmp_path):
    from lvnav_fusion.sweep import load_sweep

    path = tmp_path / 'bad.yaml'
    path.write_text('axes: [unclosed', encoding='utf-8')
    with pytest.raises(SweepError, match=r'bad\.yaml is not valid YAML'):
        load_sweep(path)


@pytest.mark.parametrize('name', ['gm-example', 'sensor-selection', 'five-axes'])
def test_bundled_example_sweeps_are_valid(name):
    from importlib import resources

    from lvnav_fusion.sweep import load_sweep

    path = resources.files('lvnav_fusion').joinpath('config', 'sweeps', f'{name}.yaml')
    spec = load_sweep(path)
    assert len(grid(spec)) == {'gm-example': 12, 'sensor-selection': 54, 'five-axes': 48}[name]


def test_the_output_reuses_a_journalled_rows_text_only_while_the_row_is_unchanged():
    """A row is JSON-encoded once (for the journal); the output takes that text only
    while the row's ``index`` and ``cost`` are those it was journalled with."""
    from lvnav_fusion.sweep.driver import _row_texts
    from lvnav_fusion.sweep.output import report_json

    rows = [{'id': 'a', 'index': 0, 'cost': 1.0}, {'id': 'b', 'index': 1, 'cost': 2},
            {'id': 'c', 'index': 2, 'cost': None}, {'id': 'd', 'index': 3, 'cost': None}]
    encoded = {r['id']: (json.dumps(r), r['index'], r['cost']) for r in rows[:3]}
    rows[0]['index'] = 5          # a new place in the grid
    rows[1]['cost'] = 2.0         # equal, but written differently
    texts = _row_texts(rows, encoded)
    assert texts == [None, None, json.dumps(rows[2]), None]
    report = {'format': 1, 'rows': rows}
    assert report_json(report, texts) == report_json(report)
    assert [r['index'] for r in json.loads(report_json(report, texts))['rows']] == [5, 1, 2, 3]


def test_a_rows_journal_line_is_json_dumps_text():
    """The journal's encoder (no check for circular references) writes what
    ``json.dumps`` writes, NaN and infinities included (as ``read_existing`` reads them)."""
    from lvnav_fusion.sweep.output import row_json

    row = {'id': 'a', 'index': 3, 'point': {'tau_r': 0.5, 'r_r': 1e-300},
           'budget': [{'states': {'x': {'rms': float('nan'), 'mean_square': float('inf'),
                                        'contributions': {'Q': {'fraction': -0.0}}}}}],
           'error': None, 'status': 'ok', 'host': 'tcp://127.0.0.1:1', 'note': 'é',
           'top_groups': [['Q', 0.82], ['R', 0.17]], 'ok': True}
    assert row_json(row) == json.dumps(row)

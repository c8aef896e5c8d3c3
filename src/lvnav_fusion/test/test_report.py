"""lvnav_fusion.analysis.report: the report folder of a recorded drive (no ROS)."""

import json

import numpy as np
import pytest

from lvnav_fusion.analysis.report import (
    budget_instants,
    budget_table,
    health_table,
    markdown_to_html,
    write_full_report,
)
from lvnav_sim.config import load_config

SHORT = {'run.duration_s': 60.0, 'gps.outages': [[40.0, 50.0]]}


@pytest.fixture(scope='module')
def report(tmp_path_factory):
    """A 60 s sa-off drive simulated into a bag (no fusion or map matching recorded)."""
    from lvnav_sim.sim_cli import simulate_to_bag

    root = tmp_path_factory.mktemp('report')
    bag = root / 'run'
    simulate_to_bag(load_config(preset='sa-off', overrides=SHORT), bag)
    out = root / 'report'
    ticks = []
    summary = write_full_report(bag, out, progress=ticks.append)
    return bag, out, summary, ticks


def test_the_instants_are_the_step_before_the_outage_and_its_last_step():
    cfg = load_config(preset='sa-off', overrides=SHORT)
    times = np.arange(0.0, 60.0 + 1e-9, 0.1)
    got = budget_instants(cfg, times)
    assert got['steady_state'] == pytest.approx(39.9)
    assert got['end_of_outage'] == pytest.approx(49.9)


def test_without_an_outage_the_steady_state_is_the_last_step():
    cfg = load_config(preset='sa-off', overrides={'gps.outages': []})
    assert budget_instants(cfg, np.arange(0.0, 10.05, 0.1)) == {
        'steady_state': pytest.approx(10.0)}


def test_the_report_folder_holds_every_file(report):
    _, out, _, _ = report
    for name in ('report.md', 'report.html', 'summary.json', 'map.png', 'rms_vs_time.png',
                 'budget_bars.png'):
        assert (out / name).stat().st_size > 0, name


def test_summary_snapshots_are_those_of_the_budget_module(report):
    from lvnav_fusion.analysis.budget import compute_bag, snapshot

    bag, out, summary, _ = report
    budget = compute_bag(str(bag))
    for name in ('steady_state', 'end_of_outage'):
        assert summary[name] == snapshot(budget, at=summary[name]['time_s'])
    assert json.loads((out / 'summary.json').read_text()) == summary


def test_the_outage_grows_the_position_error(report):
    _, _, summary, _ = report
    ss, eo = summary['steady_state'], summary['end_of_outage']
    assert eo['states']['along_track']['rms'] > ss['states']['along_track']['rms']


def test_the_markdown_summary_names_each_instant_and_state(report):
    _, _, summary, _ = report
    md = summary['markdown']
    T = load_config(preset='sa-off')['run.filter_period_s']
    assert f'steady state (t = {40 - T:g} s)' in md
    assert f'end of outage (t = {50 - T:g} s)' in md
    for state in ('cross_track', 'along_track', 'speed', 'heading'):
        assert f'| {state} |' in md


def test_the_html_inlines_the_figures(report):
    _, out, _, _ = report
    html = (out / 'report.html').read_text()
    assert html.count('src="data:image/png;base64,') == 3
    assert '<table>' in html


def test_progress_goes_from_0_to_1(report):
    _, _, _, ticks = report
    assert ticks == sorted(ticks)
    assert ticks[-1] == 1.0


def test_budget_table_rows_are_groups_columns_states_and_percentages_sum_to_100(report):
    _, _, summary, _ = report
    snap = summary['steady_state']
    table = budget_table(snap, states=('cross_track', 'heading'))
    header = table.splitlines()[0]
    assert header == '| error group | cross_track (m) | heading (deg) |'
    rows = [r for r in table.splitlines()[2:] if r.endswith('% |')]
    col = [float(r.split('|')[2].strip(' %')) for r in rows]
    assert sum(col) == pytest.approx(100.0, abs=0.5)  # groups under 0.05 % are left out


def test_health_table_lists_rejections_by_reason():
    table = health_table({'gyro': {'accepted': 10, 'rejected': 3, 'rejected_stale': 2,
                                   'rejected_gate': 1}})
    assert '| gyro | 10 | 3 | gate: 1, stale: 2 |' in table


def test_markdown_to_html_renders_headings_tables_and_code():
    html = markdown_to_html('# T\n\n| a | b |\n| --- | ---: |\n| 1 | **2** |\n\n'
                            '```yaml\nx: <1>\n```\n')
    assert '<h1>T</h1>' in html
    assert '<td>1</td><td><strong>2</strong></td>' in html
    assert '<pre><code>x: &lt;1&gt;</code></pre>' in html


def test_the_locked_fraction_counts_time_not_poses_when_the_matcher_is_thinned():
    """The demo's matcher publishes every 0.5 s (match_period_s) while the filter
    publishes every 0.1 s: locked for the first 60 s of 100 is 60 %, not the 1 in 5
    estimates that have a pose at their own stamp (the report said 20 %)."""
    from lvnav_fusion.analysis.report import DriveRecord, Track, mapmatch_result

    fused_t = np.arange(0.0, 100.0, 0.1)
    matched_t = np.arange(0.0, 60.0, 0.5)

    def track(t):
        return Track(t=t, east=np.zeros_like(t), north=10.0 * t)

    rec = DriveRecord(config_yaml='', cfg=None, truth=track(fused_t),
                      truth_yaw=np.full(fused_t.size, 0.5 * np.pi), gps=Track(),
                      fused=track(fused_t), matched=track(matched_t), health={}, topics={})
    assert mapmatch_result(rec)['locked_fraction'] == pytest.approx(0.6, abs=0.01)

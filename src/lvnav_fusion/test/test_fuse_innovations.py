"""``lvnav fuse --innovations FILE``: every update's innovation record as JSON lines, the
report's two NIS figures (all updates, accepted updates; one definition,
``estimator.innovation.nis_per_dim``, shared with the Monte Carlo), and a path that cannot
be written."""

import numpy as np
import pytest

from lvnav_fusion.cli.fuse import fuse_bag, fuse_run
from lvnav_fusion.cli.fuse_report import read_innovations
from lvnav_fusion.errors import FusionError
from lvnav_fusion.estimator.innovation import nis_per_dim
from lvnav_fusion.montecarlo import ekf_consistency
from lvnav_sim import bagio
from lvnav_sim.cli import EXIT_BAD_INPUT
from lvnav_sim.cli import main as lvnav
from lvnav_sim.config import Config, load_config
from lvnav_sim.sim_cli import simulate_to_bag

#: A gate that rejects ~10 % of a consistent filter's updates: a drive with gated updates.
NARROW_GATE = {'filter.gate_probability': 0.9}


@pytest.fixture(scope='module')
def sim_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('fuse_innovations') / 'sim'
    simulate_to_bag(load_config('sa-off', overrides={'run.duration_s': 60.0,
                                                     'gps.outages': []}), path)
    return path


@pytest.fixture(scope='module')
def from_cli(sim_bag, tmp_path_factory):
    """The ``--innovations`` rows of ``lvnav fuse`` on the bag, and the records of the
    core of the same fusion run as a function (deterministic: the same records)."""
    tmp = tmp_path_factory.mktemp('from_cli')
    rows_path = tmp / 'innovations.jsonl'
    assert lvnav(['fuse', '--bag', str(sim_bag), '--out', str(tmp / 'fused'),
                  '--innovations', str(rows_path), '--quiet']) == 0
    cfg = Config.from_yaml(bagio.read_config(sim_bag))
    records = fuse_run(sim_bag, tmp / 'again', cfg).core.innovations
    return read_innovations(rows_path), records


def test_the_innovations_file_has_one_row_per_record_in_the_cores_order(from_cli):
    rows, records = from_cli
    assert {'gps', 'odometer'} <= {r.sensor for r in records} and len(records) > 100
    assert [(r['sensor'], r['stamp_s']) for r in rows] == [(r.sensor, r.stamp)
                                                          for r in records]


def test_each_row_holds_its_records_outcome_nis_innovation_and_S_diagonal(from_cli):
    rows, records = from_cli
    for row, rec in zip(rows, records, strict=True):
        assert (row['accepted'], row['reason']) == (rec.accepted, rec.reason)
        assert (row['nis'], row['dim']) == (rec.nis, rec.dim)
        assert row['innovation'] == rec.innovation.tolist()
        assert row['S_diagonal'] == np.diag(rec.S).tolist()


@pytest.fixture(scope='module')
def gated(sim_bag, tmp_path_factory):
    cfg = Config.from_yaml(bagio.read_config(sim_bag)).replace(**NARROW_GATE)
    return fuse_run(sim_bag, tmp_path_factory.mktemp('gated') / 'fused', cfg)


def test_the_report_counts_the_gated_updates(gated):
    gps = gated.report['innovations']['gps']
    records = [r for r in gated.core.innovations if r.sensor == 'gps']
    assert gps['rejected_by_gate'] == sum(r.reason == 'gate' for r in records) > 5
    assert gps['updates'] == gps['accepted'] + gps['rejected_by_gate'] + gps[
        'rejected_numerical']


def test_the_report_gives_the_nis_over_all_updates_and_over_the_accepted_ones(gated):
    """Gated updates have the largest NIS, so the two figures differ by them."""
    gps = gated.report['innovations']['gps']
    records = [r for r in gated.core.innovations if r.sensor == 'gps']
    every = np.array([r.nis / r.dim for r in records])
    fused = np.array([r.nis / r.dim for r in records if r.accepted])
    assert gps['mean_nis_per_dim_all_updates'] == pytest.approx(every.mean(), rel=1e-12)
    assert gps['mean_nis_per_dim_accepted'] == pytest.approx(fused.mean(), rel=1e-12)
    assert gps['mean_nis_per_dim_all_updates'] > gps['mean_nis_per_dim_accepted']


def test_the_monte_carlo_takes_the_accepted_updates_figure(gated):
    """``ekf_consistency``'s NIS of a core is the report's accepted-updates definition."""
    stamps, values = ekf_consistency._nis(gated.core)['gps']
    assert values.mean() == pytest.approx(
        gated.report['innovations']['gps']['mean_nis_per_dim_accepted'], rel=1e-12)
    assert len(values) == gated.report['innovations']['gps']['accepted']
    np.testing.assert_array_equal(
        stamps, nis_per_dim(gated.core.innovations, accepted_only=True)['gps'][0])


@pytest.mark.parametrize('option', ['--innovations', '--report'])
@pytest.mark.parametrize('where', ['a_file/rows.jsonl', '.'])
def test_an_output_path_that_cannot_be_written_is_one_line_and_exit_2(
        sim_bag, tmp_path, capsys, where, option):
    """Found before fusing (``--report`` was found only after the whole bag was fused):
    no output bag is written. (A missing folder is made, as ``--out``'s is; one under a
    file cannot be.)"""
    (tmp_path / 'a_file').write_text('not a folder\n')
    path = tmp_path / where
    out = tmp_path / 'fused'
    code = lvnav(['fuse', '--bag', str(sim_bag), '--out', str(out),
                  option, str(path), '--quiet'])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == EXIT_BAD_INPUT
    assert len(err) == 1
    assert err[0].startswith(f'lvnav fuse: {option} {path}: cannot write it: ')
    assert not out.exists()


def test_a_run_that_fails_leaves_no_innovations_file(sim_bag, tmp_path):
    cfg = load_config(overrides={'fusion.gps.topic': '/nope', 'gyro.enabled': False,
                                 'odometer.enabled': False})
    rows_path = tmp_path / 'rows.jsonl'
    with pytest.raises(FusionError, match='none of the input topics'):
        fuse_bag(sim_bag, tmp_path / 'x', cfg, innovations_out=rows_path)
    assert not rows_path.exists()

"""The system description: defaults, presets, units, and errors that name the key."""

import pytest

from lvnav_sim.config import (
    Config,
    ConfigError,
    derived,
    list_presets,
    load_config,
    parse_set_arguments,
)


def test_defaults_hold_the_appendix_a_values():
    cfg = load_config()
    assert cfg['gyro.noise_rms_rad_s'] == pytest.approx(4.71e-4)
    assert cfg['gps.sa_on.psd'] == pytest.approx(7.63e-3)
    # Table A.1's 2.0821e-11 read as V^2/s (x K_T^2), Table A.3's 4.71e-4 as a psd in
    # rad^2/s (per-sample RMS / sqrt(T)): the schema's reading, docs/validation.md
    assert cfg['filter.gyro_bias_psd'] == pytest.approx(2.0821e-11 * 0.7854**2, rel=1e-5)
    assert cfg['filter.gyro_noise_rms_rad_s'] == pytest.approx(4.71e-4 / 0.5**0.5, rel=1e-5)
    assert cfg['odometer.nominal_scale_factor_m_per_pulse'] == pytest.approx(0.20)


def test_a_preset_overrides_the_defaults_and_set_overrides_the_preset():
    cfg = load_config('sa-off', {'gps.noise_rms_m': 2.0})
    assert cfg['gps.mode'] == 'sa_off'
    assert cfg['gps.noise_rms_m'] == 2.0
    assert cfg.preset == 'sa-off'


def test_values_with_units_are_converted_to_the_key_unit():
    cfg = load_config(overrides={'trajectory.initial_heading_rad': '90 deg',
                                 'odometer.nominal_scale_factor_m_per_pulse': '10 cm'})
    assert cfg['trajectory.initial_heading_rad'] == pytest.approx(1.5707963)
    assert cfg['odometer.nominal_scale_factor_m_per_pulse'] == pytest.approx(0.10)


def test_the_yaml_round_trip_is_exact():
    cfg = load_config('dgps', {'gps.outages': [[100, 200], [800, 900]]})
    assert dict(Config.from_yaml(cfg.to_yaml())) == dict(cfg)


def test_unknown_key_is_named():
    with pytest.raises(ConfigError, match=r"unknown configuration key 'gps.sa_on.bta_1_s'"):
        load_config(overrides={'gps.sa_on.bta_1_s': 1.0})


def test_wrong_unit_names_the_key_and_the_expected_unit():
    with pytest.raises(ConfigError, match=r'gps.noise_rms_m: .* wrong unit: expected m'):
        load_config(overrides={'gps.noise_rms_m': '3 s'})


def test_negative_variance_names_the_allowed_range():
    with pytest.raises(ConfigError, match=r'gyro.constant_bias_variance_rad2_s2: -1 is out of '
                                          r'range; allowed range \[0.0, 1.0\]'):
        load_config(overrides={'gyro.constant_bias_variance_rad2_s2': -1})


def test_datum_out_of_range_is_refused():
    with pytest.raises(ConfigError, match=r'datum.latitude_deg: 95 is out of range'):
        load_config(overrides={'datum.latitude_deg': 95})


def test_an_unknown_preset_lists_the_available_ones():
    with pytest.raises(ConfigError, match=r"unknown preset 'nope'; available: .*sa-on"):
        load_config('nope')


def test_outage_windows_must_be_ordered_pairs():
    with pytest.raises(ConfigError, match=r'gps.outages: window .* start_s < end_s'):
        load_config(overrides={'gps.outages': [[500, 400]]})


def test_set_arguments_parse_yaml_values():
    assert parse_set_arguments(['gps.mode=dgps', 'gps.outages=[[1, 2]]']) == {
        'gps.mode': 'dgps', 'gps.outages': [[1, 2]]}


def test_set_arguments_an_empty_value_is_yaml_null_and_quotes_give_an_empty_string():
    assert parse_set_arguments(['gps.mode=', "fusion.datum=''", ' run.seed = 3 ']) == {
        'gps.mode': None, 'fusion.datum': '', 'run.seed': 3}


@pytest.mark.parametrize('item', ['gps.mode', '=dgps', ' =dgps'])
def test_set_arguments_need_a_key_and_an_equals_sign(item):
    with pytest.raises(ConfigError, match=r'--set expects KEY=VALUE, got '):
        parse_set_arguments([item])


def test_every_bundled_preset_validates():
    for name in list_presets():
        assert load_config(name).preset == name


def test_a_written_configuration_file_loads_back_with_its_preset_name(tmp_path):
    cfg = load_config('sa-off', {'gps.noise_rms_m': 2.5})
    path = tmp_path / 'config.yaml'
    path.write_text(cfg.to_yaml(), encoding='utf-8')
    again = load_config(file=str(path))
    assert dict(again) == dict(cfg)
    assert again.preset == 'sa-off'


def test_a_value_derived_from_a_configuration_is_computed_once_and_not_shared():
    import pickle

    cfg = load_config('sa-on')
    calls = []

    def scale(c):
        calls.append(c)
        return c['gyro.true_scale_factor_rad_s_per_v'] * 2.0

    first = cfg.derived('twice', scale)
    assert cfg.derived('twice', scale) == first and calls == [cfg]
    other = cfg.replace(**{'gyro.true_scale_factor_rad_s_per_v': 1.0})
    assert other.derived('twice', scale) == 2.0 and len(calls) == 2
    assert pickle.loads(pickle.dumps(cfg)) == cfg
    assert derived(cfg, 'twice', scale) == first and len(calls) == 2      # kept on a Config
    assert derived(dict(cfg), 'twice', scale) == first and len(calls) == 3   # not on a dict

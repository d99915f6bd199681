"""Parameter table of the rack and the generic paramtable helpers."""
import dataclasses

import pytest

from clamp_io import params
from clamp_io.errors import ParamError, ParamFileError, RackConfigError
from clamp_io.paramtable import Param, load_yaml_params, validate_params
from clamp_io.rack import RackConfig


def test_defaults_complete_and_match_rack_config():
    values = params.validate({})
    assert set(values) == {p.name for p in params.RACK_PARAMS}
    assert values == dataclasses.asdict(RackConfig())
    assert values['adc_bits'] == 12 and values['watchdog_periods'] == 5 and values['nan_policy'] == 'hold'
    for p in params.RACK_PARAMS:
        assert p.unit and p.description


def test_unknown_key_named_with_suggestion():
    with pytest.raises(ParamError, match=r"unknown parameter 'adc_bit'.*did you mean 'adc_bits'"):
        params.validate({'adc_bit': 16})
    with pytest.raises(ParamError, match=r"'zzz_totally_unrelated'.*known:"):
        params.validate({'zzz_totally_unrelated': 1})


@pytest.mark.parametrize('key, value, pattern', [
    ('adc_bits', 25, r"'adc_bits' = 25 .*\[1, 24\]"),
    ('adc_bits', 0, r"'adc_bits'"),
    ('adc_bits', 12.5, r"'adc_bits' must be an integer"),
    ('adc_bits', True, r"'adc_bits' must be a int"),
    ('sample_rate_hz', 0.0, r"'sample_rate_hz' = 0.0 \[Hz\] is outside"),
    ('sample_rate_hz', -1000.0, r"'sample_rate_hz'"),
    ('sample_rate_hz', float('nan'), r"'sample_rate_hz' must be finite"),
    ('watchdog_periods', 0, r"'watchdog_periods'"),
    ('nan_policy', 'ignore', r"'nan_policy' must be one of \{hold, safe\}"),
    ('fault_command_loss_fraction', 1.0, r"'fault_command_loss_fraction'"),
    ('valve_range_v', '10', r"'valve_range_v' must be a float"),
])
def test_out_of_range_and_type_errors_name_key(key, value, pattern):
    with pytest.raises(ParamError, match=pattern):
        params.validate({key: value})
    with pytest.raises(RackConfigError, match=key):
        RackConfig.from_params({key: value})


def test_selectable_bits_and_int_to_float():
    for bits in (12, 16, 20):
        assert params.validate({'adc_bits': bits})['adc_bits'] == bits
    v = params.validate({'sample_rate_hz': 500, 'adc_bits': 16.0})
    assert v['sample_rate_hz'] == 500.0 and isinstance(v['sample_rate_hz'], float)
    assert v['adc_bits'] == 16 and isinstance(v['adc_bits'], int)
    assert RackConfig.from_params({'sample_rate_hz': 500}).period_s == 0.002


def test_param_table_definition_checks_and_custom_error():
    with pytest.raises(ParamError, match="'k'"):
        Param('k', float, 5.0, 'm', 'bad default', 0.0, 1.0)
    with pytest.raises(ParamError, match='defined twice'):
        validate_params((Param('a', int, 1, '-', 'x'), Param('a', int, 2, '-', 'y')), {})

    class MyError(ValueError):
        pass
    with pytest.raises(MyError, match="'b'"):
        validate_params((Param('a', int, 1, '-', 'x', 0, 3),), {'b': 1}, error=MyError)


def test_load_yaml_params(tmp_path):
    f = tmp_path / 'p.yaml'
    f.write_text('/**:\n  ros__parameters:\n    use_sim_time: true\n    adc_bits: 14\n'
                 'io_rack:\n  ros__parameters:\n    adc_bits: 16\n    nested:\n      a: 1.5\n'
                 'controller:\n  ros__parameters:\n    kp: 3.0\n')
    assert load_yaml_params(f, 'io_rack') == {'use_sim_time': True, 'adc_bits': 16, 'nested.a': 1.5}
    assert load_yaml_params(f, 'plant') == {'use_sim_time': True, 'adc_bits': 14}
    (tmp_path / 'empty.yaml').write_text('')
    assert load_yaml_params(tmp_path / 'empty.yaml', 'io_rack') == {}


@pytest.mark.parametrize('text, pattern', [
    ('io_rack:\n  ros__parameters: {adc_bits: 12\n', r'malformed YAML at line'),
    ('- 1\n- 2\n', r'top level must be a mapping'),
    ('io_rack:\n  adc_bits: 12\n', r"section 'io_rack' must be a mapping with a 'ros__parameters'"),
    ('io_rack:\n  ros__parameters: [1, 2]\n', r'ros__parameters must be a mapping'),
])
def test_load_yaml_params_malformed(tmp_path, text, pattern):
    f = tmp_path / 'bad.yaml'
    f.write_text(text)
    with pytest.raises(ParamFileError, match=pattern) as info:
        load_yaml_params(f, 'io_rack')
    assert 'bad.yaml' in str(info.value)
    with pytest.raises(ParamFileError, match='cannot read'):
        load_yaml_params(tmp_path / 'missing.yaml', 'io_rack')

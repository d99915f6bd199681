"""Parameter table of the I/O rack (clamp_io): used by node.py (declare_on_node) and by RackConfig (validate).

Ranges are inclusive. ``*_range_*`` is the full scale of a channel: position and pressures
unipolar ``[0, range]``, valve and force bipolar ``[-range, +range]``. Fault-injection options are
off by default (fraction 0, tick -1, periods 0).
"""
from __future__ import annotations

from typing import Any, Mapping

from clamp_io.converters import DEFAULT_BITS, MAX_BITS, MIN_BITS
from clamp_io.errors import ParamError
from clamp_io.paramtable import Param, validate_params

NAN_POLICIES = ('hold', 'safe')
BAD_VALUES = {'not_a_number': float('nan'), 'infinity': float('inf'), 'minus_infinity': float('-inf')}

RACK_PARAMS = (
    Param('adc_bits', int, DEFAULT_BITS, 'bit', 'resolution of every ADC channel (thesis: 12; 16, 20 studied)',
          MIN_BITS, MAX_BITS),
    Param('dac_bits', int, DEFAULT_BITS, 'bit', 'resolution of the valve DAC', MIN_BITS, MAX_BITS),
    Param('position_range_m', float, 2.0, 'm', 'position ADC full scale: 0 .. value', 1e-3, 100.0),
    Param('pressure_range_pa', float, 250e5, 'Pa', 'pressure ADC full scale (gauge): 0 .. value', 1e3, 1e9),
    Param('force_range_n', float, 2e6, 'N', 'cylinder-force ADC full scale (used when the actuator has no '
          'pressures): -value .. +value', 1.0, 1e9),
    Param('valve_range_v', float, 10.0, 'V', 'valve DAC full scale -value .. +value; commands outside are '
          'rejected', 1e-3, 100.0),
    Param('sample_rate_hz', float, 1000.0, 'Hz', 'rack tick rate (period T = 1/value)', 1.0, 100000.0),
    Param('watchdog_periods', int, 5, 'period', 'consecutive periods without a valid new command after which the valve is latched to 0 V until reset', 1, 100000),
    Param('analog_watchdog_periods', int, 5, 'period', 'real time: periods without a fresh analog sample of the '
          'plant (dead plant / wiring) after which the valve is latched to 0 V until reset (0 = off; armed after '
          '10 fresh ticks)', 0, 100000),
    Param('analog_max_age_periods', int, 0, 'period', 'real time: after more than this many executed periods '
          'without a new analog sample (or with one more than analog_watchdog_periods behind the tick) no '
          'measurement is sent, the tick counts as analog_missing: a dead or too slow plant stops the '
          'measurement telegrams, so the controller\'s own watchdog sees them stop', 0, 100000),
    Param('nan_policy', str, 'hold', '-', 'valve output after a rejected (non-finite / out-of-range) command: '
          'hold the previous value or go to 0 V (safe)', choices=NAN_POLICIES),
    Param('start_time_ns', int, 0, 'ns', 'real time: wall-clock epoch (time.time_ns) of tick 0 shared by the '
          'harness; 0 = once every node of the graph has reported its links matched (/graph/ready), nodes '
          'started by hand', 0, 2**63 - 1),
    Param('fault_seed', int, 0, '-', 'seed of the fault-injection random generator', 0, 2**63 - 1),
    Param('fault_command_loss_fraction', float, 0.0, '1', 'fraction of command telegrams lost controller->rack',
          0.0, 0.99),
    Param('fault_measurement_loss_fraction', float, 0.0, '1', 'fraction of measurement telegrams lost '
          'rack->controller', 0.0, 0.99),
    Param('fault_delay_jitter_periods', int, 0, 'period', 'extra telegram delay drawn uniformly from 0..value '
          'periods, both directions', 0, 1000),
    Param('fault_position_freeze_start_tick', int, -1, 'tick', 'first tick of a frozen position sensor '
          '(-1 = off)', -1, 2**53),
    Param('fault_position_freeze_ticks', int, 0, 'tick', 'length of the frozen-sensor window', 0, 2**53),
    Param('fault_position_spike_tick', int, -1, 'tick', 'tick of a position-sensor spike (-1 = off)', -1, 2**53),
    Param('fault_position_spike_m', float, 0.1, 'm', 'spike added to the analog position at that tick',
          -100.0, 100.0),
    Param('fault_measurement_bad_tick', int, -1, 'tick', 'tick whose measurement telegram carries a non-finite '
          'position (corrupted telegram; -1 = off)', -1, 2**53),
    Param('fault_measurement_bad_value', str, 'not_a_number', '-', 'value put into that telegram '
          '(names, not numbers: a ROS params file would read nan as a double)', choices=tuple(BAD_VALUES)),
    Param('fault_valve_stuck_start_tick', int, -1, 'tick', 'first tick of a valve stuck at fault_valve_stuck_v '
          '(spool jammed: the plant sees that voltage whatever the rack commands, even in the safe state; '
          '-1 = off)', -1, 2**53),
    Param('fault_valve_stuck_v', float, 0.0, 'V', 'voltage the stuck valve stays at', -100.0, 100.0),
    Param('position_noise_m', float, 0.0, 'm', 'standard deviation of Gaussian sensor noise added to the analog '
          'position before the ADC (seeded by fault_seed; 0 = off; cycle-to-cycle variation)', 0.0, 0.1),
)


def validate(values: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Complete and check rack parameters; ParamError naming the key (unknown: with a close match)."""
    return validate_params(RACK_PARAMS, values, ParamError)

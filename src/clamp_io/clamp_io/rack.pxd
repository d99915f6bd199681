# C types for the compiled build of rack.py (scripts/build_ext.py); the .py never needs this file.
cimport cython


cdef class IoRack:
    cdef public object config
    cdef public object position_adc, pressure_a_adc, pressure_b_adc, force_adc, valve_dac
    cdef public object command_link, measurement_link, monitor, _noise_rng
    cdef public bint _position_faults
    cdef public dict _count
    cdef public list _recent_ticks
    cdef public double _late_periods
    cdef public double _valve_v
    cdef public bint _differential_on, _faulted, _analog_armed, _held
    cdef public object _hold_from_k
    cdef public object _last_valid_k, _prev_valid_k, _last_position_m, _frozen_position_m, _last_k, _last_analog_k
    cdef public long _periods_without_command, _valid_run, _periods_without_analog, _analog_fresh_run

    @cython.locals(events=list, stuck=long)
    cpdef step(self, k, analog, command, analog_tick=*)
    cpdef inputs_late(self, double periods)
    @cython.locals(fresh=bint, measurable=bint, max_lag=long, behind=long, recent=list, behind_real_time=bint)
    cdef bint _analog_watchdog(self, long k, analog, analog_tick, list events) except -1
    @cython.locals(rejected=bint)
    cdef _command_path(self, long k, command, list events)
    cdef _check_command(self, telegram)
    cdef list _measurement_path(self, long k, analog)
    cdef _measure(self, long k, analog)
    cdef _sensor_position(self, long k, position_m)



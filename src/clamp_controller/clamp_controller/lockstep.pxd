# Augmenting declarations for the compiled build of lockstep.py (scripts/build_ext.py); the .py stays plain Python.
cimport cython


cdef class ControllerStepper:
    cdef public object controller
    cdef public object watchdog_periods
    cdef public object fault_bad_command_tick
    cdef public double _bad_value
    cdef public object rejected_nonfinite
    cdef public bint faulted
    cdef public object _stale_run
    cdef public object _last_good
    cdef public object sample_time_s
    cdef public tuple _areas
    cdef public dict _measurements
    cdef public dict _references
    cdef public list _pending
    cdef public object _last_tick
    cdef public object stale_ticks
    cdef public object last_command
    cdef public bint _pressures

    # internal (only this class calls them): C methods
    cdef _drain(self)
    cdef _latest(self, dict store, tick)
    @cython.locals(t_s=cython.double, events=list)
    cdef _compute(self, k, bint exact)
    cdef _usable_measurement(self, k, double t_s, m, r, bint exact, list events)
    cdef _position_for(self, k, m)
    cdef _forget_before(self, tick)
    cdef _safe_valve_v(self)

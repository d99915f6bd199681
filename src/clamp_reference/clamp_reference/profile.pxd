# C types for the compiled build of profile.py (scripts/build_ext.py); the .py never needs this file.
cimport cython


@cython.locals(w=double)
cpdef tuple cycloid(double x)


cdef class ProfileGenerator:
    cdef public object params, scenario
    cdef public bint _started, _differential_on, _lock_law
    cdef public str _phase, _segment
    cdef public object _ramp, _pending_dec1, _curve, _target_m
    cdef public double _t_phase_s, _t_last_s, _hold_request_s

    cdef _start(self, double t_s)
    cdef _ramp_value(self, double t_s)
    cdef _enter_easing(self, double t_s)
    cdef _enter_done(self)
    cdef _transitions(self, double t_s, double q_m, bint contact)
    @cython.locals(v_lock=double, gain=double, v=double)
    cdef _output(self, double t_s, double q_m)
    cpdef step(self, t_s, measured_position_m, die_kiss_contact=*)

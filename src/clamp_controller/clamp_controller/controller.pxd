# Augmenting declarations for the compiled build of controller.py (scripts/build_ext.py); the .py stays plain Python.
# The other cores (estimator, supervisor, PIDs, feed-forward) are objects: no cimport between modules.
cimport cython


cpdef segment_for(phase, double position_m, double mold_protection_start_m)
cpdef tuple reference_terms(reference)


cdef class Controller:
    cdef public object params
    cdef public object feedforward
    cdef public object estimator
    cdef public object supervisor
    cdef public object velocity_pid
    cdef public object position_pid
    cdef public double _decay
    cdef public bint _initialised
    cdef public double _last_valve_v
    cdef public double _standstill_s
    cdef public bint _stop_hold
    cdef public bint _stop_entered
    cdef public object _last_differential_on      # None or bool
    cdef public dict _gain_cache
    cdef public dict _position_gains
    cdef public object spec
    cdef public object mass_model
    cdef public object clamp_model
    cdef public object clamp_grid
    cdef public object _brake                     # None, False or [q, v, a]

    @cython.locals(dt=cython.double, q=cython.double, v_ref=cython.double, a_ref=cython.double,
                   differential_on=cython.bint, has_target=cython.bint, v_est=cython.double,
                   v_set=cython.double, u_ff=cython.double)
    cpdef step(self, t_s, measured_position_m, reference, measured_force_n=*)
    cpdef _clamp_valve_v(self, phase, double q, bint differential_on)
    @cython.locals(error=cython.double, derivative_error=cython.double, kp=cython.double,
                   gain_n_per_v=cython.double)
    cpdef _pid_step(self, double v_est, double v_set, double u_ff, segment, bint differential_on, events,
                    bint stopped=*, q=*)
    @cython.locals(valve=cython.double)
    cpdef _decay_step(self, double v_est, segment, events, bint stopped, bint differential_on=*)
    @cython.locals(a_signed=cython.double, v_next=cython.double, u=cython.double)
    cpdef _sensor_fault_brake(self, double q, double v_ref, double v_est, segment, events)
    cpdef _stop_step(self, double v_est, segment, events)

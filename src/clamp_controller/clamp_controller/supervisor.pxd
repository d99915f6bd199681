# Augmenting declarations for the compiled build of supervisor.py (scripts/build_ext.py); the .py stays plain Python.
cimport cython


cdef class Supervisor:
    cdef public object limits
    cdef public bint stopped
    cdef public object stop_reason               # None or str
    cdef public bint die_kiss_detected
    cdef public bint _over_mp
    cdef public bint _over_dk
    cdef public double _force_high_s
    cdef public double _frozen_s

    @cython.locals(events=list, speed=cython.double, closing=cython.bint, force_ok=cython.bint, in_mp=cython.bint,
                   over=cython.bint, in_dk=cython.bint, guarded=cython.bint)
    cpdef step(self, tick, t_s, double dt_s, double position_m, double v_est_mps, double v_ref_mps, phase,
               double measured_force_n)
    cpdef trip(self, reason, tick, t_s, position_m, value)
    cpdef _latch(self, reason)

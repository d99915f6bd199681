# C types for the compiled build of setpoint.py (scripts/build_ext.py); the .py never needs this file.
cimport cython


cdef class ReferenceStepper:
    cdef public object generator
    cdef public double period_s, start_position_m, _last_position_m
    cdef public dict _positions
    cdef public list _pending
    cdef public set _unusable
    cdef public long _newest_seq, _last_tick, _last_seq, stale_ticks, rejected_nonfinite
    cdef public object last_reference

    cpdef list on_clock(self, long k)
    cdef _position_for(self, long k)
    @cython.locals(out=list, k=long)
    cdef list _drain(self)


cpdef list pack_setpoint(seq, tick, ref)

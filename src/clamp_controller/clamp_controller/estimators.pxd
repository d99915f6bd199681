# Augmenting declarations for the compiled build of estimators.py (scripts/build_ext.py); the .py stays plain Python.
cimport cython


cdef class LowPass1:
    cdef public double cutoff_hz
    cdef public double sample_time_s
    cdef public double pole
    cdef public double _y

    cpdef reset(self, value)
    cpdef double step(self, double x)


cdef class Stork:
    cdef public double sample_time_s
    cdef public LowPass1 position_lp
    cdef public LowPass1 velocity_lp
    cdef public list _history
    cdef public double _position
    cdef public double _nine_t

    cpdef reset(self, position_m)
    @cython.locals(x=cython.double, h=list, v=cython.double)
    cpdef double step(self, position_m)


cdef class Svf1:
    cdef public double sample_time_s
    cdef public double cutoff_hz
    cdef public double gain
    cdef public double _xh

    cpdef reset(self, position_m)
    @cython.locals(v=cython.double)
    cpdef double step(self, position_m)


cdef class Svf2:
    cdef public double sample_time_s
    cdef public double cutoff_hz
    cdef public double damping
    cdef public double k1
    cdef public double k2
    cdef public double _x1
    cdef public double _x2

    cpdef reset(self, position_m)
    @cython.locals(t=cython.double, v=cython.double, x1=cython.double)
    cpdef double step(self, position_m)

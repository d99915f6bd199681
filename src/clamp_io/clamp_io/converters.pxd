# C types for the compiled build of converters.py (scripts/build_ext.py); the .py never needs this file.
cimport cython


cdef class _UniformQuantizer:
    cdef public object name
    cdef public object bits
    cdef public double low, high, lsb
    cdef public long levels

    @cython.locals(v=double, low=double, high=double, top=long, c=long)
    cpdef quantize(self, x)


cdef class Adc(_UniformQuantizer):
    pass


cdef class Dac(_UniformQuantizer):
    pass

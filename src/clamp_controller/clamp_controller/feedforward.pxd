# Augmenting declarations for the compiled build of feedforward.py (scripts/build_ext.py); the .py stays plain Python.
cimport cython


cdef class Feedforward:
    cdef public object model
    cdef public double gain_n_per_v
    cdef public double gain_differential_n_per_v
    cdef public bint lookup
    cdef public object _grid
    cdef public object _f0
    cdef public object _m_act
    cdef public object _c1
    cdef public object _c2
    cdef public object _t_m_act
    cdef public object _t_c2
    cdef public object _t_c1
    cdef public object _t_f0
    cdef public object _t_all

    cpdef double gain(self, differential_on)
    @cython.locals(m_act=cython.double, c2=cython.double, c1=cython.double, f0=cython.double, force=cython.double)
    cpdef valve_v(self, double q_m, double v_ref_mps, double a_ref_mps2, differential_on)


cdef class ClampLoadModel:
    cdef public double contact_position_q_m
    cdef public object _grid
    cdef public object _clamp_force
    cdef public object _load
    cdef public object _t_clamp
    cdef public object _t_load

    cpdef load_n(self, q_m)

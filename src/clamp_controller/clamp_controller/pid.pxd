# Augmenting declarations for the compiled build of pid.py (scripts/build_ext.py); the .py stays plain Python.
cimport cython


cdef class Pid:
    cdef public object _gains
    cdef public bint _enabled
    cdef public double _integral
    cdef public double _d_term
    cdef public object _prev_derivative_error      # None or float
    cdef public double _last_error
    cdef public double _last_offset
    cdef public double _last_command

    cpdef reset(self, integral=*)
    cpdef disable(self)
    @cython.locals(u_max=cython.double)
    cpdef enable(self, command, error, derivative_error=*, u_offset=*)
    @cython.locals(derivative=cython.double, new_d=cython.double, last_unsat=cython.double)
    cpdef set_gains(self, gains, bumpless=*)
    cpdef rescale_output(self, factor)
    @cython.locals(e=cython.double, ed=cython.double, prev_ed=cython.double, p=cython.double, btd=cython.double,
                   i=cython.double, v=cython.double, u=cython.double, saturated=cython.bint, rate=cython.double,
                   kp=cython.double, tau_d=cython.double, tau_i=cython.double, u_max=cython.double)
    cpdef step(self, error, double dt, derivative_error=*, double u_offset=*)

# C types of contact.py for the compiled build (scripts/build_ext.py); contact.py runs as plain Python without it.
cimport cython
from libc cimport math      # math.sqrt: the C function (the .py imports the module of the same name)

cdef class ClampContact:
    cdef public double a, b, beta_s_per_m, clamp_force_setpoint_n, contact_position_m

    @cython.locals(delta=cython.double, f_el=cython.double, f=cython.double)
    cpdef double force(self, double x_lsp_m, double v_lsp_mps)

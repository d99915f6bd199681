# C types of plant.py for the compiled build (scripts/build_ext.py); plant.py runs as plain Python without it.
# The right-hand side and the integrator are in kernel.py (PlantKernel, its own extension: an object here).
cimport cython


cdef class Plant:
    cdef public object model, output, substeps, step_index, _kernel
    cdef public double dt_s, t_s, _h, last_valve_v
    cdef public list x
    cdef public bint _fast, _thesis, last_differential

    @cython.locals(h=cython.double)
    cpdef object step(self, double valve_v, bint differential_on=*)

    @cython.locals(q=cython.double, v=cython.double, a=cython.double, f_clamp=cython.double, mass=cython.double,
                   j=cython.double, x_lsp=cython.double, i=cython.Py_ssize_t, f=cython.double, p_u=cython.double,
                   p_uu=cython.double, dp_dt=cython.double, f_fric_x=cython.double, f_apl=cython.double)
    cpdef object _output(self, object u, object f_cyl=*, object terms=*)

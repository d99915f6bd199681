# C types of plant.py for the compiled build (scripts/build_ext.py); plant.py runs as plain Python without it.
# It cimports the contact (contact.pxd) and the hydraulic right-hand side (hydraulics.pxd): C calls on the 1 kHz
# path; clamp_io.compiled counts those .py/.pxd among this module's build inputs (`CIMPORTS`).
cimport cython
from clamp_plant.contact cimport ClampContact
from clamp_plant.hydraulics cimport hydraulic_rhs

ctypedef (double, double, double, double, double, double, double, double, Py_ssize_t, double) mech_t

cdef class PlantKernel:
    cdef public object tables, model
    cdef public double q0_m, inv_dq, c_chd, c_lsp, b_den
    cdef public Py_ssize_t n_max, n_base, n, n_stages, i
    cdef public list cells
    cdef public ClampContact contact
    cdef public bint hydraulic, general, driven
    cdef public double[:] hp, a, b, xb, y, k, extra
    cdef public double f_cyl, a_mps2, f_clamp, mass, j, x_lsp, f

    @cython.locals(s=cython.double, nmax=cython.Py_ssize_t, i=cython.Py_ssize_t)
    cpdef Py_ssize_t locate(self, double q) except -1

    @cython.locals(s=cython.double, i=cython.Py_ssize_t, f=cython.double, g=cython.double,
                   m_i=cython.double, m_i1=cython.double, dm_i=cython.double, dm_i1=cython.double,
                   j_i=cython.double, j_i1=cython.double, x_i=cython.double, x_i1=cython.double,
                   mass=cython.double, dmass=cython.double, j=cython.double, v_lsp=cython.double,
                   x_lsp=cython.double, fc=cython.double, ffr=cython.double, contact=ClampContact)
    cpdef mech_t mechanics(self, double q, double v, double f_cyl)

    @cython.locals(q=cython.double, v=cython.double, nb=cython.Py_ssize_t, f_cyl=cython.double,
                   m=cython.Py_ssize_t, q_total=cython.double, mass=cython.double, dmass=cython.double,
                   j=cython.double, v_lsp=cython.double, x_lsp=cython.double, ffr=cython.double,
                   fc=cython.double, i=cython.Py_ssize_t, f=cython.double, a=cython.double)
    cpdef int derivative(self, double[:] y, double u, bint diff, double f_thesis, double[:] k,
                         Py_ssize_t ko) except -1

    @cython.locals(xb=cython.double[:], m=cython.Py_ssize_t)
    cpdef int evaluate(self, object x, double u, bint diff, double f_thesis) except -1

    @cython.locals(n=cython.Py_ssize_t, ns=cython.Py_ssize_t, xb=cython.double[:], y=cython.double[:],
                   kb=cython.double[:], ta=cython.double[:], tb=cython.double[:], hb=cython.double,
                   m=cython.Py_ssize_t, s=cython.Py_ssize_t, r=cython.Py_ssize_t, acc=cython.double,
                   c=cython.double, _=cython.Py_ssize_t)
    cpdef list step(self, object x, double u, bint diff, double f_thesis, double h, Py_ssize_t substeps)


cdef class Plant:
    cdef public object model, output, substeps, step_index
    cdef public double dt_s, t_s, _h, last_valve_v
    cdef public list x
    cdef public bint _fast, _thesis, last_differential
    cdef public PlantKernel _kernel

    @cython.locals(h=cython.double)
    cpdef object step(self, double valve_v, bint differential_on=*)

    @cython.locals(q=cython.double, v=cython.double, a=cython.double, f_clamp=cython.double, mass=cython.double,
                   j=cython.double, x_lsp=cython.double, i=cython.Py_ssize_t, f=cython.double, p_u=cython.double,
                   p_uu=cython.double, dp_dt=cython.double, f_fric_x=cython.double, f_apl=cython.double,
                   k=PlantKernel)
    cpdef object _output(self, object u, object f_cyl=*)

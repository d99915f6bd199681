# C types of kernel.py for the compiled build (scripts/build_ext.py); kernel.py runs as plain Python without it.
cimport cython
from libc cimport math      # math.sqrt: the C function (the .py imports the Python module of the same name)

ctypedef (double, double, double, double, double, double, double, double, Py_ssize_t, double) mech_t
ctypedef (double, double, double, double, double, double, Py_ssize_t, double) out_t

cdef class PlantKernel:
    cdef public object tables, model, contact, general_rhs
    cdef public double q0_m, inv_dq, c_chd, c_lsp, b_den, gate_m
    cdef public Py_ssize_t n_max, n_base, n, n_stages, i
    cdef public bint hydraulic, general, driven
    cdef public double[:] cells, hp, a, b, xb, y, k, extra
    cdef public double f_cyl, a_mps2, f_clamp, mass, j, x_lsp, f

    @cython.locals(s=cython.double, nmax=cython.Py_ssize_t, i=cython.Py_ssize_t)
    cpdef Py_ssize_t locate(self, double q) except -1

    cpdef mech_t mechanics(self, double q, double v, double f_cyl)

    @cython.locals(s=cython.double, i=cython.Py_ssize_t, f=cython.double, g=cython.double,
                   m_i=cython.double, m_i1=cython.double, dm_i=cython.double, dm_i1=cython.double,
                   j_i=cython.double, j_i1=cython.double, x_i=cython.double, x_i1=cython.double,
                   mass=cython.double, dmass=cython.double, j=cython.double, v_lsp=cython.double,
                   x_lsp=cython.double, fc=cython.double, ffr=cython.double, cv=cython.double[:],
                   c=cython.Py_ssize_t)
    cpdef mech_t terms(self, double q, double v, double f_cyl)

    @cython.locals(q=cython.double, v=cython.double, nb=cython.Py_ssize_t, f_cyl=cython.double,
                   m=cython.Py_ssize_t, q_total=cython.double, mass=cython.double, dmass=cython.double,
                   j=cython.double, v_lsp=cython.double, x_lsp=cython.double, ffr=cython.double,
                   fc=cython.double, i=cython.Py_ssize_t, f=cython.double, a=cython.double)
    cpdef int derivative(self, double[:] y, double u, bint diff, double f_thesis, double[:] k,
                         Py_ssize_t ko) except -1

    @cython.locals(xb=cython.double[:], m=cython.Py_ssize_t)
    cpdef out_t evaluate(self, object x, double u, bint diff, double f_thesis)

    @cython.locals(xn=list)
    cpdef tuple advance(self, object x, double u, bint diff, double f_thesis, double h, Py_ssize_t substeps)

    @cython.locals(n=cython.Py_ssize_t, xb=cython.double[:], m=cython.Py_ssize_t)
    cpdef list step(self, object x, double u, bint diff, double f_thesis, double h, Py_ssize_t substeps)

    @cython.locals(n=cython.Py_ssize_t, ns=cython.Py_ssize_t, xb=cython.double[:], y=cython.double[:],
                   kb=cython.double[:], ta=cython.double[:], tb=cython.double[:], hb=cython.double,
                   m=cython.Py_ssize_t, s=cython.Py_ssize_t, r=cython.Py_ssize_t, acc=cython.double,
                   c=cython.double, ch=cython.double, _=cython.Py_ssize_t)
    cpdef int integrate(self, double u, bint diff, double f_thesis, double h, Py_ssize_t substeps) except -1

    @cython.locals(n=cython.Py_ssize_t, ns=cython.Py_ssize_t, xb=cython.double[:], m=cython.Py_ssize_t,
                   kk=cython.Py_ssize_t)
    cpdef Py_ssize_t drive(self, object x, double[:] q, double[:] v, double[:] u, double[:] diff, double h,
                           Py_ssize_t substeps, double[:] out) except -1


@cython.locals(fl=cython.double, x=cython.double, p_a=cython.double, p_b=cython.double, p_p=cython.double,
               u=cython.double, dx=cython.double, lam2=cython.double, pt=cython.double, q_pa=cython.double,
               q_at=cython.double, q_pb=cython.double, q_bt=cython.double, q_diff=cython.double, dp=cython.double,
               s=cython.double, q_pump=cython.double, p_rel=cython.double, g=cython.double, r_a=cython.double,
               r_b=cython.double, r_p=cython.double, area_a=cython.double, area_b=cython.double,
               v_a=cython.double, v_b=cython.double, beta=cython.double, inv_tc=cython.double,
               target=cython.double, sw=cython.double, dsw=cython.double, g_leak=cython.double,
               q_leak=cython.double)
cpdef double hydraulic_rhs(double[:] par, double q, double v, double[:] xs, Py_ssize_t k, double valve_v,
                           bint differential_on, double[:] dxs, Py_ssize_t kd, double[:] extra) except? -1.0

# C types of plant.py for the compiled build (scripts/build_ext.py); plant.py runs as plain Python without it.
cimport cython

ctypedef (double, double, double, double, double, double, double, Py_ssize_t, double) terms_t

cdef class ThesisTerms:
    cdef public object tables
    cdef public double q0_m, inv_dq, contact_position_m, c_chd, c_lsp
    cdef public Py_ssize_t n_max
    cdef public list cells
    cdef public object contact_force

    @cython.locals(s=cython.double, nmax=cython.Py_ssize_t, i=cython.Py_ssize_t, f=cython.double, g=cython.double,
                   m_i=cython.double, m_i1=cython.double, dm_i=cython.double, dm_i1=cython.double,
                   j_i=cython.double, j_i1=cython.double, x_i=cython.double, x_i1=cython.double,
                   mass=cython.double, j=cython.double, v_lsp=cython.double, x_lsp=cython.double,
                   fc=cython.double, ffr=cython.double, a=cython.double)
    cpdef terms_t at(self, double q, double v, double f_cyl)

    @cython.locals(q=cython.double, v=cython.double, _=cython.double, h6=cython.double,
                   a1=cython.double, l1=cython.double, fr1=cython.double, fc1=cython.double,
                   q2=cython.double, v2=cython.double, a2=cython.double, l2=cython.double, fr2=cython.double,
                   fc2=cython.double, q3=cython.double, v3=cython.double, a3=cython.double, l3=cython.double,
                   fr3=cython.double, fc3=cython.double, q4=cython.double, v4=cython.double, a4=cython.double,
                   l4=cython.double, fr4=cython.double, fc4=cython.double)
    cpdef list rk4(self, list x, double f_cyl, double h)


cdef class Plant:
    cdef public object model, output, substeps, step_index
    cdef public double dt_s, t_s, _h, last_valve_v
    cdef public list x
    cdef public bint _fast, last_differential
    cdef public ThesisTerms _terms

    @cython.locals(h=cython.double)
    cpdef object step(self, double valve_v, bint differential_on=*)

    @cython.locals(q=cython.double, v=cython.double, a=cython.double, f_clamp=cython.double, mass=cython.double,
                   j=cython.double, x_lsp=cython.double, i=cython.Py_ssize_t, f=cython.double, p_u=cython.double,
                   p_uu=cython.double, dp_dt=cython.double, f_fric_x=cython.double, f_apl=cython.double)
    cpdef object _output(self, object u, object f_cyl=*)

# C types of lookup.py for the compiled build (scripts/build_ext.py); lookup.py runs as plain Python without it.

cdef class UniformTable:
    cdef public double x0, inv_dx, right
    cdef public Py_ssize_t n
    cdef public list y

cdef class UniformTables:
    cdef public double x0, inv_dx
    cdef public Py_ssize_t n
    cdef public list cells
    cdef public tuple first, last

# Augmenting declarations for the compiled build of telegrams.py (scripts/build_ext.py); the .py stays plain Python.
cimport cython

# the field indices (module-private; C integers in the compiled build)
cdef Py_ssize_t _M_LEN, _R_LEN
cdef Py_ssize_t _M_SEQ, _M_TICK, _M_POS, _M_PA, _M_PB, _M_F
cdef Py_ssize_t _R_SEQ, _R_TICK, _R_V, _R_A, _R_PHASE, _R_DIFF, _R_DONE, _R_TARGET


@cython.locals(p_a=cython.double, p_b=cython.double, force=cython.double)
cpdef decode_measurement(data, double area_a_m2, double area_b_m2)
@cython.locals(value=cython.double)
cpdef decode_reference(data)
cpdef encode_command(tick, command)

# C types for the compiled build of telegram.py (scripts/build_ext.py); the .py never needs this file.
cimport cython


cdef class TelegramLink:
    cdef public double loss_fraction
    cdef public long max_jitter_periods
    cdef public object _rng
    cdef public bint _nominal
    cdef public list _queue
    cdef public long _order, sent, dropped

    cpdef bint send(self, k, telegram) except -1
    cpdef list deliver(self, k)


cpdef list pack(telegram)
cpdef list sent_telegrams(items)

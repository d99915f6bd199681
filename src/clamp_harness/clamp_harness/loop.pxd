# C types of loop.py for the compiled build (scripts/build_ext.py); loop.py runs as plain Python without it.

cdef class InProcessGraph:
    cdef public object values, plant, rack, reference, controller, k, _y_row, _y_of, _rec, _sinks
    cdef public object _counters_interval
    cdef public double period_s
    cdef public list commands

# C types of hydraulics.py for the compiled build (scripts/build_ext.py); hydraulics.py runs as plain Python
# without it. `hydraulic_rhs` is the actuator's one right-hand side; clamp_plant.plant cimports it (C call).
cimport cython
from libc cimport math      # math.sqrt: the C function (the .py imports the module of the same name)

@cython.locals(fl=cython.double, x=cython.double, p_a=cython.double, p_b=cython.double, p_p=cython.double,
               u=cython.double, dx=cython.double, lam2=cython.double, pt=cython.double, q_pa=cython.double,
               q_at=cython.double, q_pb=cython.double, q_bt=cython.double, q_diff=cython.double, dp=cython.double,
               s=cython.double, q_pump=cython.double, p_rel=cython.double, g=cython.double, r_a=cython.double,
               r_b=cython.double, r_p=cython.double, area_a=cython.double, area_b=cython.double,
               v_a=cython.double, v_b=cython.double, beta=cython.double)
cpdef double hydraulic_rhs(double[:] par, double q, double v, double[:] xs, Py_ssize_t k, double valve_v,
                           bint differential_on, double[:] dxs, Py_ssize_t kd, double[:] extra) except? -1.0

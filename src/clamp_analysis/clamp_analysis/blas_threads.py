"""One BLAS thread for the analysis: its matrices are small (a few thousand rows, <= 10 columns), and on a
2-core machine shared with other processes OpenBLAS's worker threads make an SVD of 3900 x 8 about 50 times
slower (1.2 ms with one thread, 66 ms with two under load, measured). Environment variables
(OPENBLAS_NUM_THREADS) act only before numpy is first imported, so the OpenBLAS builds that numpy and scipy
load are told at run time (their `*_set_num_threads*` entry points, through ctypes). A library that is not
there, or has no such entry point, is left alone."""
from __future__ import annotations

import ctypes
import glob
import os

SYMBOLS = ('scipy_openblas_set_num_threads64_', 'scipy_openblas_set_num_threads', 'openblas_set_num_threads64_',
           'openblas_set_num_threads')


def limit_blas_threads(n: int = 1) -> list:
    """Set every loaded OpenBLAS of numpy and scipy to `n` threads; returns the libraries set."""
    import numpy
    import scipy
    done = []
    for pkg in (numpy, scipy):
        libdir = os.path.join(os.path.dirname(os.path.dirname(pkg.__file__)), f'{pkg.__name__}.libs')
        for path in glob.glob(os.path.join(libdir, '*openblas*.so*')):
            try:
                lib = ctypes.CDLL(path)
            except OSError:
                continue
            for sym in SYMBOLS:
                fn = getattr(lib, sym, None)
                if fn is not None:
                    fn(ctypes.c_int(n))
                    done.append(os.path.basename(path))
                    break
    return done

"""The three LAPACK routines the filters and the model bank call, from scipy's own wrappers
(``scipy.linalg.lapack`` re-exports them from its compiled ``_flapack`` module) loaded without
the ``scipy.linalg`` package: that package's import is 0.2 s of every start (its array-API
layer loads nearly every numpy submodule), and nothing else of it is on the default path.  The
functions are scipy's, so the results are the same to the bit (test_startup checks it); where
the compiled module cannot be found alone, :mod:`scipy.linalg.lapack` is used."""
from __future__ import annotations

import importlib.machinery
import importlib.util
import os
import sys


def _flapack():
    """scipy's compiled LAPACK wrappers: the package's own module when scipy.linalg is already
    loaded, else the same file loaded alone."""
    if "scipy.linalg" in sys.modules:
        from scipy.linalg import lapack

        return lapack
    import scipy

    spec = importlib.machinery.PathFinder.find_spec(
        "_flapack", [os.path.join(path, "linalg") for path in scipy.__path__])
    if spec is None:
        from scipy.linalg import lapack

        return lapack
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_LAPACK = _flapack()
#: Cholesky factor ``dpotrf(a, lower=0, clean=1) -> (c, info)``, inverse of a triangular
#: matrix ``dtrtri(c, lower=0) -> (inv, info)``, triangular solve ``dtrtrs(a, b, lower=0) ->
#: (x, info)``: scipy.linalg.lapack's.
dpotrf, dtrtri, dtrtrs = _LAPACK.dpotrf, _LAPACK.dtrtri, _LAPACK.dtrtrs

"""The compiled kernels' decorator: :func:`kernel` is ``numba.njit(signature, cache=True)``
with a lighter load from numba's on-disk cache.

Before it loads each cached function, numba refreshes its whole target: it imports every one
of its implementation modules (numba.np.linalg with scipy.linalg among them, the random
generators' tables, typed containers, ...), about 0.5 s of CPU at every start, of which
loading machine code already compiled needs only the numba runtime (NRT) that the code calls.  A
kernel loads here with the runtime initialised and nothing else; one that the cache lacks (or
whose source changed) compiles as with ``numba.njit``, whose compiler refreshes the target
itself.  The kernel modules are listed in compile_kernels.py, which fills the cache at install.
"""
from __future__ import annotations

from typing import Callable

import numba
from numba.core import typeinfer
from numba.core.caching import FunctionCache
from numba.core.dispatcher import Dispatcher
from numba.core.runtime import rtsys


class _RuntimeOnlyCache(FunctionCache):
    """numba's cache of a function's machine code, loading without the target refresh (the
    module docstring)."""

    def load_overload(self, sig, target_context):
        rtsys.initialize(target_context)
        with self._guard_against_spurious_io_errors():
            return self._load_overload(sig, target_context)


def kernel(signature) -> Callable:
    """``@kernel(sig)``: ``fn`` compiled for ``sig`` only (numba types, as ``numba.njit``
    takes them) and cached on disk; loaded from that cache when it holds ``fn`` as it is."""
    def decorate(fn):
        disp = numba.njit(cache=True)(fn)
        if not isinstance(disp, Dispatcher):     # NUMBA_DISABLE_JIT: the Python function
            return disp
        disp._cache = _RuntimeOnlyCache(fn)
        with typeinfer.register_dispatcher(disp):
            disp.compile(signature)
        disp.disable_compile()
        return disp

    return decorate

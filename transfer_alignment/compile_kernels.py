"""The numba kernels compiled into their on-disk cache (``python -m
transfer_alignment.compile_kernels``): `make venv` and the package's install (setup.py, as
colcon runs it) end with it, so the first start after an install loads the kernels instead
of compiling them (about 20 s of CPU).  The cache sits beside the sources where that is
writable, else in numba's user-wide cache directory; ``NUMBA_CACHE_DIR`` overrides both."""
from __future__ import annotations

import importlib
import sys
import time

#: Every module with numba kernels cached on disk (``cache=True``; test_colcon checks the list).
KERNEL_MODULES = (
    "transfer_alignment.nav.strapdown",
    "transfer_alignment.filters.kernels",
    "transfer_alignment.model.kernels",
    "transfer_alignment.model.residuals",
    "transfer_alignment.model.estimates",
)


def main() -> int:
    """Import every kernel module (compiling what the cache lacks); the CPU time on stderr."""
    t0 = time.process_time()
    for name in KERNEL_MODULES:
        importlib.import_module(name)
    print(f"numba kernels ready in {time.process_time() - t0:.1f} s CPU", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

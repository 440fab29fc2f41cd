"""Live SINS transfer alignment (see README)."""
import os

# The filters multiply 12x12 matrices ~10 times a second: multi-threaded BLAS only adds
# synchronisation cost (up to 12x slower on a loaded 2-core machine). Set before numpy loads.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

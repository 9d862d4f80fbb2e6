"""What the sweep's fork server loads once, so that every local worker starts with it.

A local worker is forked from Python's fork server (``multiprocessing``'s ``forkserver``
start method: one clean, single-threaded process started for this purpose, so forking it is
safe where forking the sweep, with its threads, is not). The server imports this module
first: one thread each for numba and BLAS, the pipeline's imports, and the LLR kernels
loaded from numba's on-disk cache. A worker then starts in milliseconds instead of about a
second of CPU (a fresh interpreter, its imports, numba's start and cache).
"""

from mbi_cli.sweep import _limit_threads

_limit_threads()  # before numba and BLAS are imported: they read it once

import mbi_cli.pipeline  # noqa: E402, F401 - imported for the workers forked from here
from mbi_cli.llr import warm_up  # noqa: E402

warm_up()

"""SPH physics: kernels, equations, neighbour search, particles and rigid bodies (numba).

Importing the package starts numba's threading layer before any cached kernel loads. A cached
kernel that calls a parallel one is saved with a note to start the threads on loading, but the
note is lost when the parallel callee itself came from the cache in the process that compiled
the caller (numba keeps it on the compile result, not on the reloaded code library; numba issue
8578). Two runs compiling into a cold cache at once produce such an entry (``_bin_particles``
calling the parallel ``_cell_indices``); loaded first thing in a later process whose threads
have not started, it calls an unresolved ``numba_parallel_for`` and the process dies with
SIGSEGV. With the threads started here every such entry loads safely, whoever wrote it.
"""

import numba

numba.get_num_threads()  # starts the threading layer (see above)

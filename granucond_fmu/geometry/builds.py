"""One kernel source, two numba builds: parallel (for large beds) and serial (for small ones).

    kernel, kernel_serial = two_builds(kernel)
    loop, loop_serial = two_builds(loop, parallel=False, serial_callees={"kernel": kernel_serial})
    by_size(n, kernel, kernel_serial)(...)      # the parallel build from PARALLEL_MIN items on
    BUILDS["granucond_fmu.<stage>.<module>.kernel"]  # (parallel, serial): what was compiled

Used by every stage with parallel loops over spheres, pairs or rows (geometry, network, thermal,
dem; solvers/amg.py has its own pair of builds). numba compiles a build on its first call, so a
small scene compiles only the serial builds: on a cold cache (a fresh machine) a parallel build
costs about 1.6x the compile time of its serial twin (mesh contacts: 15.5 s against 9.9 s on a
loaded 2-core machine), and on a small bed the thread launches cost more than they save.

The parallel build is the source itself jitted with parallel=True (its `prange` loops run on the
threads); the serial build is a copy of the function jitted without it (`prange` is then `range`,
no thread launches: 2 spheres step in 2.6 us, against 30-100 us through the parallel kernels).

Two things the copy must get right, which is why this is one helper and not two hand-kept twins:

* its own name: numba's on-disk cache is keyed by the qualified name and first line of a function
  (and its bytecode and signature, which the two builds share), so two builds under one name would
  load or overwrite each other's machine code. The copy is named `<name>_serial`.
* its own callees: a jitted loop that merely contains calls of parallel kernels runs even its serial
  path as slowly as the parallel one, so the serial build of a loop must call the serial builds of
  its kernels. `serial_callees` maps global names of the source to what the copy calls instead; the
  copy sees the module's globals as they are when `two_builds` runs (call it after the callees).
"""

from __future__ import annotations

import types

import numba as nb

# below this many items (spheres, pairs, rows) a kernel runs its serial build: the thread
# launches of the parallel one cost more than they save (2 spheres: a DEM step in 2.6 us serial
# against 30-100 us parallel), and a small scene compiles no parallel build at all
PARALLEL_MIN = 4000

# every pair two_builds made, by "<module>.<function>" of its source: (parallel build, serial
# build), numba dispatchers whose .signatures say which builds a process has compiled or loaded
BUILDS: dict = {}


def by_size(n: int, parallel_build, serial_build):
    """The build of a kernel for n items: parallel from PARALLEL_MIN on, else serial."""
    return parallel_build if n >= PARALLEL_MIN else serial_build


def two_builds(src, parallel: bool = True, serial_callees: dict | None = None):
    """(parallel build, serial build) of the Python function `src` (see the module docstring);
    parallel=False: the first build is a plain njit too (a loop whose parallelism is in its
    callees)."""
    glob = dict(src.__globals__)
    glob.update(serial_callees or {})
    name = src.__name__ + "_serial"
    copy = types.FunctionType(src.__code__, glob, name, src.__defaults__, src.__closure__)
    copy.__qualname__ = src.__qualname__ + "_serial"
    copy.__doc__ = f"Serial build of `{src.__name__}` (prange runs as range)."
    first = nb.njit(cache=True, parallel=True)(src) if parallel else nb.njit(cache=True)(src)
    pair = first, nb.njit(cache=True)(copy)
    BUILDS[f"{src.__module__}.{src.__qualname__}"] = pair
    return pair

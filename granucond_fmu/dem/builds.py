"""One kernel source, two numba builds: parallel (for large beds) and serial (for small ones).

    kernel, kernel_serial = two_builds(kernel)
    loop, loop_serial = two_builds(loop, parallel=False, serial_callees={"kernel": kernel_serial})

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
    return first, nb.njit(cache=True)(copy)

"""GranuCond: DC current and Joule heating through the contact network of a granular bed.

The subpackages follow the data flow of one step, lowest first: `geometry` (where spheres and
triangles are and which touch) -> `scene` (what the user describes, checked) -> `materials` (the pair
table) -> `network` (contacts become conductances) -> `solvers` and `electrics` (the certified
Kirchhoff solve, ports, probes, Joule heat) -> `thermal` (heat transfer) -> `dem` (motion) -> `io`
(CSV, VTK, plots, progress, the run loop) -> `simulation` (the one object the CLI, the FMU and the
validation drive) -> `spice` (netlists, ngspice), `gallery` (shared scenes), `bench` -> `cli`.
A stage imports only the stages below it (tests/test_layout.py checks this).
"""

__version__ = "0.1.0"

# before any stage decorates a kernel: numba's cache keyed to this version and these sources
from granucond_fmu import numba_cache  # noqa: E402

NUMBA_CACHE_DIR = numba_cache.configure(__version__)

"""A transient in ngspice's shared library with EXTERNAL sources given by Python, and a hook at
every accepted time point.

    res = run_transient(text, sources={"ibed": lambda t: 2.0}, vectors=["bt", "vsense#branch"],
                        breakpoints=np.arange(1, 101) * 1e-5, on_accept=f)
    res.time, res["bt"]

The netlist `text` holds the circuit, its `.tran` (and `.options`) line, and sources written
`I1 a b external` / `V1 a b external` (ngspice 39: `V1 a 0 dc 0 external` crashed here, the plain
form works). ngspice asks for an external source's value through the GetVSRCData / GetISRCData
callbacks of ngSpice_Init_Sync, at every time it tries, including time points it later rejects;
`sources[name](t)` answers (name lower case, t [s]). SendData reports every *accepted* time point;
`on_accept(t, values)` gets it with the values of `vectors` (node names for potentials [V],
`<vsource>#branch` for currents [A], lower case).

Breakpoints (ngSpice_SetBkpt, set before the run) make ngspice land on those times exactly: it never
steps over one, so the accepted point at a breakpoint t_k comes before any request for a time after
t_k. A co-simulation master therefore sees the circuit's accepted state at each communication time
in `on_accept` and can change what the sources return for the times after it (transient docs:
granucond_fmu/spice/cosim.py). Measured: the accepted times equal the breakpoints bit for bit.

The callbacks are the ones PySpice 1.5 registers once per process (ngspice.py `shared_instance`): one
handler is active at a time (`_Shared.external`), removed after the run, so `run_shared` is
unaffected. A Python exception inside a callback cannot cross ngspice's C frames: it is kept, the
sources then return 0, and `run_transient` raises it after ngspice returns.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field

import numpy as np

from granucond_fmu.spice import ngspice as _ng


@dataclass
class TransientResult:
    """Accepted time points `time` [s] and the `vectors` at them (potentials [V], branch currents
    [A]); seconds: wall time of the run; rejected: the number of source requests for time points
    ngspice did not accept."""

    time: np.ndarray
    values: dict
    seconds: float
    requests: int = 0
    messages: list = field(default_factory=list)

    def __getitem__(self, name) -> np.ndarray:
        return self.values[name.lower()]


class _Handler:
    def __init__(self, sources, vectors, on_accept, ffi_string):
        self.sources = {k.lower(): f for k, f in sources.items()}
        self.vectors = [v.lower() for v in vectors]
        self.on_accept = on_accept
        self.string = ffi_string
        self.index = None  # positions of time and the vectors in SendData's array
        self.rows: list = []
        self.error: BaseException | None = None
        self.requests = 0

    def source(self, node, t):
        if self.error is not None:
            return 0.0
        self.requests += 1
        try:
            return float(self.sources[node.lower()](t))
        except BaseException as e:  # noqa: BLE001 -- re-raised by run_transient
            self.error = e
            return 0.0

    def accepted(self, data, n):
        if self.error is not None:
            return
        try:
            if self.index is None:
                names = {self.string(data.vecsa[i].name).lower(): i for i in range(n)}
                missing = [v for v in ["time"] + self.vectors if v not in names]
                if missing:
                    raise _ng.SpiceError(f"ngspice has no vector {missing} (it has "
                                         f"{sorted(names)[:20]})")
                self.index = [names["time"]] + [names[v] for v in self.vectors]
            row = [data.vecsa[i].creal for i in self.index]
            self.rows.append(row)
            if self.on_accept is not None:
                self.on_accept(row[0], dict(zip(self.vectors, row[1:])))
        except BaseException as e:  # noqa: BLE001
            self.error = e


def run_transient(text: str, *, sources: dict, vectors, on_accept=None,
                  breakpoints=()) -> TransientResult:
    """Run the transient of netlist `text` (with its `.tran` line) in the shared ngspice library,
    the EXTERNAL sources answered by `sources` {name: f(t [s]) -> value [A or V]}, landing on
    every time in `breakpoints` [s]; returns the accepted points (TransientResult) and calls
    on_accept(t, {vector: value}) at each of them."""
    ng, _ffi, ffi_string = _ng.shared_instance()
    cls = type(ng)
    if cls.external is not None:
        raise _ng.SpiceError("another ngspice transient is running in this process (the shared "
                             "library is one instance)")
    h = _Handler(sources, vectors, on_accept, ffi_string)
    t0 = _time.perf_counter()

    def set_breakpoints(lib):
        for tb in breakpoints:
            if not lib.ngSpice_SetBkpt(float(tb)):
                raise _ng.SpiceError(f"ngspice refused a breakpoint at {tb!r} s")

    cls.external = h
    try:
        _ng.load_and_run(ng, text, set_breakpoints)
    finally:
        cls.external = None
    if h.error is not None:
        raise h.error
    _ng.check_messages(ng.notes + ng._stdout, "shared (transient)")
    rows = np.array(h.rows, dtype=float).reshape(-1, 1 + len(h.vectors))
    values = {v: rows[:, k + 1].copy() for k, v in enumerate(h.vectors)}
    return TransientResult(rows[:, 0].copy(), values, _time.perf_counter() - t0,
                           h.requests, list(ng.notes))

"""`mpiexec -np N granucond run scene.toml` with `engine = "lammps"`: LAMMPS on N ranks.

Rank 0 runs the whole command (the Simulation, the electrics with the serial solvers, the heat,
every output) exactly as in one process. The ranks 1..N-1 follow: each holds its part of the one
LAMMPS instance (its spatial subdomain) and executes, in the order rank 0 makes them, every
collective call of rank 0's lammps_runtime.Handle (the input lines, gathers and scatters, global
values of fixes, computes and variables, close). Rank 0's handle announces each call, (handle key,
method, arguments), before executing it itself, so a gather or a `run 100` then runs on all ranks
together and its result is used on rank 0. The engine above the Handle does not know how many
ranks there are.

An announcement is a small wake-up message that the followers poll with a sleep (they wait through
rank 0's network build and solves without spinning a core), then the call itself by broadcast
(any size: a scatter carries an array of every atom). An exit message ends the followers with rank
0's exit code; rank 0 sends it whatever its command's outcome (an exception included), after
closing the handles still open, so no rank is left waiting.

One MPI per process: this path is MPICH's (the lammps extra's, launched by its hydra `mpiexec`,
lammps_runtime.mpiexec()); the `petsc` solver's Open MPI is never loaded here.
"""

from __future__ import annotations

import os
import signal
import sys
import time

from granucond_fmu.dem import lammps_runtime
from granucond_fmu.errors import LOG, GranuCondError


_WAKE = 21  # tag of the wake-up messages (rank 0 -> each follower)


def launched() -> tuple[int, int, str | None]:
    """(ranks, rank, launcher) from the environment an MPI launcher gives its processes, without
    loading MPI: launcher "mpich" (hydra: PMI_SIZE/PMI_RANK), "openmpi" (OMPI_COMM_WORLD_*) or
    None (no launcher: (1, 0, None))."""
    env = os.environ
    if env.get("OMPI_COMM_WORLD_SIZE", "").isdigit():
        return (int(env["OMPI_COMM_WORLD_SIZE"]), int(env.get("OMPI_COMM_WORLD_RANK", "0")),
                "openmpi")
    if env.get("PMI_SIZE", "").isdigit():
        return int(env["PMI_SIZE"]), int(env.get("PMI_RANK", "0")), "mpich"
    return 1, 0, None


def _comm():
    """MPI_COMM_WORLD of mpi4py on MPICH (lammps_runtime.load opens MPICH and sets
    MPI4PY_MPIABI=mpich before mpi4py is imported)."""
    lammps_runtime.load()
    from mpi4py import MPI

    return MPI.COMM_WORLD


class Session:
    """Rank 0's side: announces each collective Handle call to the followers."""

    def __init__(self, comm):
        self.comm = comm
        self.size = comm.Get_size()
        self._next = 0
        self.handles = {}  # key -> rank 0's open Handle

    def _send(self, msg) -> None:
        reqs = [self.comm.isend(None, dest=k, tag=_WAKE) for k in range(1, self.size)]
        self.comm.bcast(msg, root=0)
        for r in reqs:
            r.wait()

    def open(self, handle, log) -> int:
        """rank 0's new `handle` over all ranks: the followers make their parts; returns its key."""
        key = self._next
        self._next += 1
        self._send(("open", key, (), {"log": log}))
        self.handles[key] = handle
        return key

    def announce(self, key, method: str, args, kw) -> None:
        self._send(("call", key, (method, args), kw))

    def forget(self, key) -> None:
        self.handles.pop(key, None)

    def exit(self, code: int) -> None:
        self._send(("exit", None, (int(code),), {}))


def _wait(comm, first=2e-5, longest=2e-3):
    """The next message of rank 0: its wake-up polled with a sleep that grows from `first` to
    `longest` seconds (a call right after the last one is seen within tens of microseconds; a
    follower waiting through a solve wakes 500 times a second), then the broadcast itself."""
    req = comm.irecv(source=0, tag=_WAKE)
    pause = first
    while True:
        done, _ = req.test()
        if done:
            return comm.bcast(None, root=0)
        time.sleep(pause)
        pause = min(2 * pause, longest)


def follow(comm) -> int:
    """A follower rank: make, drive and free its parts of rank 0's LAMMPS instances until rank 0
    says exit; returns rank 0's exit code. An error of a call is rank 0's to report (the same call
    fails there: a LAMMPS error of a collective call is raised on every rank): the follower goes
    on with the next call."""
    handles = {}
    while True:
        what, key, args, kw = _wait(comm)
        if what == "exit":
            for h in handles.values():  # not reached when rank 0 closed its handles
                h.close()
            return args[0]
        if what == "open":
            handles[key] = lammps_runtime.Handle(comm=comm, **kw)
            continue
        method, margs = args
        h = handles[key]
        try:
            getattr(h, method)(*margs, **kw)
        except Exception:  # noqa: BLE001, S110 - rank 0 met the same error and reports it
            pass
        if method == "close":
            del handles[key]


def _quiet_follower() -> None:
    """A follower computes only inside LAMMPS: numba gets one thread (were it ever loaded), and
    Ctrl-C or SIGTERM, which mpiexec forwards to every rank, are left to rank 0, which ends its
    chunk, writes its restart file and then releases the followers."""
    os.environ["NUMBA_NUM_THREADS"] = "1"
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if "numba" in sys.modules:
        sys.modules["numba"].set_num_threads(1)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)


def _cli_code(e: BaseException) -> int:
    """The exit code the CLI gives for `e` (cli.main), for the followers to exit with: mpiexec
    combines the ranks' codes, so they must agree."""
    if isinstance(e, KeyboardInterrupt):
        return 130
    if isinstance(e, (GranuCondError, OSError, MemoryError)):
        return 2
    return 1


def run_distributed(fn) -> int:
    """Run `fn()` (the whole `granucond run`) on rank 0 with LAMMPS spread over every rank of
    MPI_COMM_WORLD; the other ranks follow. Returns fn's exit code on rank 0 and the same code on
    the followers; an exception of fn releases the followers with the CLI's exit code for it and
    is re-raised on rank 0 (the CLI turns it into one line and that code)."""
    comm = _comm()
    if comm.Get_rank() != 0:
        _quiet_follower()
        try:
            return follow(comm)
        except BaseException as e:  # a follower that fails would leave rank 0 in a collective
            LOG.error(f"granucond: rank {comm.Get_rank()}: {type(e).__name__}: {e}")
            comm.Abort(1)
            raise
    session = Session(comm)
    lammps_runtime.SESSION = session
    code = 1
    try:
        code = fn()
        return code
    except BaseException as e:
        code = _cli_code(e)
        raise
    finally:
        lammps_runtime.SESSION = None
        for h in list(session.handles.values()):  # left open by an exception (or never closed):
            h.close()                            # freed on every rank together
        session.exit(code if isinstance(code, int) else 1)

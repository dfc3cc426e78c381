"""Errors that reach the user: each names the key, the value and, where known, the file and line."""

from __future__ import annotations

import difflib
import logging


# One MPI per process: the LAMMPS engine's wheel brings MPICH, Debian's PETSc (solver "petsc") links
# Open MPI, and a process holding both crashes (measured). The refusal's text, shared by both sides
# (dem.lammps_runtime.load and solvers.petsc.import_petsc), which the layering keeps apart.
# the library's one logger: its modules log notes there (what a file gave, what was adjusted),
# never print; the CLI prints them on stderr (cli.install_log_handler)
LOG = logging.getLogger("granucond")

MPI_CONFLICT = ("this LAMMPS (on MPICH) and PETSc (Debian's, on Open MPI) cannot share a "
                "process; with engine = 'lammps' the electrics run with a serial solver "
                "(solver = 'auto', 'cg_amg' or 'direct'), under mpiexec on rank 0; or run solver "
                "'petsc' in a process of its own")


class GranuCondError(Exception):
    """Base of every error GranuCond reports to a user (the CLI prints it without a traceback)."""


class SceneError(GranuCondError):
    """A scene file or scene object is malformed: names the key, the value, and the file and line."""

    def __init__(self, message: str, *, key: str | None = None, value=None,
                 file: str | None = None, line: int | None = None, hint: str | None = None):
        self.key, self.value, self.file, self.line, self.hint = key, value, file, line, hint
        where = ""
        if file is not None:
            where = f"{file}:{line}: " if line is not None else f"{file}: "
        text = where + message
        if hint:
            text += f" ({hint})"
        super().__init__(text)


class SetupError(GranuCondError):
    """The electrode setup cannot be solved (no voltage reference, a current electrode cut off, ...)."""


class SolverError(GranuCondError):
    """A linear solve failed or did not reach its tolerance; the last iterate is kept on the error."""

    def __init__(self, message: str, result=None):
        super().__init__(message)
        self.result = result


class SimulationError(GranuCondError):
    """A run cannot go on (a thermal runaway, a temperature outside a material's resistivity law):
    names the sphere, its temperature [K] and the time [s]; what was computed before stays."""

    def __init__(self, message: str, *, sphere=None, temperature=None, time=None,
                 resistivity=None):
        super().__init__(message)
        self.sphere, self.temperature, self.time = sphere, temperature, time
        self.resistivity = resistivity


def closest(name: str, choices) -> str | None:
    """The hint 'did you mean X?' for a misspelt name, or None when nothing is close."""
    match = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.6)
    return f"did you mean {match[0]!r}?" if match else None

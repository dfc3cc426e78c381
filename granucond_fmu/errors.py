"""Errors that reach the user: each names the key, the value and, where known, the file and line."""

from __future__ import annotations

import difflib
import logging
import os
import stat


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


def file_problem(path) -> str | None:
    """What keeps `path` from being read as an input file, in the words of a message ("not
    found", "is a directory", "is not a regular file (a character device)", ...), or None for a
    regular file. Only the file's kind is looked at (os.stat, no byte read): a device such as
    /dev/zero or a FIFO would never end, or block, a reader that opened it."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return ("not found (a symbolic link to a missing file)" if os.path.islink(path)
                else "not found")
    except NotADirectoryError:
        return "not found (a part of the path is a file, not a folder)"
    except OSError as e:
        return f"cannot be read: {e.strerror or e}"
    if stat.S_ISREG(st.st_mode):
        return None
    if stat.S_ISDIR(st.st_mode):
        return "is a directory, not a file"
    kind = ("a character device" if stat.S_ISCHR(st.st_mode) else
            "a block device" if stat.S_ISBLK(st.st_mode) else
            "a named pipe" if stat.S_ISFIFO(st.st_mode) else
            "a socket" if stat.S_ISSOCK(st.st_mode) else "not a file")
    return f"is not a regular file ({kind})"


def not_utf8(data: bytes, e: UnicodeDecodeError) -> tuple[int, str]:
    """(line, words) of the first byte of `data` (a whole text file) that UTF-8 refuses, as the
    UnicodeDecodeError `e` of decoding it found: the 1-based line, and e.g. "byte 0xff at column
    3"."""
    start = data.rfind(b"\n", 0, e.start) + 1
    return data.count(b"\n", 0, e.start) + 1, not_utf8_words(data[start:], e.start - start)


def not_utf8_words(line: bytes, at: int) -> str:
    """The words for the byte at offset `at` of one line that UTF-8 refuses: which byte and
    which column (1-based, in bytes)."""
    return f"byte 0x{line[at]:02x} at column {at + 1}"


def closest(name: str, choices) -> str | None:
    """The hint 'did you mean X?' for a misspelt name, or None when nothing is close."""
    match = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.6)
    return f"did you mean {match[0]!r}?" if match else None

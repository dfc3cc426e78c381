"""Where numba caches GranuCond's compiled kernels: a folder per package version and source hash.

numba's own cache (beside the sources, in __pycache__) checks only the timestamp and size of the
file that defines a kernel, so a cached kernel kept an edited callee from another file, and a
checkout of another commit could run machine code compiled from different sources. `configure()`,
called by the package's __init__ before any kernel is decorated, points numba at

    $GRANUCOND_NUMBA_CACHE (default ~/.cache/granucond/numba) / <version>-<hash16>

with the hash over every .py file of the package and the numba, llvmlite and numpy versions,
unless the user set NUMBA_CACHE_DIR (then numba's choice is theirs). Any change to any .py file of
the package makes a new folder; deleting the base folder clears every cache (it refills on the
next run, 20-60 s of compiling).
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent
# the value configure() put in NUMBA_CACHE_DIR, so that a child process (another copy of the package,
# mpirun's ranks) tells its parent's choice from the user's and keys its own sources
MARKER = "GRANUCOND_NUMBA_CACHE_DIR_SET"


def source_hash(package: Path = PACKAGE) -> str:
    """sha256 (hex) over the relative paths and bytes of every .py file of the package, sorted."""
    h = hashlib.sha256()
    for p in sorted(package.rglob("*.py")):
        if "__pycache__" in p.parts:
            continue
        h.update(p.relative_to(package).as_posix().encode())
        h.update(b"\0")
        h.update(p.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


def base_dir() -> Path:
    """The folder that holds one cache folder per version and source hash (delete it to clear)."""
    env = os.environ.get("GRANUCOND_NUMBA_CACHE")
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "granucond" / "numba"


def compiler_versions() -> str:
    """The installed numba and numpy versions ("numba=0.68.1 numpy=2.4.6"), read from the
    distributions' metadata (nothing imported): the machine code depends on them too."""
    from importlib import metadata

    out = []
    for name in ("numba", "numpy", "llvmlite"):
        try:
            out.append(f"{name}={metadata.version(name)}")
        except metadata.PackageNotFoundError:
            out.append(f"{name}=none")
    return " ".join(out)


def keyed_dir(version: str, package: Path = PACKAGE) -> Path:
    """The cache folder of this version of these sources, compiled by these numba, llvmlite and
    numpy: base_dir() / <version>-<hash16>."""
    h = hashlib.sha256((source_hash(package) + compiler_versions()).encode()).hexdigest()
    return base_dir() / f"{version}-{h[:16]}"


def user_choice() -> str | None:
    """NUMBA_CACHE_DIR as the user set it, or None (unset, or set by configure() in a parent)."""
    d = os.environ.get("NUMBA_CACHE_DIR")
    if not d or d == os.environ.get(MARKER):
        return None
    return d


def configure(version: str) -> str:
    """Point numba's cache at keyed_dir(version) (the user's NUMBA_CACHE_DIR wins); returns the
    folder in use. Sets the environment (read when numba is imported, and inherited by child
    processes) and, if numba is already imported, numba.config.CACHE_DIR."""
    mine = user_choice()
    if mine is not None:
        return mine
    d = str(keyed_dir(version))
    os.environ["NUMBA_CACHE_DIR"] = os.environ[MARKER] = d
    numba = sys.modules.get("numba")
    if numba is not None and hasattr(numba, "config"):
        numba.config.CACHE_DIR = d
    return d

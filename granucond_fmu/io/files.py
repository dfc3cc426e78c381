"""The file-system steps the run's writers share: the output folder created with one line naming it
when it cannot be (`make_folder`), and a file replaced whole or not at all (`atomic_write`: the
restart file, a cut probes.csv)."""

from __future__ import annotations

import os
from pathlib import Path

from granucond_fmu.errors import GranuCondError


def atomic_write(path: Path, payload: bytes) -> None:
    """payload into path through a temporary file of the same folder: written, flushed, fsynced
    and renamed over path, so that path holds the old or the new content, never a part; on an
    OSError the temporary file is removed and the error raised."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as fh:
            fh.write(payload)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
        raise


def make_folder(out: Path, path: Path | None = None) -> None:
    """Create `path` (default: the output folder `out` itself) with its parents; GranuCondError
    naming --out `out` when it cannot be created."""
    try:
        (path or out).mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise GranuCondError(f"--out {out}: cannot create the output folder: "
                             f"{e.strerror or e}") from None

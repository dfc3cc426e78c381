"""The restart file as a run-loop observer (io/restart_file.py): the checkpoint's bytes written
whole; a write that fails (a full disk) leaves the last good file and no temporary file, in one
line."""

from __future__ import annotations

import errno
import os

import pytest

from granucond_fmu.errors import GranuCondError
from granucond_fmu.io import files
from granucond_fmu.io.restart_file import RestartFile


def test_checkpoints_replace_the_file_whole(tmp_path):
    r = RestartFile(tmp_path / "out")
    r.on_start(0.0, 0, 0, False)
    r.on_checkpoint(0.002, b"first")
    r.on_checkpoint(0.004, b"second")
    assert r.files == [tmp_path / "out" / "restart.granucond"]
    assert r.path.read_bytes() == b"second"
    assert sorted(p.name for p in r.out.iterdir()) == ["restart.granucond"]


def test_a_full_disk_keeps_the_last_good_restart_file(tmp_path, monkeypatch):
    r = RestartFile(tmp_path)
    r.on_start(0.0, 0, 0, False)
    r.on_checkpoint(0.002, b"good")

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(files.os, "fsync", full)
    with pytest.raises(GranuCondError) as e:
        r.on_checkpoint(0.004, b"lost")
    assert str(e.value) == (f"{r.path}: cannot write the restart file at t = 0.004 s: "
                            "No space left on device; the last good restart file is kept")
    assert r.path.read_bytes() == b"good"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["restart.granucond"]

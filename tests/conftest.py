"""Fixtures shared by the test packages (tests/<stage>/ mirrors granucond_fmu/<stage>/; behaviour
tests of the CLI, the runs and the examples are in tests/behaviour/, the FMU's in tests/fmu/).
Shared builders that are not fixtures (the small DEM scenes, fmu_src/testing.py) are in
tests/support.py.

The small static bed and its FMU are session fixtures here, not in tests/fmu/: the restart and
the LAMMPS tests drive the same FMU, and one build serves every module (a build took 1.7 s here,
five modules built it)."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from tests.support import ROOT, testing


@pytest.fixture(scope="session")
def root():
    """The repository root (README.md, examples/, fmu_src/, validation/)."""
    return ROOT


@pytest.fixture(scope="session")
def static_bed_toml(tmp_path_factory) -> Path:
    """The small static copper bed as a scene file (testing.static_scene_toml: the seed's 500
    spheres between the floor at 0 V and the lid at 10 mV, electric heating, heat transfer with
    the floor a 293.15 K bath), written once per session. Read only: a test that changes the
    scene writes its own copy."""
    return testing.static_scene_toml(tmp_path_factory.mktemp("static_bed") / "heat.toml")


@pytest.fixture(scope="session")
def plain_bed_toml(static_bed_toml) -> Path:
    """The same bed without heat transfer (heat=False), beside static_bed_toml; read only."""
    return testing.static_scene_toml(static_bed_toml.parent / "plain.toml", heat=False)


@pytest.fixture(scope="session")
def static_bed_fmu(tmp_path_factory, static_bed_toml) -> Path:
    """GranuCond.fmu built once per session for static_bed_toml (bundled in its resources/scene,
    scene_file empty = that copy; the floor and lid electrodes); skipped without pythonfmu. Read only: a test that needs
    the file elsewhere copies it."""
    pytest.importorskip("pythonfmu")
    return testing.build_once(tmp_path_factory.mktemp("static_bed_fmu"), str(static_bed_toml))


class Notes:
    """The notes the library logged on its logger "granucond" (INFO and up), one message a line as
    the CLI prints them on stderr; read() gives those since the last read, like capsys.readouterr."""

    def __init__(self, caplog):
        self.caplog = caplog

    def read(self) -> str:
        text = "\n".join(self.caplog.messages)
        self.caplog.clear()
        return text


@pytest.fixture
def notes(caplog):
    """What the library's modules said while the test ran (Notes): they log, only the CLI prints."""
    caplog.set_level(logging.INFO, logger="granucond")
    return Notes(caplog)

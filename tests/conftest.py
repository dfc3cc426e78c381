"""Fixtures shared by the test packages (tests/<stage>/ mirrors granucond_fmu/<stage>/; behaviour
tests of the CLI, the runs and the examples are in tests/behaviour/, the FMU's in tests/fmu/).
Shared builders that are not fixtures (the small DEM scenes) are in tests/support.py."""

from __future__ import annotations

import logging

import pytest

from tests.support import ROOT


@pytest.fixture(scope="session")
def root():
    """The repository root (README.md, examples/, fmu_src/, validation/)."""
    return ROOT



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

"""Fixtures shared by the test packages (tests/<stage>/ mirrors granucond_fmu/<stage>/; behaviour
tests of the CLI, the runs and the examples are in tests/behaviour/, the FMU's in tests/fmu/).
Shared builders that are not fixtures (the small DEM scenes) are in tests/support.py."""

from __future__ import annotations

import pytest

from tests.support import ROOT


@pytest.fixture(scope="session")
def root():
    """The repository root (README.md, examples/, fmu_src/, validation/)."""
    return ROOT


"""Fixtures of the FMU tests: the names these modules drive the small static bed's FMU by. The
FMU and its scene files are the session's (tests/conftest.py: static_bed_fmu, static_bed_toml,
plain_bed_toml), built once for every module here and the other packages' FMU tests."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def fmu_path(static_bed_fmu):
    """GranuCond.fmu of the small static bed (floor and lid electrodes; scene_file starts at
    heat_scene)."""
    return static_bed_fmu


@pytest.fixture(scope="session")
def heat_scene(static_bed_toml):
    """The small static bed with heat transfer, the FMU's build scene."""
    return static_bed_toml


@pytest.fixture(scope="session")
def scenes(static_bed_toml, plain_bed_toml):
    """{"heat": the build scene, "plain": the same bed without heat transfer}."""
    return {"heat": static_bed_toml, "plain": plain_bed_toml}

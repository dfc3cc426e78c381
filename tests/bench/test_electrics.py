"""`granucond bench electrics`'s sizes and its figure block, on figures given (no bed is built)."""

from __future__ import annotations

import pytest

from granucond_fmu.bench import electrics


def test_sizes_are_a_count_or_a_comma_list():
    assert electrics.particle_counts("100000") == [100000]
    assert electrics.particle_counts("2e4, 200000,1e6") == [20000, 200000, 1000000]
    for bad in ("", "many", "0", "1e4,-3"):
        with pytest.raises(SystemExit, match="--particles"):
            electrics.particle_counts(bad)


def test_the_block_has_a_row_per_bed_and_solver_and_the_ratios():
    run = {"particles": 1000, "contacts": 5000, "network_build_seconds": 0.25,
           "contacts_seconds": 0.1, "conductances_seconds": 0.05, "assembly_seconds": 0.1,
           "reference": "direct (superlu)", "build_over_cg_amg": 0.5,
           "solvers": {
               "cg_amg": {"setup_seconds": 0.2, "solve_seconds": 0.3, "iterations": 9,
                          "error": 3.25e-8, "peak_gb": 0.5},
               "petsc": {"skipped": "not installed (pip install -e .[mpi])"},
               "petsc_2_ranks": {"setup_seconds": 1.0, "solve_seconds": 2.0, "iterations": 8,
                                 "error": 1e-9, "peak_gb": 0.9, "rank_peaks_gb": [0.6, 0.3]}}}
    text = electrics.markdown([run])
    lines = text.splitlines()
    assert lines[0].startswith("| spheres | contacts | network build s | solver |")
    assert lines[2] == "| 1000 | 5000 | 0.250 | cg_amg | 0.200 | 0.300 | 9 | 3.2e-08 | 0.50 GB |"
    assert lines[3] == "|  |  |  | petsc, 1 rank | not installed (pip install -e .[mpi]) |  |  |  |  |"
    assert lines[4] == ("|  |  |  | petsc, 2 ranks | 1.000 | 2.000 | 8 | 1.0e-09 | "
                        "0.90 GB (0.60 + 0.30) |")
    assert ("* 1000 spheres: build 0.250 s = contacts 0.100 + conductances 0.050 + assembly 0.100; "
            "error against direct (superlu); network build / cg_amg (setup + solve) 0.5") in text

"""Benchmarks behind `granucond bench`: the electrics (`electrics`: network build, solver setup and
solve against pyamg in the same process) and the DEM (`dem`: particle-steps per second against
LAMMPS on the same bed). They print figures and ratios; they assert nothing.

They sit above everything they measure and may import any stage; no stage imports them.
"""

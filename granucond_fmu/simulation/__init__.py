"""The simulation stage: the one `Simulation` that the CLI, the FMU and the validation suite drive,
and the small objects it orchestrates (docs/architecture.md says who owns which state).

`Simulation` (simulation.py) holds a scene and advances it in time; it may import every stage
below it (scene, materials, network, solvers, electrics, thermal, dem, io)."""

from granucond_fmu.simulation.simulation import CHUNK, PortOutputs, Result, Simulation, electrode_power

__all__ = ["CHUNK", "PortOutputs", "Result", "Simulation", "electrode_power"]

"""The simulation stage: the one `Simulation` that the CLI, the FMU and the validation suite drive,
and the small objects it orchestrates, each the one owner of its state (docs/architecture.md):

    simulation.py    Simulation: the clock, the engine handles, orchestration only
    electric_bed.py  ElectricBed: network, Kirchhoff system, port basis, electrode values, result
    resolve.py       ResolvePolicy: when the network is built and solved again
    timeline.py      Timeline: the scene's timed changes
    ledger.py        EnergyLedger: electric = stored + baths + owed
    stepping.py      the FMU's step policy (Simulation.step / outputs)
    dynamics.py      the DEM engine and the static heat transfer of a scene
    saved_state.py   the parts' own states composed into one state file
    probe_row.py, snapshot.py   the probes row and the frame data, from the public API
    run_loop.py, run_folder.py  `granucond run`: the loop and its observers

The stage may import every stage below it (scene, materials, network, solvers, electrics, thermal,
dem, io)."""

from granucond_fmu.simulation.simulation import (CHUNK, PortOutputs, Result, Simulation,
                                                 StepOutputs, electrode_power)

__all__ = ["CHUNK", "PortOutputs", "Result", "Simulation", "StepOutputs", "electrode_power"]

"""Writers and readers of what a user plots and opens: CSV outputs and the summary (`outputs`),
ParaView files (`vtk`), PNG plots (`plots`), the progress line (`progress`), state files
(`state_file`), and the writers of a run's output folder, observers of the run loop
(simulation.run_loop) given plain data: probes.csv (`probes_csv`), the VTK series of `Snapshot`s
(`vtk_series`, `snapshot`) and the restart file (`restart_file`).

It takes a result or plain arrays as an argument and reads its public attributes; it does not
import the Simulation, the CLI or the FMU.
"""

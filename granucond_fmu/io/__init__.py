"""Writers and readers of what a user plots and opens: CSV outputs and the summary (`outputs`),
ParaView files (`vtk`), PNG plots (`plots`), the progress line (`progress`) and the run loop that
writes probes, VTK frames and restart files at their intervals (`run`).

It takes a `Simulation` or a result as an argument and reads its public attributes; it does not
import the Simulation, the CLI or the FMU.
"""

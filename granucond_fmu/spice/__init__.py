"""SPICE: the solved contact network as a netlist (`netlist`) and the ngspice runners, through the
shared library (PySpice) or `ngspice -b` with a rawfile reader (`ngspice`).

It may import `electrics`, `network`, `scene` and the `simulation` (a netlist is written of a
solved bed); never the CLI or the FMU.
"""

"""GranuCond validation suite: cross-checks against ngspice and references (see README.md)."""

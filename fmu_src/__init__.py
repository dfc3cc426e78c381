"""GranuCond's FMU sources: `build` (GranuCond.fmu from a scene: `granucond fmu build`),
`build3` and `variables3` (GranuCond3.fmu, FMI 3.0: `granucond fmu build --fmi 3`, its array
variables), `modeldescription` and `documentation` (what the FMU's modelDescription.xml and documentation/
hold), `cross_check` (the FMI cross-check layout and its fmpy validation), `testing` (helpers of
the tests and benchmarks), and as files the slaves `granucond_bed_slave.py` (FMI 2.0) and
`granucond_bed_slave3.py` (FMI 3.0) with the `granucond_bed_core.py` they share (copied into every
FMU as its script and beside it), the patched pythonfmu export library and the loader (wrapper/, compiled by the
build) and the C host example (c_host/). Shipped in the wheel beside `granucond_fmu`, so that an
installed package builds the FMU; nothing in `granucond_fmu` imports it except the CLI.
"""

"""GranuCond's FMU sources: `build` (GranuCond.fmu from a scene: `granucond fmu build`),
`modeldescription` and `documentation` (what the FMU's modelDescription.xml and documentation/
hold), `cross_check` (the FMI cross-check layout and its fmpy validation), `testing` (helpers of
the tests and benchmarks), and as files the slave `granucond_bed_slave.py` (copied into every
FMU as its script), the patched pythonfmu export library and the loader (wrapper/, compiled by the
build) and the C host example (c_host/). Shipped in the wheel beside `granucond_fmu`, so that an
installed package builds the FMU; nothing in `granucond_fmu` imports it except the CLI.
"""

site_name: GranuCond
site_description: DC current and Joule heating through the contact network of a granular bed
docs_dir: docs
theme:
  name: mkdocs
nav:
  - Getting started: index.md
  - Running a scene: running.md
  - Scene files: scene.md
  - Scene key reference: scene-keys.md
  - The model and its laws: model.md
  - Effective conductivity: effective-conductivity.md
  - Solvers and accuracy: solvers.md
  - The DEM: dem.md
  - LAMMPS and MPI: lammps.md
  - The FMU: fmu.md
  - SPICE and ngspice: spice.md
  - Validation: validation.md
  - Benchmarks: benchmarks.md
  - Examples: examples.md
  - Architecture: architecture.md
  - Changelog: changelog.md
markdown_extensions:
  - tables
  - toc:
      permalink: true
validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

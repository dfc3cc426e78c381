"""Write the seed's two examples (enable_electrical_conductivity manual page) as scene files.

    python examples/make_examples.py [OUTDIR]      (default: the directory of this script)

Writes OUTDIR/seed_voltage/ and OUTDIR/seed_current/, each with floor.stl, lid.stl (ASCII STL),
particles.csv (a perturbed FCC bed of 500 copper spheres of radius 0.5 mm) and scene.toml:

    seed_voltage: floor voltage 0.0, lid voltage 100.0
    seed_current: floor voltage 0.0, lid current 1e-5 A

The plates press 1 um into the outer layers of spheres (+- the 0.3 um jitter of the centres).
Deterministic: the same files on every run. The scenes are granucond_fmu.gallery's
seed_example_toml and write_seed_example.
"""

from __future__ import annotations

import sys
from pathlib import Path

from granucond_fmu.gallery import SEED_EXAMPLES, write_seed_example


def write(outdir: Path) -> list[Path]:
    """Write both examples under outdir; returns the paths written."""
    return [p for name in SEED_EXAMPLES for p in write_seed_example(outdir / name, name)]


if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent
    for p in write(out):
        print(p)

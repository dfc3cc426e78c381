"""The scene: what a user describes, as checked data. It holds the model dataclasses with their
validation (`model`), the declarative key tables with units and defaults (`schema`), the typed
settings built from them (`settings`: a setting's name and default are written once, in its Key),
the generated key reference (`reference`, docs/scene-keys.md), the TOML reader (`toml`) and the
particle CSV reader (`particles_csv`).

A scene is read from a TOML file (`load_scene`) or built in Python (`Scene(...)`, as the gallery
does); either way `Scene.validate()` checks it. This package may import `geometry` (to read and
generate meshes and insert spheres) and `errors`; nothing that computes on a scene.
"""

from granucond_fmu.scene.model import (ConductivitySettings, Material, MaterialInteraction, Mesh,
                                       Particles, Probe, Scene)
from granucond_fmu.scene.particles_csv import read_particles_csv
from granucond_fmu.scene.toml import load_scene, parse_scene

__all__ = ["ConductivitySettings", "Material", "MaterialInteraction", "Mesh", "Particles", "Probe",
           "Scene", "load_scene", "parse_scene", "read_particles_csv"]

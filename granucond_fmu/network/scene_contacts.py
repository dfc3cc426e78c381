"""The sphere-sphere contacts of a static scene: its particles and periodic cell unpacked for the
geometry (geometry.given_contacts.static_pair_contacts), which knows arrays, not scenes."""

from __future__ import annotations

from granucond_fmu.geometry.contacts import PairContacts
from granucond_fmu.geometry.given_contacts import static_pair_contacts


def scene_pair_contacts(scene) -> PairContacts:
    """The sphere-sphere contacts of a static scene as it is now: the pairs another engine gave
    (`scene.particles.pairs`, from a pair/local dump) with their geometry from the positions, or
    else the contact search, both in the scene's periodic cell."""
    p = scene.particles
    return static_pair_contacts(p.x, p.radius, getattr(p, "pairs", None), scene.periodic_cell())

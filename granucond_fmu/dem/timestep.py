"""The time step: from the Rayleigh time of the smallest (fastest) sphere, checked against limits.

    t_R = pi r sqrt(rho / G) / (0.1631 nu + 0.8766),   G = E / (2 (1 + nu))     (Rayleigh wave time)
    t_H = 2.87 (m*^2 / (R* E*^2 v))^(1/5)   Hertz collision duration of two equal spheres at impact
                                             speed v (Johnson, Contact Mechanics 11.4)

Default step: timestep_fraction * min t_R. A user step above the stable limit
min(0.25 t_R, t_H(v)/10) (v a characteristic speed, 1 m/s by default) gets a warning that names
the limit.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

RAYLEIGH_LIMIT = 0.25
HERTZ_LIMIT = 0.1


def rayleigh_time(radius, density, E, nu):
    """t_R [s] of spheres of radius [m], density [kg/m^3], Young's modulus E [Pa], Poisson ratio nu."""
    G = np.asarray(E, float) / (2.0 * (1.0 + np.asarray(nu, float)))
    return np.pi * np.asarray(radius, float) * np.sqrt(np.asarray(density, float) / G) / (
        0.1631 * np.asarray(nu, float) + 0.8766)


def hertz_time(radius, density, E, nu, velocity):
    """Duration t_H [s] of a head-on Hertz collision of two equal spheres at relative speed [m/s]."""
    r = np.asarray(radius, float)
    m = density * 4.0 / 3.0 * np.pi * r ** 3
    mstar = 0.5 * m
    Rstar = 0.5 * r
    Estar = np.asarray(E, float) / (2.0 * (1.0 - np.asarray(nu, float) ** 2))
    return 2.868 * (mstar ** 2 / (Rstar * Estar ** 2 * velocity)) ** 0.2


def step_limits(radius, density, E, nu, velocity=1.0):
    """(min Rayleigh time, stable limit) [s] over the spheres."""
    tR = float(np.min(rayleigh_time(radius, density, E, nu)))
    tH = float(np.min(hertz_time(radius, density, E, nu, velocity)))
    return tR, min(RAYLEIGH_LIMIT * tR, HERTZ_LIMIT * tH)


def choose_dt(timestep, timestep_fraction, radius, density, E, nu, velocity=1.0) -> float:
    """The step dt [s]: the user's timestep [s] (warned about when above the stable limit) or
    timestep_fraction * t_R (the [simulation] keys of those names)."""
    tR, limit = step_limits(radius, density, E, nu, velocity)
    dt = timestep
    if dt is None:
        return min(timestep_fraction * tR, limit)
    if not (math.isfinite(dt) and dt > 0):
        from granucond_fmu.errors import SceneError

        raise SceneError(f"timestep must be a number > 0 [s], got {dt!r}", key="timestep",
                         value=dt)
    if dt > limit:
        warnings.warn(f"DEM time step dt = {dt:.4g} s is above the stable limit {limit:.4g} s "
                      f"(min of {RAYLEIGH_LIMIT} Rayleigh time {tR:.4g} s and {HERTZ_LIMIT} Hertz "
                      f"time at {velocity} m/s); the contacts may blow up", stacklevel=3)
    return float(dt)

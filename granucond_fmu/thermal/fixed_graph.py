"""Explicit heat steps on a fixed contact graph, all sub-steps in one kernel [K, W, J, s].

    C_i dT_i/dt = sum_j H_ij (T_j - T_i) + sum_walls H_iw (T_w - T_i) + q_i

HeatTransfer.advance (conduction.py) cuts a duration into n equal forward-Euler steps within the
stability limit; on a graph that does not change during the advance (a static bed, or the DEM's
contacts between two of its heat steps) every step is the same sweep over the same arrays. This
kernel runs the n steps in one call, with the arithmetic of `HeatTransfer.step` in the same order
(rates = sources + pair flows + wall flows; T += dt rate / C; heat into the baths accumulated step
by step), so it gives the temperatures, the heat into the baths and the clock of the step-by-step
path to the bit (tested over 50 advances of 9 sub-steps on the 500-sphere bed; the heat balance
to 1e-12). What the kernel saves is
the per-step work around the sweep: the stability bound (three np.add.at over the contacts,
~0.2 ms on 2430 contacts, computed once per graph in conduction.py), the rate arrays and the
Python calls.
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True)
def rates_into(rate, T, pi, pj, H, wp, wH, wT, q):
    """dE_i/dt [W] of each particle written into `rate` (N,): the sources q [W], conduction of the
    pairs (pi, pj, H [W/K]) and of the wall contacts (wp, wH [W/K], bath temperature wT [K]);
    returns the heat flow into the baths [W]. The one sweep of the step path and of this kernel."""
    for i in range(T.shape[0]):
        rate[i] = q[i]
    for e in range(pi.shape[0]):
        flow = H[e] * (T[pj[e]] - T[pi[e]])
        rate[pi[e]] += flow
        rate[pj[e]] -= flow
    baths = 0.0
    for e in range(wp.shape[0]):
        flow = wH[e] * (wT[e] - T[wp[e]])
        rate[wp[e]] += flow
        baths -= flow
    return baths


@nb.njit(cache=True)
def advance_explicit(T, C, pi, pj, H, wp, wH, wT, q, dt, n, rate, heat_to_baths, time):
    """n forward-Euler steps of dt [s] on T (N,) [K] in place (rate: an (N,) work array);
    returns (heat_to_baths + the heat into the baths [J], time + n dt [s]), both summed step by
    step as `HeatTransfer.step` sums them, so that the result is that path's to the bit."""
    for _ in range(n):
        baths = rates_into(rate, T, pi, pj, H, wp, wH, wT, q)
        for i in range(T.shape[0]):
            T[i] += dt * rate[i] / C[i]
        heat_to_baths += dt * baths
        time += dt
    return heat_to_baths, time


def rates_reference(T, pi, pj, H, wp, wH, wT, q):
    """numpy version of `rates_into` (for tests): (dE_i/dt (N,) [W], heat flow into the baths [W])."""
    out = np.array(q, float)
    flow = H * (T[pj] - T[pi])
    np.add.at(out, pi, flow)
    np.add.at(out, pj, -flow)
    wflow = wH * (wT - T[wp])
    np.add.at(out, wp, wflow)
    return out, -float(wflow.sum())


def advance_explicit_reference(T, C, pi, pj, H, wp, wH, wT, q, dt, n, heat_to_baths, time):
    """numpy version of `advance_explicit` (for tests): T is updated in place; returns
    (heat_to_baths [J], time [s]) after the n steps."""
    for _ in range(n):
        rate, baths = rates_reference(T, pi, pj, H, wp, wH, wT, q)
        T += dt * rate / C
        heat_to_baths += dt * baths
        time += dt
    return heat_to_baths, time

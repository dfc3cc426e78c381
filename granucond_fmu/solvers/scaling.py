"""Symmetric diagonal scaling D^-1/2 A D^-1/2 of the network matrix (unit diagonal).

The scaling is what keeps a conductance contrast of 1e12 solvable: every solver factors or
iterates on the scaled matrix, and maps vectors back with s = 1/sqrt(diag A) [1/sqrt(S)].
"""

from __future__ import annotations

import numba as nb
import numpy as np
import scipy.sparse as sp


@nb.njit(cache=True, parallel=True)
def _scale_entries(indptr, indices, data, s):
    """Entries a_ij (s_i s_j) of D^-1/2 A D^-1/2 in CSR order."""
    out = np.empty_like(data)
    for i in nb.prange(indptr.shape[0] - 1):
        si = s[i]
        for k in range(indptr[i], indptr[i + 1]):
            out[k] = data[k] * (si * s[indices[k]])
    return out


def scale_reference(A: sp.csr_matrix, s: np.ndarray) -> sp.csr_matrix:
    """S A S with S = diag(s) by two sparse products: the slow, obvious reference of the kernel
    (and the product the factorisation keeps, see `Scaled`)."""
    S = sp.diags(s)
    return (S @ A @ S).tocsr()


class Scaled:
    """A [S] with its symmetric diagonal scaling s = 1/sqrt(diag A) and As = D^-1/2 A D^-1/2 [-]."""

    def __init__(self, A: sp.csr_matrix, fast: bool = True):
        self.A = A.tocsr()
        d = self.A.diagonal()
        if not (d > 0).all():
            raise ValueError("the system has a row without conductance (zero diagonal)")
        self.s = 1.0 / np.sqrt(d)
        # a_ij (s_i s_j) in one pass over the entries; the product s_i s_j is the same number for
        # (i, j) and (j, i), so the scaled matrix stays exactly symmetric (S A S by two sparse
        # products costs 3x more and is 1 ulp off symmetric)
        A = self.A
        if fast:
            self.As = sp.csr_matrix((_scale_entries(A.indptr, A.indices, A.data, self.s),
                                     A.indices, A.indptr), shape=A.shape)
        else:
            # the factorisation keeps scipy's product: on a 1e4-node chain over 12 decades its
            # refinement then reaches 4e-15 of the span, with the one-pass scaling it stalled at
            # 3e-11 (measured; the rounding of the factor differs)
            self.As = scale_reference(A, self.s)

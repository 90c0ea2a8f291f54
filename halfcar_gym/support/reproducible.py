"""Fixed-order products and sums: a car's numbers independent of its batch, worker or BLAS.

A BLAS matrix product may round an entry differently depending on the number of rows of
the operand (other blocking, another kernel for a single row), so a car simulated among
three others could get another last bit than the same car alone.  The functions here sum
every entry in index order, one row at a time, so each row's result depends only on that
row: the same bits for any batch size.  They serve the paths promised bit-identical (J and
the mean squares of :mod:`halfcar_gym.evaluation.evaluate`, the runtime H-infinity controller).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["matmul_rows", "weighted_sum"]


@njit(cache=True, error_model="numpy")
def _matmul_rows(x, m, out):
    n, k = x.shape
    r = m.shape[0]
    for i in range(n):
        for j in range(r):
            s = 0.0
            for q in range(k):
                s += x[i, q] * m[j, q]
            out[i, j] = s


def matmul_rows(x: np.ndarray, m: np.ndarray) -> np.ndarray:
    """``x @ m.T`` for (N, K) x and (R, K) m, each entry summed over K in index order."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    m = np.ascontiguousarray(m, dtype=np.float64)
    if x.ndim != 2 or m.ndim != 2 or x.shape[1] != m.shape[1]:
        raise ValueError(f"matmul_rows needs (N, K) and (R, K) arrays, got {x.shape} and {m.shape}")
    out = np.empty((x.shape[0], m.shape[0]))
    _matmul_rows(x, m, out)
    return out


def weighted_sum(values: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """``values @ weights`` for (N, K) values, added column by column in index order."""
    values = np.asarray(values, dtype=np.float64)
    weights = np.asarray(weights, dtype=np.float64)
    if values.ndim != 2 or weights.shape != (values.shape[1],):
        raise ValueError(f"weighted_sum needs (N, K) values and (K,) weights, got {values.shape} "
                         f"and {weights.shape}")
    out = np.zeros(values.shape[0])
    for q in range(values.shape[1]):
        out += weights[q] * values[:, q]           # element-wise: exact IEEE operations per row
    return out

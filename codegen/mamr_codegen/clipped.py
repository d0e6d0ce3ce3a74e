"""Exact centroid sums of clipped output sets without touching every sample per point.

With min implication a rule of strength w contributes min(w, m_k) at output sample k. For fixed
samples m_k (sorted ascending) and a strength w,

    sum_k min(w, m_k)       = sum_{m_k < w} m_k       + w * #{m_k >= w}
    sum_k y_k min(w, m_k)   = sum_{m_k < w} y_k m_k   + w * sum_{m_k >= w} y_k

so after one sort and cumulative sums, a point costs one binary search instead of K samples.
Max aggregation over output terms uses inclusion-exclusion (max(a, b) = a + b - min(a, b), and a
min of clipped sets is a clipped set of the pointwise min), exact for any number of terms and
cheap for the two or three terms a controller has.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np


class ClippedSums:
    """sum_k min(w, m_k) and sum_k y_k min(w, m_k) for arrays of strengths w."""

    def __init__(self, m: np.ndarray, y: np.ndarray) -> None:
        order = np.argsort(m, kind="stable")
        self.m = m[order]
        ys = y[order]
        zero = np.zeros(1)
        self.below0 = np.concatenate([zero, np.cumsum(self.m)])
        self.below1 = np.concatenate([zero, np.cumsum(self.m * ys)])
        self.above0 = len(m) - np.arange(len(m) + 1, dtype=float)
        self.above1 = np.concatenate([np.cumsum(ys[::-1])[::-1], zero])

    def moments(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(numerator, denominator) of the centroid of the set clipped at w."""
        j = np.searchsorted(self.m, w, side="left")
        return self.below1[j] + w * self.above1[j], self.below0[j] + w * self.above0[j]


class MaxOfClipped:
    """Centroid sums of max_t min(W_t, M_t) by inclusion-exclusion over the output terms."""

    def __init__(self, degrees: np.ndarray, y: np.ndarray) -> None:
        self.parts = []
        terms = range(len(degrees))
        for size in range(1, len(degrees) + 1):
            sign = 1.0 if size % 2 else -1.0
            for subset in combinations(terms, size):
                envelope = np.min(degrees[list(subset)], axis=0)
                self.parts.append((sign, list(subset), ClippedSums(envelope, y)))

    def moments(self, strengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """strengths: (points, terms) -> (numerator, denominator)."""
        num = np.zeros(strengths.shape[0])
        den = np.zeros(strengths.shape[0])
        for sign, subset, sums in self.parts:
            n, d = sums.moments(strengths[:, subset].min(axis=1))
            num += sign * n
            den += sign * d
        return num, den

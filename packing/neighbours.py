"""Neighbour pairs of spheres in a box, with lateral periodic images.

Candidate pairs come from ``scipy.spatial.cKDTree.query_pairs``.  With
lateral periodicity the tree is built with ``boxsize`` = (LX, LY, LZ) where
LZ exceeds the bed height by more than the cutoff, so no pair is found across
z, and separations use the minimum image in x and y.  Pairs are returned
with i < j in the tree's deterministic order.
"""

import numpy as np
from scipy.spatial import cKDTree


class PairFinder:
    """Neighbour search and pair separations for one container geometry."""

    def __init__(self, box_min, box_max, periodic):
        self.box_min = np.asarray(box_min, dtype=np.float64)
        self.box_max = np.asarray(box_max, dtype=np.float64)
        self.periodic = bool(periodic)
        self.period = (self.box_max - self.box_min)[:2]

    def wrap(self, positions):
        """Positions with x and y folded into [box_min, box_max) when periodic (a copy)."""
        positions = np.array(positions, dtype=np.float64)
        if self.periodic:
            lateral = np.mod(positions[:, :2] - self.box_min[:2], self.period)
            # np.mod rounds tiny negative offsets up to exactly the period.
            lateral = np.where(lateral >= self.period, lateral - self.period, lateral)
            positions[:, :2] = self.box_min[:2] + lateral
        return positions

    def candidate_pairs(self, positions, cutoff):
        """Index arrays (i, j), i < j, of all pairs with centre distance <= cutoff [m]."""
        if self.periodic:
            shifted = self.wrap(positions) - self.box_min
            lowest = np.min(shifted[:, 2])
            shifted[:, 2] -= lowest
            height = np.max(shifted[:, 2])
            boxsize = np.array([self.period[0], self.period[1], height + 2.0 * cutoff + 1.0])
            tree = cKDTree(shifted, boxsize=boxsize)
        else:
            tree = cKDTree(positions)
        pairs = tree.query_pairs(cutoff, output_type="ndarray")
        return pairs[:, 0].astype(np.intp), pairs[:, 1].astype(np.intp)

    def separation(self, positions, i, j):
        """Vectors x_j - x_i [m] (minimum image in x and y when periodic)."""
        delta = positions[j] - positions[i]
        if self.periodic:
            delta[:, :2] -= self.period * np.round(delta[:, :2] / self.period)
        return delta

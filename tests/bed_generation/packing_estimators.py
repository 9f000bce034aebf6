"""Independent estimators for the packing tests (no code from packing.metrics or packing.volumes).

A plain module, not a conftest, so its name cannot clash with other test directories."""

import numpy as np
from scipy.spatial import cKDTree

NEAREST_CENTRES_CHECKED = 8


def monte_carlo_solid_fraction(positions, radii, low, high, n_points, rng, period_xy=None, box_min_xy=None):
    """(solid fraction, standard error) in the box [low, high] from uniform random points.

    A point is solid when it lies inside any sphere; with ``period_xy`` the
    spheres are replicated laterally through the tree's periodic box.
    """
    points = rng.uniform(low, high, size=(n_points, 3))
    if period_xy is None:
        tree = cKDTree(positions)
        query_points = points
    else:
        origin = np.array([box_min_xy[0], box_min_xy[1], np.min(positions[:, 2]) - 2.0 * np.max(radii)])
        shifted = positions - origin
        shifted[:, :2] = np.mod(shifted[:, :2], period_xy)
        boxsize = [period_xy[0], period_xy[1], np.ptp(shifted[:, 2]) + 10.0 * np.max(radii) + high[2] - low[2]]
        tree = cKDTree(np.minimum(shifted, np.nextafter(np.array(boxsize), 0.0)), boxsize=boxsize)
        query_points = points - origin
        query_points[:, :2] = np.mod(query_points[:, :2], period_xy)
    k = min(NEAREST_CENTRES_CHECKED, positions.shape[0])
    distance, index = tree.query(query_points, k=k)
    distance = distance.reshape(n_points, k)
    index = index.reshape(n_points, k)
    # A covering sphere farther than the k-th nearest centre would be missed;
    # make sure the k-th centre is always beyond the largest radius.
    assert k == positions.shape[0] or np.all(distance[:, -1] > np.max(radii))
    solid = np.any(distance < radii[index], axis=1)
    fraction = float(np.mean(solid))
    return fraction, float(np.sqrt(fraction * (1.0 - fraction) / n_points))


def bulk_bounds(positions, radii, box_min, box_max, periodic, margin_diameters=2.0):
    """The bulk region recomputed from its definition: two mean diameters from floor, walls and top."""
    margin = margin_diameters * float(np.mean(2.0 * radii))
    top = float(np.max(positions[:, 2] + radii))
    low = np.array([box_min[0] + margin, box_min[1] + margin, box_min[2] + margin])
    high = np.array([box_max[0] - margin, box_max[1] - margin, top - margin])
    if periodic:
        low[:2] = box_min[:2]
        high[:2] = box_max[:2]
    return low, high

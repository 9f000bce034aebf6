"""Independent estimators of a bed's acceptance numbers, from positions and radii alone.

Written for the tests, sharing nothing with the code under test: brute-force pair distances,
the container's planes from its box, and the bulk porosity by counting grid points inside
spheres (no exact volumes). A bed with periodic sides (`periodic`) has no side walls; its pair
distances and grid points take the nearest image in x and y, by the estimator's own arithmetic."""

import numpy as np

GAP = 1e-8


def _nearest(diff, box_min, box_max):
    """Differences (..., 3) with x and y moved by whole periods to the nearest image."""
    diff = np.array(diff, dtype=float)
    for axis in (0, 1):
        period = box_max[axis] - box_min[axis]
        diff[..., axis] -= period * np.floor(diff[..., axis] / period + 0.5)
    return diff


def coordination(positions, radii, box_min, box_max, floor=True, side_walls=True, periodic=False):
    """Per-sphere contact count: pairs with gap <= 1e-8 R*, walls with gap <= 1e-8 r."""
    diff = positions[:, None, :] - positions[None, :, :]
    if periodic:
        diff = _nearest(diff, box_min, box_max)
        side_walls = False
    distance = np.sqrt(np.sum(diff * diff, axis=2))
    rsum = radii[:, None] + radii[None, :]
    reduced = radii[:, None] * radii[None, :] / rsum
    touch = (distance - rsum) <= GAP * reduced
    np.fill_diagonal(touch, False)
    z = touch.sum(axis=1)
    gaps = []
    if floor:
        gaps.append(positions[:, 2] - box_min[2] - radii)
    if side_walls:
        for axis in (0, 1):
            gaps.append(positions[:, axis] - box_min[axis] - radii)
            gaps.append(box_max[axis] - positions[:, axis] - radii)
    for gap in gaps:
        z = z + (gap <= GAP * radii)
    return z


def surface_mask(positions, radii):
    tops = positions[:, 2] + radii
    return tops >= tops.max() - 2.0 * radii.mean()


def bulk_porosity(positions, radii, box_min, box_max, points_per_axis=60, periodic=False):
    """Porosity of the box two mean diameters in from floor, side walls (none when periodic: the
    whole period) and max(z + r), by counting the points of a regular grid (cell centres) that lie
    in no sphere."""
    margin = 2.0 * 2.0 * radii.mean()
    lateral = 0.0 if periodic else margin
    low = np.array([box_min[0] + lateral, box_min[1] + lateral, box_min[2] + margin])
    high = np.array([box_max[0] - lateral, box_max[1] - lateral, (positions[:, 2] + radii).max() - margin])
    axes = [low[k] + (np.arange(points_per_axis) + 0.5) * (high[k] - low[k]) / points_per_axis for k in range(3)]
    gx, gy, gz = np.meshgrid(*axes, indexing="ij")
    points = np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1)
    inside = np.zeros(len(points), dtype=bool)
    near = (positions[:, 2] + radii > low[2]) & (positions[:, 2] - radii < high[2])
    if not periodic:
        near &= np.all((positions + radii[:, None] > low) & (positions - radii[:, None] < high), axis=1)
    for c, r in zip(positions[near], radii[near]):
        d = points - c
        if periodic:
            d = _nearest(d, box_min, box_max)
        inside |= np.einsum("ij,ij->i", d, d) <= r * r
    return 1.0 - inside.mean()

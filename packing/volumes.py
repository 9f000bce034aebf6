"""Volumes of spheres inside axis-aligned boxes and slabs.

Slab (one axis cut): exact.  The volume of a sphere of radius R below the
plane at height t above its centre (t clipped to [-R, R]) is

    P(t) = pi (R^2 t - t^3 / 3 + 2 R^3 / 3),

so the part between two planes is P(t_high) - P(t_low) (the spherical-cap
formula pi h^2 (3R - h) / 3 in another form).

Box (cuts in x and y as well): the cross-section at height z is a disk of
radius rho = sqrt(R^2 - (z - z_c)^2) cut by a rectangle, whose area is exact
(inclusion-exclusion over the rectangle corners of the disk-quadrant area F
below).  The height integral is done by Gauss-Legendre quadrature in the
angle theta (z - z_c = R sin theta), which removes the square-root ends of
rho(z), piecewise (with a smoothing map) between the angles where the disk radius equals the
distance to a rectangle side or corner (where the area has kinks).  The
result agrees with exact caps, half, quarter and eighth spheres to about
1e-9 relative (tests).  Only spheres cut along two or three axes (near an
edge or corner of the box) take this path; all others are exact.
"""

import numpy as np

GAUSS_NODES_PER_PIECE = 12
_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(GAUSS_NODES_PER_PIECE)
_UNIT_NODES = 0.5 * (_NODES + 1.0)
_WEIGHTS = 0.5 * _WEIGHTS
_SMOOTH_MAP = 3.0 * _UNIT_NODES**2 - 2.0 * _UNIT_NODES**3
_SMOOTH_MAP_DERIVATIVE = 6.0 * _UNIT_NODES * (1.0 - _UNIT_NODES)


def sphere_volume(radius):
    """Volume of spheres of radius ``radius`` [m^3]."""
    return (4.0 / 3.0) * np.pi * np.asarray(radius, dtype=np.float64) ** 3


def _volume_below(height_above_centre, radius):
    t = np.clip(height_above_centre, -radius, radius)
    return np.pi * (radius**2 * t - t**3 / 3.0 + 2.0 * radius**3 / 3.0)


def sphere_slab_volume(z_centre, radius, z_low, z_high):
    """Volume [m^3] of each sphere between the planes z = z_low and z = z_high (exact)."""
    return _volume_below(z_high - z_centre, radius) - _volume_below(z_low - z_centre, radius)


def _primitive(x, rho):
    # Antiderivative of sqrt(rho^2 - x^2) on [-rho, rho].
    root = np.sqrt(np.maximum(rho**2 - x**2, 0.0))
    ratio = np.clip(np.divide(x, rho, out=np.zeros_like(x), where=rho > 0.0), -1.0, 1.0)
    return 0.5 * (x * root + rho**2 * np.arcsin(ratio))


def _disk_lower_left_area(x, y, rho):
    """Area of {X < x, Y < y} inside the disk of radius rho centred at the origin."""
    x = np.clip(x, -rho, rho)
    y_clipped = np.clip(y, -rho, rho)
    half_chord = np.sqrt(np.maximum(rho**2 - y_clipped**2, 0.0))
    # |X| < half_chord: the column is cut at Y = y, length y + sqrt(rho^2 - X^2).
    inner_end = np.clip(x, -half_chord, half_chord)
    inner = y_clipped * (inner_end + half_chord) + _primitive(inner_end, rho) - _primitive(-half_chord, rho)
    # |X| > half_chord: the whole column if y > 0, nothing if y < 0.
    outer = 2.0 * (
        _primitive(np.minimum(x, -half_chord), rho)
        - _primitive(-rho, rho)
        + _primitive(np.maximum(x, half_chord), rho)
        - _primitive(half_chord, rho)
    )
    return inner + np.where(y > 0.0, outer, 0.0)


def disk_rectangle_area(rho, x_low, x_high, y_low, y_high):
    """Area of the disk of radius rho (centre at the origin) inside [x_low, x_high] x [y_low, y_high] (exact)."""
    return (
        _disk_lower_left_area(x_high, y_high, rho)
        - _disk_lower_left_area(x_low, y_high, rho)
        - _disk_lower_left_area(x_high, y_low, rho)
        + _disk_lower_left_area(x_low, y_low, rho)
    )


def sphere_box_volume(positions, radii, box_low, box_high):
    """Volume [m^3] of each sphere inside the box [box_low, box_high] (3-vectors; +-inf allowed)."""
    positions = np.asarray(positions, dtype=np.float64)
    radii = np.asarray(radii, dtype=np.float64)
    box_low = np.asarray(box_low, dtype=np.float64)
    box_high = np.asarray(box_high, dtype=np.float64)
    low_gap = positions - box_low
    high_gap = box_high - positions
    outside = np.any((low_gap <= -radii[:, None]) | (high_gap <= -radii[:, None]), axis=1)
    cut = (low_gap < radii[:, None]) | (high_gap < radii[:, None])
    cut_axes = np.sum(cut, axis=1)
    volume = sphere_volume(radii)
    # Cut along one axis only: the exact slab formula along that axis.
    for axis in range(3):
        single = ~outside & (cut_axes == 1) & cut[:, axis]
        volume[single] = sphere_slab_volume(positions[single, axis], radii[single], box_low[axis], box_high[axis])
    volume[outside] = 0.0
    edge = ~outside & (cut_axes > 1)
    if np.any(edge):
        volume[edge] = _crossing_volume(positions[edge], radii[edge], box_low, box_high)
    return volume


def _crossing_volume(positions, radii, box_low, box_high):
    theta_low = np.arcsin(np.clip((box_low[2] - positions[:, 2]) / radii, -1.0, 1.0))
    theta_high = np.arcsin(np.clip((box_high[2] - positions[:, 2]) / radii, -1.0, 1.0))
    side_x = np.stack([box_low[0] - positions[:, 0], box_high[0] - positions[:, 0]], axis=1)
    side_y = np.stack([box_low[1] - positions[:, 1], box_high[1] - positions[:, 1]], axis=1)
    corner = np.hypot(side_x[:, :, None], side_y[:, None, :]).reshape(-1, 4)
    # The area is smooth in theta except where the disk radius equals the distance
    # to a side or a corner; integrating piecewise between those angles keeps the
    # quadrature accurate to round-off instead of ~1e-5.
    kink_rho = np.concatenate([np.abs(side_x), np.abs(side_y), corner], axis=1) / radii[:, None]
    kink_theta = np.arccos(np.clip(kink_rho, 0.0, 1.0))
    breaks = np.concatenate(
        [theta_low[:, None], theta_high[:, None], kink_theta, -kink_theta], axis=1
    )
    breaks = np.sort(np.clip(breaks, theta_low[:, None], theta_high[:, None]), axis=1)
    span = np.diff(breaks, axis=1)[:, :, None]
    # theta = start + span (3u^2 - 2u^3) flattens the (theta - kink)^(3/2) ends of
    # each piece into smooth u^3 behaviour that Gauss-Legendre integrates well.
    theta = breaks[:, :-1, None] + span * _SMOOTH_MAP
    jacobian = span * _SMOOTH_MAP_DERIVATIVE
    rho = radii[:, None, None] * np.cos(theta)
    area = disk_rectangle_area(
        rho,
        side_x[:, 0, None, None],
        side_x[:, 1, None, None],
        side_y[:, 0, None, None],
        side_y[:, 1, None, None],
    )
    # dz = R cos(theta) d(theta)
    return np.sum(_WEIGHTS * area * rho * jacobian, axis=(1, 2))

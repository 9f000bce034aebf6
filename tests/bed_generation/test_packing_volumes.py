import math

import numpy as np
import pytest

from packing.volumes import disk_rectangle_area, sphere_box_volume, sphere_slab_volume

INF = math.inf
RADIUS = 2.0
SPHERE = 4.0 / 3.0 * math.pi * RADIUS**3


def cap(height):
    return math.pi * height**2 * (3.0 * RADIUS - height) / 3.0


def volume(low, high, centre=(0.0, 0.0, 0.0)):
    return sphere_box_volume(np.array([centre]), np.array([RADIUS]), low, high)[0]


@pytest.mark.parametrize("cut", [-1.5, -0.3, 0.0, 0.7, 1.9])
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_one_plane_gives_the_cap(cut, axis):
    low = [-INF, -INF, -INF]
    low[axis] = cut
    assert volume(low, [INF, INF, INF]) == pytest.approx(cap(RADIUS - cut), rel=1e-9)


def test_symmetric_pieces():
    assert volume([0, -INF, -INF], [INF] * 3) == pytest.approx(SPHERE / 2, rel=1e-9)
    assert volume([0, 0, -INF], [INF] * 3) == pytest.approx(SPHERE / 4, rel=1e-9)
    assert volume([0, 0, 0], [INF] * 3) == pytest.approx(SPHERE / 8, rel=1e-9)
    assert volume([-INF] * 3, [INF] * 3) == pytest.approx(SPHERE, rel=1e-14)
    assert volume([3, -INF, -INF], [INF] * 3) == 0.0


def test_box_pieces_add_up_to_the_sphere():
    edges = [-INF, -0.7, 0.4, INF]
    total = sum(
        volume([x0, y0, z0], [x1, y1, z1])
        for x0, x1 in zip(edges, edges[1:])
        for y0, y1 in zip(edges, edges[1:])
        for z0, z1 in zip(edges, edges[1:])
    )
    assert total == pytest.approx(SPHERE, rel=1e-9)


def test_generic_box_against_monte_carlo():
    rng = np.random.default_rng(5)
    points = rng.uniform(-RADIUS, RADIUS, (2_000_000, 3))
    points = points[np.sum(points**2, axis=1) < RADIUS**2]
    low, high = np.array([-0.6, 0.4, -1.2]), np.array([1.0, 4.0, 0.8])
    fraction = np.mean(np.all((points > low) & (points < high), axis=1))
    error = math.sqrt(fraction * (1 - fraction) / points.shape[0])
    assert volume(low, high) / SPHERE == pytest.approx(fraction, abs=4 * error)


def test_slab_volume_is_exact():
    assert sphere_slab_volume(0.0, RADIUS, 0.5, 10.0) == pytest.approx(cap(RADIUS - 0.5), rel=1e-14)


def test_disk_rectangle_area():
    assert disk_rectangle_area(np.array(1.0), -INF, INF, -INF, INF) == pytest.approx(math.pi)
    assert disk_rectangle_area(np.array(1.0), 0.0, INF, 0.0, INF) == pytest.approx(math.pi / 4)
    segment = math.acos(0.5) - 0.5 * math.sqrt(0.75)
    assert disk_rectangle_area(np.array(1.0), 0.5, INF, -INF, INF) == pytest.approx(segment)

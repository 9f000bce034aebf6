"""The loaded hold's last step for spheres still falling: each moved straight down to its first
touch, a cluster of spheres stuck together as one rigid body. Expected heights by Pythagoras, by
hand."""

import math

import numpy as np
import pytest

from taichi_dem.run.settle import drop_heights, unsupported_groups
from taichi_dem.scene.periodic import LateralPeriod

FLOOR = [((0.0, 0.0, 0.0), (0.0, 0.0, 1.0))]


def test_a_sphere_lands_on_the_shoulder_of_the_sphere_below():
    # centres 1 apart sideways, radii 1 + 1: they touch 2 apart, so sqrt(4 - 1) above the lower one
    z = drop_heights([[0.0, 0.0, 10.0], [1.0, 0.0, 1.0]], [1.0, 1.0], [0], FLOOR)
    assert z[0] == pytest.approx(1.0 + math.sqrt(3.0), rel=1e-12)
    assert z[1] == 1.0


def test_with_nothing_below_it_lands_on_the_floor_and_side_walls_do_not_stop_it():
    walls = FLOOR + [((0.0, 0.0, 0.0), (1.0, 0.0, 0.0))]
    z = drop_heights([[0.5, 0.0, 10.0], [5.0, 0.0, 1.0]], [0.5, 1.0], [0], walls)
    assert z[0] == pytest.approx(0.5, rel=1e-12)


def test_a_column_of_falling_spheres_stacks_lowest_first():
    z = drop_heights([[0.0, 0.0, 20.0], [0.0, 0.0, 5.0]], [2.0, 1.0], [0, 1], FLOOR)
    assert z[1] == pytest.approx(1.0, rel=1e-12)
    assert z[0] == pytest.approx(1.0 + 3.0, rel=1e-12)


def test_a_sphere_beside_the_column_or_above_it_does_not_stop_it():
    # one 2.5 away sideways (out of reach of 1 + 1), one above: the floor is what it meets
    z = drop_heights([[0.0, 0.0, 10.0], [2.5, 0.0, 5.0], [0.0, 0.0, 13.0]], [1.0, 1.0, 1.0], [0], FLOOR)
    assert z[0] == pytest.approx(1.0, rel=1e-12)


def test_the_column_reaches_across_a_periodic_side():
    period = LateralPeriod(origin=(0.0, 0.0), period=(10.0, 10.0))
    # x = 0.2 and x = 9.7 are 0.5 apart through the boundary
    positions = [[0.2, 5.0, 10.0], [9.7, 5.0, 1.0]]
    z = drop_heights(positions, [1.0, 1.0], [0], FLOOR, period)
    assert z[0] == pytest.approx(1.0 + math.sqrt(4.0 - 0.25), rel=1e-12)
    assert np.array_equal(drop_heights(positions, [1.0, 1.0], [0], FLOOR), [1.0, 1.0])


def test_on_a_sloped_wall_it_stops_where_its_distance_to_the_plane_is_its_radius():
    # plane through the origin with normal (0, 1, 1)/sqrt(2); centre at y = 1: (y + z)/sqrt(2) = r
    wall = [((0.0, 0.0, 0.0), (0.0, math.sqrt(0.5), math.sqrt(0.5)))]
    z = drop_heights([[0.0, 1.0, 10.0]], [1.0], [0], wall)
    assert z[0] == pytest.approx(math.sqrt(2.0) - 1.0, rel=1e-12)


def test_with_nothing_at_all_below_it_stays_where_it_is():
    z = drop_heights([[0.0, 0.0, 10.0], [0.0, 0.0, 14.0]], [1.0, 1.0], [0])
    assert z[0] == 10.0


def test_a_falling_pair_drops_as_one_body_until_one_of_them_touches():
    # a pair side by side (x = 0 and 2, radii 1, touching) at z = 10; a sphere of radius 1 at
    # x = 2.5, z = 1 below the second: it meets it where the centres are 2 apart, sqrt(4 - 0.25)
    # above z = 1, long before the first reaches the floor (z = 1). Both move by the same amount.
    positions = [[0.0, 0.0, 10.0], [2.0, 0.0, 10.0], [2.5, 0.0, 1.0]]
    z = drop_heights(positions, [1.0, 1.0, 1.0], [[0, 1]], FLOOR)
    landed = 1.0 + math.sqrt(4.0 - 0.25)
    assert z[1] == pytest.approx(landed, rel=1e-12)
    assert z[0] == pytest.approx(landed, rel=1e-12)
    assert z[2] == 1.0


def test_a_member_of_the_falling_pair_does_not_stop_the_other():
    # one on top of the other, touching: the upper one must not land on the lower one
    positions = [[0.0, 0.0, 12.0], [0.0, 0.0, 10.0]]
    z = drop_heights(positions, [1.0, 1.0], [[0, 1]], FLOOR)
    assert z[1] == pytest.approx(1.0, rel=1e-12) and z[0] == pytest.approx(3.0, rel=1e-12)


def test_the_unsupported_clusters_are_those_that_touch_no_wall_through_their_contacts():
    # 0 on the floor, 1 resting on 0 (held through it), 2 and 3 stuck together in the air, 4 alone
    positions = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 3.0], [10.0, 0.0, 5.0], [12.0, 0.0, 5.0],
                          [20.0, 0.0, 5.0]])
    groups = unsupported_groups(positions, np.ones(5), FLOOR)
    assert sorted(sorted(g.tolist()) for g in groups) == [[2, 3], [4]]
    assert unsupported_groups(positions[:2], np.ones(2), FLOOR) == []

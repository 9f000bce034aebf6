"""Clusters held up by one contact: which they are, and where toppling them about it ends.

Expected angles are worked out by hand from the geometry in each test."""

import math

import numpy as np
import pytest

from taichi_dem.run.topple import bridge_tree, clusters_to_topple, hanging_group, topple

R = 25e-6
FLOOR = [((0.0, 0.0, 0.0), (0.0, 0.0, 1.0))]


def tree_of(pairs, wall_contacts):
    return bridge_tree(np.array(pairs, dtype=int).reshape(-1, 2), wall_contacts, len(wall_contacts))


def test_hanging_groups_follow_the_bridges():
    # 0 on the floor, triangle 0-1-2, tail 2-3-4; 5 alone; 6 on two walls
    pairs = [(0, 1), (1, 2), (2, 0), (2, 3), (3, 4)]
    walls = [1, 0, 0, 0, 0, 0, 2]
    tree = tree_of(pairs, walls)
    members, member, supporter = hanging_group(tree, 4)
    assert sorted(members) == [0, 1, 2, 3, 4] and member == 0 and supporter is None
    assert hanging_group(tree, 5) is None          # held by nothing: the drop's business
    assert hanging_group(tree, 6) is None          # two contacts with the walls
    # a second support for the triangle (7 on the floor touching 1): only the tail hangs
    tree = tree_of(pairs + [(1, 7)], walls + [1])
    members, member, supporter = hanging_group(tree, 4)
    assert sorted(members) == [3, 4] and member == 3 and supporter == 2
    assert hanging_group(tree, 3)[0].tolist() == members.tolist()
    assert hanging_group(tree, 1) is None and hanging_group(tree, 7) is None


def test_only_clusters_of_two_or_more_are_toppled_each_once():
    # 0-1-2 on the floor (a triangle: 0 and 1 on it); 3 alone on 2; the chain 4-5 on 2
    pairs = [(0, 1), (1, 2), (2, 0), (2, 3), (2, 4), (4, 5)]
    tree = tree_of(pairs, [1, 1, 0, 0, 0, 0])
    groups = clusters_to_topple(tree, [3, 4, 5, 0])
    assert len(groups) == 1
    members, member, supporter = groups[0]
    assert sorted(members) == [4, 5] and member == 4 and supporter == 2


def test_a_cluster_rolls_over_its_supporter_to_its_first_touch():
    # S (fixed, at the origin) holds A on top; B is stuck to A's side. The pair turns about S's
    # centre towards B; B (2 sqrt(2) R from S) meets O at (4R, 0, 0) where |B - O| = 2R:
    # 24 R^2 - 16 R^2 (cos t + sin t) = 4 R^2, so t = asin(1.25 / sqrt(2)) - pi / 4.
    p = np.array([[0, 0, 0], [0, 0, 2 * R], [2 * R, 0, 2 * R], [4 * R, 0, 0]], dtype=float)
    radii, masses = np.full(4, R), np.ones(4)
    new, angle = topple(p, radii, masses, [1, 2], 1, 0)
    assert angle == pytest.approx(math.asin(1.25 / math.sqrt(2.0)) - math.pi / 4.0, rel=1e-9)
    assert np.linalg.norm(new[1] - p[3]) == pytest.approx(2 * R, rel=1e-9)
    assert np.linalg.norm(new[0] - p[0]) == pytest.approx(2 * R, rel=1e-12)     # A still on S
    assert np.linalg.norm(new[1] - new[0]) == pytest.approx(2 * R, rel=1e-12)   # rigid
    assert new[1, 1] == 0.0 and new[1, 2] < p[2, 2]                              # in the plane, down


def test_a_cluster_standing_on_the_floor_turns_about_its_foot_s_centre():
    # A on the floor, B on A at 45 degrees: B reaches the floor after pi / 4, at (2R, 0, R)
    p = np.array([[0, 0, R], [R * math.sqrt(2), 0, R + R * math.sqrt(2)]], dtype=float)
    new, angle = topple(p, np.full(2, R), np.ones(2), [0, 1], 0, None, FLOOR)
    assert angle == pytest.approx(math.pi / 4.0, rel=1e-9)
    np.testing.assert_allclose(new[1], [2 * R, 0, R], rtol=0, atol=1e-9 * R)
    np.testing.assert_array_equal(new[0], p[0])


def test_with_nothing_in_the_way_the_cluster_ends_hanging_below_its_pivot():
    p = np.array([[0, 0, 0], [0, 0, 2 * R], [2 * R, 0, 2 * R]], dtype=float)
    new, angle = topple(p, np.full(3, R), np.array([1.0, 1.0, 3.0]), [1, 2], 1, 0)
    centre = (new[0] + 3.0 * new[1]) / 4.0
    np.testing.assert_allclose(centre[:2], 0.0, atol=1e-12 * R)
    assert centre[2] < 0.0


def test_a_cluster_balanced_over_its_pivot_is_left_alone():
    p = np.array([[0, 0, 0], [0, 0, 2 * R], [0, 0, 4 * R]], dtype=float)
    assert topple(p, np.full(3, R), np.ones(3), [1, 2], 1, 0) is None

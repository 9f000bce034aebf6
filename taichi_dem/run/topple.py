"""Clusters that a single contact holds up, toppled about it to their first touch.

A cluster of spheres stuck together that rests on the bed through one contact (a bridge of the
contact graph) is held by that contact's rolling and twisting limits alone. Off the contact's normal
line its weight has a couple about the normal, which twisting friction over a disc of a = sqrt(R* delta)
(~140 nm at 1 g) need not hold for a cluster of a few spheres. One that it does not hold turns about
the contact through every relaxation, and a released bed with such a cluster does not pass the
undamped check however often it is relaxed. It is moved on instead, as
the drop moves a fall on: the cluster, as one rigid body, rolls over its supporter (turns about the
supporter's centre, so the contact keeps its overlap) in the plane of its weight's couple until a
member touches anything else; then the relaxation starts again. This is a preparation device: the
roll is not the twist that the contact fails to hold, but both keep the one contact and end at a
first touch, and the bed is judged by the undamped check alone.
"""

import numpy as np

SCAN_STEP = 0.05                # largest move of a member per scanned angle, in radii of the smallest sphere
BISECTIONS = 60                 # halvings of the bracket around the first touch


def bridge_tree(pairs, wall_contacts, n):
    """The contact graph of n spheres plus a ground node (index n) joined once to a sphere per wall
    contact, searched depth-first from the ground: (parent, entry, exit, bridge) per node, where
    bridge[c] says that the edge from c to its parent is a bridge, so that c's subtree (the nodes
    with entry[c] <= entry < exit[c]) touches the rest only through that one contact. Nodes the
    search does not reach have entry -1."""
    ends = [np.asarray(pairs, dtype=int).reshape(-1, 2)]
    walled = np.repeat(np.arange(n), np.asarray(wall_contacts, dtype=int))
    ends.append(np.stack([walled, np.full(len(walled), n)], axis=1))
    edges = np.concatenate(ends)
    m = len(edges)
    # adjacency by edge id, so that two contacts between the same nodes (two walls) are no bridge
    heads = np.concatenate([edges[:, 1], edges[:, 0]])
    tails = np.concatenate([edges[:, 0], edges[:, 1]])
    ids = np.concatenate([np.arange(m), np.arange(m)])
    order = np.lexsort((heads, tails))
    start = np.searchsorted(tails[order], np.arange(n + 2))
    neighbour, edge_id = heads[order], ids[order]

    parent = np.full(n + 1, -1)
    parent_edge = np.full(n + 1, -1)
    entry = np.full(n + 1, -1)
    exit_ = np.full(n + 1, -1)
    low = np.zeros(n + 1, dtype=int)
    bridge = np.zeros(n + 1, dtype=bool)
    clock = 0
    entry[n] = low[n] = clock
    clock += 1
    stack = [(n, start[n])]
    while stack:
        u, k = stack[-1]
        if k < start[u + 1]:
            stack[-1] = (u, k + 1)
            v, e = neighbour[k], edge_id[k]
            if e == parent_edge[u]:
                continue
            if entry[v] < 0:
                parent[v], parent_edge[v] = u, e
                entry[v] = low[v] = clock
                clock += 1
                stack.append((v, start[v]))
            else:
                low[u] = min(low[u], entry[v])
        else:
            stack.pop()
            exit_[u] = clock
            p = parent[u]
            if p >= 0:
                low[p] = min(low[p], low[u])
                bridge[u] = low[u] > entry[p]
    return parent, entry, exit_, bridge


def hanging_group(tree, sphere):
    """The largest cluster that holds `sphere` and hangs from the supported bed through a single
    contact: (members, member, supporter), the supporter being a sphere index or None for the ground
    (a wall); None if `sphere` is held along two independent paths or not at all."""
    parent, entry, exit_, bridge = tree
    if entry[sphere] < 0:
        return None
    top, u = None, sphere
    while parent[u] >= 0:
        if bridge[u]:
            top = u
        u = parent[u]
    if top is None:
        return None
    inside = (entry >= entry[top]) & (entry < exit_[top])     # the ground, the root, is never inside
    ground = len(parent) - 1
    return np.flatnonzero(inside), int(top), None if parent[top] == ground else int(parent[top])


def clusters_to_topple(tree, restless):
    """The hanging groups (hanging_group) of the `restless` spheres that have two or more members,
    each once. A single sphere is left out: its weight has no couple about its contact's normal,
    and under adhesion rolling resistance holds its rolling couple many times over
    (mu_r R* 2 F_adh >> m g r), so one not at rest is still ringing down, which the next
    relaxation is for."""
    groups = {}
    for sphere in restless:
        hanging = hanging_group(tree, sphere)
        if hanging is not None and len(hanging[0]) > 1:
            groups[hanging[1]] = hanging
    return list(groups.values())


def _rotate(vectors, axis, angle):
    """Rodrigues' rotation of row vectors about the unit `axis`."""
    c, s = np.cos(angle), np.sin(angle)
    return vectors * c + np.cross(axis, vectors) * s + np.outer(vectors @ axis, axis) * (1.0 - c)


def topple(positions, radii, masses, group, member, supporter, walls=(), period=None, up=(0.0, 0.0, 1.0)):
    """New centres of the `group` (rigid) turned, in the plane of its weight's couple, about the
    centre of its `supporter` sphere (or about `member`'s own centre when it stands on a wall,
    supporter None) until a member first touches a sphere outside the group or a wall, or until its
    centre of mass hangs straight below the pivot; with the angle turned. None when the centre of
    mass is on the vertical through the pivot (no couple). `period`: the minimum image."""
    p = np.asarray(positions, dtype=float)
    radii = np.asarray(radii, dtype=float)
    group = np.asarray(group, dtype=int)
    up = np.asarray(up, dtype=float)
    pivot_index = member if supporter is None else supporter

    def image(delta):
        return period.minimum_image(delta) if period is not None else delta

    pivot = p[pivot_index]
    arm = image(p[group] - pivot)
    weight = np.asarray(masses, dtype=float)[group]
    centre = weight @ arm / weight.sum()
    axis = np.cross(up, centre)
    if np.linalg.norm(axis) <= 1e-9 * np.linalg.norm(centre):
        return None
    axis /= np.linalg.norm(axis)
    last = float(np.arccos(np.clip(-(centre @ up) / np.linalg.norm(centre), -1.0, 1.0)))

    reach = float(np.max(np.linalg.norm(arm, axis=1) + radii[group]))
    others = np.ones(len(p), dtype=bool)
    others[group] = False
    near = image(p - pivot)
    candidate = others & (np.linalg.norm(near, axis=1) <= reach + 2.0 * radii.max())
    obstacle, obstacle_r = near[candidate], radii[candidate]
    skip = np.zeros((len(group), len(obstacle)), dtype=bool)
    if supporter is not None:
        skip[np.flatnonzero(group == member), np.flatnonzero(np.flatnonzero(candidate) == supporter)] = True
    wall_terms = [(np.asarray(point, dtype=float) - pivot, np.asarray(normal, dtype=float)) for point, normal in walls]

    def gap(angle):
        x = _rotate(arm, axis, angle)
        d = np.linalg.norm(x[:, None, :] - obstacle[None, :, :], axis=2) - radii[group][:, None] - obstacle_r[None, :]
        d[skip] = np.inf
        out = float(d.min()) if d.size else np.inf
        for point, normal in wall_terms:
            w = (x - point) @ normal - radii[group]
            if supporter is None:
                w[group == member] = np.inf     # it stands on this wall and stays there
            out = min(out, float(w.min()))
        return out

    step = SCAN_STEP * float(radii.min()) / float(np.max(np.linalg.norm(arm, axis=1)))
    before, angle = 0.0, 0.0
    while angle < last:
        angle = min(last, angle + step)
        if gap(angle) <= 0.0:
            low, high = before, angle
            for _ in range(BISECTIONS):
                middle = 0.5 * (low + high)
                if gap(middle) <= 0.0:
                    high = middle
                else:
                    low = middle
            angle = high
            break
        before = angle
    return pivot + _rotate(arm, axis, angle), angle

"""Frames of a run for ParaView: VTU files per frame (meshio) and a .pvd time index.

Each frame has three parts in `frames.pvd`: part 0, `frames/frame_<step>.vtu`, the spheres as points
with point data `radius`, `velocity`, `force`, `n_contacts`, `id` and `ejected`; part 1,
`frames/contacts_<step>.vtu`, the contact network as lines between the centres of touching spheres
with cell data `overlap` (m), `overlap_ratio` (overlap / R*) and `hertz_force` (N, the elastic Hertz
force 4/3 E* sqrt(R*) overlap^1.5 of that overlap: a plastic or adhesive contact carries less);
part 2, `frames/walls.vtu`, the walls as squares (cell data `wall`, `normal`) spanning the spheres'
extent. With periodic sides the spheres are shown wrapped into the box, and a contact across the
boundary ends at the partner's image just outside it. Each file and the index are written
atomically, so a killed run leaves a readable series.
"""

from pathlib import Path

import meshio
import numpy as np

from .output import atomic_write_text, atomic_write_with


def frame_mesh(position, radius, velocity, force, n_contacts, ejected, angular_velocity=None):
    """Spheres as points; `angular_velocity` (rad/s) joins the point data when the run rotates."""
    n = len(radius)
    mesh = meshio.Mesh(
        points=np.asarray(position, dtype=np.float64),
        cells=[("vertex", np.arange(n, dtype=np.int64).reshape(-1, 1))],
        point_data={
            "radius": np.asarray(radius, dtype=np.float64),
            "velocity": np.asarray(velocity, dtype=np.float64),
            "force": np.asarray(force, dtype=np.float64),
            "n_contacts": np.asarray(n_contacts, dtype=np.int32),
            "id": np.arange(n, dtype=np.int32),
            "ejected": np.asarray(ejected, dtype=np.int32),
        },
    )
    if angular_velocity is not None:
        mesh.point_data["angular_velocity"] = np.asarray(angular_velocity, dtype=np.float64)
    return mesh


def contact_mesh(position, radius, estar, tolerance=1e-9, period=None):
    """The contact network: a line per pair of touching spheres, by the engine's rule (overlap above
    -tolerance x R*: 1e-9 in f64, 1e-5 in f32); `estar`: E* per pair, a function of the two index arrays.
    With periodic sides (`period`, scene.periodic.LateralPeriod) a pair touching across the boundary
    is a line from the lower id's centre to the nearest image of the other, an extra point outside the box."""
    from ..scene.periodic import near_pairs

    position = np.asarray(position, dtype=np.float64)
    radius = np.asarray(radius, dtype=np.float64)
    i, j, delta = near_pairs(position, 2.0 * float(radius.max()) * (1.0 + 1e-6), period)
    overlap = radius[i] + radius[j] - np.linalg.norm(delta, axis=1)
    r_star = radius[i] * radius[j] / (radius[i] + radius[j])
    touching = overlap > -tolerance * r_star
    i, j, r_star, delta = i[touching], j[touching], r_star[touching], delta[touching]
    overlap = np.maximum(overlap[touching], 0.0)
    force = 4.0 / 3.0 * estar(i, j) * np.sqrt(r_star) * overlap ** 1.5
    points, end = position, j.astype(np.int64)
    across = np.zeros(0, dtype=np.intp)
    if period is not None:                # the plain difference is off the minimum image by a period
        across = np.nonzero(np.any(np.abs(position[j] - position[i] - delta) > 0.5 * min(period.period), axis=1))[0]
    if len(across):
        points = np.concatenate([position, position[i[across]] + delta[across]])
        end = end.copy()
        end[across] = len(position) + np.arange(len(across))
    return meshio.Mesh(points=points, cells=[("line", np.stack([i.astype(np.int64), end], axis=1))],
                       cell_data={"overlap": [overlap], "overlap_ratio": [overlap / r_star], "hertz_force": [force]})


def walls_mesh(walls, position, radius):
    """Each plane wall as a square centred under the spheres, as wide as their extent (+ 2 diameters)."""
    position = np.asarray(position, dtype=np.float64)
    low = position.min(axis=0) - 2.0 * radius.max()
    high = position.max(axis=0) + 2.0 * radius.max()
    centre, half = 0.5 * (low + high), 0.5 * float(np.linalg.norm(high - low))
    points, quads, normals = [], [], []
    for k, wall in enumerate(walls):
        n = np.asarray(wall.normal, dtype=np.float64)
        p = np.asarray(wall.point, dtype=np.float64)
        foot = centre - np.dot(centre - p, n) * n
        u = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
        u /= np.linalg.norm(u)
        v = np.cross(n, u)
        points += [foot + half * (a * u + b * v) for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
        quads.append([4 * k, 4 * k + 1, 4 * k + 2, 4 * k + 3])
        normals.append(n)
    return meshio.Mesh(points=np.array(points).reshape(-1, 3), cells=[("quad", np.array(quads, dtype=np.int64)
                                                                        .reshape(-1, 4))],
                       cell_data={"wall": [np.arange(len(quads), dtype=np.int32)],
                                  "normal": [np.array(normals).reshape(-1, 3)]})


def write_mesh_atomically(path, mesh):
    atomic_write_with(path, lambda tmp: meshio.write(tmp, mesh))


class FrameWriter:
    def __init__(self, out_dir):
        self.dir = Path(out_dir) / "frames"
        self.index = Path(out_dir) / "frames.pvd"
        self.entries = []

    def write(self, time, mesh, step, contacts=None, walls=None):
        name = f"frame_{step:09d}.vtu"
        write_mesh_atomically(self.dir / name, mesh)
        if contacts is not None:
            write_mesh_atomically(self.dir / name.replace("frame_", "contacts_"), contacts)
        if walls is not None and len(walls.cells[0].data) and not (self.dir / "walls.vtu").exists():
            write_mesh_atomically(self.dir / "walls.vtu", walls)
        self.entries = [e for e in self.entries if e[1] != name] + [(time, name)]
        lines = []
        for t, f in self.entries:
            lines.append(f'    <DataSet timestep="{t:.17g}" part="0" file="frames/{f}"/>')
            if (self.dir / f.replace("frame_", "contacts_")).exists():
                lines.append(f'    <DataSet timestep="{t:.17g}" part="1" file="frames/{f.replace("frame_", "contacts_")}"/>')
            if (self.dir / "walls.vtu").exists():
                lines.append(f'    <DataSet timestep="{t:.17g}" part="2" file="frames/walls.vtu"/>')
        datasets = "\n".join(lines)
        atomic_write_text(self.index, '<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n'
                          f"  <Collection>\n{datasets}\n  </Collection>\n</VTKFile>\n")

    def state(self):
        return [list(e) for e in self.entries]

    def restore(self, entries):
        self.entries = [tuple(e) for e in entries]

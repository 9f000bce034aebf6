"""Scenes with periodic sides for the tests, and a minimum image of the tests' own.

A periodic scene needs a periodic bed: `bed_file` writes one (packing's .npz keys) and `raw_scene`
loads it with `kind = "file"`, unsettled, so that the spheres start exactly where a test puts them.
"""

import numpy as np

import packing
from builders import _toml_value
from taichi_dem.scene import scene_from_dict

BRONZE = {"density": 8800.0, "youngs_modulus": 110e9, "poisson_ratio": 0.33, "yield_stress": 1e9,
          "surface_energy": 1.2, "friction": 0.2}


def bed_file(path, positions, radii, box_min, box_max):
    """A bed with periodic sides at `path` (.npz); returns the path."""
    packing.save_bed(packing.Bed(positions=positions, radii=radii, box_min=box_min, box_max=box_max, periodic=True),
                     path)
    return path


def raw_scene(bed_path, *, effects, end_time=1e-6, particles=(), impact=None, floor=True, **sections):
    raw = {
        "simulation": {"dt": "auto", "end_time": end_time, "effects": list(effects)},
        "materials": {"bronze": dict(BRONZE)},
        "bed": {"kind": "file", "path": str(bed_path), "material": "bronze", "settle": False, "floor": floor},
    }
    if particles:
        raw["particles"] = [dict(p) for p in particles]
    if impact is not None:
        raw["impact"] = dict(impact)
    for name, table in sections.items():
        raw.setdefault(name, {}).update(table)
    return raw


def scene(raw, folder):
    return scene_from_dict(raw, base_dir=str(folder))


def minimum_image(delta, period):
    """x_j - x_i (..., 3) with x and y folded into [-L/2, L/2) by the test's own arithmetic."""
    delta = np.array(delta, dtype=float)
    for a in range(2):
        delta[..., a] = (delta[..., a] + 0.5 * period[a]) % period[a] - 0.5 * period[a]
    return delta


def write_toml(path, raw):
    """Write a raw scene (tables, and arrays of tables such as [[walls]]) as TOML; returns the path."""
    lines = []
    for name, value in raw.items():
        for table in value if isinstance(value, list) else [value]:
            lines.append(f"[[{name}]]" if isinstance(value, list) else f"[{name}]")
            lines += [f"{key} = {_toml_value(v)}" for key, v in table.items()]
            lines.append("")
    path.write_text("\n".join(lines))
    return path

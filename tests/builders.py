"""Tiny scenes built in code, and closed-form references computed independently of the package."""

import math

from taichi_dem.scene import scene_from_dict

BRONZE = {"density": 8800.0, "youngs_modulus": 110e9, "poisson_ratio": 0.33,
          "yield_stress": 0.2e9, "surface_energy": 0.4, "friction": 0.2}
GLASS = {"density": 2500.0, "youngs_modulus": 63e9, "poisson_ratio": 0.24,
         "yield_stress": 1e9, "surface_energy": 0.1, "friction": 0.3}


def scene(particles, *, effects=("hertz",), walls=(), materials=None, dt="auto", end_time=1e-6,
          integrator="velocity_verlet", gravity=(0.0, 0.0, -9.81), track_every=10, guards=None, **simulation):
    raw = {
        "simulation": {"dt": dt, "end_time": end_time, "integrator": integrator, "effects": list(effects),
                       "gravity": list(gravity), **simulation},
        "materials": materials or {"bronze": dict(BRONZE), "glass": dict(GLASS)},
        "particles": list(particles),
        "walls": list(walls),
        "output": {"track_every": track_every},
    }
    if guards:
        raw["guards"] = dict(guards)
    return scene_from_dict(raw)


def sphere(position, velocity=(0.0, 0.0, 0.0), diameter=55e-6, material="bronze", name=None, fixed=False):
    p = {"position": list(position), "velocity": list(velocity), "diameter": diameter, "material": material,
         "fixed": fixed}
    if name:
        p["name"] = name
    return p


# The same floor as TOML, for scene files written by the command-line tests.
BRONZE_FLOOR_TOML = """
[[walls]]
point = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]
material = "bronze"
"""


def floor(material="bronze", z=0.0):
    return {"point": [0.0, 0.0, z], "normal": [0.0, 0.0, 1.0], "material": material}


# ---------------------------------------------------------------- closed forms (Johnson 1987)

def e_star(m1, m2=None):
    m2 = m2 or m1
    return 1.0 / ((1 - m1["poisson_ratio"] ** 2) / m1["youngs_modulus"]
                  + (1 - m2["poisson_ratio"] ** 2) / m2["youngs_modulus"])


def sphere_mass(diameter, material):
    return math.pi / 6.0 * diameter ** 3 * material["density"]


def hertz_max_overlap(m_star, r_star, estar, v):
    return (15.0 * m_star * v * v / (16.0 * estar * math.sqrt(r_star))) ** 0.4


def hertz_contact_time(m_star, r_star, estar, v):
    return 2.868266 * (m_star ** 2 / (r_star * estar ** 2 * v)) ** 0.2


def lattice_impact(n=3, speed=0.6, end_time=2e-6, effects=("hertz", "gravity", "plasticity", "adhesion", "friction"),
                   offset=(27e-6, 27e-6), **sections):
    """Raw scene: a 54 um bronze sphere onto an n^3 bronze lattice (lands on top of a sphere by
    default). `sections` merge into the tables, e.g. simulation={"dt": 1e-9}, output={...}."""
    raw = {
        "simulation": {"dt": "auto", "end_time": end_time, "effects": list(effects)},
        "bed": {"kind": "cubic_lattice", "nx": n, "ny": n, "nz": n, "diameter": 54e-6, "material": "bronze"},
        "impact": {"speed": speed, "diameter": 54e-6, "material": "bronze", "offset": list(offset), "height": 1e-7},
    }
    for name, table in sections.items():
        raw.setdefault(name, {}).update(table)
    return raw


def _toml_value(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + "}"
    return repr(value)


def write_scene(path, raw):
    """Write a raw scene of plain tables (no arrays of tables) as a TOML file; returns the path."""
    lines = []
    for name, table in raw.items():
        lines.append(f"[{name}]")
        lines += [f"{key} = {_toml_value(value)}" for key, value in table.items()]
        lines.append("")
    path.write_text("\n".join(lines))
    return path

"""The small bed of the bed tests: 250 spheres, its acceptance limits relaxed for its size (its
bulk region is only ~2 diameters wide and more of its spheres touch a wall)."""

import math

SIMULATION = """
[simulation]
dt = "auto"
end_time = 1e-5
integrator = "velocity_verlet"
effects = ["hertz", "gravity", "plasticity", "adhesion", "friction"]
"""

SMALL_BED = SIMULATION + """
[bed]
kind = "random"
porosity = 0.48
n = 250
seed = 1
material = "bronze"
prep_surface_energy = 0.1
settle_load_time = 3e-4
settle_max_time = 6e-4
compaction = 0.02
min_coordination = 2.0
min_surface_coordination = 1.0
max_contactless_fraction = 0.1
max_force_ratio = 5.0
porosity_tolerance = 0.05
"""

# a 10 us run of a prepared bed file, no impact: the release check
FILE_BED = SIMULATION + """
[bed]
kind = "file"
path = "{path}"
material = "bronze"
"""

# 1e-3 of the kinetic energy of a 55 um bronze sphere (8800 kg/m^3) at 0.2 m/s
QUIET_LIMIT = 1e-3 * 0.5 * 8800.0 * math.pi / 6.0 * (55e-6) ** 3 * 0.2 ** 2


def small_bed(periodic=False):
    return SMALL_BED.replace('kind = "random"\n', 'kind = "random"\nperiodic = true\n') if periodic else SMALL_BED


def file_bed(path):
    return FILE_BED.format(path=path)


def cli(*argv):
    from taichi_dem.cli import main

    return main([str(a) for a in argv])

"""Built-in materials, SI units, each value with its source.

`yield_stress` is the paper's y, which is Thornton's (1997) limiting contact pressure p_y: it is
used as given, never converted from a uniaxial yield stress. `surface_energy` is the paper's
Gamma in F_adh = 3/2 pi R* Gamma (eq. 12), i.e. the work of adhesion w of JKR theory.

Gamma and y for micron metal powders are not measured in any source we could read; the values
below are calibrations, stated as such (see README, "Materials").
"""

MATERIAL_KEYS = (
    "density",          # kg/m^3
    "youngs_modulus",   # Pa
    "poisson_ratio",    # -
    "yield_stress",     # Pa, limiting contact pressure p_y
    "surface_energy",   # J/m^2, work of adhesion Gamma
    "friction",         # -, Coulomb coefficient mu
)

BUILTIN_MATERIALS = {
    "bronze": {
        # Phosphor bronze C5210 (Cu-8Sn): JX Nippon Mining & Metals phosphor-bronze table.
        "density": 8800.0,
        "youngs_modulus": 110e9,
        "poisson_ratio": 0.33,
        # Calibrated: between 1.6 sigma_y of annealed bronze (~0.2 GPa) and its hardness
        # (~0.8-1 GPa); chosen with surface_energy so that a sphere sticks below ~0.24 m/s
        # (PHYSICS.md sec. 3.4 calibration table). Not read from the paper.
        "yield_stress": 0.2e9,
        # Calibrated with yield_stress above (work of adhesion); van der Waals estimates give
        # 0.03-0.4 J/m^2, so this sits at the top of the physical range.
        "surface_energy": 0.4,
        # Not verified for clean bronze; typical DEM value for metal powders (0.1-0.3).
        "friction": 0.2,
    },
    "copper": {
        # Annealed C10800 copper: makeitfrom.com (E, nu, sigma_y = 75 MPa); rho: MatWeb 8930.
        "density": 8930.0,
        "youngs_modulus": 120e9,
        "poisson_ratio": 0.34,
        # 1.6-3 sigma_y of annealed copper = 0.12-0.23 GPa (Johnson 1985 first yield, Tabor).
        "yield_stress": 0.15e9,
        # Same calibration logic as bronze (PHYSICS.md sec. 3.4 table, p_y = 0.15 GPa).
        "surface_energy": 0.25,
        "friction": 0.2,
    },
    "glass": {
        # Soda-lime glass: E = 63 GPa, nu = 0.24, rho = 2500 kg/m^3 (typical handbook values).
        "density": 2500.0,
        "youngs_modulus": 63e9,
        "poisson_ratio": 0.24,
        # Glass is brittle; 1 GPa keeps it elastic at the speeds studied (as in the issue example).
        "yield_stress": 1e9,
        # Dry glass beads in air: work of adhesion of order 0.1 J/m^2 (JKR measurements); unverified.
        "surface_energy": 0.1,
        "friction": 0.3,
    },
}
